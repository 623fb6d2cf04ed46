"""The constraint kinds beyond points and planes, resolved on a mesh: rows at most quadratic, and their measures.

:func:`resolve` turns a :class:`~shapemesh.constrain.document.ConstraintSet`
into a :class:`Design` on one mesh (its numbering, its frame): the linear
rows (points, planes) as :class:`~shapemesh.constrain.constraints.Constraints`,
and arrays for the rest, each written as equations at most quadratic in the
vertices and auxiliary unknowns, as guided projection writes them (Tang et
al. 2014):

planar
    per face an auxiliary unit normal ``n_f`` and offset ``d_f``:
    ``n_f . v_i - d_f = 0`` for its four vertices and ``(|n_f|^2 - 1) L / 2 = 0``
    (``L`` the mean edge, so every row is a length).
edge-length
    ``(|e|^2 - b^2) / (2 b) = 0`` on the bound ``b`` an edge is outside of or
    on (the active set); edges strictly inside have no row: active bounds
    hold exactly, slack ones are inside.
on-curve
    ``v - p(v) = 0`` with ``p`` the closest point of the input polyline
    (linear on each segment); the row slides, its ends may move inwards.
mirror
    ``v_j - H v_i - 2 d n = 0`` for each pair ``(i, j)`` of the grid symmetry
    that maps the mesh closest to its mirror image (``H = I - 2 n n^T``), and
    ``n . v_i = d`` for a vertex paired with itself.

Soft terms (closeness to a reference, fairness) are weights only.
:func:`measure` gives the largest residual of each kind in plain geometric
terms (planarity: the distance of each face's fourth vertex from the plane of
the other three, the largest of the four choices).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from shapemesh.constrain.constraints import Constraints
from shapemesh.constrain.distortion import mesh_edges
from shapemesh.constrain.document import (Boundary, CloseTo, ConstraintSet, EdgeLength, Fairness, Mirror, OnCurve,
                                          Planar, Plane, Point, Selection)
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import grid_faces, symmetry_perms
from shapemesh.mesh.topology import GridMap

HARD_KINDS = ("point", "plane", "planar", "edge-length", "on-curve", "mirror")
# A mirror pairing whose vertices lie further than this fraction of the
# bounding-box diagonal (RMS) from their partners' mirror images is no
# symmetry of the mesh: refused rather than forced.
MIRROR_PAIRING = 0.25


@dataclass
class Design:
    """Every constraint of a set, resolved on one mesh (its numbering and frame).

    Attributes
    ----------
    linear : Constraints
        Points and planes.
    faces : (p, 4) int array
        Planar faces (vertex indices, in cyclic order).
    edges : (e, 2) int array, lo, hi : (e,) arrays
        Edges with length bounds (``lo`` 0: no lower bound).
    curve_vertex : (q,) int array, seg_a, seg_b : (q, s, 3) arrays
        On-curve vertices and the segments of their polylines (padded by
        repeating the last).
    pair_i, pair_j : (k,) int arrays, pair_H : (k, 3, 3), pair_t : (k, 3)
        Mirror pairs: ``v_j = H v_i + t``.
    self_v : (s,) int array, self_n : (s, 3), self_d : (s,)
        Vertices paired with themselves: on the mirror plane.
    close_weight : float, close_to : (nv, 3) array or None
    fairness : float
    labels : dict
        kind -> the labels of its entries (as the user wrote them).
    """

    nv: int
    linear: Constraints
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.int64))
    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    lo: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    curve_vertex: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    seg_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 1, 3)))
    seg_b: np.ndarray = field(default_factory=lambda: np.zeros((0, 1, 3)))
    pair_i: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pair_j: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pair_H: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    pair_t: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    self_v: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    self_n: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    self_d: np.ndarray = field(default_factory=lambda: np.zeros(0))
    close_weight: float = 0.0
    close_to: np.ndarray | None = None
    fairness: float = 0.0
    labels: dict = field(default_factory=dict)
    mirror_symmetry: list = field(default_factory=list)

    def bound_side(self, V: np.ndarray) -> np.ndarray:
        """(e,) +1 for an edge on or above its upper bound, -1 on or below its lower, 0 inside."""
        e = V[self.edges[:, 0]] - V[self.edges[:, 1]]
        sq = np.einsum("ec,ec->e", e, e)
        return np.where(sq >= self.hi ** 2, 1, np.where((sq <= self.lo ** 2) & (self.lo > 0), -1, 0))

    @property
    def nonlinear(self) -> bool:
        """Anything beyond points and planes (a kind or a soft term): the general projection is needed."""
        return bool(len(self.faces) or len(self.edges) or len(self.curve_vertex) or len(self.pair_i)
                    or len(self.self_v) or self.close_weight or self.fairness)

    @property
    def kinds(self) -> list[str]:
        """The hard kinds present."""
        present = {"point": any(it["kind"] == "point" for it in self.linear.items),
                   "plane": any(it["kind"] == "plane" for it in self.linear.items),
                   "planar": len(self.faces) > 0, "edge-length": len(self.edges) > 0,
                   "on-curve": len(self.curve_vertex) > 0, "mirror": len(self.pair_i) + len(self.self_v) > 0}
        return [k for k in HARD_KINDS if present[k]]

    # -- rows --------------------------------------------------------------

    def initial_aux(self, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each planar face's best-fit plane: (aux (p, 4): unit normal, oriented with its diagonals' cross, and
        offset 0; origin (p, 3): the face's centroid)."""
        Q = V[self.faces]                                     # (p, 4, 3)
        c = Q.mean(1)
        _, _, Vt = np.linalg.svd(Q - c[:, None], full_matrices=False)
        n = Vt[:, 2]
        cross = np.cross(Q[:, 2] - Q[:, 0], Q[:, 3] - Q[:, 1])
        n *= np.where(np.einsum("pc,pc->p", n, cross) < 0, -1.0, 1.0)[:, None]
        return np.concatenate([n, np.zeros((len(n), 1))], 1), c

    def rows(self, V: np.ndarray, aux: np.ndarray, length: float, *, origin: np.ndarray | None = None,
             held: np.ndarray | None = None, jacobian: bool = True):
        """The equations' residuals and their Jacobians.

        Parameters
        ----------
        V : (nv, 3) array
        aux : (p, 4) array
            Planar faces' unit normals ``n`` and offsets ``e``, the plane being
            ``n . (v - origin) = e``.
        length : float
            The mean edge length (scales the unit-normal rows).
        origin : (p, 3) array, optional
            A point of each face's frame (its centroid at the start): offsets measured from it
            do not change when the mesh is moved, so the solver's steps don't either.
        held : (e,) int array, optional
            Edges whose bound row is kept whatever their length: +1 the upper bound, -1 the lower
            (the Newton projection holds an edge on the bound it once met, so the active set cannot
            cycle).

        Returns
        -------
        c : (k,) array
        Jx : (k, 3 nv) sparse, Ja : (k, 4 p) sparse (None without ``jacobian``)
        """
        c, rx, cx, vx, ra, ca, va = [], [], [], [], [], [], []
        top = 0

        def add(res, xr=None, xc=None, xv=None, ar=None, ac=None, av=None):
            nonlocal top
            c.append(res)
            if xr is not None:
                rx.append(top + xr), cx.append(xc), vx.append(xv)
            if ar is not None:
                ra.append(top + ar), ca.append(ac), va.append(av)
            top += len(res)

        p = len(self.faces)
        if p:
            n, d = aux[:, :3], aux[:, 3]
            Q = V[self.faces] - (0.0 if origin is None else origin[:, None])  # (p, 4, 3)
            res = (np.einsum("pkc,pc->pk", Q, n) - d[:, None]).reshape(-1)
            unit = 0.5 * length * (np.einsum("pc,pc->p", n, n) - 1)
            r4 = np.arange(4 * p)
            f4 = np.repeat(np.arange(p), 4)
            add(res, np.repeat(r4, 3), (3 * self.faces.reshape(-1)[:, None] + np.arange(3)).reshape(-1),
                np.repeat(n, 4, axis=0).reshape(-1),
                np.r_[np.repeat(r4, 3), r4], np.r_[(4 * f4[:, None] + np.arange(3)).reshape(-1), 4 * f4 + 3],
                np.r_[Q.reshape(-1), -np.ones(4 * p)])
            add(unit, ar=np.repeat(np.arange(p), 3), ac=(4 * np.arange(p)[:, None] + np.arange(3)).reshape(-1),
                av=(length * n).reshape(-1))
        if len(self.edges):
            e = V[self.edges[:, 0]] - V[self.edges[:, 1]]
            sq = np.einsum("ec,ec->e", e, e)
            over, under = sq >= self.hi ** 2, (sq <= self.lo ** 2) & (self.lo > 0)
            if held is not None:
                over, under = (over | (held > 0)) & ~(held < 0), (under | (held < 0)) & ~(held > 0)
            act = over | under
            b = np.where(over, self.hi, self.lo)[act]
            k = int(act.sum())
            g = e[act] / b[:, None]
            ed = self.edges[act]
            add((sq[act] - b ** 2) / (2 * b), np.repeat(np.arange(k), 6),
                np.c_[3 * ed[:, :1] + np.arange(3), 3 * ed[:, 1:] + np.arange(3)].reshape(-1),
                np.c_[g, -g].reshape(-1))
        if len(self.curve_vertex):
            x = V[self.curve_vertex]
            cp, u, inner = closest_on_polylines(x, self.seg_a, self.seg_b)
            P = np.eye(3)[None] - np.where(inner, 1.0, 0.0)[:, None, None] * u[:, :, None] * u[:, None, :]
            q = len(x)
            add((x - cp).reshape(-1), np.repeat(np.arange(3 * q), 3),
                np.repeat(3 * self.curve_vertex[:, None] + np.arange(3), 3, axis=0).reshape(-1), P.reshape(-1))
        if len(self.pair_i):
            k = len(self.pair_i)
            res = V[self.pair_j] - np.einsum("kab,kb->ka", self.pair_H, V[self.pair_i]) - self.pair_t
            r3 = np.arange(3 * k)
            ci = np.repeat(3 * self.pair_i[:, None] + np.arange(3), 3, axis=0).reshape(-1)
            add(res.reshape(-1), np.r_[r3, np.repeat(r3, 3)], np.r_[(3 * self.pair_j[:, None] + np.arange(3))
                                                                   .reshape(-1), ci],
                np.r_[np.ones(3 * k), -self.pair_H.reshape(-1)])
        if len(self.self_v):
            s = len(self.self_v)
            add(np.einsum("sc,sc->s", self.self_n, V[self.self_v]) - self.self_d, np.repeat(np.arange(s), 3),
                (3 * self.self_v[:, None] + np.arange(3)).reshape(-1), self.self_n.reshape(-1))
        cc = np.concatenate(c) if c else np.zeros(0)
        if not jacobian:
            return cc, None, None
        cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
        Jx = sp.csr_matrix((cat(vx), (cat(rx).astype(np.int64), cat(cx).astype(np.int64))), shape=(top, 3 * self.nv))
        Ja = sp.csr_matrix((cat(va), (cat(ra).astype(np.int64), cat(ca).astype(np.int64))), shape=(top, 4 * p))
        return cc, Jx, Ja

    # -- measures ----------------------------------------------------------

    def measure(self, V: np.ndarray) -> dict:
        """Per hard kind present: ``max`` (its largest residual, in length units), ``where`` (what it is at).

        Points and planes: the distance from the target; planar: the
        distance of a face's fourth vertex from the plane of the other three
        (the largest of its four choices); edge-length: how far an edge is
        outside its bounds; on-curve: the distance from the polyline;
        mirror: the distance of a vertex from its partner's mirror image.
        """
        out = {}
        lin = self.linear.residual(V) if len(self.linear) else np.zeros(0)
        for kind in ("point", "plane"):
            mask = np.array([it["kind"] == kind for it in self.linear.items], bool)
            if mask.any():
                k = int(np.argmax(np.where(mask, lin, -1)))
                out[kind] = {"max": float(lin[k]), "where": {"vertex": self.linear.items[k]["vertex"]}}
        if len(self.faces):
            pl = planarity(V, self.faces)
            k = int(np.argmax(pl))
            out["planar"] = {"max": float(pl[k]), "where": {"face_vertices": self.faces[k].tolist()}}
        if len(self.edges):
            length = np.linalg.norm(V[self.edges[:, 0]] - V[self.edges[:, 1]], axis=1)
            gap = np.maximum(np.maximum(length - self.hi, np.where(self.lo > 0, self.lo - length, 0.0)), 0.0)
            k = int(np.argmax(gap))
            tol = 1e-9 * float(length.mean())
            out["edge-length"] = {"max": float(gap[k]), "where": {"edge": self.edges[k].tolist()},
                                  "at_upper": int((np.abs(length - self.hi) <= tol).sum()),
                                  "at_lower": int(((np.abs(length - self.lo) <= tol) & (self.lo > 0)).sum()),
                                  "edges": len(self.edges)}
        if len(self.curve_vertex):
            cp, _, _ = closest_on_polylines(V[self.curve_vertex], self.seg_a, self.seg_b)
            dist = np.linalg.norm(V[self.curve_vertex] - cp, axis=1)
            k = int(np.argmax(dist))
            out["on-curve"] = {"max": float(dist[k]), "where": {"vertex": int(self.curve_vertex[k])}}
        if len(self.pair_i) or len(self.self_v):
            a = np.linalg.norm(V[self.pair_j] - np.einsum("kab,kb->ka", self.pair_H, V[self.pair_i]) - self.pair_t,
                               axis=1)
            b = np.abs(np.einsum("sc,sc->s", self.self_n, V[self.self_v]) - self.self_d)
            allv = np.r_[a, b]
            k = int(np.argmax(allv))
            where = ({"pair": [int(self.pair_i[k]), int(self.pair_j[k])]} if k < len(a)
                     else {"vertex": int(self.self_v[k - len(a)])})
            out["mirror"] = {"max": float(allv[k]), "where": where}
        return out


