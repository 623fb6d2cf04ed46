"""shapemesh serve over real HTTP (uvicorn on 127.0.0.1, a free port): every endpoint, bad requests, sessions.

Facts checked: the served mesh is in the file's own numbering and frame; axis planes and pinned points hold
exactly (they are set, not approached); undo and redo give back the very states; sessions do not see each
other's edits, also when edited at the same time; every bad request gets a 4xx with a message and the
service answers the next request.
"""

from __future__ import annotations

import contextlib
import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

httpx = pytest.importorskip("httpx")
uvicorn = pytest.importorskip("uvicorn")

from shapemesh.mesh.obj import parse_obj, read_obj  # noqa: E402
from shapemesh.serve.run import open_service  # noqa: E402
from shapemesh.serve.sessions import Limits  # noqa: E402

DATA = Path(__file__).parent / "data"
HYPAR = DATA / "hypar.obj"
LIMITS = Limits(sessions=4, vertices=500, body_bytes=300_000, history=5)


@contextlib.contextmanager
def running(mesh=HYPAR, model=None, limits=LIMITS):
    """A service on 127.0.0.1 (a free port) in a thread: yields its URL; stopped after."""
    svc = open_service(mesh, model=model, port=0, limits=limits)
    server = uvicorn.Server(uvicorn.Config(svc.app, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [svc.sock]}, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.02)
    try:
        yield svc.url
    finally:
        server.should_exit = True
        thread.join(10)


@pytest.fixture(scope="module")
def url():
    with running() as u:
        yield u


@pytest.fixture
def client(url):
    with httpx.Client(base_url=url, timeout=60) as c:
        yield c


@pytest.fixture
def session(client):
    r = client.post("/api/sessions")
    assert r.status_code == 201, r.text
    sid = r.json()["session"]
    yield sid, r.json()
    client.delete(f"/api/sessions/{sid}")


def alive(client):
    assert client.get("/api").status_code == 200


def test_a_session_opens_on_the_mesh_in_its_own_numbering_and_grid(session):
    sid, body = session
    mesh = read_obj(HYPAR)
    assert np.array_equal(np.array(body["mesh"]["vertices"]), mesh.V)
    assert np.array_equal(np.array(body["mesh"]["faces"]), mesh.quads())
    g = body["mesh"]["grid"]
    assert g["label"] == "8x8" and len(g["rows"]) == 9 and len(g["columns"]) == 9
    # every edge of the mesh joins neighbours of one row or one column
    assert len(body["mesh"]["edges"]) == 2 * 8 * 9
    assert body["result"]["status"] == "met" and body["result"]["undo"] == 0
    assert np.array_equal(np.array(body["result"]["vertices"]), mesh.V)


def test_constraints_are_met_exactly_in_the_files_frame(client, session):
    sid, body = session
    row0 = body["mesh"]["grid"]["rows"][0]
    doc = {"version": 1, "up": "z", "constraints": [{"kind": "plane", "row": 0, "axis": "x", "offset": 0.3},
                                                     {"kind": "point", "vertices": [40], "move": [0, 0, 0.4]}]}
    r = client.put(f"/api/sessions/{sid}/constraints", json=doc)
    assert r.status_code == 200, r.text
    res = r.json()
    V = np.array(res["vertices"])
    V0 = np.array(body["mesh"]["vertices"])
    assert (V[row0, 0] == 0.3).all()
    assert np.array_equal(V[40], V0[40] + [0, 0, 0.4])
    assert res["status"] in ("met", "distorted") and res["status"] in res["status_line"]
    assert res["report"]["residual_max_over_diagonal"] == 0.0
    assert client.get(f"/api/sessions/{sid}/constraints").json() == doc
    # the stretch colours are each edge's length over the input's
    E = np.array(body["mesh"]["edges"])
    ratio = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1) / np.linalg.norm(V0[E[:, 1]] - V0[E[:, 0]], axis=1)
    assert np.allclose(res["stretch"], ratio, rtol=1e-12)
    assert client.get(f"/api/sessions/{sid}/result").json()["vertices"] == res["vertices"]


