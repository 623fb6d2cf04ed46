"""The canonical M x N quad grid: the one home of the grid numbering.

A grid has M rows and N columns of quads (M = N for a square grid). Vertex
(i, j) (row i in 0..M, column j in 0..N) has index ``i * (N + 1) + j``.
Face (i, j) is ``[v(i, j), v(i, j+1), v(i+1, j+1), v(i+1, j)]``, counter-
clockwise seen from +z on the flat start grid, whose column index runs along x
and row index along y. "Row r" means the vertices (r, 0..N), "column c" the
vertices (0..M, c).

A grid's *size* is an int ``n`` for a square n x n grid (as every file and
model of the first round wrote it) or a pair ``(M, N)`` for any grid;
:func:`grid_shape` reads either, :func:`grid_size` writes the normal form (an
int exactly when square), so square grids keep their files unchanged.
"""

from __future__ import annotations

import re

import numpy as np

Size = int | tuple[int, int]  # n (square) or (rows, cols) of quads


def grid_shape(size) -> tuple[int, int]:
    """``(rows, cols)`` of quads of a grid size: an int ``n`` (square) or a pair.

    Raises
    ------
    ValueError
        Not an int or a pair of ints (a length-2 array counts).
    """
    if isinstance(size, (int, np.integer)):
        return int(size), int(size)
    a = np.asarray(size)
    if a.shape != (2,) or a.dtype.kind not in "iu":
        raise ValueError(f"a grid size is n or (rows, cols), not {size!r}")
    return int(a[0]), int(a[1])


def grid_size(size) -> Size:
    """The normal form of a size: ``n`` when square, else ``(rows, cols)``."""
    m, n = grid_shape(size)
    return m if m == n else (m, n)


def read_size(value) -> Size:
    """A size as files store it (``n``, ``[M, N]``, or 0 for "not a grid") -> normal form.

    Raises ``ValueError`` for anything else (a float, a negative count, three numbers).
    """
    a = np.asarray(value)
    if a.dtype.kind not in "iu" or a.shape not in ((), (2,)) or (a < 0).any() or (a.shape == (2,) and (a == 0).any()):
        raise ValueError(f"not a grid size: {value!r}")
    return int(a) if a.shape == () else grid_size(a)


def plain_size(size) -> int | list[int]:
    """What files store for a size: an int when square (or 0), else ``[M, N]``."""
    if isinstance(size, (int, np.integer)):
        return int(size)
    m, n = grid_shape(size)
    return m if m == n else [m, n]


def size_label(size) -> str:
    """``'8x8'``, ``'7x12'``: rows x cols, as the CLI and file names spell it."""
    m, n = grid_shape(size)
    return f"{m}x{n}"


def parse_size(text: str) -> Size:
    """A size as a user writes it: ``'8'`` (square) or ``'12x7'`` / ``'12X7'``.

    Returns the size with the counts in the order written, normal form
    (``grid_size``). Raises ``ValueError`` with what to write instead.
    """
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+)\s*)?", str(text))
    if not m:
        raise ValueError(f"a grid size is N (square) or MxN, e.g. 8 or 12x7, not {text!r}")
    a = int(m.group(1))
    b = int(m.group(2)) if m.group(2) is not None else a
    return grid_size((a, b))


def transpose_size(size) -> Size:
    m, n = grid_shape(size)
    return grid_size((n, m))


def vertex_index(size, i, j):
    """Index of vertex (row ``i``, column ``j``) of a grid of ``size`` (broadcasts)."""
    _, n = grid_shape(size)
    return np.asarray(i) * (n + 1) + np.asarray(j)


def grid_vertex_count(size) -> int:
    """``(M + 1) (N + 1)``."""
    m, n = grid_shape(size)
    return (m + 1) * (n + 1)


def grid_face_count(size) -> int:
    """``M N``."""
    m, n = grid_shape(size)
    return m * n


