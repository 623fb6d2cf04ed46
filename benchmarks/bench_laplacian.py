"""Time to build the Alexa-Wardetzky W, M and to compute 100 smooth modes.

Run from the repository root: ``python benchmarks/bench_laplacian.py``.
Grids up to 1500 vertices take the dense eigensolver, larger ones shift-invert.
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shapemesh.cli.common import one_blas_thread  # noqa: E402
from shapemesh.geometry.laplacian import DENSE_MAX_VERTICES, polygon_laplacian, smooth_modes  # noqa: E402
from shapemesh.mesh.grid import flat_grid, grid_faces  # noqa: E402

one_blas_thread()  # numpy's BLAS on one thread, as the shapemesh command runs it (import shapemesh does not)


def best_of(repeats, fn):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main(sizes=(16, 32, 64), count=100, repeats=3):
    print(f"{'grid':>6} {'vertices':>9} {'solver':>7} {'W,M (ms)':>10} {'W,M+modes (s)':>14}")
    for n in sizes:
        V, F = flat_grid(n), grid_faces(n)
        build = best_of(repeats, lambda: polygon_laplacian(V, F))
        modes = best_of(repeats, lambda: smooth_modes(V, F, count=count))
        solver = "dense" if V.shape[0] <= DENSE_MAX_VERTICES else "sparse"
        print(f"{n:>3}x{n:<2} {V.shape[0]:>9} {solver:>7} {build * 1e3:>10.2f} {modes:>14.3f}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="16x16 and 32x32 only")
    a = ap.parse_args()
    main(sizes=(16, 32) if a.quick else (16, 32, 64))