def test_drag_steps_pin_vertices_and_undo_redo_give_back_the_states(client, session):
    sid, body = session
    states = [body["result"]]
    states.append(client.put(f"/api/sessions/{sid}/constraints", json={"version": 1, "constraints": [
        {"kind": "plane", "row": 0, "axis": "z", "offset": 0.0}]}).json())
    for k in range(3):
        r = client.post(f"/api/sessions/{sid}/move", json={"vertices": [40], "to": [2.5, 2.5, 2.0 + 0.1 * k]})
        assert r.status_code == 200, r.text
        states.append(r.json())
        assert states[-1]["vertices"][40] == [2.5, 2.5, 2.0 + 0.1 * k]
    # one entry for the dragged vertex, however often it moved
    pins = [e for e in states[-1]["constraints"]["constraints"] if e["kind"] == "point"]
    assert pins == [{"kind": "point", "vertices": [40], "at": [2.5, 2.5, 2.2]}]
    row = body["mesh"]["grid"]["rows"][3]
    r = client.post(f"/api/sessions/{sid}/move", json={"row": 3, "by": [0, 0, 0.05]})
    before, after = np.array(states[-1]["vertices"]), np.array(r.json()["vertices"])
    assert np.allclose(after[row], before[row] + [0, 0, 0.05], rtol=0, atol=1e-12)
    assert (after[body["mesh"]["grid"]["rows"][0], 2] == 0).all()
    states.append(r.json())
    for k in range(len(states) - 2, -1, -1):
        back = client.post(f"/api/sessions/{sid}/undo").json()
        assert back["vertices"] == states[k]["vertices"] and back["constraints"] == states[k]["constraints"]
    r = client.post(f"/api/sessions/{sid}/undo")
    assert r.status_code == 409 and r.json() == {"error": "nothing to undo"}
    forward = client.post(f"/api/sessions/{sid}/redo").json()
    assert forward["vertices"] == states[1]["vertices"]
    for _ in range(len(states) - 2):
        client.post(f"/api/sessions/{sid}/redo")
    r = client.post(f"/api/sessions/{sid}/redo")
    assert r.status_code == 409 and r.json() == {"error": "nothing to redo"}


def test_history_is_bounded(client, session):
    sid, _ = session
    for k in range(LIMITS.history + 3):
        client.post(f"/api/sessions/{sid}/move", json={"vertices": [0], "by": [0, 0, 0.01]})
    assert client.get(f"/api/sessions/{sid}/result").json()["undo"] == LIMITS.history


def test_loading_a_mesh_as_obj_text_or_arrays(client, session):
    sid, body = session
    text = HYPAR.read_text()
    r = client.post("/api/sessions", json={"obj": text, "name": "h2"})
    assert r.status_code == 201
    other = r.json()["session"]
    assert r.json()["mesh"]["vertices"] == body["mesh"]["vertices"]
    V = np.array(body["mesh"]["vertices"]) * 2.0
    r = client.put(f"/api/sessions/{other}/mesh", json={"vertices": V.tolist(), "faces": body["mesh"]["faces"]})
    assert r.status_code == 200 and np.array_equal(np.array(r.json()["mesh"]["vertices"]), V)
    # keep_constraints: the document solved on the new mesh
    client.put(f"/api/sessions/{other}/constraints",
               json={"version": 1, "constraints": [{"kind": "plane", "column": 2, "axis": "y", "offset": 1.0}]})
    r = client.put(f"/api/sessions/{other}/mesh", json={"obj": text, "keep_constraints": True})
    col = r.json()["mesh"]["grid"]["columns"][2]
    assert (np.array(r.json()["result"]["vertices"])[col, 1] == 1.0).all()
    assert client.delete(f"/api/sessions/{other}").status_code == 200
    assert client.get(f"/api/sessions/{other}").status_code == 404


def test_saving_obj_3dm_and_the_constraints_file(client, session):
    sid, _ = session
    doc = {"version": 1, "constraints": [{"kind": "plane", "row": 8, "axis": "x", "offset": -0.2}]}
    res = client.put(f"/api/sessions/{sid}/constraints", json=doc).json()
    r = client.get(f"/api/sessions/{sid}/mesh.obj")
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    saved = parse_obj(r.text)
    assert np.array_equal(saved.V, np.array(res["vertices"]))        # 17 digits: exact
    assert json.loads(client.get(f"/api/sessions/{sid}/constraints.json").text) == doc
    pytest.importorskip("rhino3dm")
    from shapemesh.mesh.rhino import read_3dm

    r = client.get(f"/api/sessions/{sid}/mesh.3dm")
    path = Path(__import__("tempfile").mkdtemp()) / "m.3dm"
    path.write_bytes(r.content)
    V, F = read_3dm(path)
    assert np.allclose(V, np.array(res["vertices"]), rtol=0, atol=1e-6)   # single precision in Rhino meshes
    assert np.array_equal(F, saved.quads())


