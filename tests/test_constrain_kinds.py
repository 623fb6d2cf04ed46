"""constrain's kinds beyond points and planes: planar faces, edge-length bounds, curves, mirror symmetry, soft terms.

Each family: its residual is zero (to 1e-9 of the mean edge) after the projection, the result does not
depend on the file's numbering nor on a move that keeps the vertical, and its document form reads back
as the same constraints. The issue's acceptance checks (the hypar planarized, the planar shell's crown
raised) and the infeasible case's exit 3 are here too.
"""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.app.constraint_flags import flags_to_set
from shapemesh.app.shape import solve
from shapemesh.cli import app
from shapemesh.constrain.distortion import mesh_edges
from shapemesh.constrain.document import (CloseTo, ConstraintSet, Fairness, dump_constraints, load_constraints,
                                          read_document)
from shapemesh.constrain.kinds import closest_on_polylines, planarity, resolve
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import flat_grid, grid_faces, row_vertices, vertex_index
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.topology import recognise_grid
from shapemesh.user_mesh import UserMesh
from tests.conftest import DATA, smooth_grid

runner = CliRunner()
# The same problem in another numbering and frame ends at the same mesh to the solver's convergence
# (its stops are relative decreases of the cost), not to round-off.
INVARIANT = 1e-6
SHELL = DATA / "quadmesh_planar.obj"


def mean_edge(V, F):
    E = mesh_edges(F)
    return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


def ratios(A, B, F):
    E = mesh_edges(F)
    return np.linalg.norm(B[E[:, 0]] - B[E[:, 1]], axis=1) / np.linalg.norm(A[E[:, 0]] - A[E[:, 1]], axis=1)


def doc(*entries, up="z"):
    return {"version": 1, "up": up, "constraints": list(entries)}


