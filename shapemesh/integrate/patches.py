"""The constructive layout of a large mesh, in overlapping patches merged by rigid fits.

Grown from one root, the constructive layout (:mod:`shapemesh.integrate.construct`)
places each vertex from vertices placed before it, so rounding errors compound
along the waves: on consistent float64 features the start is off by 1e-13 at
16x16, 3e-11 at 32x32, up to 4e-6 at 64x64 and 0.3 at 128x128 (where
Gauss-Newton then needed up to 42 iterations). The number of waves, each a
round of small vectorised numpy calls, also grows with the mesh's diameter.

So a large mesh is laid out in patches:

1. *Plan* (per layout, cached): the vertex graph is cut into pieces of about
   ``piece`` vertices by recursive bisection at the median breadth-first level
   from a pseudo-peripheral vertex (mesh-generic: only the layout's pairs are
   used); each piece grows by ``overlap`` rings into a patch. The patches,
   their vertices copied apart, form one layout of disjoint parts, whose
   features are a gather of the mesh's; its schedule grows every patch at once
   from a root of its own (so the waves number those of one patch).
2. *Run*: the disjoint layout is built in one go, vectorised over patches and
   meshes; then the patches are merged in a breadth-first order of their
   overlaps: each is moved by the proper rigid motion (Kabsch) that best fits
   its vertices already placed, and gives the vertices not yet placed. The
   signed dihedral angles fix each patch's chirality, so a rotation suffices.

Exact up to rounding on consistent features, with errors those of one patch
(1e-13 of the size where one root left 1e-8 to 1e-5 at 64x64). On
inconsistent features it is a start like any other; the multi-start of
:func:`shapemesh.integrate.gn.integrate_gn` keeps its single-root layouts.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import FeatureLayout
from shapemesh.integrate.construct import Schedule, _build_schedule, _run_schedule
from shapemesh.integrate.incidence import Incidence, expand_rows
from shapemesh.integrate.residuals import angle_weights, check_features

# Pieces of about this many vertices (a 16 x 16 block of a grid: its one-root
# layout is exact to 1e-13), each grown by OVERLAP rings of neighbours.
PIECE = 256
OVERLAP = 2
# Meshes with fewer vertices are laid out from one root (the patches gain nothing there).
MIN_VERTICES = 2000


@dataclass(frozen=True)
class PatchPlan:
    """How a layout is cut into patches and merged back (topology only).

    Attributes
    ----------
    nv : int
        Vertices of the mesh.
    schedule : Schedule
        The schedule of the patches' disjoint layout (one root per patch).
    features : (D_u,) int array
        For each feature of the disjoint layout, its index in the mesh's.
    vertex : (nv_u,) int array
        For each vertex of the disjoint layout, the mesh's vertex.
    patch_ptr : (k + 1,) int array
        Patch ``p``'s vertices are ``patch_ptr[p]:patch_ptr[p + 1]`` of the
        disjoint layout (in merge order).
    """

    nv: int
    schedule: Schedule
    features: np.ndarray
    vertex: np.ndarray
    patch_ptr: np.ndarray
    n_lengths: int


def _levels(topo: Incidence, inside: np.ndarray, start: int, level: np.ndarray) -> np.ndarray:
    """Breadth-first levels from ``start`` within the vertices marked ``inside``
    (the others keep -1); ``level`` is scratch, reset on the vertices reached."""
    level[start] = 0
    front, d = np.array([start]), 0
    while front.size:  # one vectorised step per level
        d += 1
        _, pos = expand_rows(topo.nbr_ptr, front)
        nb = topo.nbr[pos]
        nb = np.unique(nb[inside[nb] & (level[nb] < 0)])
        level[nb] = d
        front = nb
    return level


def pieces(topo: Incidence, size: int) -> list[np.ndarray]:
    """Cut the vertex graph into connected pieces of at most about ``size`` vertices.

    Recursive bisection: breadth-first levels from a pseudo-peripheral vertex
    (the farthest from the farthest of the piece's first vertex), cut at the
    level that halves the piece.
    """
    nv = topo.nv
    inside = np.zeros(nv, bool)
    level = np.full(nv, -1, dtype=np.int64)
    out, todo = [], [np.arange(nv)]
    while todo:
        S = todo.pop()
        if len(S) <= size:
            out.append(S)
            continue
        inside[S] = True
        lv = _levels(topo, inside, int(S[0]), level)[S]
        level[S] = -1
        if (lv < 0).any():  # disconnected: each component on its own
            inside[S] = False
            todo += [S[lv >= 0], S[lv < 0]]
            continue
        lv = _levels(topo, inside, int(S[np.argmax(lv)]), level)[S]
        level[S] = -1
        inside[S] = False
        cum = np.cumsum(np.bincount(lv))
        m = int(np.argmin(np.abs(cum - len(S) / 2))) + 1
        if m > lv.max():
            out.append(S)
            continue
        todo += [S[lv >= m], S[lv < m]]
    return out


def plan(layout: FeatureLayout, nv: int, piece: int = PIECE, overlap: int = OVERLAP) -> PatchPlan:
    """The patch plan of a layout (cached per layout).

    Raises
    ------
    ShapemeshError
        If a patch cannot be laid out from its root (the caller falls back
        to one root).
    """
    pairs = np.ascontiguousarray(layout.pairs, dtype=np.int32)
    hinges = np.ascontiguousarray(layout.hinges, dtype=np.int32)
    return _plan_cached(pairs.tobytes(), hinges.tobytes(), nv, int(piece), int(overlap))


@lru_cache(maxsize=8)
def _plan_cached(pairs_b: bytes, hinges_b: bytes, nv: int, piece: int, overlap: int) -> PatchPlan:
    pairs = np.frombuffer(pairs_b, dtype=np.int32).reshape(-1, 2).astype(np.int64)
    hinges = np.frombuffer(hinges_b, dtype=np.int32).reshape(-1, 4).astype(np.int64)
    layout = FeatureLayout(pairs.astype(np.int32), hinges.astype(np.int32))
    topo = Incidence(layout, nv)
    cells = pieces(topo, piece)
    # Merge order: breadth-first over the cells' adjacency, from the cell of vertex 0,
    # so that every patch after the first overlaps patches placed before it.
    cell_of = np.empty(nv, dtype=np.int64)
    for c, S in enumerate(cells):
        cell_of[S] = c
    a, b = cell_of[pairs[:, 0]], cell_of[pairs[:, 1]]
    cross = a != b
    adj = np.unique(np.concatenate([a[cross] * len(cells) + b[cross], b[cross] * len(cells) + a[cross]]))
    nbrs: dict[int, list[int]] = {}
    for k in adj.tolist():
        nbrs.setdefault(k // len(cells), []).append(k % len(cells))
    order, seen = [], np.zeros(len(cells), bool)
    for start in [int(cell_of[0])] + list(range(len(cells))):
        if seen[start]:
            continue
        seen[start] = True
        queue = [start]
        while queue:
            c = queue.pop(0)
            order.append(c)
            for d in nbrs.get(c, []):
                if not seen[d]:
                    seen[d] = True
                    queue.append(d)
    # Patches: each cell grown by `overlap` rings. Membership as keys patch * nv + vertex.
    member = np.concatenate([p * nv + np.sort(cells[c]) for p, c in enumerate(order)])
    for _ in range(overlap):
        p, v = np.divmod(member, nv)
        owner, pos = expand_rows(topo.nbr_ptr, v)
        member = np.union1d(member, p[owner] * nv + topo.nbr[pos])
    p_of, v_of = np.divmod(member, nv)                 # sorted by patch, then vertex
    k = len(order)
    patch_ptr = np.searchsorted(p_of, np.arange(k + 1))

    def local(p, v):
        """Disjoint-layout index of vertex v in patch p, or -1."""
        key = p * nv + v
        i = np.minimum(np.searchsorted(member, key), len(member) - 1)
        return np.where(member[i] == key, i, -1)

    # pairs of each patch: both ends in it
    owner, pos = expand_rows(topo.nbr_ptr, v_of)
    f, other = topo.nbr_f[pos], topo.nbr[pos]
    keep = other > v_of[owner]
    pi, f, other = owner[keep], f[keep], other[keep]
    lo = local(p_of[pi], other)
    keep = lo >= 0
    pu = np.stack([pi[keep], lo[keep]], 1)             # local ends, first < second
    pf = f[keep]
    o = np.lexsort((pu[:, 1], pu[:, 0]))
    pu, pf = pu[o], pf[o]
    # hinges of each patch: all four corners in it (found from their first corner)
    owner, pos = expand_rows(topo.hin_ptr, v_of)
    h = topo.hin_of[pos]
    keep = hinges[h, 0] == v_of[owner]
    owner, h = owner[keep], h[keep]
    hl = np.stack([local(p_of[owner], hinges[h, j]) for j in range(4)], 1)
    keep = (hl >= 0).all(1)
    hu, hf = hl[keep], h[keep]
    nv_u = len(member)
    sub = FeatureLayout(pu.astype(np.int32), hu.astype(np.int32))
    sub_topo = Incidence(sub, nv_u)
    # one root per patch: its lowest-numbered vertex with the fewest lengths (a corner)
    deg = np.bincount(pu.ravel(), minlength=nv_u)
    deg = np.where(deg > 0, deg, deg.max() + 1)
    roots = [int(patch_ptr[p] + np.argmin(deg[patch_ptr[p]:patch_ptr[p + 1]])) for p in range(k)]
    part = np.repeat(np.arange(k), np.diff(patch_ptr))
    sched = _build_schedule(sub_topo, roots, part)
    return PatchPlan(nv=nv, schedule=sched, features=np.concatenate([pf, len(pairs) + hf]),
                     vertex=v_of, patch_ptr=patch_ptr, n_lengths=len(pf))


def patch_layout(features, layout: FeatureLayout, nv: int, *, angle_weight=None, iters: int = 1,
                 piece: int = PIECE, overlap: int = OVERLAP) -> np.ndarray:
    """Vertex positions built from the features alone, in patches (see the module).

    Parameters
    ----------
    features : (N, D) or (D,) array
    layout : FeatureLayout
    nv : int
    angle_weight : float or (N,) array, optional
        As in :func:`~shapemesh.integrate.construct.constructive_layout`.
    iters : int
        Gauss-Newton steps per placed vertex.
    piece, overlap : int
        Vertices per piece, and rings of neighbours each grows by.

    Returns
    -------
    V : (N, nv, 3) array
        Exact up to rounding and a rigid motion on consistent features.

    Raises
    ------
    ShapemeshError
        Bad features, or a layout that does not cut into patches that can be
        laid out (the caller then takes the one-root layout).
    """
    F = check_features(features, layout, nv)
    w = angle_weights(F, layout, angle_weight)
    pp = plan(layout, nv, piece, overlap)
    with np.errstate(invalid="ignore", divide="ignore"):  # degenerate candidates lose on cost
        Xu = _run_schedule(pp.schedule, F[:, pp.features], pp.n_lengths, w, iters)   # (N, nv_u, 3)
    return merge(Xu, pp)


def merge(Xu: np.ndarray, pp: PatchPlan) -> np.ndarray:
    """Merge patch layouts ``Xu (N, nv_u, 3)`` into one mesh ``(N, nv, 3)``: each patch,
    in order, fitted rigidly to its vertices already placed and giving the rest."""
    N = Xu.shape[0]
    X = np.zeros((N, pp.nv, 3))
    placed = np.zeros(pp.nv, bool)
    for p in range(len(pp.patch_ptr) - 1):
        sl = slice(pp.patch_ptr[p], pp.patch_ptr[p + 1])
        v, Y = pp.vertex[sl], Xu[:, sl]
        old = placed[v]
        if old.any():
            if old.sum() < 3:
                raise ShapemeshError("a patch overlaps the ones before it in fewer than three vertices")
            A, B = Y[:, old], X[:, v[old]]
            ca, cb = A.mean(1, keepdims=True), B.mean(1, keepdims=True)
            # the proper rotation that best maps the patch's copy onto the placed vertices
            R = kabsch_rotation(A - ca, B - cb)
            Y = (Y - ca) @ R.transpose(0, 2, 1) + cb
        X[:, v[~old]] = Y[:, ~old]
        placed[v] = True
    return X


def kabsch_rotation(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Proper rotations ``R (N, 3, 3)`` minimising ``|A R^T - B|`` for centred ``A, B (N, m, 3)``."""
    H = A.transpose(0, 2, 1) @ B
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.transpose(0, 2, 1) @ U.transpose(0, 2, 1)))
    D = np.broadcast_to(np.eye(3), H.shape).copy()
    D[:, 2, 2] = d
    return Vt.transpose(0, 2, 1) @ D @ U.transpose(0, 2, 1)


__all__ = ["PatchPlan", "merge", "patch_layout", "pieces", "plan", "MIN_VERTICES"]
