"""Does the learned space earn its place? Design scenarios in user frames, every pipeline on each.

For validation meshes of DATA (and the Rhino examples of the model's grid
size), each put in a user frame (renumbered, rotated, scaled by 3.7, moved
far from the origin), the scenarios:

- crown h: the four corners held, the middle vertex raised by h of the
  bounding-box diagonal (h = 5%, 10%, 20%);
- side on ground: grid row 0 onto the ground plane (the plane under the mesh's
  lowest point, normal "up");
- two sides: row 0 and column n onto two planes, each 5% of the diagonal
  outside the mesh;
- squeeze s: corners (0, 0) and (n, n) moved toward each other by s of the
  diagonal (s = 5%, 10%);

and the thesis's own three (corner moved along x, squeeze, column 0 onto a
plane, as in `make reproduce`) in the model's frame. Pipelines:

- project: the projection alone, from the input (``--method project``);
- thesis: the thesis's latent search, w = 100, over the decoded shape, no free
  rigid motion, no projection (``--method latent --no-detail --weight 100
  --motion none --no-project``);
- latent: shapemesh's latent search, then the projection (``--method latent``);
- auto: the projection, and where it distorts the latent pipeline too, the
  less stretched kept (``--method auto``, the default).

Measured on each: residual over the diagonal, edge-length ratio range and
stretch, largest dihedral change, bending energy after over before, roughness,
largest distance moved over the diagonal, time (after the model is loaded).

    python benchmarks/bench_constrain.py --model AE.pt --data DATA.h5 [--meshes 3] [--json OUT.json]
    python benchmarks/bench_constrain.py --quick      # tiny 4x4 model trained here (make bench)
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from shapemesh.cli.common import one_blas_thread
from shapemesh.constrain import Constraints, constrain_mesh
from shapemesh.data.store import open_dataset
from shapemesh.geometry.align import random_rotation
from shapemesh.mesh.grid import column_vertices, grid_faces, row_vertices, vertex_index
from shapemesh.nn.checkpoint import load_model

one_blas_thread()  # numpy's BLAS on one thread, as the shapemesh command runs it (import shapemesh does not)

PIPELINES = {
    "project": dict(method="project"),
    "thesis": dict(method="latent", keep_detail=False, weight=100.0, motion="none", project_exactly=False),
    "latent": dict(method="latent"),
    "auto": None,  # the command's default, the app's over the two pipelines (shapemesh.app.shape.solve_auto)
}
HERE = Path(__file__).resolve().parent


def user_frame(V: np.ndarray, F: np.ndarray, seed: int):
    """The mesh renumbered, rotated, scaled by 3.7 and moved: (U, FU, perm, up) with U[perm[v]] ~ V[v]."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    R = random_rotation(rng)
    U = np.empty_like(V)
    U[perm] = 3.7 * V @ R.T + [120.0, -45.0, 8.0]
    return U, perm[F], perm, R[:, 2]