def planarity(V: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(p,) per quad the largest distance of a vertex from the plane of the other three."""
    Q = V[faces]
    worst = np.zeros(len(faces))
    for k in range(4):  # the four choices of the "fourth" vertex: the measure does not depend on the numbering
        a, b, c, d = Q[:, (k + 1) % 4], Q[:, (k + 2) % 4], Q[:, (k + 3) % 4], Q[:, k]
        n = np.cross(b - a, c - a)
        size = np.linalg.norm(n, axis=1)
        h = np.abs(np.einsum("pc,pc->p", n, d - a)) / np.where(size > 0, size, 1.0)
        worst = np.maximum(worst, np.where(size > 0, h, 0.0))
    return worst


def closest_on_polylines(x: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Closest points of per-point polylines.

    Parameters
    ----------
    x : (q, 3) array
    a, b : (q, s, 3) arrays
        Each point's polyline as segments ``a -> b``.

    Returns
    -------
    cp : (q, 3) array
        The closest points.
    u : (q, 3) array
        The unit direction of the closest segment.
    inner : (q,) bool array
        Whether the closest point is inside its segment (not at an end).
    """
    ab = b - a
    size = np.einsum("qsc,qsc->qs", ab, ab)
    t = np.einsum("qsc,qsc->qs", x[:, None] - a, ab) / np.where(size > 0, size, 1.0)
    tc = np.clip(t, 0.0, 1.0)
    p = a + tc[..., None] * ab
    dist = np.einsum("qsc,qsc->qs", x[:, None] - p, x[:, None] - p)
    k = np.argmin(dist, axis=1)
    q = np.arange(len(x))
    u = ab[q, k] / np.sqrt(np.where(size[q, k] > 0, size[q, k], 1.0))[:, None]
    inner = (t[q, k] > 0) & (t[q, k] < 1)
    return p[q, k], u, inner


# --------------------------------------------------------------------------
# resolving a set on a mesh


def select_vertices(s: Selection, grid: GridMap, nv: int, what: str) -> np.ndarray:
    """The vertex indices (file's numbering) a selection names; range errors name ``what``."""
    m, n = grid.size
    if s.vertices is not None:
        idx = np.asarray(s.vertices, np.int64)
        bad = idx[(idx < 0) | (idx >= nv)]
        if len(bad):
            raise ShapemeshError(f"{what}: vertex {bad[0]} is out of range: the mesh has {nv} vertices (0..{nv - 1})")
        return idx
    if s.corners:
        c = np.array([0, n, m * (n + 1), m * (n + 1) + n])
        return grid.perm[c]
    rows = [s.row] if s.row is not None else list(s.rows or [])
    cols = [s.column] if s.column is not None else list(s.columns or [])
    out = []
    for kind, ks, last in (("row", rows, m), ("column", cols, n)):
        for k in ks:
            if not 0 <= k <= last:
                raise ShapemeshError(f"{what}: {kind} {k} is out of range: the mesh has {kind}s 0..{last}")
            out.append(grid.row(k) if kind == "row" else grid.column(k))
    if not out:
        raise ShapemeshError(f"{what}: no vertices selected")
    return np.unique(np.concatenate(out))


def _planar_faces(c: Planar, F: np.ndarray, grid: GridMap) -> np.ndarray:
    s = c.select
    m, n = grid.size
    if s.faces == "all" or not s.given:
        return np.asarray(F, np.int64)
    if s.faces is not None:
        idx = np.asarray(s.faces, np.int64)
        bad = idx[(idx < 0) | (idx >= len(F))]
        if len(bad):
            raise ShapemeshError(f"{c.label}: face {bad[0]} is out of range: the mesh has {len(F)} faces "
                                 f"(0..{len(F) - 1})")
        return np.asarray(F, np.int64)[idx]
    G = grid.perm[grid_faces(grid.size).astype(np.int64)].reshape(m, n, 4)  # canonical face (i, j), file's vertices
    out = []
    for kind, ks, last in (("row", s.rows or (), m - 1), ("column", s.columns or (), n - 1)):
        for k in ks:
            if not 0 <= k <= last:
                raise ShapemeshError(f"{c.label}: face {kind} {k} is out of range: the mesh has face {kind}s "
                                     f"0..{last}")
            out.append(G[k] if kind == "row" else G[:, k])
    return np.unique(np.concatenate(out), axis=0)


def _curve(vertices: np.ndarray, V: np.ndarray, smax: int):
    """One polyline's padded segments (smax, 3) twice."""
    P = V[vertices]
    a, b = P[:-1], P[1:]
    pad = smax - len(a)
    return np.r_[a, np.repeat(a[-1:], pad, 0)], np.r_[b, np.repeat(b[-1:], pad, 0)]


def mirror_pairing(V: np.ndarray, grid: GridMap, normal: np.ndarray, offset: float, what: str):
    """The grid symmetry that maps the mesh closest to its mirror image in ``normal . v = offset``.

    Returns
    -------
    sigma : (nv,) int array
        Vertex ``i``'s partner (file's numbering), an involution.
    rms : float
        The RMS distance of vertices from their partners' mirror images.
    """
    nv = len(V)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    d = float(offset) / float(np.linalg.norm(normal))
    M = V - 2 * (V @ n - d)[:, None] * n
    perms = symmetry_perms(grid.size)
    inv = grid.inverse
    best = None
    for k, p in enumerate(perms):            # at most 8 grid symmetries: a loop over maps, not vertices
        if k == 0 or not np.array_equal(p[p], np.arange(len(p))):
            continue                         # the identity, or a quarter turn (no involution)
        sigma = grid.perm[p[inv]]            # file's numbering: i -> its partner
        rms = float(np.sqrt(((V[sigma] - M) ** 2).sum(1).mean()))
        if best is None or rms < best[1]:
            best = (sigma, rms)
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) or 1.0
    if best is None or best[1] > MIRROR_PAIRING * diag:
        found = "" if best is None else f" (the closest leaves vertices {best[1]:.3g} from their partners' images, " \
                                        f"{best[1] / diag:.2f} of the diagonal)"
        raise ShapemeshError(f"{what}: no symmetry of the grid pairs the mesh with its mirror image{found}; is the "
                             "plane through the mesh's middle?")
    assert len(best[0]) == nv
    return best


