"""Latency of a live drag through shapemesh serve's HTTP API: p50 and p95 per edit.

A real uvicorn on 127.0.0.1 (a free port), a client over HTTP as the page or Grasshopper would be. For
each grid size, a hyperbolic paraboloid of that many quads (side 0.625 m per quad, as
tests/data/hypar.obj), one session, and:

- points and planes: the four corners pinned, rows 0 and M on the vertical planes through their ends;
  then a scripted drag of the middle vertex: 100 steps up, 0.2% of the diagonal each, each a drag step
  (``"drag": true``: the looser stop), then the release (``POST .../settle``: the full solve);
- planarity (where the solver has the 'planar' kind): the same with every face planar.

Each edit's time is the client's wall time for one POST .../move (JSON in and out, the solve, the
distortion report); the solve alone is the report's ``seconds``.

    python benchmarks/bench_serve.py [--sizes 8,16,32] [--steps 100] [--planar-sizes 8,16] [--planar-steps 20]
                                     [--json OUT.json]
    python benchmarks/bench_serve.py --quick          # 8 and 16, 20 steps, planarity 5 steps at 8 (make bench)

Planarity runs fewer steps (its solve, the guided projection, takes seconds where the projection takes
tens of milliseconds: 100 steps at 16x16 would take the better part of an hour on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def hypar(n: int) -> tuple[np.ndarray, np.ndarray]:
    """An n x n hyperbolic paraboloid: ((n+1)^2, 3) vertices, (n^2, 4) faces (grid numbering)."""
    from shapemesh.mesh.grid import grid_faces

    s = np.linspace(0, 0.625 * n, n + 1)
    x, y = np.meshgrid(s, s)
    h = 0.625 * n
    z = 3.0 * (1 - 2 * x / h) * (1 - 2 * y / h) * 0.5 + 1.5
    return np.stack([x.ravel(), y.ravel(), z.ravel()], 1), grid_faces(n)


def scenario(mesh: dict, V: np.ndarray, planar: bool) -> dict:
    g = mesh["grid"]
    rows = g["rows"]
    corners = [rows[0][0], rows[0][-1], rows[-1][0], rows[-1][-1]]
    doc = [{"kind": "point", "vertices": corners}]
    for r in (0, len(rows) - 1):
        a, b = V[rows[r][0]], V[rows[r][-1]]
        n = np.array([-(b[1] - a[1]), b[0] - a[0], 0.0])
        n /= np.linalg.norm(n)
        doc.append({"kind": "plane", "row": r, "normal": n.tolist(), "offset": float(n @ a)})
    if planar:
        doc.append({"kind": "planar", "faces": "all"})
    return {"version": 1, "up": "z", "constraints": doc}


def run(url: str, n: int, steps: int, planar: bool) -> dict:
    import httpx

    V, F = hypar(n)
    with httpx.Client(base_url=url, timeout=600) as c:
        t = time.perf_counter()
        r = c.post("/api/sessions", json={"vertices": V.tolist(), "faces": F.tolist(), "name": f"hypar{n}"})
        r.raise_for_status()
        opened = time.perf_counter() - t
        sid, mesh = r.json()["session"], r.json()["mesh"]
        t = time.perf_counter()
        r = c.put(f"/api/sessions/{sid}/constraints", json=scenario(mesh, V, planar))
        if r.status_code != 200:
            c.delete(f"/api/sessions/{sid}")
            return {"size": n, "planar": planar, "skipped": r.json()["error"]}
        first = time.perf_counter() - t
        middle = mesh["grid"]["rows"][n // 2][n // 2]
        diag = float(np.linalg.norm(V.max(0) - V.min(0)))
        wall, solve, status = [], [], []
        for _ in range(steps):
            t = time.perf_counter()
            r = c.post(f"/api/sessions/{sid}/move", json={"vertices": [middle], "by": [0, 0, 0.002 * diag],
                                                          "drag": True})
            wall.append(time.perf_counter() - t)
            r.raise_for_status()
            res = r.json()
            solve.append(res["report"].get("seconds", 0.0))
            status.append(res["status"])
        t = time.perf_counter()
        r = c.post(f"/api/sessions/{sid}/settle")   # the drag released: the last step solved fully
        settle = time.perf_counter() - t
        r.raise_for_status()
        settled = r.json()["status"]
        c.delete(f"/api/sessions/{sid}")
    ms = lambda x, q: 1e3 * float(np.percentile(x, q))  # noqa: E731
    return {"size": n, "planar": planar, "vertices": len(V), "open_ms": 1e3 * opened, "first_solve_ms": 1e3 * first,
            "p50_ms": ms(wall, 50), "p95_ms": ms(wall, 95), "max_ms": ms(wall, 100),
            "solve_p50_ms": ms(solve, 50), "solve_p95_ms": ms(solve, 95),
            "final_status": status[-1], "statuses": {s: status.count(s) for s in set(status)},
            "settle_ms": 1e3 * settle, "settled_status": settled}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="8,16,32")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--planar-sizes", default="8,16")
    ap.add_argument("--planar-steps", type=int, default=20)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    if a.quick:
        a.sizes, a.steps, a.planar_sizes, a.planar_steps = "8,16", 20, "8", 5
    import uvicorn

    from shapemesh.serve.run import open_service
    from shapemesh.serve.sessions import Limits

    svc = open_service(None, port=0, limits=Limits(history=a.steps + 5))
    server = uvicorn.Server(uvicorn.Config(svc.app, log_level="warning", lifespan="off"))
    threading.Thread(target=server.run, kwargs={"sockets": [svc.sock]}, daemon=True).start()
    while not server.started:
        time.sleep(0.02)
    print(f"# bench_serve: {a.steps}-step drag through {svc.url}; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print("| grid | constraints | p50 ms | p95 ms | max ms | solve p50 / p95 ms | first solve ms | settle ms | "
          "status at the end (settled) |")
    print("|---|---|---|---|---|---|---|---|---|")
    out = []
    planar_sizes = {int(s) for s in a.planar_sizes.split(",") if s}
    runs = [(int(s), False) for s in a.sizes.split(",")] + [(n, True) for n in sorted(planar_sizes)]
    for n, planar in runs:
        r = run(svc.url, n, a.planar_steps if planar else a.steps, planar)
        out.append(r)
        what = "points, planes" + (f", every face planar ({a.planar_steps} steps)" if planar else "")
        if "skipped" in r:
            print(f"| {n}x{n} | {what} | - | - | - | - | - | - | not run: {r['skipped']} |")
            continue
        print(f"| {n}x{n} | {what} | {r['p50_ms']:.0f} | {r['p95_ms']:.0f} | {r['max_ms']:.0f} | "
              f"{r['solve_p50_ms']:.0f} / {r['solve_p95_ms']:.0f} | {r['first_solve_ms']:.0f} | "
              f"{r['settle_ms']:.0f} | {r['final_status']} ({', '.join(f'{k} {v}' for k, v in sorted(r['statuses'].items()))}"
              f"; {r['settled_status']}) |",
              flush=True)
    server.should_exit = True
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