def upright_copy(V, F, seed):
    """The mesh renumbered, turned about z and moved: (U, FU, perm, R, t) with U[perm[v]] = R V[v] + t."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    a = rng.uniform(0, 2 * np.pi)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    t = np.array([40.0, -25.0, 3.0])
    U = np.empty_like(V)
    U[perm] = V @ R.T + t
    return U, perm[np.asarray(F)], perm, R, t


def dome(n, h=0.4):
    """A symmetric, doubly curved n x n grid (about x = 0 and y = 0), faces not planar."""
    V = flat_grid(n)
    V[:, 2] = h * (1 - V[:, 0] ** 2) * (1 - 0.5 * V[:, 1] ** 2)
    return V


# -- the document ---------------------------------------------------------------------------------


def test_every_flag_is_one_entry_and_reads_back():
    cs = flags_to_set(fix_point=["0=1,2,3"], move_point=["4=0,0,0.5"], fix_plane=["x=0:row=0", "1,1,0=2:column=2"],
                      hold=["corners", "3,5"], planar=["all", "rows=0,1"], edge_length=["0.9..1.1"],
                      edge_ratio=["0.95..1.05"], on_curve=["row=0", "column=4"], keep_boundary=True,
                      mirror=["x=2.5", "0,1,0=1"], close_to=["ref.obj:3"], fairness=0.5, up="y")
    kinds = [c.kind for c in cs.items]
    assert kinds == ["point", "point", "plane", "plane", "point", "point", "planar", "planar", "edge-length",
                     "edge-length", "on-curve", "on-curve", "boundary", "mirror", "mirror", "close-to", "fairness"]
    d = cs.to_document()
    assert d["version"] == 1 and d["up"] == "y"
    back = read_document(json.loads(json.dumps(d)))
    assert back == cs and back.to_document() == d
    assert d["constraints"][1] == {"kind": "point", "vertices": [4], "move": [0.0, 0.0, 0.5]}
    assert d["constraints"][3] == {"kind": "plane", "column": 2, "normal": [1.0, 1.0, 0.0], "offset": 2.0}
    assert d["constraints"][7] == {"kind": "planar", "rows": [0, 1]}
    assert d["constraints"][9] == {"kind": "edge-length", "min": 0.95, "max": 1.05, "relative": True}
    assert d["constraints"][15] == {"kind": "close-to", "reference": "ref.obj", "weight": 3.0}


def test_flags_and_file_give_the_same_result(tmp_path):
    V, F = dome(4), grid_faces(4)
    src = tmp_path / "m.obj"
    write_obj(src, V, F)
    flags = ["--planar", "--hold", "corners", "--edge-ratio", "0.9..1.2"]
    r = runner.invoke(app, ["constrain", str(src), *flags, "--print-constraints"])
    assert r.exit_code == 0, r.output
    (tmp_path / "c.json").write_text(r.stdout)
    assert read_document(json.loads(r.stdout)) == flags_to_set(planar=["all"], hold=["corners"],
                                                               edge_ratio=["0.9..1.2"])
    a = runner.invoke(app, ["constrain", str(src), *flags, "-o", str(tmp_path / "a.obj")])
    b = runner.invoke(app, ["constrain", str(src), "--constraints", str(tmp_path / "c.json"),
                            "-o", str(tmp_path / "b.obj")])
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    assert np.array_equal(read_obj(tmp_path / "a.obj").V, read_obj(tmp_path / "b.obj").V)
    # --print-constraints PATH writes the file.
    r = runner.invoke(app, ["constrain", str(src), "--planar", "rows=1", "--print-constraints",
                            str(tmp_path / "p.json")])
    assert r.exit_code == 0 and load_constraints(tmp_path / "p.json") == flags_to_set(planar=["rows=1"])


def test_document_errors_name_the_entry(tmp_path):
    for bad, message in [({"version": 1, "constraints": [{"kind": "planar", "faces": "some"}]},
                          r"constraints\[0\] \(planar\): 'faces' must be a non-empty list"),
                         ({"version": 1, "constraints": [{"kind": "mirror", "axis": "x", "normal": [1, 0, 0]}]},
                          r"constraints\[0\] \(mirror\): give either 'axis'"),
                         ({"version": 1, "constraints": [{"kind": "fairness", "weight": -1}]},
                          r"constraints\[0\] \(fairness\): 'weight' must be >= 0"),
                         ({"version": 1, "constraints": [{"kind": "point", "vertices": [1.5]}]},
                          r"constraints\[0\] \(point\): 'vertices' must hold whole numbers"),
                         ({"version": 1, "up": "w", "constraints": []}, "'up' must be x, y or z"),
                         ({"version": 1, "extra": 1}, "unknown key 'extra'")]:
        with pytest.raises(ShapemeshError, match=message):
            read_document(bad)
    cs = ConstraintSet(items=[CloseTo(reference="ref.obj", weight=2.0), Fairness(0.1)])
    (tmp_path / "sub").mkdir()
    dump_constraints(cs, tmp_path / "sub" / "c.json")
    # A file's reference is relative to the file.
    assert load_constraints(tmp_path / "sub" / "c.json").items[0].reference == str(tmp_path / "sub" / "ref.obj")


# -- planar -----------------------------------------------------------------------------------------


def test_planarity_measure():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.3]], float)
    # The fourth vertex is 0.3 above the plane of the others; another choice of "fourth" sees it as well.
    assert planarity(V, np.array([[0, 1, 2, 3]]))[0] == pytest.approx(0.3, rel=1e-12)
    assert planarity(V, np.array([[0, 1, 2, 3]]))[0] == planarity(V, np.array([[2, 3, 0, 1]]))[0]
    assert planarity(V * [1, 1, 0], np.array([[0, 1, 2, 3]]))[0] == 0


def test_hypar_planarized_with_planar_alone():
    """The issue's check: every face planar to 1e-9 of the mean edge, edge ratios within [0.8, 1.25]."""
    m = UserMesh.read(DATA / "hypar.obj", None)
    assert planarity(m.V, m.F).max() / mean_edge(m.V, m.F) > 0.1       # 0.14: far from planar
    c = solve(m.V, m.F, doc({"kind": "planar"}), method="project")
    assert c.status == "met"
    assert planarity(c.V, m.F).max() <= 1e-9 * mean_edge(c.V, m.F)
    q = ratios(m.V, c.V, m.F)
    assert 0.8 <= q.min() and q.max() <= 1.25
    assert c.report["residuals"]["planar"]["max_over_mean_edge"] <= 1e-9