def grid_faces(size) -> np.ndarray:
    """Faces of the canonical grid.

    Returns
    -------
    F : (M*N, 4) int32 array
        Face (i, j) is row ``i * N + j``.
    """
    m, n = grid_shape(size)
    i, j = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    F = np.stack(
        [vertex_index(size, i, j), vertex_index(size, i, j + 1),
         vertex_index(size, i + 1, j + 1), vertex_index(size, i + 1, j)], axis=1)
    return F.astype(np.int32)


def flat_grid(size, side: float = 2.0) -> np.ndarray:
    """The flat start grid: square quads, the longer side ``side``, centred at the origin, in z = 0.

    Returns
    -------
    V : ((M+1)(N+1), 3) float64 array
        Column j runs along x, row i along y. A square grid spans
        ``[-side/2, side/2]^2``; an M x N one keeps its quads square, so its
        other side is ``side * min(M, N) / max(M, N)``.
    """
    m, n = grid_shape(size)
    longer = max(m, n)
    x = np.linspace(-side / 2 * (n / longer), side / 2 * (n / longer), n + 1)  # n / longer is 1.0 exactly
    y = np.linspace(-side / 2 * (m / longer), side / 2 * (m / longer), m + 1)  # on the longer side
    Y, X = np.meshgrid(y, x, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)


def row_vertices(size, r: int) -> np.ndarray:
    """Indices of the vertices of row ``r``: (r, 0..N)."""
    _, n = grid_shape(size)
    return vertex_index(size, r, np.arange(n + 1)).astype(np.int64)


def column_vertices(size, c: int) -> np.ndarray:
    """Indices of the vertices of column ``c``: (0..M, c)."""
    m, _ = grid_shape(size)
    return vertex_index(size, np.arange(m + 1), c).astype(np.int64)


def line_triples(size) -> np.ndarray:
    """Every three consecutive vertices along a row or a column: (M'(N-1) + N'(M-1), 3) with M' = M+1, N' = N+1.

    The stencils of second differences along grid lines (smoothness).
    """
    m, n = grid_shape(size)
    G = np.arange(grid_vertex_count(size), dtype=np.int64).reshape(m + 1, n + 1)
    along_rows = np.stack([G[:, :-2], G[:, 1:-1], G[:, 2:]], -1).reshape(-1, 3)
    along_columns = np.stack([G[:-2], G[1:-1], G[2:]], -1).reshape(-1, 3)
    return np.concatenate([along_rows, along_columns])


def symmetry_perms(size) -> np.ndarray:
    """The renumberings of a grid by the symmetries of its rectangle: (8 or 4, (M+1)(N+1)) int64.

    Row ``k``: vertex ``v`` of the renumbered grid is vertex ``perms[k, v]``
    of the original. Row 0 is the identity; then the reflections of the
    column and row index and the half turn; a square grid adds the four maps
    that exchange rows and columns (the diagonal reflections and the quarter
    turns), which keep an M x N grid an M x N grid only when M = N.
    """
    m, n = grid_shape(size)
    i, j = np.divmod(np.arange(grid_vertex_count(size)), n + 1)
    images = [(i, j), (i, n - j), (m - i, j), (m - i, n - j)]
    if m == n:
        images += [(j, i), (j, n - i), (n - j, i), (n - j, n - i)]
    return np.stack([vertex_index(size, a, b) for a, b in images]).astype(np.int64)


def transpose_perm(size) -> np.ndarray:
    """The renumbering that exchanges rows and columns: ((M+1)(N+1),) int64.

    Vertex ``v`` of the transposed grid (of size (N, M)) is vertex ``perm[v]``
    of the original (of size (M, N)).
    """
    m, n = grid_shape(size)
    i, j = np.divmod(np.arange(grid_vertex_count(size)), m + 1)  # (i, j) in the transposed (N, M) grid
    return vertex_index(size, j, i).astype(np.int64)
