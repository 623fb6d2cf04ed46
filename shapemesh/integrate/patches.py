"""The constructive layout of a large mesh, in overlapping patches merged by rigid fits.

Grown from one root, the constructive layout (:mod:`shapemesh.integrate.construct`)
places each vertex from vertices placed before it, so rounding errors compound
along the waves: on consistent float64 features the start is off by 1e-13 at
16x16, 3e-11 at 32x32, up to 4e-6 at 64x64 and 0.3 at 128x128 (where
Gauss-Newton then needed up to 42 iterations). The number of waves, each a
round of small vectorised numpy calls, also grows with the mesh's diameter.

So a large mesh is laid out in patches:

0. *Tiles* (a grid's layout, :func:`grid_tiles`): tiles of about ``piece``
   vertices, all translates of one small grid, neighbours overlapping by
   ``2 overlap`` quads or more. One schedule, the small grid's (cached),
   lays them all out as one batch of small meshes, so planning is that of a
   16 x 16 grid (about 0.05 s) and the waves those of one tile (64x64: 48
   waves where the bisected patches below took 240). Merged as in 2.

Other layouts, and grids numbered otherwise:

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
from shapemesh.geometry.features import FeatureLayout, feature_layout
from shapemesh.integrate.construct import Schedule, build_schedule, run_schedule, schedule
from shapemesh.mesh.grid import grid_faces
from shapemesh.integrate.incidence import Incidence, expand_rows
from shapemesh.integrate.residuals import angle_weights, check_features, residuals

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
    n_lengths : int
        Lengths among ``features`` (they come first).
    tiles : int
        0, or the number ``k`` of tiles of a grid (:func:`grid_tiles`), all
        alike: then ``schedule`` is one tile's, ``features`` is ``(k, D_t)``
        (tile ``p``'s features in the tile's own layout order) and the tiles
        are laid out as a batch of ``N k`` small meshes.
    tile_shape : (int, int)
        Rows and columns of quads of a tile, where ``tiles``.
    """

    nv: int
    schedule: Schedule
    features: np.ndarray
    vertex: np.ndarray
    patch_ptr: np.ndarray
    n_lengths: int
    tiles: int = 0
    tile_shape: tuple = ()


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
        lv = topo.rings(int(S[0]), inside, level)[S]
        level[S] = -1
        if (lv < 0).any():  # disconnected: each component on its own
            inside[S] = False
            todo += [S[lv >= 0], S[lv < 0]]
            continue
        lv = topo.rings(int(S[np.argmax(lv)]), inside, level)[S]
        level[S] = -1
        inside[S] = False
        cum = np.cumsum(np.bincount(lv))
        m = int(np.argmin(np.abs(cum - len(S) / 2))) + 1
        if m > lv.max():
            out.append(S)
            continue
        todo += [S[lv >= m], S[lv < m]]
    return out


def plan(layout: FeatureLayout, nv: int, piece: int = PIECE, overlap: int = OVERLAP,
         tiles: bool = True) -> PatchPlan:
    """The patch plan of a layout (cached per layout).

    ``tiles``: on a grid's layout, cut it into alike tiles (:func:`grid_tiles`);
    otherwise, and on other meshes, into pieces by bisection.

    Raises
    ------
    ShapemeshError
        If a patch cannot be laid out from its root (the caller falls back
        to one root).
    """
    pairs = np.ascontiguousarray(layout.pairs, dtype=np.int32)
    hinges = np.ascontiguousarray(layout.hinges, dtype=np.int32)
    return _plan_cached(pairs.tobytes(), hinges.tobytes(), nv, int(piece), int(overlap), bool(tiles))


@lru_cache(maxsize=8)
def _plan_cached(pairs_b: bytes, hinges_b: bytes, nv: int, piece: int, overlap: int,
                 tiles: bool = True) -> PatchPlan:
    pairs = np.frombuffer(pairs_b, dtype=np.int32).reshape(-1, 2).astype(np.int64)
    hinges = np.frombuffer(hinges_b, dtype=np.int32).reshape(-1, 4).astype(np.int64)
    layout = FeatureLayout(pairs.astype(np.int32), hinges.astype(np.int32))
    topo = Incidence(layout, nv)
    if tiles:
        pp = grid_tiles(topo, piece, overlap)
        if pp is not None:
            return pp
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
    sched = build_schedule(sub_topo, roots, part)
    return PatchPlan(nv=nv, schedule=sched, features=np.concatenate([pf, len(pairs) + hf]),
                     vertex=v_of, patch_ptr=patch_ptr, n_lengths=len(pf))