def test_planar_shell_crown_raised_keeps_planarity():
    """The issue's check: the COMPAS planar shell, corners held, crown raised 10%: planar to 1e-9."""
    m = UserMesh.read(SHELL, None)
    g = recognise_grid(m.F, len(m.V), m.V)
    n = g.shape[0]
    mid = int(g.perm[vertex_index(g.size, n // 2, n // 2)])
    diag = float(np.linalg.norm(m.V.max(0) - m.V.min(0)))
    c = solve(m.V, m.F, doc({"kind": "planar"}, {"kind": "point", "corners": True},
                            {"kind": "point", "vertices": [mid], "move": [0, 0, 0.1 * diag]}), method="project")
    assert c.status in ("met", "distorted")                     # the crown itself stretches the corner quads
    assert planarity(c.V, m.F).max() <= 1e-9 * mean_edge(c.V, m.F)
    assert np.linalg.norm(c.V[mid] - m.V[mid] - [0, 0, 0.1 * diag]) < 1e-12 * diag


def test_planar_rows_only_and_invariance():
    """Two rows of faces planar: those hold, the result follows renumbering and turns about z."""
    n = 4
    V, F = dome(n), grid_faces(n)
    d = doc({"kind": "planar", "rows": [0, 1]}, {"kind": "point", "corners": True})
    c = solve(V, F, d, method="project")
    rows01 = F[: 2 * n]
    assert planarity(c.V, rows01).max() <= 1e-9 * mean_edge(c.V, F)
    assert planarity(c.V, F[2 * n:]).max() > 1e-3                 # the others were left curved
    # The same faces by index (a renumbered file's rows may be another side of the grid).
    assert solve(V, F, doc({"kind": "planar", "faces": list(range(2 * n))}, {"kind": "point", "corners": True}),
                 method="project").V.tolist() == c.V.tolist()
    U, FU, perm, R, t = upright_copy(V, F, seed=3)
    cu = solve(U, FU, doc({"kind": "planar", "faces": list(range(2 * n))}, {"kind": "point", "corners": True}),
               method="project")
    assert np.abs(cu.V[perm] - (c.V @ R.T + t)).max() < INVARIANT * mean_edge(V, F)


# -- edge lengths ---------------------------------------------------------------------------------


def test_edge_bounds_hold_and_some_are_active():
    n = 4
    V, F = smooth_grid(n, seed=2), grid_faces(n)
    mid = int(vertex_index(n, n // 2, n // 2))
    L = mean_edge(V, F)
    E = mesh_edges(F)
    L0 = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    lo, hi = 0.9 * L0.min(), 1.1 * L0.max()
    d = doc({"kind": "point", "corners": True}, {"kind": "point", "vertices": [mid], "move": [0, 0, 0.5]},
            {"kind": "edge-length", "min": lo, "max": hi})
    c = solve(V, F, d, method="project")
    length = np.linalg.norm(c.V[E[:, 0]] - c.V[E[:, 1]], axis=1)
    assert length.max() <= hi + 1e-9 * L and length.min() >= lo - 1e-9 * L
    assert c.report["residuals"]["edge-length"]["max_over_mean_edge"] <= 1e-9
    # Relative bounds, the crown lowered: no edge longer than now, none shorter than 0.97 of it; the
    # bounds the shape-keeping terms push against are met exactly (active), the others are inside.
    d = doc({"kind": "point", "corners": True}, {"kind": "point", "vertices": [mid], "move": [0, 0, -0.1]},
            {"kind": "edge-length", "min": 0.97, "max": 1.0, "relative": True})
    c = solve(V, F, d, method="project")
    q = ratios(V, c.V, F)
    assert c.status == "met" and q.max() <= 1 + 1e-9 and q.min() >= 0.97 - 1e-9
    e = c.report["residuals"]["edge-length"]
    assert e["max_over_mean_edge"] <= 1e-9 and 0 < e["at_upper"] < len(E)
    U, FU, perm, R, t = upright_copy(V, F, seed=4)
    du = doc({"kind": "point", "corners": True}, {"kind": "point", "vertices": [int(perm[mid])], "move": [0, 0, -0.1]},
             {"kind": "edge-length", "min": 0.97, "max": 1.0, "relative": True})
    cu = solve(U, FU, du, method="project")
    assert np.abs(cu.V[perm] - (c.V @ R.T + t)).max() < INVARIANT * mean_edge(V, F)


# -- curves ---------------------------------------------------------------------------------------


def test_closest_point_on_polylines():
    a = np.array([[[0, 0, 0], [1, 0, 0]]], float)
    b = np.array([[[1, 0, 0], [1, 1, 0]]], float)
    cp, u, inner = closest_on_polylines(np.array([[0.5, -0.2, 0.1]]), a, b)
    assert np.allclose(cp, [[0.5, 0, 0]]) and np.allclose(u, [[1, 0, 0]]) and inner[0]
    cp, _, inner = closest_on_polylines(np.array([[2.0, 2.0, 0]]), a, b)
    assert np.allclose(cp, [[1, 1, 0]]) and not inner[0]


def test_on_curve_and_boundary_slide_on_their_input_curves():
    n = 4
    V, F = dome(n), grid_faces(n)
    mid = int(vertex_index(n, n // 2, n // 2))
    g = recognise_grid(F, len(V), V)
    # A row vertex pulled along the row: it slides, the row stays on its polyline.
    row = row_vertices(n, 0)
    d = doc({"kind": "on-curve", "row": 0}, {"kind": "point", "vertices": [mid], "move": [0.3, 0.2, 0.2]})
    c = solve(V, F, d, method="project")
    cs = read_document(d)
    des = resolve(cs, V, F, g)
    cp, _, _ = closest_on_polylines(c.V[des.curve_vertex], des.seg_a, des.seg_b)
    assert np.abs(c.V[des.curve_vertex] - cp).max() <= 1e-9 * mean_edge(c.V, F)
    assert np.abs(c.V[row] - V[row]).max() > 1e-3                         # it moved: slid, not held
    # The whole boundary on its curves, and the same in another numbering and frame.
    d = doc({"kind": "boundary"}, {"kind": "point", "vertices": [mid], "move": [0, 0, 0.3]})
    c = solve(V, F, d, method="project")
    assert c.report["residuals"]["on-curve"]["max_over_mean_edge"] <= 1e-9
    U, FU, perm, R, t = upright_copy(V, F, seed=5)
    cu = solve(U, FU, doc({"kind": "boundary"}, {"kind": "point", "vertices": [int(perm[mid])],
                                                 "move": [0, 0, 0.3]}), method="project")
    assert np.abs(cu.V[perm] - (c.V @ R.T + t)).max() < INVARIANT * mean_edge(V, F)


# -- mirror ---------------------------------------------------------------------------------------


def test_mirror_pairs_by_grid_symmetry_and_holds():
    n = 4
    V, F = dome(n), grid_faces(n)
    V[:, 0] += 2.5                                          # symmetric about x = 2.5
    i = int(vertex_index(n, 1, 1))
    d = doc({"kind": "mirror", "axis": "x", "offset": 2.5}, {"kind": "point", "vertices": [i], "move": [0, 0, 0.3]})
    c = solve(V, F, d, method="project")
    assert c.status == "met"
    M = c.V * [-1, 1, 1] + [5.0, 0, 0]
    partner = vertex_index(n, np.arange(n + 1)[:, None], n - np.arange(n + 1)[None, :]).reshape(-1)
    assert np.abs(M[np.arange(len(V))] - c.V[partner]).max() <= 1e-9 * mean_edge(V, F)
    assert c.report["mirror"][0]["pairs"] == 10 and c.report["mirror"][0]["on_plane"] == 5
    # Another numbering, turned about z: the mirror plane turns with it.
    U, FU, perm, R, t = upright_copy(V, F, seed=6)
    nrm = R @ [1.0, 0, 0]
    du = doc({"kind": "mirror", "normal": nrm.tolist(), "offset": float(nrm @ (R @ [2.5, 0, 0] + t))},
             {"kind": "point", "vertices": [int(perm[i])], "move": [0, 0, 0.3]})
    cu = solve(U, FU, du, method="project")
    assert np.abs(cu.V[perm] - (c.V @ R.T + t)).max() < INVARIANT * mean_edge(V, F)
    with pytest.raises(ShapemeshError, match="no symmetry of the grid pairs the mesh"):
        solve(V, F, doc({"kind": "mirror", "axis": "x", "offset": 40.0}), method="project")


# -- soft terms -----------------------------------------------------------------------------------


def test_close_to_and_fairness_pull_their_way():
    n = 4
    V, F = smooth_grid(n, seed=2), grid_faces(n)
    mid = int(vertex_index(n, n // 2, n // 2))
    base = [{"kind": "point", "corners": True}, {"kind": "point", "vertices": [mid], "move": [0, 0, 0.4]}]
    free = solve(V, F, doc(*base), method="project").V
    near = [solve(V, F, doc(*base, {"kind": "close-to", "vertices": V.tolist(), "weight": w}), method="project").V
            for w in (1.0, 100.0)]
    far = [np.linalg.norm(W - V, axis=1).sum() for W in (free, *near)]
    assert far[0] > far[1] > far[2]                       # closer to the reference as its weight grows
    from shapemesh.constrain.pipeline import roughness

    g = recognise_grid(F, len(V), V)
    rough = [roughness(g.to_canonical(solve(V, F, doc(*base, *([{"kind": "fairness", "weight": w}] if w else [])),
                                            method="project").V), n) for w in (0.0, 1.0)]
    assert rough[1] < rough[0]


# -- infeasible -------------------------------------------------------------------------------------


def test_contradictory_set_is_infeasible_exit_3(tmp_path):
    """Planar + the hypar's four non-coplanar corners held + every edge length fixed: exit 3, said, written."""
    src, out, report = DATA / "hypar.obj", tmp_path / "h.obj", tmp_path / "r.json"
    r = runner.invoke(app, ["constrain", str(src), "--planar", "--hold", "corners", "--edge-ratio", "1..1",
                            "-o", str(out), "--report", str(report)])
    assert r.exit_code == 3, r.output
    assert "infeasible: the constraints cannot all hold; 'planar' is left at" in r.stderr
    rep = json.loads(report.read_text())
    assert rep["status"] == "infeasible" and rep["infeasible"]["kind"] == "planar"
    assert rep["infeasible"]["residual_over_mean_edge"] > 1e-3
    assert set(rep["residuals"]) == {"point", "planar", "edge-length"}
    assert rep["residuals"]["point"]["met"]
    assert out.exists()


def test_the_learned_space_joins_and_the_projection_meets_every_kind(tiny_models):
    """--method latent: the latent search sees the points, the projection after it makes the faces planar."""
    from shapemesh.nn.checkpoint import load_model

    ae = load_model(tiny_models[1])
    n = 4
    V, F = dome(n), grid_faces(n)
    d = doc({"kind": "planar"}, {"kind": "point", "corners": True},
            {"kind": "point", "vertices": [int(vertex_index(n, 2, 2))], "move": [0, 0, 0.1]})
    c = solve(V, F, d, model=ae, method="latent")
    assert c.report["method"] == "latent" and "latent" in c.report
    assert planarity(c.V, F).max() <= 1e-9 * mean_edge(c.V, F)
    assert c.report["residuals"]["point"]["max"] <= 1e-12
    # 'auto' with the model: the projection first; the result meets every kind whichever is kept.
    a = solve(V, F, d, model=ae, method="auto")
    assert a.report["method_asked"] == "auto" and planarity(a.V, F).max() <= 1e-9 * mean_edge(a.V, F)


def test_points_and_planes_alone_keep_the_linear_projection():
    """A document of points and planes takes the exact linear projection of before, bit for bit."""
    from shapemesh.constrain import Constraints, constrain_mesh

    n = 4
    V, F = smooth_grid(n, seed=3), grid_faces(n)
    mid = int(vertex_index(n, 2, 2))
    c = solve(V, F, doc({"kind": "point", "vertices": [mid], "move": [0, 0, 0.2]},
                        {"kind": "plane", "row": 0, "axis": "z", "offset": 0.0}), method="project")
    C = Constraints().add_point(mid, V[mid] + [0, 0, 0.2], "p").add_plane(row_vertices(n, 0), [0, 0, 1], 0.0, "q")
    r = constrain_mesh(V, F, None, C, method="project")
    assert "solver" not in c.report["projection"] and np.array_equal(c.V, r.V)


def test_a_warm_start_ends_where_a_cold_one_does():
    """solve(start=...) (the service's drag step): from the previous solution, the same constraints met."""
    n = 4
    V, F = dome(n), grid_faces(n)
    d = doc({"kind": "planar"}, {"kind": "point", "corners": True},
            {"kind": "point", "vertices": [int(vertex_index(n, 2, 2))], "move": [0, 0, 0.1]})
    cold = solve(V, F, d, method="project")
    warm = solve(V, F, d, method="project", start=cold.V)
    assert planarity(warm.V, F).max() <= 1e-9 * mean_edge(warm.V, F)
    assert np.abs(warm.V - cold.V).max() < 1e-4 * mean_edge(V, F)
