"""Connectivity of quad meshes: half-edges, orientation, grid recognition."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import GridSize, column_vertices, grid_faces, row_vertices, transpose_perm


def _half_edges(F: np.ndarray):
    """Directed half-edges ``u -> v`` of every face corner, face-major.

    Returns ``(u, v, face, corner)``, each ``(m * k,)``.
    """
    m, k = F.shape
    u = F.ravel()
    v = np.roll(F, -1, axis=1).ravel()
    face = np.repeat(np.arange(m), k)
    corner = np.tile(np.arange(k), m)
    return u, v, face, corner


def check_quad_mesh(F: np.ndarray, nv: int) -> np.ndarray:
    """Validate a quad mesh's connectivity; return ``F`` as an int64 array.

    Raises
    ------
    ShapemeshError
        Empty mesh, indices out of range, a face using a vertex twice, an edge
        shared by more than two faces, or a vertex used by no face.
    """
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[0] == 0:
        raise ShapemeshError("the mesh has no faces")
    if F.shape[1] != 4:
        raise ShapemeshError(f"expected quad faces, got faces with {F.shape[1]} vertices")
    F = F.astype(np.int64)
    if F.min() < 0 or F.max() >= nv:
        raise ShapemeshError(f"face indices must lie in 0..{nv - 1}")
    s = np.sort(F, axis=1)
    bad = np.flatnonzero((s[:, 1:] == s[:, :-1]).any(axis=1))
    if bad.size:
        raise ShapemeshError(f"face {bad[0]} uses a vertex twice")
    used = np.zeros(nv, bool)
    used[F.ravel()] = True
    if not used.all():
        raise ShapemeshError(f"vertex {np.flatnonzero(~used)[0]} belongs to no face")
    u, v, _, _ = _half_edges(F)
    key = np.minimum(u, v) * nv + np.maximum(u, v)
    _, counts = np.unique(key, return_counts=True)
    if counts.max() > 2:
        raise ShapemeshError("the mesh is not manifold: an edge is shared by more than two faces")
    return F


def orient_faces(F: np.ndarray) -> np.ndarray:
    """Wind all faces consistently, keeping the first face of each component.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    F : (m, k) int64 array
        A copy with some faces reversed, so each interior edge is traversed in
        opposite directions by its two faces.

    Raises
    ------
    ShapemeshError
        If the mesh is not orientable (or not edge-manifold).
    """
    F = np.asarray(F, dtype=np.int64)
    nv = int(F.max()) + 1
    u, v, face, _ = _half_edges(F)
    directed = u * nv + v
    if np.unique(directed).size == directed.size:
        return F.copy()  # already consistent: the common case, no search needed
    key = np.minimum(u, v) * nv + np.maximum(u, v)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    a, b = order[same], order[same + 1]
    fa, fb = face[a], face[b]
    # Two faces are "opposite" when they traverse their shared edge alike.
    alike = u[a] == u[b]
    neighbours: list[list[tuple[int, bool]]] = [[] for _ in range(len(F))]
    for x, y, s in zip(fa.tolist(), fb.tolist(), alike.tolist()):
        neighbours[x].append((y, s))
        neighbours[y].append((x, s))
    flip = np.full(len(F), -1, dtype=np.int8)
    for seed in range(len(F)):  # a loop over faces, once per mesh file, not per sample
        if flip[seed] >= 0:
            continue
        flip[seed] = 0
        queue = deque([seed])
        while queue:
            x = queue.popleft()
            for y, s in neighbours[x]:
                want = flip[x] ^ int(s)
                if flip[y] < 0:
                    flip[y] = want
                    queue.append(y)
                elif flip[y] != want:
                    raise ShapemeshError("the mesh is not orientable (like a Moebius strip)")
    out = F.copy()
    out[flip == 1] = out[flip == 1, ::-1]
    return out


def interior_edge_faces(F: np.ndarray):
    """The two faces at each interior edge of a consistently oriented mesh.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    f1, k1, f2, k2 : (e,) int64 arrays
        Interior edge ``c -> d`` is ``F[f1, k1] -> F[f1, k1+1]`` with ``c < d``;
        its twin ``d -> c`` is ``F[f2, k2] -> F[f2, k2+1]``. Sorted by ``(c, d)``.
    """
    F = np.asarray(F, dtype=np.int64)
    nv = int(F.max()) + 1
    u, v, face, corner = _half_edges(F)
    directed = u * nv + v
    order = np.argsort(directed)
    sorted_keys = directed[order]
    fwd = np.flatnonzero(u < v)
    fwd = fwd[np.argsort(directed[fwd])]
    twin_key = v[fwd] * nv + u[fwd]
    pos = np.searchsorted(sorted_keys, twin_key)
    pos = np.minimum(pos, len(sorted_keys) - 1)
    found = sorted_keys[pos] == twin_key
    fwd, twin = fwd[found], order[pos[found]]
    return face[fwd], corner[fwd], face[twin], corner[twin]


@dataclass(frozen=True)
class GridMap:
    """How an input quad mesh maps onto the canonical M x N grid.

    Attributes
    ----------
    size : GridSize
        Grid size: M rows and N columns of quads (an int ``n`` or a pair given
        here is read by :meth:`GridSize.of`).
    perm : ((M+1)(N+1),) int64 array
        ``perm[c]`` is the input index of canonical vertex ``c``; so
        ``V_input[perm]`` is in canonical numbering and
        ``V_canonical[inverse]`` is back in the input's.
    """

    size: GridSize
    perm: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "size", GridSize.of(self.size))

    @property
    def shape(self) -> GridSize:
        """(rows, cols) of quads: the size."""
        return self.size

    @property
    def n(self) -> int:
        """The side of a square grid (the size of first-round code, square only)."""
        m, n = self.shape
        if m != n:
            raise ValueError(f"a {m}x{n} grid has no single side n")
        return n

    @property
    def label(self) -> str:
        return self.size.label

    @property
    def inverse(self) -> np.ndarray:
        inv = np.empty_like(self.perm)
        inv[self.perm] = np.arange(len(self.perm))
        return inv

    def to_canonical(self, V: np.ndarray) -> np.ndarray:
        """``(..., nv, 3)`` input-numbered vertices -> canonical numbering."""
        return V[..., self.perm, :]

    def to_input(self, V: np.ndarray) -> np.ndarray:
        """``(..., nv, 3)`` canonical vertices -> the input's numbering."""
        return V[..., self.inverse, :]

    def row(self, r: int) -> np.ndarray:
        """Input indices of the vertices of row ``r``."""
        return self.perm[row_vertices(self.size, r)]

    def column(self, c: int) -> np.ndarray:
        """Input indices of the vertices of column ``c``."""
        return self.perm[column_vertices(self.size, c)]

    def renumbered(self, sym: np.ndarray) -> "GridMap":
        """The same mesh in the numbering of a grid symmetry (a row of :func:`symmetry_perms`)."""
        return GridMap(size=self.size, perm=self.perm[sym])

    def transposed(self) -> "GridMap":
        """The same mesh with rows and columns exchanged: an N x M grid map."""
        return GridMap(size=self.size.transposed(), perm=self.perm[transpose_perm(self.size)])

    def oriented(self, size: GridSize | None) -> "GridMap | None":
        """This map for a grid of ``size``: itself, its transpose, or None if neither fits (or ``size`` is None)."""
        want = GridSize.optional(size)
        if self.shape == want:
            return self
        if self.shape[::-1] == want:
            return self.transposed()
        return None

    def oriented_for(self, size: GridSize | None, what: str = "the mesh") -> "GridMap":
        """:meth:`oriented`, or the one-line error that names both sizes ("the mesh is a 4x4 grid but the
        model was trained on 3x5 grids")."""
        g = self.oriented(size)
        if g is None:
            raise ShapemeshError(f"{what} is a {self.label} grid but the model was trained on {GridSize.label_of(GridSize.optional(size))} "
                                 "grids")
        return g


