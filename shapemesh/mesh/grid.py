"""The canonical n x n quad grid: the one home of the grid numbering.

Vertex (i, j) (row i, column j, both 0..n) has index ``i * (n + 1) + j``.
Face (i, j) is ``[v(i, j), v(i, j+1), v(i+1, j+1), v(i+1, j)]``, counter-
clockwise seen from +z on the flat start grid, whose column index runs along x
and row index along y. "Row r" means the vertices (r, 0..n).
"""

from __future__ import annotations

import numpy as np


def vertex_index(n: int, i, j):
    """Index of vertex (row ``i``, column ``j``) of an ``n`` x ``n`` grid (broadcasts)."""
    return np.asarray(i) * (n + 1) + np.asarray(j)


def grid_vertex_count(n: int) -> int:
    return (n + 1) ** 2


def grid_faces(n: int) -> np.ndarray:
    """Faces of the canonical grid.

    Returns
    -------
    F : (n*n, 4) int32 array
        Face (i, j) is row ``i * n + j``.
    """
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    F = np.stack(
        [vertex_index(n, i, j), vertex_index(n, i, j + 1),
         vertex_index(n, i + 1, j + 1), vertex_index(n, i + 1, j)], axis=1)
    return F.astype(np.int32)


def flat_grid(n: int, side: float = 2.0) -> np.ndarray:
    """The flat start grid: side ``side``, centred at the origin, in z = 0.

    Returns
    -------
    V : ((n+1)**2, 3) float64 array
        Column j runs along x, row i along y.
    """
    t = np.linspace(-side / 2, side / 2, n + 1)
    y, x = np.meshgrid(t, t, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


def row_vertices(n: int, r: int) -> np.ndarray:
    """Indices of the vertices of row ``r``: (r, 0..n)."""
    return vertex_index(n, r, np.arange(n + 1)).astype(np.int64)


def column_vertices(n: int, c: int) -> np.ndarray:
    """Indices of the vertices of column ``c``: (0..n, c)."""
    return vertex_index(n, np.arange(n + 1), c).astype(np.int64)


def size_from_vertex_count(nv: int) -> int | None:
    """Grid size n with (n+1)**2 == nv, or None."""
    r = int(round(np.sqrt(nv)))
    return r - 1 if r * r == nv and r >= 2 else None


def line_triples(n: int) -> np.ndarray:
    """Every three consecutive vertices along a row or a column: (2 (n+1) (n-1), 3).

    The stencils of second differences along grid lines (smoothness).
    """
    G = np.arange(grid_vertex_count(n), dtype=np.int64).reshape(n + 1, n + 1)
    along_rows = np.stack([G[:, :-2], G[:, 1:-1], G[:, 2:]], -1).reshape(-1, 3)
    along_columns = np.stack([G[:-2], G[1:-1], G[2:]], -1).reshape(-1, 3)
    return np.concatenate([along_rows, along_columns])


def square_symmetries(n: int) -> np.ndarray:
    """The 8 renumberings of an n x n grid by the square's symmetries: (8, (n+1)^2) int64.

    Row ``k``: vertex ``v`` of the renumbered grid is vertex ``perms[k, v]``
    of the original. Row 0 is the identity; then the reflections and quarter
    turns of (row, column).
    """
    i, j = np.divmod(np.arange(grid_vertex_count(n)), n + 1)
    images = [(i, j), (i, n - j), (n - i, j), (n - i, n - j), (j, i), (j, n - i), (n - j, i), (n - j, n - i)]
    return np.stack([vertex_index(n, a, b) for a, b in images]).astype(np.int64)
