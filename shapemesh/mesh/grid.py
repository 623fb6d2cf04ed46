"""The canonical M x N quad grid: the one home of the grid numbering.

A grid has M rows and N columns of quads (M = N for a square grid). Vertex
(i, j) (row i in 0..M, column j in 0..N) has index ``i * (N + 1) + j``.
Face (i, j) is ``[v(i, j), v(i, j+1), v(i+1, j+1), v(i+1, j)]``, counter-
clockwise seen from +z on the flat start grid, whose column index runs along x
and row index along y. "Row r" means the vertices (r, 0..N), "column c" the
vertices (0..M, c).

A grid's *size* is a :class:`GridSize` ``(rows, cols)`` of quads: a
NamedTuple, so ``M, N = size`` reads it and ``GridSize(3, 5) == (3, 5)``.
It is the one home of the size's forms:

* the label ``'8x8'``, ``'7x12'`` (rows x cols, as messages and entry names
  spell it): :attr:`GridSize.label`;
* the short form ``'8'`` / ``'7x12'`` (what a user gives ``--size``, and
  dataset file names): :attr:`GridSize.short`; :meth:`GridSize.parse` reads
  ``'8'``, ``'12x7'``, ``'12X7'`` with the counts in the order written
  (``GridSize(12, 7)``); ``gen`` and the model store make a rectangle with its
  longer side along x (:meth:`GridSize.landscape`), so ``--size 12x7`` is 7
  rows of 12 quads, ``GridSize(7, 12)``, labelled ``7x12``;
* the file form: an int ``n`` for a square grid (as every file and model of
  the first round wrote it), ``[M, N]`` otherwise, and 0 for a mesh that is no
  grid (in Python: ``None``): :meth:`GridSize.to_file`,
  :meth:`GridSize.file_form`, :meth:`GridSize.from_file`. The HDF5 ``size``
  attribute, a model file's ``size``, the store's info.json and the JSON
  reports all hold this form, so square grids keep their files unchanged;
  a training checkpoint's run record holds :meth:`GridSize.plain` (a tuple
  for a rectangle, as it always has).

Library functions take a GridSize; the public functions of this module (and
the library's entry points that say so) also take an int ``n`` or a pair,
through :meth:`GridSize.of`.
"""

from __future__ import annotations

import re
from typing import NamedTuple

import numpy as np


