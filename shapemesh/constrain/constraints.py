"""Constraints as linear equations on vertices.

Every point and plane constraint is linear in the vertex positions: a fixed
point is three equations ``e_c . v = p_c``, a plane one equation ``n . v = d``
per vertex on it. :class:`Constraints` stores them as rows
``(vertex, unit normal, offset)``, so points, axis planes and general planes
are one kind of thing for the solvers, and keeps, per row, which *item*
(one vertex of one constraint as the user wrote it) it belongs to, for reports.
:func:`linear_constraints` builds them from the typed entries of
:mod:`shapemesh.constrain.document` (:class:`~shapemesh.constrain.document.Point`,
:class:`~shapemesh.constrain.document.Plane`); their spellings on the command line
are parsed by the app (:mod:`shapemesh.app.constraint_flags`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shapemesh.constrain.document import Plane, Point, Selection
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.mesh.obj import MAX_COORDINATE

AXES = {"x": 0, "y": 1, "z": 2}
# Rows of one vertex that a least-squares solve leaves further than this
# fraction of the mesh's size from their offsets (beyond the offsets' own
# round-off) contradict each other.
_CONSISTENT = 1e-9
# Singular values below this (normals are unit vectors) count as zero: rows
# this close to parallel are one constraint, everywhere the rows are solved.
_RANK = 1e-9


def _tolerance(b: np.ndarray, size: float) -> np.ndarray:
    """How far from its offsets ``b (..., k)`` a vertex may be and still meet them."""
    return _CONSISTENT * size + 8 * np.finfo(float).eps * np.abs(b).max(-1)


@dataclass
class Constraints:
    """Linear constraints ``normal . V[vertex] = offset``, in the user's frame and numbering.

    Attributes
    ----------
    vertex : (r,) int array
        The vertex of each row (0-based, the input OBJ's indices).
    normal : (r, 3) float array
        Unit normals.
    offset : (r,) float array
    item : (r,) int array
        The item (one vertex of one user constraint) each row belongs to.
    items : list of dict
        Per item: ``label`` (as the user wrote the constraint), ``kind``
        ('point' or 'plane'), ``vertex``, and ``point`` (3,) or ``plane``
        ``(normal, offset)``.
    """

    vertex: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    item: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    items: list = field(default_factory=list)

    def __len__(self) -> int:
        """Number of items (constrained vertex, constraint) pairs."""
        return len(self.items)

    # -- building -----------------------------------------------------------

    def _rows(self, vertex, normal, offset, items):
        self.vertex = np.r_[self.vertex, np.asarray(vertex, np.int64)]
        self.normal = np.r_[self.normal, np.asarray(normal, float).reshape(-1, 3)]
        self.offset = np.r_[self.offset, np.asarray(offset, float)]
        first = len(self.items)
        self.items += items
        return first

    def add_point(self, index, point, label: str) -> "Constraints":
        """Vertices ``index`` (one or several) at ``point`` (3,) each."""
        index = np.atleast_1d(np.asarray(index, np.int64))
        p = np.asarray(point, float)
        first = len(self.items)
        self._rows(np.repeat(index, 3), np.tile(np.eye(3), (len(index), 1)), np.tile(p, len(index)),
                   [{"label": label, "kind": "point", "vertex": int(i), "point": p} for i in index])
        self.item = np.r_[self.item, np.repeat(np.arange(first, first + len(index)), 3)]
        return self

    def add_plane(self, index, normal, offset: float, label: str) -> "Constraints":
        """Vertices ``index`` on the plane ``normal . v = offset`` (normal of any non-zero length)."""
        index = np.atleast_1d(np.asarray(index, np.int64))
        n = np.asarray(normal, float)
        big = float(np.abs(n).max())
        if not big > 0:
            raise ShapemeshError(f"'{label}': the plane's normal is zero")
        n, d = n / big, float(offset) / big               # scaled first: no underflow for tiny normals
        size = float(np.linalg.norm(n))
        n, d = n / size, d / size
        if not abs(d) <= MAX_COORDINATE:
            raise ShapemeshError(f"'{label}': the plane lies {abs(d):.3g} from the origin, beyond the coordinates "
                                 f"an OBJ may hold ({MAX_COORDINATE:g})")
        first = len(self.items)
        self._rows(index, np.tile(n, (len(index), 1)), np.full(len(index), d),
                   [{"label": label, "kind": "plane", "vertex": int(i), "plane": (n, d)} for i in index])
        self.item = np.r_[self.item, np.arange(first, first + len(index))]
        return self

    def add(self, index, mask, value, kind: str, label: str) -> "Constraints":
        """Coordinates ``mask`` (3,) of vertices ``index`` fixed to ``value`` (3,).

        All three: a point; one: an axis plane. Kept for the many callers that
        think in coordinates.
        """
        mask = np.asarray(mask, bool)
        value = np.asarray(value, float)
        if mask.all():
            return self.add_point(index, value, label)
        for c in np.flatnonzero(mask):
            self.add_plane(index, np.eye(3)[c], value[c], label)
        return self

    # -- reading ------------------------------------------------------------

    @property
    def index(self) -> np.ndarray:
        """(k,) the vertex of each item."""
        return np.array([it["vertex"] for it in self.items], dtype=np.int64)

    @property
    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Point targets: (vertex indices (p,), targets (p, 3))."""
        pts = [it for it in self.items if it["kind"] == "point"]
        return (np.array([it["vertex"] for it in pts], dtype=np.int64),
                np.array([it["point"] for it in pts], dtype=float).reshape(-1, 3))

    @property
    def planes(self) -> list[tuple[np.ndarray, float]]:
        """The distinct target planes ``(unit normal, offset)``, for pictures."""
        seen, out = set(), []
        for it in self.items:
            if it["kind"] == "plane" and it["label"] not in seen:
                seen.add(it["label"])
                out.append(it["plane"])
        return out

    def residual(self, V: np.ndarray) -> np.ndarray:
        """(k,) per item: the distance of its vertex from its target (point or plane)."""
        r = np.einsum("rc,rc->r", self.normal, np.asarray(V)[self.vertex]) - self.offset
        return np.sqrt(np.bincount(self.item, r * r, minlength=len(self.items)))

    def moved(self, scale: float, R: np.ndarray, t: np.ndarray) -> "Constraints":
        """The same constraints in the frame ``X' = scale * X @ R.T + t`` (normals rotate, offsets follow)."""
        n = self.normal @ R.T
        return Constraints(vertex=self.vertex.copy(), normal=n, offset=scale * self.offset + n @ t,
                           item=self.item.copy(), items=self.items)

    def renumbered(self, new_index: np.ndarray) -> "Constraints":
        """The same constraints with vertex ``v`` renamed ``new_index[v]``."""
        return Constraints(vertex=np.asarray(new_index)[self.vertex], normal=self.normal.copy(),
                           offset=self.offset.copy(), item=self.item.copy(), items=self.items)

    # -- per-vertex systems ---------------------------------------------------

    def by_vertex(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each constrained vertex's rows, padded with zero rows.

        Returns
        -------
        verts : (m,) int array
            The constrained vertices, sorted.
        A : (m, kmax, 3) array, b : (m, kmax) array
            Their rows (normals and offsets).
        rows : (m, kmax) int array
            Row indices into this object, -1 for padding.
        """
        order = np.argsort(self.vertex, kind="stable")
        verts, start, count = np.unique(self.vertex[order], return_index=True, return_counts=True)
        kmax = int(count.max(initial=1))
        slot = np.arange(len(order)) - np.repeat(start, count)
        at = np.repeat(np.arange(len(verts)), count)
        A = np.zeros((len(verts), kmax, 3))
        b = np.zeros((len(verts), kmax))
        rows = np.full((len(verts), kmax), -1)
        A[at, slot] = self.normal[order]
        b[at, slot] = self.offset[order]
        rows[at, slot] = order
        return verts, A, b, rows

    def check(self, nv: int, size: float = 1.0) -> "Constraints":
        """Indices in range, and no vertex asked to be in two places (two values, parallel planes).

        ``size`` is the mesh's (its bounding-box diagonal): targets closer
        than ``1e-9 size`` count as the same, wherever the mesh sits.
        """
        if len(self) == 0:
            return self
        bad = (self.vertex < 0) | (self.vertex >= nv)
        if bad.any():
            raise ShapemeshError(f"vertex {self.vertex[bad][0]} is out of range: the mesh has {nv} vertices "
                                 f"(0..{nv - 1})")
        verts, A, b, rows = self.by_vertex()
        x = np.einsum("mck,mk->mc", np.linalg.pinv(A, rcond=_RANK), b)
        gap = np.abs(np.einsum("mkc,mc->mk", A, x) - b).max(1)
        bad = gap > _tolerance(b, size)
        if bad.any():
            m = int(np.flatnonzero(bad)[0])
            raise ShapemeshError(self._contradiction(int(verts[m]), rows[m][rows[m] >= 0], size))
        return self

    def _contradiction(self, v: int, rows: np.ndarray, size: float) -> str:
        """The message for vertex ``v`` whose ``rows`` can't all hold: the first row that breaks them."""
        for k in range(2, len(rows) + 1):
            A, b = self.normal[rows[:k]], self.offset[rows[:k]]
            x = np.linalg.pinv(A, rcond=_RANK) @ b
            if np.abs(A @ x - b).max() > _tolerance(b, size):
                last = self.items[self.item[rows[k - 1]]]["label"]
                n, d = self.normal[rows[k - 1]], self.offset[rows[k - 1]]
                for j in rows[:k - 1]:  # a single earlier row it clashes with, if there is one
                    if abs(abs(self.normal[j] @ n) - 1) < 1e-12:
                        other = self.items[self.item[j]]["label"]
                        axis = np.flatnonzero(np.abs(n) == 1.0)
                        if len(axis):
                            c = axis[0]
                            return (f"contradictory constraints: vertex {v} {'xyz'[c]} is fixed to "
                                    f"{self.offset[j] * self.normal[j, c]:g} by '{other}' and to {d * n[c]:g} "
                                    f"by '{last}'")
                        gap = abs(d - np.sign(self.normal[j] @ n) * self.offset[j])
                        return (f"contradictory constraints: vertex {v} is on two parallel planes {gap:g} apart, "
                                f"by '{other}' and '{last}'")
                others = sorted({self.items[self.item[j]]["label"] for j in rows[:k - 1]})
                return (f"contradictory constraints: vertex {v} cannot meet '{last}' together with "
                        + ", ".join(f"'{o}'" for o in others))
        return f"contradictory constraints on vertex {v}"  # pragma: no cover (check found a gap)

    def meet(self, V: np.ndarray) -> np.ndarray:
        """``V`` with every constrained vertex moved the least way onto its constraints (exactly).

        Coordinates fixed by an axis row are set to their value exactly, so
        they hold to the last bit, not to round-off.
        """
        W = np.array(V, dtype=np.float64)
        verts, A, b, rows = self.by_vertex()
        if len(verts) == 0:
            return W
        gap = b - np.einsum("mkc,mc->mk", A, W[verts])
        W[verts] += np.einsum("mck,mk->mc", np.linalg.pinv(A, rcond=_RANK), gap)
        axis = np.abs(self.normal) == 1.0
        r, c = np.nonzero(axis)
        W[self.vertex[r], c] = self.offset[r] * self.normal[r, c]
        return W

    def free_basis(self, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The directions each vertex may still move in, as a sparse map ``dx = T dy``.

        Returns
        -------
        rows, cols, vals : arrays
            The non-zeros of ``T`` (3 nv, f): column ``j`` is a unit direction
            of one vertex left free by its constraints (an axis plane leaves
            the other two axes, a general plane two directions in it, a point
            none). Unconstrained vertices keep x, y and z.
        """
        basis = np.tile(np.eye(3), (nv, 1, 1))            # (nv, 3 directions, 3 coords)
        keep = np.ones((nv, 3), bool)
        verts, A, _, _ = self.by_vertex()
        if len(verts):
            _, S, Vt = np.linalg.svd(A, full_matrices=True)   # Vt (m, 3, 3): rows beyond the rank are free
            basis[verts] = Vt
            keep[verts] = np.arange(3)[None] >= (S > _RANK * S[:, :1]).sum(1)[:, None]
            # A vertex held by axis rows only keeps the free axes themselves,
            # exact zeros elsewhere, so its fixed coordinates never move by
            # round-off.
            axis_row = (np.abs(A) == 1.0).sum(2) == 1
            axis_only = (axis_row | (A == 0).all(2)).all(1)
            basis[verts[axis_only]] = np.eye(3)
            keep[verts[axis_only]] = ~(np.abs(A[axis_only]) == 1.0).any(1)
        v, d = np.nonzero(keep)
        cols = np.repeat(np.arange(len(v)), 3)
        rows = (3 * v[:, None] + np.arange(3)).reshape(-1)
        return rows, cols, basis[v, d].reshape(-1)


# --------------------------------------------------------------------------
# typed points and planes on one mesh


def linear_constraints(V: np.ndarray, grid, items) -> Constraints:
    """Points and planes (typed entries of a constraints document) as rows on one mesh, checked.

    The command line's points and planes come here (:func:`shapemesh.app.constraint_flags.flags_to_constraints`
    parses them); a constraints file's are resolved with every other kind by
    :func:`shapemesh.constrain.kinds.resolve`, whose errors name the entry. Here a
    grid line out of range is a :class:`~shapemesh.errors.ParameterError` of the
    selection's field (``row``, ``column``), a moved vertex out of range names the
    entry's label, and any other vertex out of range or a contradiction is
    :meth:`Constraints.check`'s.

    Parameters
    ----------
    V : (nv, 3) array
        The input mesh (a ``move`` is relative to where a vertex is).
    grid : GridMap
        Its grid numbering (rows and columns as ``shapemesh info`` prints them).
    items : iterable of Point and Plane
        :class:`~shapemesh.constrain.document.Point` (``at``, ``move``, or held) and
        :class:`~shapemesh.constrain.document.Plane` entries, selecting ``vertices``,
        a ``row`` or a ``column``; rows are added in their order.

    Returns
    -------
    Constraints
    """
    nv = len(V)
    C = Constraints()
    for c in items:
        if isinstance(c, Point) and c.at is not None:
            C.add_point(_selected(c.select, grid), c.at, c.label)
        elif isinstance(c, Point):  # moved by ``move``, or held where it is
            idx = _selected(c.select, grid)
            bad = idx[(idx < 0) | (idx >= nv)]
            if len(bad):
                raise ShapemeshError(f"{c.label}: vertex {bad[0]} is out of range (the mesh has {nv})")
            for i in idx:  # per vertex: its own target (one row each, few vertices)
                C.add_point(int(i), V[i] + (np.asarray(c.move, float) if c.move is not None else 0.0), c.label)
        elif isinstance(c, Plane):
            C.add_plane(_selected(c.select, grid), c.normal, c.offset, c.label)
        else:
            raise ParameterError("items", f"must be points and planes (got {c!r})")
    return C.check(nv, float(np.linalg.norm(V.max(0) - V.min(0))) if nv else 1.0)


def _selected(s: Selection, grid) -> np.ndarray:
    """The vertices of ``s.vertices``, ``s.row`` or ``s.column`` (file's numbering); a line out of range refused."""
    for kind, k in (("row", s.row), ("column", s.column)):
        if k is not None:
            last = grid.shape[0] if kind == "row" else grid.shape[1]  # vertex rows 0..M, columns 0..N
            if not 0 <= k <= last:
                raise ParameterError(kind, f"{k} is out of range: the mesh has {kind}s 0..{last}")
            return grid.row(k) if kind == "row" else grid.column(k)
    if s.vertices is None:
        raise ParameterError("items", f"must select vertices, a row or a column (got {s!r})")
    return np.asarray(s.vertices, np.int64)