def resolve(cs: ConstraintSet, V: np.ndarray, F: np.ndarray, grid: GridMap, linear: Constraints | None = None
            ) -> Design:
    """A constraint set on one mesh: the :class:`Design` the solvers take.

    Parameters
    ----------
    cs : ConstraintSet
        ``close-to`` entries must carry their ``vertices`` (the app reads
        reference files).
    V : (nv, 3) array, F : (m, 4) int array
        The input mesh (targets "where it is now" and relative bounds refer to it).
    grid : GridMap
        Its grid numbering.
    linear : Constraints, optional
        Points and planes already built (the command line's, by
        :func:`~shapemesh.constrain.constraints.linear_constraints`, with its own messages): the
        set's are added to them.
    """
    V = np.asarray(V, float)
    nv = len(V)
    diag = float(np.linalg.norm(V.max(0) - V.min(0))) if nv else 1.0
    lin = linear if linear is not None else Constraints()
    des = Design(nv=nv, linear=lin)
    labels: dict = {}
    faces, bounds, curves, mirrors = [], [], [], []
    m, n = grid.size
    for c in cs.items:
        labels.setdefault(c.kind, []).append(c.label)
        if isinstance(c, Point):
            idx = select_vertices(c.select, grid, nv, c.label)
            if c.at is not None:
                lin.add_point(idx, c.at, c.label)
            else:
                for i in idx:  # per vertex: its own target (one row each, few vertices)
                    lin.add_point(int(i), V[i] + (np.asarray(c.move) if c.move is not None else 0.0), c.label)
        elif isinstance(c, Plane):
            lin.add_plane(select_vertices(c.select, grid, nv, c.label), c.normal, c.offset, c.label)
        elif isinstance(c, Planar):
            faces.append(_planar_faces(c, F, grid))
        elif isinstance(c, EdgeLength):
            bounds.append(c)
        elif isinstance(c, OnCurve):
            last = m if c.row is not None else n
            k = c.row if c.row is not None else c.column
            if not 0 <= k <= last:
                kind = "row" if c.row is not None else "column"
                raise ShapemeshError(f"{c.label}: {kind} {k} is out of range: the mesh has {kind}s 0..{last}")
            curves.append(grid.row(k) if c.row is not None else grid.column(k))
        elif isinstance(c, Boundary):
            curves += [grid.row(0), grid.row(m), grid.column(0), grid.column(n)]
            if c.hold_corners:
                for i in select_vertices(Selection(corners=True), grid, nv, c.label):
                    lin.add_point(int(i), V[i], c.label)
        elif isinstance(c, Mirror):
            mirrors.append(c)
        elif isinstance(c, CloseTo):
            if c.vertices is None:
                raise ShapemeshError(f"{c.label}: the reference {c.reference} has not been read")
            ref = np.asarray(c.vertices, float)
            if ref.shape != (nv, 3):
                raise ShapemeshError(f"{c.label}: the reference has {len(ref)} vertices, the mesh {nv}: closeness "
                                     "is vertex to vertex, in the file's numbering")
            total = des.close_weight + c.weight
            if total > 0:
                des.close_to = ref if des.close_to is None else (des.close_weight * des.close_to
                                                                 + c.weight * ref) / total
            des.close_weight = total
        elif isinstance(c, Fairness):
            des.fairness += c.weight
    lin.check(nv, diag or 1.0)
    if faces:
        des.faces = np.unique(np.concatenate(faces), axis=0)
    if bounds:
        E = mesh_edges(F).astype(np.int64)
        L0 = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
        lo, hi = np.zeros(len(E)), np.full(len(E), np.inf)
        lo_of, hi_of = np.full(len(E), -1), np.full(len(E), -1)
        for k, b in enumerate(bounds):
            scale = L0 if b.relative else 1.0
            blo, bhi = b.min * scale, b.max * scale
            lo_of = np.where(blo > lo, k, lo_of)
            hi_of = np.where(bhi < hi, k, hi_of)
            lo, hi = np.maximum(lo, blo), np.minimum(hi, bhi)
        bad = np.flatnonzero(lo > hi * (1 + 1e-12))
        if len(bad):
            e = bad[0]
            raise ShapemeshError(f"contradictory constraints: edge {E[e, 0]}-{E[e, 1]} must be at least {lo[e]:.6g} "
                                 f"long by '{bounds[lo_of[e]].label}' and at most {hi[e]:.6g} by "
                                 f"'{bounds[hi_of[e]].label}'")
        des.edges, des.lo, des.hi = E, lo, np.minimum(hi, np.finfo(float).max ** 0.25)
    if curves:
        smax = max(len(cv) for cv in curves) - 1
        segs = [_curve(cv, V, smax) for cv in curves]
        vert = np.concatenate(curves)
        a = np.concatenate([np.repeat(s[0][None], len(cv), 0) for s, cv in zip(segs, curves)])
        b = np.concatenate([np.repeat(s[1][None], len(cv), 0) for s, cv in zip(segs, curves)])
        # A vertex on two curves (a corner of the boundary, a crossing) keeps one row per curve: together they hold it.
        des.curve_vertex, des.seg_a, des.seg_b = vert, a, b
    if mirrors:
        pi, pj, pH, pt, sv, sn, sd = [], [], [], [], [], [], []
        for c in mirrors:
            normal = np.asarray(c.normal, float)
            size = np.linalg.norm(normal)
            if not size > 0:
                raise ShapemeshError(f"{c.label}: the mirror plane's normal is zero")
            u, d = normal / size, c.offset / size
            sigma, rms = mirror_pairing(V, grid, u, d, c.label)
            i = np.arange(nv)
            pair = i < sigma
            selfs = i == sigma
            H = np.eye(3) - 2 * np.outer(u, u)
            pi.append(i[pair]), pj.append(sigma[pair])
            pH.append(np.repeat(H[None], pair.sum(), 0)), pt.append(np.repeat((2 * d * u)[None], pair.sum(), 0))
            sv.append(i[selfs]), sn.append(np.repeat(u[None], selfs.sum(), 0)), sd.append(np.full(selfs.sum(), d))
            des.mirror_symmetry.append({"label": c.label, "pairs": int(pair.sum()), "on_plane": int(selfs.sum()),
                                        "input_mismatch_rms": rms})
        des.pair_i, des.pair_j = np.concatenate(pi), np.concatenate(pj)
        des.pair_H, des.pair_t = np.concatenate(pH), np.concatenate(pt)
        des.self_v, des.self_n, des.self_d = np.concatenate(sv), np.concatenate(sn), np.concatenate(sd)
    des.labels = labels
    return des