class GridSize(NamedTuple):
    """The size of an M x N quad grid: ``rows`` (M, along y) and ``cols`` (N, along x) of quads.

    A square grid is ``GridSize(n, n)``. Compare with a pair (``size == (3, 5)``);
    an int is no size (``GridSize(4, 4) != 4``, as a tuple's equality says): read
    ints with :meth:`of`. A mesh that is no grid has no GridSize: ``None``
    where a size may be missing (files write 0 for it).
    """

    rows: int
    cols: int

    @classmethod
    def of(cls, size) -> "GridSize":
        """A GridSize from an int ``n`` (square), a pair (tuple, list, length-2 int array),
        a string as :meth:`parse` reads it, or a GridSize (returned as it is).

        Raises
        ------
        ValueError
            Anything else (a float, three numbers, a bool).
        """
        if isinstance(size, GridSize):
            return size
        if isinstance(size, str):
            return cls.parse(size)
        if isinstance(size, (int, np.integer)) and not isinstance(size, bool):
            return cls(int(size), int(size))
        a = np.asarray(size)
        if a.shape != (2,) or a.dtype.kind not in "iu":
            raise ValueError(f"a grid size is n or (rows, cols), not {size!r}")
        return cls(int(a[0]), int(a[1]))

    @classmethod
    def optional(cls, size) -> "GridSize | None":
        """:meth:`of`, with None (and the file form's 0) for a mesh that is no grid."""
        if size is None or (isinstance(size, (int, np.integer)) and not isinstance(size, bool) and size == 0):
            return None
        return cls.of(size)

    @classmethod
    def parse(cls, text: str) -> "GridSize":
        """A size as a user writes it: ``'8'`` (square) or ``'12x7'`` / ``'12X7'`` (rows x cols as written).

        Raises ``ValueError`` with what to write instead.
        """
        m = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+)\s*)?", str(text))
        if not m:
            raise ValueError(f"a grid size is N (square) or MxN, e.g. 8 or 12x7, not {text!r}")
        a = int(m.group(1))
        return cls(a, int(m.group(2)) if m.group(2) is not None else a)

    @classmethod
    def from_file(cls, value) -> "GridSize | None":
        """A size as files store it (``n``, ``[M, N]``, or 0 for "not a grid": None).

        Raises ``ValueError`` for anything else (a float, a negative count, three numbers).
        """
        a = np.asarray(value)
        if a.dtype.kind not in "iu" or a.shape not in ((), (2,)) or (a < 0).any() or (a.shape == (2,) and (a == 0).any()):
            raise ValueError(f"not a grid size: {value!r}")
        if a.shape == ():
            return cls(int(a), int(a)) if int(a) else None
        return cls(int(a[0]), int(a[1]))

    @staticmethod
    def file_form(size: "GridSize | None") -> int | list[int]:
        """What files store for a size or None: :meth:`to_file`, or 0 for a mesh that is no grid."""
        return 0 if size is None else size.to_file()

    def to_file(self) -> int | list[int]:
        """What files store: an int when square, else ``[M, N]`` (plain ints, for JSON, HDF5 and torch.save)."""
        return int(self.rows) if self.rows == self.cols else [int(self.rows), int(self.cols)]

    @staticmethod
    def plain(size: "GridSize | None") -> int | tuple[int, int]:
        """The run record's form (a training checkpoint's ``run["size"]``, compared on resume): an int when
        square, else the plain tuple ``(M, N)``, 0 for None. torch.save keeps a tuple a tuple, so checkpoints of
        earlier runs resume; files and JSON take :meth:`file_form`."""
        if size is None:
            return 0
        return int(size.rows) if size.square else (int(size.rows), int(size.cols))

    @property
    def label(self) -> str:
        """``'8x8'``, ``'7x12'``: rows x cols, as messages and the store's entry names spell it."""
        return f"{self.rows}x{self.cols}"

    @staticmethod
    def label_of(size: "GridSize | None") -> str:
        """:attr:`label`, or ``'0x0'`` for None (a model or data of meshes that are no grid, as messages say it)."""
        return "0x0" if size is None else size.label

    @property
    def short(self) -> str:
        """``'8'`` when square, else :attr:`label`: what ``--size`` takes back (:meth:`parse`)."""
        return str(self.rows) if self.rows == self.cols else self.label

    @property
    def square(self) -> bool:
        return self.rows == self.cols

    def transposed(self) -> "GridSize":
        """Rows and columns exchanged: ``(N, M)``."""
        return GridSize(self.cols, self.rows)

    def landscape(self) -> "GridSize":
        """The same grid with its longer side along x (``cols >= rows``), as ``gen`` makes it."""
        return GridSize(min(self), max(self))

    def fits(self, other: "GridSize") -> bool:
        """Whether a grid of this size is one of ``other`` in either orientation (M x N or N x M)."""
        return other in (self, self.transposed())

    @property
    def n_vertices(self) -> int:
        """``(M + 1) (N + 1)``."""
        return (self.rows + 1) * (self.cols + 1)

    @property
    def n_faces(self) -> int:
        """``M N``."""
        return self.rows * self.cols


def vertex_index(size: GridSize, i, j):
    """Index of vertex (row ``i``, column ``j``) of a grid of ``size`` (broadcasts)."""
    _, n = GridSize.of(size)
    return np.asarray(i) * (n + 1) + np.asarray(j)


def grid_vertex_count(size: GridSize) -> int:
    """``(M + 1) (N + 1)``."""
    return GridSize.of(size).n_vertices


def grid_face_count(size: GridSize) -> int:
    """``M N``."""
    return GridSize.of(size).n_faces