def recognise_grid(F: np.ndarray, nv: int, V: np.ndarray | None = None) -> GridMap:
    """Recognise a quad mesh as an M x N grid, in any numbering and winding.

    Vertex (0, 0) is the corner with the lowest index; row 0 runs from it toward
    the lower-indexed of its two boundary neighbours, up to the next corner,
    so the file decides which side is a row. A mesh already in the canonical
    numbering maps to itself.

    Parameters
    ----------
    F : (m, 4) int array
    nv : int
        Number of vertices.
    V : (nv, 3) array, optional
        The vertices: where they show the mesh is unwelded (corners repeated
        per face), the error says so.

    Returns
    -------
    GridMap

    Raises
    ------
    ShapemeshError
        If the faces do not form a grid.
    """
    F = check_quad_mesh(F, nv)
    m = len(F)
    # An M x N grid has M N faces and (M+1)(N+1) = M N + (M + N) + 1 vertices: M + N = nv - m - 1.
    s = nv - m - 1
    if not any(r * (s - r) == m for r in range(1, max(s, 1))):
        from shapemesh.mesh.obj import unwelded_hint

        raise ShapemeshError(
            f"not an M x N quad grid: {nv} vertices and {m} faces "
            "(an M x N grid has (M+1)(N+1) vertices and M N faces)" + ("" if V is None else unwelded_hint(V)))
    F = orient_faces(F)
    u, v, face, corner = _half_edges(F)
    key = np.minimum(u, v) * nv + np.maximum(u, v)
    uniq, counts = np.unique(key, return_counts=True)
    faces_per_vertex = np.bincount(F.ravel(), minlength=nv)
    corners = np.flatnonzero(faces_per_vertex == 1)
    if len(corners) != 4:
        raise ShapemeshError(f"not a quad grid: {len(corners)} corner vertices, a grid has 4")
    boundary = uniq[counts == 1]
    half = len(boundary) // 2
    bu, bv = boundary // nv, boundary % nv
    c0 = int(corners.min())
    nbrs = np.sort(np.concatenate([bv[bu == c0], bu[bv == c0]]))
    if len(nbrs) != 2:
        raise ShapemeshError("not a quad grid: a corner without two boundary edges")

    # Per face-corner lookup: for the half-edge a -> b of a face, the vertex
    # across the face from a (a's other neighbour in that face) and from b.
    directed = u * nv + v
    order = np.argsort(directed)
    dsorted = directed[order]

    def across(a: np.ndarray, b: np.ndarray):
        """For each edge a-b and the face holding a -> b or b -> a (the unused
        side), the vertices next to a and next to b across that face."""
        ka = a * nv + b
        kb = b * nv + a
        out_a = np.full(len(a), -1)
        out_b = np.full(len(a), -1)
        fcs = np.full(len(a), -1)
        for keys, forward in ((ka, True), (kb, False)):
            pos = np.minimum(np.searchsorted(dsorted, keys), len(dsorted) - 1)
            hit = dsorted[pos] == keys
            h = order[pos[hit]]
            f, k = face[h], corner[h]
            free = ~used[f] & (fcs[hit] < 0)
            idx = np.flatnonzero(hit)[free]
            f, k = f[free], k[free]
            if forward:   # F[f,k] = a, F[f,k+1] = b: next to b is k+2, next to a is k+3
                out_a[idx], out_b[idx] = F[f, (k + 3) % 4], F[f, (k + 2) % 4]
            else:         # F[f,k] = b, F[f,k+1] = a: next to a is k+2, next to b is k+3
                out_a[idx], out_b[idx] = F[f, (k + 2) % 4], F[f, (k + 3) % 4]
            fcs[idx] = f
        return out_a, out_b, fcs

    # Row 0 walks the boundary from (0,0) through its lower-indexed neighbour
    # to the next corner: its length is the number of columns.
    bnbr: dict[int, list[int]] = {}
    for x, y in zip(bu.tolist(), bv.tolist()):
        bnbr.setdefault(x, []).append(y)
        bnbr.setdefault(y, []).append(x)
    is_corner = faces_per_vertex == 1
    row0 = [c0, int(nbrs[0])]
    while not is_corner[row0[-1]]:  # O(N) walk along one boundary row
        nxt = [w for w in bnbr.get(row0[-1], []) if w != row0[-2]]
        if len(nxt) != 1 or len(row0) > half:
            raise ShapemeshError("not a quad grid: the boundary is not a simple loop")
        row0.append(nxt[0])
    cols = len(row0) - 1
    if m % cols or (m // cols + 1) * (cols + 1) != nv:
        raise ShapemeshError(f"not a quad grid: its first row has {cols} quads, which does not divide {m} faces "
                             "into rows")
    rows = m // cols
    grid = np.full((rows + 1, cols + 1), -1, dtype=np.int64)
    used = np.zeros(m, bool)
    grid[0] = row0
    for i in range(rows):  # one vectorised step per row
        a, b = grid[i, :-1], grid[i, 1:]
        na, nb, fcs = across(a, b)
        if (fcs < 0).any() or (na[1:] != nb[:-1]).any():
            raise ShapemeshError(f"not a quad grid: rows {i} and {i + 1} do not line up")
        used[fcs] = True
        grid[i + 1, :-1], grid[i + 1, -1] = na, nb[-1]
    perm = grid.ravel()
    if np.unique(perm).size != nv or perm.min() < 0:
        raise ShapemeshError("not a quad grid: the rows do not cover every vertex once")
    size = GridSize(rows, cols)
    # The canonical faces, renumbered, must be the input's faces as vertex sets.
    want = np.sort(perm[grid_faces(size)], axis=1)
    have = np.sort(F, axis=1)
    if not np.array_equal(np.unique(want, axis=0), np.unique(have, axis=0)):
        raise ShapemeshError("not a quad grid: its faces differ from a grid's")
    return GridMap(size=size, perm=perm)