def _tile_starts(m: int, t: int, overlap: int) -> np.ndarray:
    """Starts of tiles ``t`` quads long covering ``0..m``, neighbours sharing at
    least ``2 overlap`` quads, spread evenly."""
    if t >= m:
        return np.zeros(1, dtype=np.int64)
    k = -(-(m - t) // max(t - 2 * overlap, 1)) + 1
    return np.round(np.arange(k) * (m - t) / (k - 1)).astype(np.int64)


def grid_tiles(topo: Incidence, piece: int = PIECE, overlap: int = OVERLAP) -> PatchPlan | None:
    """The tile plan of a grid's layout, or None where the layout is not one.

    An ``M x N`` grid (:mod:`shapemesh.mesh.grid`'s numbering) is covered by
    tiles of ``t x t`` quads, ``t + 1 = round(sqrt(piece))`` (fewer where the
    grid is narrower), neighbours overlapping by at least ``2 overlap`` quads.
    Every tile is a translate of one small grid, so one schedule (that grid's,
    cached) lays them all out, as a batch; the plan only maps each tile's
    features and vertices to the mesh's. Sound on any layout: a tile counts
    only if every feature of the small grid is one of the layout's, with its
    vertices in the same order (a hinge's order fixes its angle's sign).
    """
    nv, H = topo.nv, len(topo.hinges)
    if nv ** 4 >= 2 ** 62:  # hinge keys below would overflow
        return None
    t = max(int(round(np.sqrt(piece))) - 1, 2)
    key_h = None
    for r in range(2, int(np.sqrt(nv)) + 2):
        if nv % r:
            continue
        for M, N in {(r - 1, nv // r - 1), (nv // r - 1, r - 1)}:
            if min(M, N) < 1 or 2 * (M * N + M * (N - 1) + (M - 1) * N) != H:
                continue
            ta, tb = min(t, M), min(t, N)
            if ta < 2 or tb < 2:
                continue
            tlay = _tile_layout(ta, tb)
            nv_t = (ta + 1) * (tb + 1)
            li, lj = np.divmod(np.arange(nv_t), tb + 1)
            r0, c0 = np.meshgrid(_tile_starts(M, ta, overlap), _tile_starts(N, tb, overlap), indexing="ij")
            vert = (r0.reshape(-1, 1) + li) * (N + 1) + c0.reshape(-1, 1) + lj        # (k, nv_t)
            pv = vert[:, tlay.pairs]                                                  # (k, P_t, 2)
            try:
                pf = topo.pair_index(pv[..., 0], pv[..., 1])
            except ShapemeshError:
                continue
            if key_h is None:
                hk = topo.hinges
                key_h = ((hk[:, 0] * nv + hk[:, 1]) * nv + hk[:, 2]) * nv + hk[:, 3]
                order_h = np.argsort(key_h)
                key_h = key_h[order_h]
            hv = vert[:, tlay.hinges]                                                 # (k, H_t, 4)
            hk = ((hv[..., 0] * nv + hv[..., 1]) * nv + hv[..., 2]) * nv + hv[..., 3]
            pos = np.minimum(np.searchsorted(key_h, hk), len(key_h) - 1)
            if not np.array_equal(key_h[pos], hk):
                continue
            tsched = _tile_schedule(ta, tb)
            k = len(vert)
            return PatchPlan(nv=nv, schedule=tsched, features=np.concatenate([pf, len(topo.pairs) + order_h[pos]], 1),
                             vertex=vert.ravel(), patch_ptr=np.arange(k + 1) * nv_t,
                             n_lengths=len(tlay.pairs), tiles=k, tile_shape=(ta, tb))
    return None


@lru_cache(maxsize=8)
def _tile_layout(ta: int, tb: int) -> FeatureLayout:
    return feature_layout(grid_faces((ta, tb)))


def _tile_schedule(ta: int, tb: int) -> Schedule:
    tlay = _tile_layout(ta, tb)
    return schedule(tlay, (ta + 1) * (tb + 1))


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
    N = F.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):  # degenerate candidates lose on cost
        if pp.tiles:  # the tiles of N meshes: a batch of N k small grids
            Xu = _layout_tiles(F[:, pp.features].reshape(N * pp.tiles, -1), np.repeat(w, pp.tiles),
                               pp, iters).reshape(N, -1, 3)
        else:
            Xu = run_schedule(pp.schedule, F[:, pp.features], pp.n_lengths, w, iters)   # (N, nv_u, 3)
    return merge(Xu, pp)


# A tile whose RMS residual exceeds this many times its median length is laid out
# again from its other corners (consistent features leave 1e-14 or so).
TILE_TOL = 1e-12


def _layout_tiles(Ft: np.ndarray, wt: np.ndarray, pp: PatchPlan, iters: int) -> np.ndarray:
    """Tiles ``Ft (T, D_t)`` laid out from their first corner; the few whose
    residual shows a poorly conditioned spot (off by 1e-10 to 1e-5 here and
    there, where the waves cross a nearly flat stretch: more of them the
    finer the grid) again from the other three corners, keeping the best.
    (Gauss-Newton on such a tile alone lowers its residual but not its
    error: the tile's features barely fix the shape there; the whole mesh's do.)
    Returns ``(T, nv_t, 3)``."""
    ta, tb = pp.tile_shape
    tlay = _tile_layout(ta, tb)
    nv_t = (ta + 1) * (tb + 1)
    X = run_schedule(pp.schedule, Ft, pp.n_lengths, wt, iters)
    scale = np.median(Ft[:, :pp.n_lengths], axis=1)
    rms = np.sqrt(np.mean(residuals(X, Ft, tlay, wt) ** 2, 1))
    for root in (tb, nv_t - 1 - tb, nv_t - 1):  # the other corners
        bad = np.flatnonzero(~(rms <= TILE_TOL * scale))
        if bad.size == 0:
            break
        Xb = run_schedule(schedule(tlay, nv_t, root), Ft[bad], pp.n_lengths, wt[bad], iters)
        rb = np.sqrt(np.mean(residuals(Xb, Ft[bad], tlay, wt[bad]) ** 2, 1))
        better = rb < rms[bad]
        X[bad[better]], rms[bad[better]] = Xb[better], rb[better]
    return X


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
