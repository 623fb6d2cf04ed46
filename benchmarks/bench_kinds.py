"""constrain's kinds beyond points and planes: residuals, distortion and time of the guided projection.

Cases (``--method project``, the defaults):

- hypar planar: the Rhino hypar (tests/data/hypar.obj, 8x8) with ``--planar`` alone;
- shell crown: the COMPAS planar shell (tests/data/quadmesh_planar.obj, 9x9), corners held, the middle
  vertex raised by 10% of the diagonal, every face planar;
- dome NxN planar + corners: a doubly curved shell on a 5 m x 5 m footprint, 1.5 m high (the COMPAS
  shells' size), sampled as an N x N grid, every face planar and the four corners held (N = 8, 16, 24);
- hypar planar + corners: the Rhino hypar, every face planar and its four (non-coplanar) corners held;
- edges bounded: the shell's crown raised 10% with every edge within 0.95..1.05 of its input length;
- infeasible: the hypar planar, its corners held, every edge length fixed (``--edge-ratio 1..1``).

Time: the best of ``--repeat`` runs of :func:`shapemesh.app.shape.solve` after one warm-up run (start-up,
imports and first calls, excluded), with OMP_NUM_THREADS=1: wall-clock, and the process's CPU time (which
other jobs on shared cores inflate less); the load average is printed with them.

    OMP_NUM_THREADS=1 python benchmarks/bench_kinds.py [--repeat 5] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from shapemesh.app.shape import solve
from shapemesh.cli.common import one_blas_thread
from shapemesh.constrain.distortion import mesh_edges
from shapemesh.constrain.kinds import planarity
from shapemesh.mesh.grid import flat_grid, grid_faces, vertex_index
from shapemesh.mesh.topology import recognise_grid
from shapemesh.user_mesh import UserMesh

one_blas_thread()  # numpy's BLAS on one thread, as the shapemesh command runs it (import shapemesh does not)

ROOT = Path(__file__).resolve().parent.parent


def dome(n: int) -> tuple[np.ndarray, np.ndarray]:
    """An n x n doubly curved shell on a 5 x 5 footprint, 1.5 high at the middle, the corners on the ground."""
    V = flat_grid(n)
    x, y = V[:, 0].copy(), V[:, 1].copy()
    V[:, 2] = 1.5 * (1 - 0.5 * x ** 2) * (1 - 0.5 * y ** 2)
    V[:, :2] *= 2.5
    V[:, 2] -= V[:, 2].min()
    return V, grid_faces(n)


def cases():
    h = UserMesh.read(ROOT / "tests/data/hypar.obj", None)
    yield "hypar 8x8 planar", h.V, h.F, [{"kind": "planar"}]
    s = UserMesh.read(ROOT / "tests/data/quadmesh_planar.obj", None)
    g = recognise_grid(s.F, len(s.V), s.V)
    n = g.shape[0]
    mid = int(g.perm[vertex_index(g.size, n // 2, n // 2)])
    diag = float(np.linalg.norm(s.V.max(0) - s.V.min(0)))
    crown = [{"kind": "point", "corners": True}, {"kind": "point", "vertices": [mid], "move": [0, 0, 0.1 * diag]}]
    yield "shell 9x9 crown +10%, planar", s.V, s.F, [{"kind": "planar"}, *crown]
    for k in (8, 16, 24):
        V, F = dome(k)
        yield f"dome {k}x{k} planar, corners held", V, F, [{"kind": "planar"}, {"kind": "point", "corners": True}]
        if k == 16:  # the reference on the same machine at the same moment: the linear projection of before
            mid = int(vertex_index(k, k // 2, k // 2))
            yield ("dome 16x16 corners held, crown +5% (points only: the linear projection)", V, F,
                   [{"kind": "point", "corners": True}, {"kind": "point", "vertices": [mid], "move": [0, 0, 0.37]}])
    yield "hypar 8x8 planar, corners held", h.V, h.F, [{"kind": "planar"}, {"kind": "point", "corners": True}]
    yield "shell 9x9 crown +10%, edges 0.95..1.05", s.V, s.F, [
        *crown, {"kind": "edge-length", "min": 0.95, "max": 1.05, "relative": True}]
    yield "hypar 8x8 planar + corners + edge-ratio 1..1", h.V, h.F, [
        {"kind": "planar"}, {"kind": "point", "corners": True},
        {"kind": "edge-length", "min": 1.0, "max": 1.0, "relative": True}]


def measure(name, V, F, entries, repeat):
    doc = {"version": 1, "constraints": entries}
    solve(V, F, doc, method="project")                       # warm-up: first calls
    times, cpu = [], []
    for _ in range(repeat):
        t, tc = time.perf_counter(), time.process_time()
        c = solve(V, F, doc, method="project")
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - tc)
    E = mesh_edges(F)
    ratio = np.linalg.norm(c.V[E[:, 0]] - c.V[E[:, 1]], axis=1) / np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    L = float(np.linalg.norm(c.V[E[:, 0]] - c.V[E[:, 1]], axis=1).mean())
    d = c.report["distortion"]
    return {"case": name, "vertices": len(V), "status": c.status,
            "solver": c.report["projection"].get("solver", "linear"),
            "residuals": {k: v["max_over_mean_edge"] for k, v in c.report["residuals"].items()},
            "planarity_after": float(planarity(c.V, F).max() / L),
            "edge_ratio_min": float(ratio.min()), "edge_ratio_max": float(ratio.max()),
            "fold_max_degrees": d["fold_max_degrees"], "tilt_degrees": c.report["rigid_motion"]["tilt_degrees"],
            "iterations": c.report["projection"]["iterations"],
            "newton_steps": c.report["projection"].get("newton_steps", 0),
            "seconds_best": min(times), "seconds_median": float(np.median(times)), "cpu_seconds_best": min(cpu)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    rows = [measure(*c, a.repeat) for c in cases()]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load average {load:.1f}, "
          f"OMP_NUM_THREADS=1, best of {a.repeat} after a warm-up")
    print("| case | status | largest residual per kind (of the mean edge) | edge ratios | fold change (deg) "
          "| iterations + Newton | time (s) | CPU time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        res = ", ".join(f"{k} {v:.1e}" for k, v in r["residuals"].items())
        print(f"| {r['case']} | {r['status']} | {res} | {r['edge_ratio_min']:.3f}..{r['edge_ratio_max']:.3f} "
              f"| {r['fold_max_degrees']:.1f} | {r['iterations']} + {r['newton_steps']} | {r['seconds_best']:.3f} "
              f"| {r['cpu_seconds_best']:.3f} |")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
