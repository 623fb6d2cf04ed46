"""Writes canopy_12x7.obj and vault_20x6.obj: rectangular grids as a Rhino export writes them.

Run from the repository root: ``.venv/bin/python tests/data/make_rect_examples.py``. The files are
committed; this script says how they were made. Like Rhino's exports, they are in metres, away from
the origin, with vertices in scrambled order and faces wound clockwise seen from +z, under a
"# Rhino" header; coordinates are written with 6 decimals.
"""

from pathlib import Path

import numpy as np


def rhino_obj(path: Path, X: np.ndarray, rows: int, cols: int, seed: int) -> None:
    """X: ((rows+1)(cols+1), 3) in (row, column) order; written scrambled and wound clockwise."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(X))  # file vertex perm[v] is grid vertex v
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    v = lambda a, b: a * (cols + 1) + b  # noqa: E731
    F = np.stack([v(i, j), v(i + 1, j), v(i + 1, j + 1), v(i, j + 1)], -1).reshape(-1, 4)  # clockwise
    F = perm[F][rng.permutation(len(F))]
    out = np.empty_like(X)
    out[perm] = X
    lines = ["# Rhino", "", "g object_1"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in out]
    lines += ["f " + " ".join(str(k + 1) for k in f) for f in F]
    path.write_text("\n".join(lines) + "\n")


here = Path(__file__).parent
# A canopy of 12 x 7 quads on a 9 m x 5 m footprint: a shallow twisted saddle, one long edge raised (the
# twist keeps its quads non-planar: a translational surface z = f(x) + g(y) has planar quads, all dihedral
# angles zero, and features that cannot tell it from its mirror image).
rows, cols = 7, 12
y, x = np.meshgrid(np.linspace(-2.5, 2.5, rows + 1), np.linspace(-4.5, 4.5, cols + 1), indexing="ij")
z = 3.2 + 0.04 * (x ** 2 - 1.8 * y ** 2) + 0.03 * x * y + 0.004 * x ** 2 * y + 0.25 * (y + 2.5)
rhino_obj(here / "canopy_12x7.obj", np.stack([x + 120.0, y + 45.0, z], -1).reshape(-1, 3), rows, cols, seed=12)
# A barrel vault of 20 x 6 quads: 16 m long, a half-cylinder section of radius 2.4 m, its axis along y.
rows, cols = 20, 6
t, s = np.meshgrid(np.linspace(0, 16, rows + 1), np.linspace(0.15 * np.pi, 0.85 * np.pi, cols + 1), indexing="ij")
X = np.stack([2.4 * np.cos(s) - 30.0, t + 8.0, 2.4 * np.sin(s) + 0.05 * np.sin(np.pi * t / 16)], -1)
rhino_obj(here / "vault_20x6.obj", X.reshape(-1, 3), rows, cols, seed=20)