def test_the_page_the_openapi_and_the_vendored_three_js(client):
    page = client.get("/")
    assert page.status_code == 200 and "app.js" in page.text and "importmap" in page.text
    assert client.get("/static/app.js").status_code == 200
    three = client.get("/static/vendor/three/three.module.js")
    assert three.status_code == 200 and "REVISION" in three.text
    assert "MIT" in client.get("/static/vendor/three/LICENSE").text
    spec = client.get("/openapi.json").json()
    for path in ("/api/sessions", "/api/sessions/{sid}/move", "/api/sessions/{sid}/constraints",
                 "/api/sessions/{sid}/undo", "/api/sessions/{sid}/explore"):
        assert path in spec["paths"]
    assert client.get("/docs").status_code == 200


BAD = [
    ("post", "/api/sessions/{sid}/move", {"content": b"{not json"}, 422, "not the JSON asked for"),
    ("put", "/api/sessions/{sid}/constraints", {"content": b"[1, 2"}, 422, "not the JSON asked for"),
    ("post", "/api/sessions/{sid}/move", {"json": {"vertices": [81], "by": [0, 0, 1]}}, 400,
     "vertex 81 is out of range: the mesh has 81 vertices"),
    ("post", "/api/sessions/{sid}/move", {"json": {"vertices": [1], "by": [0, 0]}}, 400, "three finite numbers"),
    ("post", "/api/sessions/{sid}/move", {"json": {"vertices": [1, 2], "to": [0, 0, 1]}}, 400, "'to' moves one"),
    ("post", "/api/sessions/{sid}/move", {"json": {"row": 9, "by": [0, 0, 1]}}, 400, "row 9 is out of range"),
    ("post", "/api/sessions/{sid}/move", {"json": {"by": [0, 0, 1]}}, 400, "exactly one of"),
    ("put", "/api/sessions/{sid}/constraints", {"json": {"version": 2, "constraints": []}}, 400, "'version' must be 1"),
    ("put", "/api/sessions/{sid}/constraints", {"json": {"version": 1, "constraints": [{"kind": "twist"}]}}, 400,
     "constraints[0]: unknown kind 'twist'"),
    ("put", "/api/sessions/{sid}/constraints",
     {"json": {"version": 1, "constraints": [{"kind": "plane", "row": 0, "axis": "x", "offset": 0},
                               {"kind": "plane", "row": 0, "axis": "x", "offset": 1}]}}, 400, "contradictory"),
    ("put", "/api/sessions/{sid}/constraints", {"json": {"version": 1, "constraints": [{"kind": "point", "vertices": [1],
                                                                             "at": [0, 0, 1e300]}]}}, 400, "finite"),
    ("post", "/api/sessions/nosuch/move", {"json": {"vertices": [1], "by": [0, 0, 1]}}, 404, "no session"),
    ("get", "/api/sessions/nosuch/result", {}, 404, "no session"),
    ("delete", "/api/sessions/nosuch", {}, 404, "no session"),
    ("post", "/api/sessions", {"json": {"obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n"}}, 400, "triangle"),
    ("post", "/api/sessions", {"json": {"vertices": [[0, 0, 0]], "faces": [[0, 1, 2, 3]]}}, 400, "out of range"),
    ("post", "/api/sessions/{sid}/reconstruct", {}, 409, "no model is loaded"),
    ("get", "/api/sessions/{sid}/explore", {}, 409, "no model is loaded"),
]


@pytest.mark.parametrize("method, path, kw, status, message", BAD, ids=[f"{b[0]} {b[1]} {b[3]}" for b in BAD])
def test_a_bad_request_gets_a_4xx_with_a_message_and_the_service_stays_up(client, session, method, path, kw,
                                                                         status, message):
    sid, _ = session
    r = getattr(client, method)(path.format(sid=sid), **kw)
    assert r.status_code == status, r.text
    assert message in r.json()["error"]
    alive(client)


def test_a_bad_edit_leaves_the_session_as_it_was(client, session):
    sid, _ = session
    before = client.get(f"/api/sessions/{sid}/result").json()
    client.post(f"/api/sessions/{sid}/move", json={"vertices": [999], "by": [0, 0, 1]})
    assert client.get(f"/api/sessions/{sid}/result").json() == before