def grid_faces(size: GridSize) -> np.ndarray:
    """Faces of the canonical grid.

    Returns
    -------
    F : (M*N, 4) int32 array
        Face (i, j) is row ``i * N + j``.
    """
    m, n = GridSize.of(size)
    i, j = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    F = np.stack(
        [vertex_index(size, i, j), vertex_index(size, i, j + 1),
         vertex_index(size, i + 1, j + 1), vertex_index(size, i + 1, j)], axis=1)
    return F.astype(np.int32)


def flat_grid(size: GridSize, side: float = 2.0) -> np.ndarray:
    """The flat start grid: square quads, the longer side ``side``, centred at the origin, in z = 0.

    Returns
    -------
    V : ((M+1)(N+1), 3) float64 array
        Column j runs along x, row i along y. A square grid spans
        ``[-side/2, side/2]^2``; an M x N one keeps its quads square, so its
        other side is ``side * min(M, N) / max(M, N)``.
    """
    m, n = GridSize.of(size)
    longer = max(m, n)
    x = np.linspace(-side / 2 * (n / longer), side / 2 * (n / longer), n + 1)  # n / longer is 1.0 exactly
    y = np.linspace(-side / 2 * (m / longer), side / 2 * (m / longer), m + 1)  # on the longer side
    Y, X = np.meshgrid(y, x, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)


def row_vertices(size: GridSize, r: int) -> np.ndarray:
    """Indices of the vertices of row ``r``: (r, 0..N)."""
    _, n = GridSize.of(size)
    return vertex_index(size, r, np.arange(n + 1)).astype(np.int64)


def column_vertices(size: GridSize, c: int) -> np.ndarray:
    """Indices of the vertices of column ``c``: (0..M, c)."""
    m, _ = GridSize.of(size)
    return vertex_index(size, np.arange(m + 1), c).astype(np.int64)


def line_triples(size: GridSize) -> np.ndarray:
    """Every three consecutive vertices along a row or a column: (M'(N-1) + N'(M-1), 3) with M' = M+1, N' = N+1.

    The stencils of second differences along grid lines (smoothness).
    """
    m, n = GridSize.of(size)
    G = np.arange(grid_vertex_count(size), dtype=np.int64).reshape(m + 1, n + 1)
    along_rows = np.stack([G[:, :-2], G[:, 1:-1], G[:, 2:]], -1).reshape(-1, 3)
    along_columns = np.stack([G[:-2], G[1:-1], G[2:]], -1).reshape(-1, 3)
    return np.concatenate([along_rows, along_columns])


def symmetry_perms(size: GridSize) -> np.ndarray:
    """The renumberings of a grid by the symmetries of its rectangle: (8 or 4, (M+1)(N+1)) int64.

    Row ``k``: vertex ``v`` of the renumbered grid is vertex ``perms[k, v]``
    of the original. Row 0 is the identity; then the reflections of the
    column and row index and the half turn; a square grid adds the four maps
    that exchange rows and columns (the diagonal reflections and the quarter
    turns), which keep an M x N grid an M x N grid only when M = N.
    """
    m, n = GridSize.of(size)
    i, j = np.divmod(np.arange(grid_vertex_count(size)), n + 1)
    images = [(i, j), (i, n - j), (m - i, j), (m - i, n - j)]
    if m == n:
        images += [(j, i), (j, n - i), (n - j, i), (n - j, n - i)]
    return np.stack([vertex_index(size, a, b) for a, b in images]).astype(np.int64)


def transpose_perm(size: GridSize) -> np.ndarray:
    """The renumbering that exchanges rows and columns: ((M+1)(N+1),) int64.

    Vertex ``v`` of the transposed grid (of size (N, M)) is vertex ``perm[v]``
    of the original (of size (M, N)).
    """
    m, n = GridSize.of(size)
    i, j = np.divmod(np.arange(grid_vertex_count(size)), m + 1)  # (i, j) in the transposed (N, M) grid
    return vertex_index(size, j, i).astype(np.int64)
