"""Interpolation time per step and how far the steps' lengths stray from the straight line.

For two meshes A and B (OBJ files of the model's grid size) and an integrator
(and optionally an autoencoder), runs ``shapemesh.interp.interpolate`` once
untimed (the Gauss-Newton solver plans itself once per layout and process),
then times each method and prints ms per step, the largest length deviation
of our steps and of a vertex blend, the ends' error against A and B, and the
worst step over the mean step (vertex motion, in place) (a jump between fold basins shows above 2).

    python benchmarks/bench_interp.py --a A.obj --b B.obj --model INT.pt [--ae AE.pt] [--steps 8]
    python benchmarks/bench_interp.py --quick      # tiny 4x4 model trained here (make bench)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from shapemesh.cli.common import one_blas_thread
from shapemesh.interp import interpolate, jump_ratio, length_deviation
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.nn.checkpoint import load_model

one_blas_thread()  # numpy's BLAS on one thread, as the shapemesh command runs it (import shapemesh does not)


def quick_inputs(folder: Path):
    """A 4x4 dataset, integrator and autoencoder (a few epochs) and two of its meshes: a smoke run."""
    from bench_constrain import quick_model  # beside this script
    from shapemesh.data.store import open_dataset
    from shapemesh.mesh.grid import grid_faces

    data, ae = quick_model(folder)
    with open_dataset(data) as ds:
        V = ds.vertices(ds.split("val")[:2])
    for name, W in zip("ab", V):
        write_obj(folder / f"{name}.obj", W, grid_faces(4))
    return folder / "a.obj", folder / "b.obj", folder / "int4.pt", ae


def far_apart(data: Path, folder: Path):
    """The two of the first 50 validation meshes whose standardised features differ most, as OBJ files."""
    from shapemesh.data.store import open_dataset

    with open_dataset(data) as ds:
        idx = ds.split("val")[:50]
        X, V, F = ds.features(idx).astype(np.float64), ds.vertices(idx), ds.faces
    Z = (X - X.mean(0)) / np.maximum(X.std(0), 1e-12)
    D = ((Z[:, None] - Z[None]) ** 2).sum(-1)
    i, j = np.unravel_index(np.argmax(D), D.shape)
    print(f"far-apart pair: validation meshes {i} and {j}")
    for name, k in (("a", i), ("b", j)):
        write_obj(folder / f"{name}.obj", V[k], F)
    return folder / "a.obj", folder / "b.obj"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a")
    ap.add_argument("--b")
    ap.add_argument("--model", help="integration network")
    ap.add_argument("--ae", help="autoencoder, for --space latent")
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--data", help="instead of --a/--b: the two validation meshes of this dataset (among the "
                    "first 50) whose features are furthest apart")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.a, a.b, a.model, a.ae = quick_inputs(Path(tempfile.mkdtemp(prefix="shapemesh-bench-")))
    elif a.data and a.model:
        a.a, a.b = far_apart(Path(a.data), Path(tempfile.mkdtemp(prefix="shapemesh-bench-")))
    elif not (a.a and a.b and a.model):
        ap.error("--a, --b and --model are needed (or --data and --model, or --quick)")
    A, B = read_obj(a.a), read_obj(a.b)
    net = load_model(a.model)
    runs = [("features", "net", net), ("features", "gn", None)]
    if a.ae:
        ae = load_model(a.ae)
        runs += [("latent", "net", ae), ("latent", "gn", ae)]
    interpolate(A.V, A.quads(), B.V, B.quads(), steps=2, method="gn")  # plan the solver, untimed
    diag = float(np.linalg.norm(A.V.max(0) - A.V.min(0)))
    print(f"{len(A.V)} vertices, {a.steps} steps; best of {a.repeats}")
    print(f"{'space':<9} {'method':<7} {'ms/step':>8} {'len dev':>8} {'blend':>8} {'ends/diag':>10} "
          f"{'jump':>6} {'blend jump':>10}")
    for space, method, model in runs:
        best = np.inf
        for _ in range(a.repeats):
            t = time.perf_counter()
            r = interpolate(A.V, A.quads(), B.V, B.quads(), steps=a.steps, space=space, method=method, model=model)
            best = min(best, time.perf_counter() - t)
        dev = length_deviation(r.V, A.quads(), r.t).max()
        blend = length_deviation(r.V_vertex, A.quads(), r.t).max()
        ends = max(np.abs(r.V[0] - A.V).max(), np.abs(r.V[-1] - B.V[r.b_index]).max()) / diag
        print(f"{space:<9} {method:<7} {1e3 * best / a.steps:>8.1f} {dev:>8.2e} {blend:>8.2e} {ends:>10.1e} "
              f"{jump_ratio(r.V):>6.2f} {jump_ratio(r.V_vertex):>10.2f}")


if __name__ == "__main__":
    main()