def test_a_huge_body_gets_413_declared_or_chunked(client, session):
    sid, _ = session
    big = b'{"obj": "' + b"v 0 0 0\\n" * 50_000 + b'"}'
    assert len(big) > LIMITS.body_bytes
    r = client.post("/api/sessions", content=big, headers={"Content-Type": "application/json"})
    assert r.status_code == 413 and "larger than" in r.json()["error"]

    def chunks():
        for k in range(0, len(big), 65536):
            yield big[k:k + 65536]

    r = client.post("/api/sessions", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413
    alive(client)


def test_a_mesh_beyond_the_vertex_limit_gets_413(client):
    n = 23  # 24 x 24 = 576 vertices > 500
    V = [[i, j, 0.0] for j in range(n + 1) for i in range(n + 1)]
    F = [[j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i + 1, (j + 1) * (n + 1) + i]
         for j in range(n) for i in range(n)]
    r = client.post("/api/sessions", json={"vertices": V, "faces": F})
    assert r.status_code == 413 and "at most 500" in r.json()["error"]


def test_sessions_are_bounded_and_a_deleted_one_makes_room(url):
    with httpx.Client(base_url=url, timeout=60) as c:
        open_now = len(c.get("/api/sessions").json()["sessions"])
        made = [c.post("/api/sessions").json()["session"] for _ in range(LIMITS.sessions - open_now)]
        r = c.post("/api/sessions")
        assert r.status_code == 429 and "sessions are open" in r.json()["error"]
        c.delete(f"/api/sessions/{made.pop()}")
        made.append(c.post("/api/sessions").json()["session"])
        for sid in made:
            c.delete(f"/api/sessions/{sid}")


def test_concurrent_sessions_do_not_see_each_others_edits(url):
    with httpx.Client(base_url=url, timeout=120) as c:
        sids = [c.post("/api/sessions").json()["session"] for _ in range(3)]
    errors, done = [], {}

    def drag(k, sid):
        try:
            with httpx.Client(base_url=url, timeout=120) as c:
                for step in range(4):
                    r = c.post(f"/api/sessions/{sid}/move", json={"vertices": [k * 10], "to": [0.0, 0.0, k + 0.1 * step]})
                    assert r.status_code == 200, r.text
                done[sid] = r.json()
        except Exception as e:  # noqa: BLE001 (reported below)
            errors.append(e)

    threads = [threading.Thread(target=drag, args=(k, sid)) for k, sid in enumerate(sids)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors, errors
    with httpx.Client(base_url=url, timeout=60) as c:
        for k, sid in enumerate(sids):
            res = c.get(f"/api/sessions/{sid}/result").json()
            assert res == done[sid]
            pins = [e for e in res["constraints"]["constraints"] if e["kind"] == "point"]
            last = [0.0, 0.0, k + 0.1 * 3]
            assert pins == [{"kind": "point", "vertices": [k * 10], "at": last}]
            assert res["vertices"][k * 10] == last
            c.delete(f"/api/sessions/{sid}")


def test_a_service_without_a_mesh_asks_for_one():
    with running(mesh=None) as u, httpx.Client(base_url=u) as c:
        r = c.post("/api/sessions")
        assert r.status_code == 400 and "no mesh of its own" in r.json()["error"]
        assert c.post("/api/sessions", json={"obj": HYPAR.read_text()}).status_code == 201


def test_the_command_prints_the_url_and_serves_the_page(tmp_path):
    p = subprocess.Popen([sys.executable, "-m", "shapemesh", "serve", str(HYPAR), "--port", "0"],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = p.stdout.readline()  # the URL is the command's result: stdout
        m = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
        assert m, line
        assert httpx.get(m.group(1), timeout=30).status_code == 200
        assert httpx.post(m.group(1) + "api/sessions", timeout=60).status_code == 201
    finally:
        p.terminate()
        p.wait(30)


def test_the_command_refuses_a_taken_port_in_one_line():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        r = subprocess.run([sys.executable, "-m", "shapemesh", "serve", "--port", str(port)], capture_output=True,
                           text=True, timeout=120)
    finally:
        s.close()
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and f"cannot listen on 127.0.0.1:{port}" in r.stderr


def test_another_host_is_opened_with_a_warning(monkeypatch, capsys):
    from shapemesh.cli import serve as cli_serve
    from shapemesh.serve import run

    class Fake:
        url = "http://0.0.0.0:1/"

        def run(self):
            pass

    monkeypatch.setattr(run, "open_service", lambda *a, **k: Fake())
    cli_serve.serve(mesh=None, model=None, port=1, host="0.0.0.0", device="cpu")
    out = capsys.readouterr()
    assert "warning: listening on 0.0.0.0" in out.out + out.err


@pytest.mark.slow  # a tiny autoencoder trained first (tests/conftest.py's tiny_models)
def test_the_learned_space_endpoints_with_a_model(tiny_models, tmp_path):
    from shapemesh.mesh.grid import grid_faces
    from shapemesh.mesh.obj import write_obj
    from tests.conftest import smooth_grid

    a, b = tmp_path / "a.obj", tmp_path / "b.obj"
    write_obj(a, smooth_grid(4, seed=1), grid_faces(4))
    write_obj(b, smooth_grid(4, seed=2), grid_faces(4))
    with running(mesh=a, model=tiny_models[1]) as u, httpx.Client(base_url=u, timeout=120) as c:
        about = c.get("/api").json()
        assert about["model"]["kind"] == "autoencoder" and about["model"]["size"] == 4
        sid = c.post("/api/sessions").json()["session"]
        r = c.post(f"/api/sessions/{sid}/reconstruct")
        assert r.status_code == 200, r.text
        assert np.array(r.json()["vertices"]).shape == (25, 3) and np.isfinite(r.json()["error"])
        r = c.get(f"/api/sessions/{sid}/explore", params={"directions": 2, "steps": 1, "basis": "jacobian"})
        assert r.status_code == 200, r.text
        ex = r.json()
        assert np.array(ex["vertices"]).shape == (2, 3, 25, 3) and ex["t"] == [-1.0, 0.0, 1.0]
        assert max(d[1] for d in ex["displacement"]) < 1e-3        # step 0 is the design itself
        assert c.get(f"/api/sessions/{sid}/explore", params={"steps": 11}).status_code == 400
        r = c.post(f"/api/sessions/{sid}/interpolate", json={"obj": b.read_text(), "steps": 3})
        assert r.status_code == 200, r.text
        blend = np.array(r.json()["vertices"])
        assert blend.shape == (3, 25, 3) and r.json()["t"] == [0.0, 0.5, 1.0]
        assert np.allclose(blend[0], read_obj(a).V, rtol=0, atol=1e-9)   # A itself at t = 0
        r = c.post(f"/api/sessions/{sid}/interpolate", json={"obj": b.read_text(), "space": "nowhere"})
        assert r.status_code == 400 and "space must be" in r.json()["error"]
        # with a model the solve is constrain's 'auto': the projection, the learned space where it distorts
        r = c.put(f"/api/sessions/{sid}/constraints",
                  json={"version": 1, "constraints": [{"kind": "point", "vertices": [0], "move": [0, 0, 0.2]}]})
        assert r.status_code == 200 and r.json()["report"]["method_asked"] == "auto"


def test_an_idle_session_gives_way_to_a_new_one():
    from shapemesh.serve.sessions import Sessions

    mesh = read_obj(HYPAR)
    box = Sessions(Limits(sessions=2, idle_seconds=0.0))
    first = box.create(mesh.V, mesh.quads())
    second = box.create(mesh.V, mesh.quads())
    second.touched = first.touched + 1.0                 # the first is the longer idle
    third = box.create(mesh.V, mesh.quads())
    assert sorted(box.ids()) == sorted([second.id, third.id])
    assert np.array_equal(third.current.solved.V, mesh.V)


def test_drag_steps_meet_the_constraints_and_settle_solves_fully(client, session):
    sid, body = session
    doc = {"version": 1, "constraints": [{"kind": "plane", "row": 0, "axis": "z", "offset": 0.0}]}
    client.put(f"/api/sessions/{sid}/constraints", json=doc)
    row0 = body["mesh"]["grid"]["rows"][0]
    for k in range(3):
        r = client.post(f"/api/sessions/{sid}/move", json={"vertices": [40], "by": [0, 0, 0.05], "drag": True})
        res = r.json()
        assert r.status_code == 200 and res["settled"] is False
        V = np.array(res["vertices"])
        assert (V[row0, 2] == 0).all()                              # exact during the drag too
    dragged = res
    settled = client.post(f"/api/sessions/{sid}/settle").json()
    assert settled["settled"] is True and settled["undo"] == dragged["undo"]   # no new history step
    V = np.array(settled["vertices"])
    assert (V[row0, 2] == 0).all() and V[40].tolist() == dragged["vertices"][40]
    # the full solve from the drag's end is where a full solve of the document ends
    full = client.put(f"/api/sessions/{sid}/constraints", json=settled["constraints"]).json()
    diag = np.linalg.norm(V.max(0) - V.min(0))
    assert np.abs(np.array(full["vertices"]) - V).max() < 1e-3 * diag
    again = client.post(f"/api/sessions/{sid}/settle").json()   # settled already: nothing to do
    assert again["vertices"] == full["vertices"]