def design_cases(V: np.ndarray, n: int, up: np.ndarray, ids: np.ndarray):
    """Scenarios for mesh ``V`` whose canonical vertex ``c`` is ``ids[c]``, 'up' the direction ``up``."""
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    corners = ids[[vertex_index(n, 0, 0), vertex_index(n, 0, n), vertex_index(n, n, 0), vertex_index(n, n, n)]]
    mid = int(ids[vertex_index(n, n // 2, n // 2)])
    for h in (0.05, 0.10, 0.20):
        C = Constraints()
        for c in corners:
            C.add_point(c, V[c], "corner held")
        C.add_point(mid, V[mid] + h * diag * up, f"crown +{h:.0%}")
        yield "crown", f"+{h:.0%}", C
    row0 = ids[row_vertices(n, 0)]
    yield "side on ground", "row 0", Constraints().add_plane(row0, up, float((V @ up).min()), "ground")
    col = ids[column_vertices(n, n)]
    a, b = V[row0].mean(0) - V.mean(0), V[col].mean(0) - V.mean(0)
    a, b = a - (a @ up) * up, b - (b @ up) * up       # horizontal directions out of the two sides
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    C = Constraints().add_plane(row0, a, float((V[row0] @ a).max() + 0.05 * diag), "side 1")
    C.add_plane(col, b, float((V[col] @ b).max() + 0.05 * diag), "side 2")
    yield "two sides", "+5%", C
    p, q = int(corners[0]), int(corners[3])
    d = (V[q] - V[p]) / np.linalg.norm(V[q] - V[p])
    for s in (0.05, 0.10):
        C = Constraints().add_point(p, V[p] + s * diag * d, "corner 1").add_point(q, V[q] - s * diag * d, "corner 2")
        yield "squeeze", f"{s:.0%}", C


def thesis_cases(V: np.ndarray, n: int):
    """The thesis's three experiments, in the model's frame and canonical numbering."""
    corner, origin = int(vertex_index(n, n, n)), int(vertex_index(n, 0, 0))
    for dx in (-0.4, 0.4):
        yield "thesis: one point", f"dx={dx:+.1f}", Constraints().add_point(corner, V[corner] + [dx, 0, 0], "point")
    for s in (0.1, 0.3):
        C = Constraints().add_point(origin, V[origin] + [s, s, 0], "a").add_point(corner, V[corner] - [s, s, 0], "b")
        yield "thesis: squeeze", f"{s:.1f}", C
    for c in (-1.2, -0.8):
        yield "thesis: plane", f"x={c:+.1f}", Constraints().add_plane(column_vertices(n, 0), [1, 0, 0], c, "plane")


def measure(V, F, model, C, pipeline: str) -> dict:
    t = time.perf_counter()
    if pipeline == "auto":
        from shapemesh.app.shape import solve_auto
        from shapemesh.mesh.topology import recognise_grid

        r = solve_auto(V, F, model, C, grid=recognise_grid(F, len(V), V))
    else:
        r = constrain_mesh(V, F, model, C, **PIPELINES[pipeline])
    seconds = time.perf_counter() - t
    rep, d = r.report, r.report["distortion"]
    stage = rep["projection"] if "projection" in rep else rep["latent"]
    return {"pipeline": pipeline, "status": r.status, "residual": rep["residual_max_over_diagonal"],
            "ratio_min": d["edge_ratio_min"], "ratio_max": d["edge_ratio_max"], "stretch": d["stretch"],
            "dihedral_max": d["dihedral_change_max_degrees"],
            "bending_ratio": d["bending_energy_after"] / max(d["bending_energy_before"], 1e-12),
            "roughness": rep["roughness"], "moved": stage["moved_max"] / rep["mesh"]["bbox_diagonal"],
            "seconds": seconds}


def examples(n: int) -> list[Path]:
    """The Rhino exports of grid size n (tests/data and shared/examples)."""
    from shapemesh.mesh.quad import load_quad_mesh
    from shapemesh.mesh.topology import recognise_grid

    out = []
    for folder in (HERE.parent / "tests" / "data", HERE.parent.parent / "shared" / "examples"):
        for p in sorted(folder.glob("*.obj")) if folder.is_dir() else []:
            try:
                m, F = load_quad_mesh(p)
                if recognise_grid(F, len(m.V)).n == n and p.name not in {q.name for q in out}:
                    out.append(p)
            except Exception:  # not a grid: not a case here  # noqa: BLE001
                continue
    return out


def summarise(rows: list[dict]) -> dict:
    """Per pipeline, over the design scenarios: met / distorted counts and medians."""
    out = {}
    for p in PIPELINES:
        rs = [r for r in rows if r["pipeline"] == p and not r["scenario"].startswith("thesis")]
        if not rs:
            continue
        med = lambda k: float(np.median([r[k] for r in rs]))  # noqa: E731
        out[p] = {"cases": len(rs), "met": sum(r["status"] == "met" for r in rs),
                  "distorted": sum(r["status"] == "distorted" for r in rs),
                  "approximate": sum(r["status"] == "approximate" for r in rs),
                  "median_stretch": med("stretch"), "median_bending_ratio": med("bending_ratio"),
                  "median_dihedral": med("dihedral_max"), "median_residual": med("residual"),
                  "median_seconds": med("seconds"),
                  "within_goal": sum(r["residual"] < 1e-9 and 0.8 <= r["ratio_min"] and r["ratio_max"] <= 1.25
                                     for r in rs)}
    return out


def quick_model(folder: Path) -> tuple[Path, Path]:
    """A 4x4 dataset, integrator and autoencoder, a few epochs each: for a smoke run only."""
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.integrator import train_integrator

    data = folder / "grids4.h5"
    write_dataset(data, GenSettings(size=4, count=400, val=50, seed=0))
    featurize_dataset(data)
    train_integrator(data, folder / "int4.pt", recipe="improved", epochs=10, progress=False)
    train_autoencoder(data, folder / "int4.pt", folder / "ae4.pt", epochs=10, progress=False)
    return data, folder / "ae4.pt"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="autoencoder model file")
    ap.add_argument("--data", help="featurized dataset of the model's grid size")
    ap.add_argument("--quick", action="store_true", help="one mesh; with no --model, a tiny 4x4 model trained here")
    ap.add_argument("--meshes", type=int, default=3, help="validation meshes to use")
    ap.add_argument("--no-examples", action="store_true", help="leave out the Rhino examples")
    ap.add_argument("--json", default=None, help="also write the rows and the summary as JSON")
    a = ap.parse_args()
    if a.quick and not a.model:
        a.data, a.model = quick_model(Path(tempfile.mkdtemp(prefix="shapemesh-bench-")))
    elif not (a.model and a.data):
        ap.error("--model and --data are needed (or --quick)")
    model = load_model(a.model)
    n = model.size.rows  # a square model: n x n
    F = grid_faces(n)
    with open_dataset(a.data) as ds:
        val = ds.split("val")[: 1 if a.quick else a.meshes]
        meshes = [(f"val {k}", ds.vertices([int(i)])[0]) for k, i in enumerate(val)]
    jobs = []
    for k, (name, V) in enumerate(meshes):
        U, FU, perm, up = user_frame(V, F, seed=k)
        jobs += [(name, U, FU, s, c, C) for s, c, C in design_cases(U, n, up, perm)]
        if k == 0:
            jobs += [(name, V, F, s, c, C) for s, c, C in thesis_cases(V, n)]
    if not a.no_examples:
        from shapemesh.mesh.quad import load_quad_mesh
        from shapemesh.mesh.topology import recognise_grid

        for p in examples(n):
            m, FE = load_quad_mesh(p)
            g = recognise_grid(FE, len(m.V))
            jobs += [(p.name, m.V, FE, s, c, C) for s, c, C in design_cases(m.V, n, np.array([0, 0, 1.0]), g.perm)]
    print(f"{n}x{n} autoencoder {a.model}; {len(jobs)} cases x {len(PIPELINES)} pipelines")
    head = (f"{'mesh':<12} {'scenario':<18} {'case':<8} {'pipeline':<8} {'status':<11} {'residual':>9} "
            f"{'edge ratios':>13} {'dihedral':>8} {'bending':>7} {'rough':>6} {'moved':>6} {'s':>6}")
    print(head)
    rows = []
    for name, V, FF, scenario, case, C in jobs:
        for p in PIPELINES:
            r = {"mesh": name, "scenario": scenario, "case": case} | measure(V, FF, model, C, p)
            rows.append(r)
            print(f"{name:<12} {scenario:<18} {case:<8} {p:<8} {r['status']:<11} {r['residual']:>9.1e} "
                  f"{r['ratio_min']:>6.3f}..{r['ratio_max']:<6.3f} {r['dihedral_max']:>8.2f} "
                  f"{r['bending_ratio']:>7.2f} {r['roughness']:>6.3f} {r['moved']:>6.3f} {r['seconds']:>6.2f}")
    summary = summarise(rows)
    print("\nsummary over the design scenarios (medians):")
    for p, s in summary.items():
        print(f"  {p:<8} met {s['met']}/{s['cases']}, distorted {s['distorted']}, approximate {s['approximate']}; "
              f"within [0.8, 1.25] and exact: {s['within_goal']}; stretch {s['median_stretch']:.3f}, "
              f"bending after/before {s['median_bending_ratio']:.2f}, dihedral {s['median_dihedral']:.2f} deg, "
              f"{s['median_seconds']:.2f} s")
    if a.json:
        Path(a.json).write_text(json.dumps({"size": n, "model": str(a.model), "rows": rows, "summary": summary},
                                           indent=2) + "\n")


if __name__ == "__main__":
    main()
