"""Constructive layout: vertex positions built from the features themselves.

A virtual quad's four vertices are mutually paired (its four sides and two
diagonals are all lengths), so when three of them are placed the fourth is
fixed by three distances up to a mirror image, and the quad's dihedral angle
picks the mirror. The layout grows the mesh in *waves* from a root triangle
(by default at a corner, where the front stays a staircase):

``A`` (the common move)
    Every unplaced vertex with a *complete* hinge (its other three vertices
    placed) is placed at once, vectorised over the wave's vertices and the
    meshes. Where the vertex is a wing of that hinge it is placed exactly on
    the circle about the hinge's diagonal that its two distances define, at
    the turn the dihedral angle gives; otherwise trilateration gives the two
    mirror candidates and the one fitting the vertex's known features better
    is kept. Then a Gauss-Newton step on all its known lengths and angles. On
    a grid grown from a corner the waves run along anti-diagonals.
``B`` (where no vertex has a complete hinge)
    Every quad holding one vertex of a pair ``(v, u)`` may hold the other
    (across a grid's boundary rows the front always meets this). The pair is
    placed together: ``v`` by trilateration from three or more placed
    neighbours (three of them in one quad, so never collinear), both mirror
    candidates; ``u`` from the hinge that ``v`` completes; the pair refined on
    all its lengths and angles; the better of the two configurations kept.
    The pairs chosen are compact ones that give other vertices complete
    hinges, several independent ones per wave.
``C`` (fallback, unusual meshes)
    A vertex with three or more placed neighbours but no angle to choose the
    mirror: the better-fitting candidate by lengths alone.

Trilateration works in the best-fit plane of the references (robust when the
mesh is nearly flat and the references nearly coplanar); heights that the
lengths leave ill-determined (``h = sqrt(d^2 - ...)`` loses half the digits
near ``h = 0``) are recovered by the refinement, which uses the angles.

Exact (to rounding) on consistent features. On inconsistent ones the errors
grow along the waves, and a ``B`` pair's mirror choice rests on weak evidence
where the surface bends like a cylinder (the quads across such a bend are
planar, so no angle carries the bend's sign): hence the multi-start of
:func:`shapemesh.integrate.gn.integrate_gn`, from several roots.

The schedule (which vertices in which wave, from which references) depends
only on the feature layout and is cached; the numeric work is vectorised over
the vertices of a wave and over the meshes of a batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import FeatureLayout, wrap_angle
from shapemesh.integrate.incidence import Incidence, expand_rows
from shapemesh.integrate.residuals import angle_weights, check_features, hinge_terms
from shapemesh.integrate.vec3 import cross, dot


# --------------------------------------------------------------------------
# Schedule (topology only)


@dataclass(frozen=True)
class _Unit:
    """``m`` units of ``k`` free vertices each, placed together, with the
    features that constrain them. Padded entries have mask ``False``.
    """

    verts: np.ndarray   # (m, k) free vertices
    pr_f: np.ndarray    # (m, R) length indices
    pr_v: np.ndarray    # (m, R, 2) their vertex pairs
    pr_s: np.ndarray    # (m, R, 2, k) float, 1 where a pair end is free vertex s
    pr_m: np.ndarray    # (m, R) bool
    hg_h: np.ndarray    # (m, K) hinge indices
    hg_c: np.ndarray    # (m, K, 4) their vertices
    hg_s: np.ndarray    # (m, K, 4, k) float, 1 where a corner is free vertex s
    hg_m: np.ndarray    # (m, K) bool
    tri_v: np.ndarray   # (m, T) trilateration references of verts[:, 0]
    tri_f: np.ndarray   # (m, T) their length indices
    tri_m: np.ndarray   # (m, T) bool
    prim_h: np.ndarray  # (m,) primary hinge of verts[:, 0] (tri_v are its other corners), or -1
    prim_r: np.ndarray  # (m,) role of verts[:, 0] in it (0..3), or -1


@dataclass(frozen=True)
class _Step:
    kind: str                    # "A", "B" or "C"
    unit: _Unit                  # A, C: single vertices; B: the first vertex v of each pair
    partner: _Unit | None = None  # B: the second vertex u, given v
    joint: _Unit | None = None    # B: (v, u) together, all their features


@dataclass(frozen=True)
class Schedule:
    """How the constructive layout grows a mesh (it depends on the layout only).

    Attributes
    ----------
    nv : int
    root : (3,) int array
        Root triangle ``(a, b, c)``: ``a`` at the origin, ``b`` on +x, ``c`` in
        the xy-plane.
    root_f : (3,) int array
        Length indices of ``ab``, ``ac``, ``bc``.
    steps : tuple
        The waves in order.
    roots, roots_f : (R, 3) int arrays
        Every root triangle and its lengths, ``root`` and ``root_f`` first:
        one per part of a layout of several disjoint parts, grown together
        (:mod:`shapemesh.integrate.patches`).
    """

    nv: int
    root: np.ndarray
    root_f: np.ndarray
    steps: tuple
    roots: np.ndarray | None = None
    roots_f: np.ndarray | None = None

    @property
    def counts(self) -> dict:
        """Number of waves of each kind ``{"A": .., "B": .., "C": ..}``."""
        out = {"A": 0, "B": 0, "C": 0}
        for s in self.steps:
            out[s.kind] += 1
        return out


def _pad(owner, m, *cols):
    """Ragged per-owner lists -> padded ``(m, width)`` int arrays plus a mask."""
    counts = np.bincount(owner, minlength=m)
    width = max(int(counts.max(initial=0)), 1)
    o = np.argsort(owner, kind="stable")
    owner = owner[o]
    slot = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    out = []
    for c in cols:
        a = np.zeros((m, width), dtype=np.int64)
        a[owner, slot] = c[o]
        out.append(a)
    mask = np.zeros((m, width), bool)
    mask[owner, slot] = True
    return (*out, mask)


def _unit(topo: Incidence, units, known, extra=None, primary=None) -> _Unit:
    """Features of each unit whose vertices are placed (``known``, or in the
    unit, or in the unit's ``extra`` vertices). Trilateration references for
    ``units[:, 0]``: the ``primary`` hinge's other three vertices, or else
    all its placed neighbours."""
    units = np.asarray(units, dtype=np.int64)
    m, k = units.shape
    own = np.full(topo.nv, -1)
    own[units.ravel()] = np.repeat(np.arange(m), k)
    if extra is not None:
        own[np.asarray(extra).ravel()] = np.repeat(np.arange(m), np.asarray(extra).shape[1])
    P, H = len(topo.pairs), len(topo.hinges)

    def collect(ptr, data, width_of, ok_of):
        keys = []
        for s in range(k):
            owner, pos = expand_rows(ptr, units[:, s])
            f = data[pos]
            keys.append(owner[ok_of(owner, f)] * width_of + f[ok_of(owner, f)])
        key = np.unique(np.concatenate(keys))
        return key // width_of, key % width_of

    def pair_ok(owner, f):
        e = topo.pairs[f]
        return (known[e] | (own[e] == owner[:, None])).all(1)

    def hinge_ok(owner, h):
        c = topo.hinges[h]
        return (known[c] | (own[c] == owner[:, None])).all(1)

    ow, f = collect(topo.nbr_ptr, topo.nbr_f, P, pair_ok)
    pr_f, pr_m = _pad(ow, m, f)
    pr_v = topo.pairs[pr_f]
    pr_s = ((pr_v[..., None] == units[:, None, None, :]) & pr_m[..., None, None]).astype(np.float64)
    ow, h = collect(topo.hin_ptr, topo.hin_of, H, hinge_ok)
    hg_h, hg_m = _pad(ow, m, h)
    hg_c = topo.hinges[hg_h]
    hg_s = ((hg_c[..., None] == units[:, None, None, :]) & hg_m[..., None, None]).astype(np.float64)
    v0 = units[:, 0]
    if primary is not None:
        prim_h = np.asarray(primary, dtype=np.int64)
        c = topo.hinges[prim_h]
        prim_r = np.argmax(c == v0[:, None], axis=1)
        tri_v = c[c != v0[:, None]].reshape(m, 3)  # keeps the order: (i, j, other wing) for a wing
        tri_f = topo.pair_index(np.repeat(v0, 3), tri_v.ravel()).reshape(m, 3)
        tri_m = np.ones((m, 3), bool)
    else:
        prim_h = prim_r = np.full(m, -1)
        owner, pos = expand_rows(topo.nbr_ptr, v0)
        nb = topo.nbr[pos]
        keep = known[nb]
        tri_v, tri_f, tri_m = _pad(owner[keep], m, nb[keep], topo.nbr_f[pos][keep])
    return _Unit(units, pr_f, pr_v, pr_s, pr_m, hg_h, hg_c, hg_s, hg_m, tri_v, tri_f, tri_m,
                 prim_h, prim_r)


def default_root(layout: FeatureLayout, nv: int) -> int:
    """The default root: the lowest-numbered vertex with the fewest lengths (a
    grid's corner (0, 0)). Growing from a corner keeps the front a staircase,
    where most vertices have a complete hinge."""
    deg = np.bincount(layout.pairs.ravel().astype(np.int64), minlength=nv)
    deg = np.where(deg > 0, deg, deg.max() + 1)
    return int(np.argmin(deg))


def corner_roots(layout: FeatureLayout, nv: int, count: int = 4) -> list[int]:
    """Up to ``count`` roots far apart among the fewest-lengths vertices.

    On a grid: its corners, ``(0, 0)`` first. Used for extra constructive starts.
    """
    deg = np.bincount(layout.pairs.ravel().astype(np.int64), minlength=nv)
    cand = np.flatnonzero(deg == deg[deg > 0].min())
    roots = [default_root(layout, nv)]
    topo = Incidence(layout, nv)
    while len(roots) < min(count, len(cand)):
        dist = np.maximum(topo.rings(roots), 0)  # graph distance over lengths from the nearest root
        nxt = int(cand[np.argmax(dist[cand])])
        if dist[nxt] == 0:
            break
        roots.append(nxt)
    return roots


def schedule(layout: FeatureLayout, nv: int, root: int | None = None) -> Schedule:
    """The wave schedule of the constructive layout (cached per layout and root).

    Parameters
    ----------
    layout : FeatureLayout
    nv : int
    root : int, optional
        Root vertex; default :func:`default_root`.

    Raises
    ------
    ShapemeshError
        If some vertices cannot be reached (parts of the mesh joined by less
        than an edge: the features do not fix their relative position).
    """
    if root is None:
        root = default_root(layout, nv)
    pairs = np.ascontiguousarray(layout.pairs, dtype=np.int32)
    hinges = np.ascontiguousarray(layout.hinges, dtype=np.int32)
    return _schedule_cached(pairs.tobytes(), hinges.tobytes(), nv, int(root))


@lru_cache(maxsize=32)
def _schedule_cached(pairs_b: bytes, hinges_b: bytes, nv: int, root: int) -> Schedule:
    pairs = np.frombuffer(pairs_b, dtype=np.int32).reshape(-1, 2)
    hinges = np.frombuffer(hinges_b, dtype=np.int32).reshape(-1, 4)
    return build_schedule(Incidence(FeatureLayout(pairs, hinges), nv), root)


def _root_triangle(topo: Incidence, root: int) -> np.ndarray:
    """The root triangle at ``root``: three corners of its most compact hinge."""
    if not (0 <= root < topo.nv) or topo.hin_ptr[root + 1] == topo.hin_ptr[root]:
        raise ShapemeshError(f"root vertex {root} belongs to no hinge")
    hs = topo.hin_of[topo.hin_ptr[root]:topo.hin_ptr[root + 1]]
    h0 = int(hs[np.argmax(topo.compact[hs])])
    return topo.hinges[h0, :3].copy()


def build_schedule(topo: Incidence, root, part: np.ndarray | None = None) -> Schedule:
    """The schedule (uncached; :func:`schedule` caches) from ``root`` (a vertex), or from several roots at once (a
    sequence: one per disjoint part of the layout, ``part (nv,)`` naming each
    vertex's). With parts, a part whose front has no complete hinge takes its
    ``B`` pairs in the same round as the others take their ``A`` wave, so
    that the parts grow side by side rather than in turn."""
    nv, hinges = topo.nv, topo.hinges
    tris = np.array([_root_triangle(topo, int(r)) for r in np.atleast_1d(root)]).reshape(-1, 3)
    tri = tris[0]
    tris_f = topo.pair_index(tris[:, [0, 0, 1]], tris[:, [1, 2, 2]])
    root_f = tris_f[0]
    known = np.zeros(nv, bool)
    known[tris] = True
    steps: list[_Step] = []
    cnt = known[hinges].sum(1)

    def mark(verts):
        known[verts] = True
        _, pos = expand_rows(topo.hin_ptr, np.asarray(verts, dtype=np.int64))
        np.add.at(cnt, topo.hin_of[pos], 1)

    hinge_part = None if part is None else part[hinges[:, 0]]
    while not known.all():
        # --- A wave: every vertex with a complete hinge.
        complete = np.flatnonzero(cnt == 3)
        allow = None
        if part is not None:  # the unfinished parts without a complete hinge
            stalled = np.zeros(int(part.max()) + 1, bool)
            stalled[part[~known]] = True
            stalled[part[hinges[complete, 0]]] = False
            allow = stalled[hinge_part]
        if complete.size:
            verts, primary = _choose_primary(topo, known, complete)
            steps.append(_Step("A", _unit(topo, verts[:, None], known, primary=primary)))
            mark(verts)
            if allow is None or not allow.any():
                continue
        # --- B: pairs (v, u) in a hinge whose other two vertices are placed.
        chosen = _choose_b_pairs(topo, known, cnt, allow, part)
        if chosen is None and complete.size:
            continue
        if chosen is not None:
            v, u, hb = chosen
            unit_v = _unit(topo, v[:, None], known)
            unit_u = _unit(topo, u[:, None], known, extra=v[:, None], primary=hb)
            joint = _unit(topo, np.stack([v, u], 1), known)
            steps.append(_Step("B", unit_v, unit_u, joint))
            mark(np.concatenate([v, u]))
            continue
        # --- C: three placed neighbours but no angle to tell the mirror images apart.
        cand = np.flatnonzero((topo.placed_refs(known) >= 3) & ~known)
        if cand.size == 0:
            missing = np.flatnonzero(~known)
            raise ShapemeshError(
                f"the features do not fix the position of vertex {missing[0]} ({len(missing)} vertices "
                "in all): the mesh has parts joined by less than an edge; integrate each part separately")
        steps.append(_Step("C", _unit(topo, cand[:, None], known)))
        mark(cand)
    return Schedule(nv=nv, root=tri, root_f=root_f, steps=tuple(steps), roots=tris, roots_f=tris_f)


def _choose_primary(topo: Incidence, known, complete):
    """One primary hinge per newly placeable vertex: the vertex as a wing (the
    angle then fixes it directly) of the most compact quad (a face)."""
    c = topo.hinges[complete]
    role = np.argmin(known[c], axis=1)
    unk = c[np.arange(len(c)), role]
    key = np.lexsort((-topo.compact[complete], role < 2, unk))
    unk_s, comp_s = unk[key], complete[key]
    first = np.concatenate([[True], unk_s[1:] != unk_s[:-1]])
    return unk_s[first], comp_s[first]


def _has_placed_triangle(topo: Incidence, known: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Whether three of each vertex's placed neighbours lie in one hinge.

    Three corners of a virtual quad are never collinear, so trilateration from
    them is well posed; three placed neighbours along a grid row would not be.
    """
    verts, back = np.unique(verts, return_inverse=True)
    owner, pos = expand_rows(topo.nbr_ptr, verts)
    nb = topo.nbr[pos]
    keep = known[nb]
    owner, nb = owner[keep], nb[keep]
    o2, pos = expand_rows(topo.hin_ptr, nb)
    H = len(topo.hinges)
    k, c = np.unique(owner[o2] * H + topo.hin_of[pos], return_counts=True)
    ok = np.zeros(len(verts), bool)
    ok[k[c >= 3] // H] = True
    return ok[back]


def _choose_b_pairs(topo: Incidence, known: np.ndarray, cnt: np.ndarray, allow=None, part=None):
    """Non-overlapping pairs ``(v, u, hinge)`` to place together.

    Candidates: the two unplaced vertices of a hinge with two placed ones,
    ``v`` having three placed neighbours in one quad. Preferred: compact
    hinges, then many placed neighbours; only pairs that give some other
    vertex a complete hinge (when any does), each such vertex unlocked once.
    With ``part`` (the part of each vertex), all that per part, among the
    hinges that ``allow`` marks.
    """
    hinges, nv = topo.hinges, topo.nv
    two = np.flatnonzero((cnt == 2) if allow is None else (cnt == 2) & allow)
    if two.size == 0:
        return None
    c2 = hinges[two][~known[hinges[two]]].reshape(-1, 2)
    v = np.concatenate([c2[:, 0], c2[:, 1]])
    u = np.concatenate([c2[:, 1], c2[:, 0]])
    hb = np.concatenate([two, two])
    nref = topo.placed_refs(known)
    ok = nref[v] >= 3
    v, u, hb = v[ok], u[ok], hb[ok]
    ok = _has_placed_triangle(topo, known, v)
    v, u, hb = v[ok], u[ok], hb[ok]
    if v.size == 0:
        return None
    # One candidate per unordered pair: its most compact hinge, v the better-referenced.
    order = np.lexsort((-nref[v], -topo.compact[hb]))
    v, u, hb = v[order], u[order], hb[order]
    pkey = np.minimum(v, u) * nv + np.maximum(v, u)
    ukeys, first = np.unique(pkey, return_index=True)
    v, u, hb = v[first], u[first], hb[first]
    # What each pair unlocks: a hinge with two placed and unplaced {a, w} gives w
    # a complete hinge once a is placed; one with one placed and unplaced
    # {a, b, w} does so once a and b are.
    single = np.concatenate([c2, c2[:, ::-1]])
    so = np.argsort(single[:, 0], kind="stable")
    s0, s1 = single[so, 0], single[so, 1]
    rows = []
    for side in (v, u):
        lo, hi = np.searchsorted(s0, side), np.searchsorted(s0, side, side="right")
        n = hi - lo
        pos = np.repeat(lo - (np.cumsum(n) - n), n) + np.arange(n.sum())
        rows.append(np.stack([np.repeat(np.arange(len(side)), n), s1[pos]], 1))
    one = np.flatnonzero(cnt == 1)
    c1 = hinges[one][~known[hinges[one]]].reshape(-1, 3)
    triple = np.concatenate([c1[:, [0, 1, 2]], c1[:, [0, 2, 1]], c1[:, [1, 2, 0]]])
    tkey = np.minimum(triple[:, 0], triple[:, 1]) * nv + np.maximum(triple[:, 0], triple[:, 1])
    to = np.argsort(tkey, kind="stable")
    tk, tw = tkey[to], triple[to, 2]
    lo, hi = np.searchsorted(tk, ukeys), np.searchsorted(tk, ukeys, side="right")
    n = hi - lo
    pos = np.repeat(lo - (np.cumsum(n) - n), n) + np.arange(n.sum())
    rows.append(np.stack([np.repeat(np.arange(len(ukeys)), n), tw[pos]], 1))
    R = np.concatenate(rows)
    R = np.unique(R[:, 0] * nv + R[:, 1])
    R = np.stack([R // nv, R % nv], 1)
    R = R[(R[:, 1] != v[R[:, 0]]) & (R[:, 1] != u[R[:, 0]])]
    score = np.bincount(R[:, 0], minlength=len(v))
    unlocked: dict[int, list[int]] = {}
    for p, w in R.tolist():
        unlocked.setdefault(p, []).append(w)
    pp = np.zeros(len(v), dtype=np.int64) if part is None else part[v]
    need_unlock = np.zeros(int(pp.max(initial=0)) + 1, bool)
    need_unlock[pp[score > 0]] = True
    order = np.lexsort((-score, -(nref[v] + nref[u]), -topo.compact[hb]))
    used: set[int] = set()
    single: set[int] = set()   # parts where nothing unlocks: one pair each
    chosen = []
    for p in order.tolist():  # greedy along the front, at schedule time only
        q = int(pp[p])
        if need_unlock[q] and score[p] == 0 or q in single:
            continue
        touch = {int(v[p]), int(u[p]), *unlocked.get(p, [])}
        if touch & used:
            continue
        chosen.append(p)
        used |= touch
        if not need_unlock[q]:
            single.add(q)
    chosen = np.array(chosen, dtype=np.int64)
    return v[chosen], u[chosen], hb[chosen]


# --------------------------------------------------------------------------
# Numerics. Positions are coordinate-first arrays X (3, C, N, nv): C candidate
# configurations (mirror images being compared) of N meshes, so that gathering
# vertices is a fast last-axis take. Everything is vectorised over
# candidates, meshes and the units of a wave.


def _trilaterate(P, d, mask):
    """Both mirror solutions of ``|x - P_t| = d_t`` in the references' best-fit plane.

    Parameters
    ----------
    P : (3, C, N, m, T) references, d : (N, m, T) distances, mask : (m, T) bool

    Returns
    -------
    x_plus, x_minus : (3, C, N, m)
    """
    wt = mask.astype(np.float64)
    c = (P * wt).sum(-1) / wt.sum(-1)
    Q = (P - c[..., None]) * wt
    _, vecs = np.linalg.eigh(np.einsum("a...t,b...t->...ab", Q, Q))
    vecs = np.moveaxis(vecs, -2, 0)                      # (3, C, N, m, 3): columns last
    nrm, e2, e1 = vecs[..., 0], vecs[..., 1], vecs[..., 2]
    s1 = (Q * e1[..., None]).sum(0)
    s2 = (Q * e2[..., None]).sum(0)
    z = (Q * nrm[..., None]).sum(0)
    # |y - s_t|^2 + h^2 = d_t^2 (z_t ~ 0) is linear in (y1, y2, t = |y|^2 + h^2).
    A = np.stack([-2 * s1, -2 * s2, np.broadcast_to(wt, s1.shape)], -1) * wt[..., None]
    b = (d * d - s1 * s1 - s2 * s2 - z * z) * wt
    M = np.einsum("...ti,...tj->...ij", A, A)
    M += (1e-12 * np.trace(M, axis1=-2, axis2=-1) + 1e-300)[..., None, None] * np.eye(3)
    sol = np.linalg.solve(M, np.einsum("...ti,...t->...i", A, b)[..., None])[..., 0]
    y1, y2, t = sol[..., 0], sol[..., 1], sol[..., 2]
    h = np.sqrt(np.maximum(t - y1 * y1 - y2 * y2, 0.0))
    base = c + y1 * e1 + y2 * e2
    return base + h * nrm, base - h * nrm


def _wing(X, g: _Unit, F, P_len):
    """Place wing vertices exactly from the primary hinge's diagonal lengths and angle.

    The wing lies on the circle about the diagonal ``i-j`` fixed by its two
    distances; the dihedral angle is its turn from the mirror image of the
    other wing. Well conditioned even on a flat mesh (where trilateration's
    height loses half its digits). Returns ``(3, C, N, m)``; meaningful where
    ``g.prim_r >= 2``.
    """
    xi, xj, xo = (X[..., g.tri_v[:, a]] for a in range(3))
    dvi, dvj = F[:, g.tri_f[:, 0]], F[:, g.tri_f[:, 1]]
    theta = F[:, P_len + np.maximum(g.prim_h, 0)]
    e = xj - xi
    le = np.maximum(np.sqrt(dot(e, e)), 1e-300)
    eh = e / le
    t = (dvi * dvi - dvj * dvj + le * le) / (2 * le)
    rho = np.sqrt(np.maximum(dvi * dvi - t * t, 0.0))
    a = xo - xi
    a = a - dot(a, eh) * eh
    ah = a / np.maximum(np.sqrt(dot(a, a)), 1e-300)
    phi = np.where(g.prim_r == 2, theta, -theta)
    return xi + t * eh + rho * (np.sin(phi) * cross(eh, ah) - np.cos(phi) * ah)


def _local(X, g: _Unit, F, P_len, w, jac=True):
    """Residuals ``(C, N, m, R + K)`` of the features constraining each unit, and
    (``jac``) their Jacobians ``(C, N, m, R + K, 3 k)`` w.r.t. the unit's vertices."""
    ends = X[..., g.pr_v]                                 # (3, C, N, m, R, 2)
    d = ends[..., 1] - ends[..., 0]
    dist = np.sqrt(dot(d, d))
    r_d = np.where(g.pr_m, dist - F[:, g.pr_f], 0.0)
    corners = X[..., g.hg_c]                              # (3, C, N, m, K, 4)
    theta, G = hinge_terms(corners[..., 0], corners[..., 1], corners[..., 2], corners[..., 3], grad=jac)
    wk = w[:, None, None]
    r_a = np.where(g.hg_m, wk * wrap_angle(theta - F[:, P_len + g.hg_h]), 0.0)
    r = np.concatenate([r_d, r_a], -1)
    if not jac:
        return r, None
    k = g.verts.shape[1]
    u = d / np.maximum(dist, 1e-300)
    J_d = np.einsum("acnmr,mrk->cnmrka", u, g.pr_s[:, :, 1] - g.pr_s[:, :, 0])
    J_a = np.einsum("eacnmh,mhek->cnmhka", G * wk, g.hg_s)
    J = np.concatenate([J_d, J_a], 3)
    return r, J.reshape(J.shape[:4] + (3 * k,))


def _cost(X, g, F, P_len, w):
    r, _ = _local(X, g, F, P_len, w, jac=False)
    return (r * r).sum(-1)


def _get(X, v):
    """Positions of vertices ``v (m, k)`` as ``(C, N, m, 3 k)``."""
    x = np.moveaxis(X[..., v], 0, -1)
    return x.reshape(x.shape[:-2] + (-1,))


def _put(X, v, x):
    X[..., v] = np.moveaxis(x.reshape(x.shape[:-1] + (v.shape[1], 3)), -1, 0)


def _refine(X, g: _Unit, F, P_len, w, iters):
    """Damped Gauss-Newton on each unit's vertices (3 k unknowns), in place.

    Returns the final cost ``(C, N, m)`` of each unit's features."""
    v = g.verts
    k = v.shape[1]
    x = _get(X, v)
    r, J = _local(X, g, F, P_len, w, jac=iters > 0)
    cost = (r * r).sum(-1)
    mu = np.full(cost.shape, 1e-9)
    eye = np.eye(3 * k)
    for it in range(iters):
        A = np.einsum("...qi,...qj->...ij", J, J)
        b = np.einsum("...qi,...q->...i", J, r)
        scale = np.trace(A, axis1=-2, axis2=-1) / (3 * k) + 1e-300
        xt = x - np.linalg.solve(A + (mu * scale)[..., None, None] * eye, b[..., None])[..., 0]
        _put(X, v, xt)
        last = it == iters - 1
        rt, Jt = _local(X, g, F, P_len, w, jac=not last)
        ct = (rt * rt).sum(-1)
        better = ct < cost
        x = np.where(better[..., None], xt, x)
        cost = np.where(better, ct, cost)
        _put(X, v, x)
        if not last:
            r = np.where(better[..., None], rt, r)
            J = np.where(better[..., None, None], Jt, J)
            mu = np.where(better, np.maximum(mu * 0.1, 1e-12), mu * 100.0)
    return cost


def _place(X, g: _Unit, F, P_len, w, iters):
    """Place single vertices: exactly from the primary hinge where the vertex is
    a wing, else the trilateration mirror candidate that fits better; refined."""
    v = g.verts[:, 0]
    wing = g.prim_r >= 2
    if wing.all():
        X[..., v] = _wing(X, g, F, P_len)
    else:
        cands = list(_trilaterate(X[..., g.tri_v], F[:, g.tri_f], g.tri_m))
        if wing.any():
            cands.append(_wing(X, g, F, P_len))
        n, C = len(cands), X.shape[1]
        Xc = np.concatenate([X] * n, axis=1)
        Xc[..., v] = np.concatenate(cands, axis=1)
        cost = _cost(Xc, g, F, P_len, w).reshape((n, C) + (F.shape[0], len(v)))
        if wing.any():
            cost[-1] = np.where(wing, -1.0, np.inf)  # exact where it applies
        best = np.argmin(cost, axis=0)                                   # (C, N, m)
        xs = Xc[..., v].reshape((3, n, C) + best.shape[1:])
        X[..., v] = np.take_along_axis(xs, best[None, None], 1)[:, 0]
    return _refine(X, g, F, P_len, w, iters)


def _place_pairs(X, s: _Step, F, P_len, w, iters):
    """B step: for both mirror candidates of ``v``, place ``u`` from it, refine
    the pair on all its features, keep the better pair."""
    v, u = s.unit.verts[:, 0], s.partner.verts[:, 0]
    Xc = np.concatenate([X, X], axis=1)
    Xc[..., v] = np.concatenate(_trilaterate(X[..., s.unit.tri_v], F[:, s.unit.tri_f], s.unit.tri_m), 1)
    _refine(Xc, s.unit, F, P_len, w, 1)
    _place(Xc, s.partner, F, P_len, w, 1)
    cost = _refine(Xc, s.joint, F, P_len, w, iters + 1)
    best = (cost[1] < cost[0]).astype(np.int64)[None, None]            # (1, 1, N, m)
    X[..., v] = np.take_along_axis(Xc[..., v], best, 1)
    X[..., u] = np.take_along_axis(Xc[..., u], best, 1)


def constructive_layout(features, layout: FeatureLayout, nv: int, *, root: int | None = None,
                        angle_weight=None, iters: int = 1) -> np.ndarray:
    """Vertex positions built from the features alone (no initial mesh needed).

    Parameters
    ----------
    features : (N, D) or (D,) array
        Lengths then angles, in ``layout``'s order.
    layout : FeatureLayout
    nv : int
        Number of vertices.
    root : int, optional
        Vertex to grow from (default :func:`default_root`, a corner).
    angle_weight : float or (N,) array, optional
        Weight of the angle residuals in the per-vertex refinement (default: the
        median target length, as in :mod:`shapemesh.integrate.residuals`).
    iters : int
        Gauss-Newton steps per placed vertex (one more per pair). Placement is
        exact for consistent features already; the steps spread the errors of
        inconsistent ones over all of a vertex's known lengths and angles.
    Returns
    -------
    V : (N, nv, 3) array
        Exact up to rounding and a rigid motion for consistent features; for
        inconsistent ones a start for :func:`shapemesh.integrate.gn.integrate_gn`.

    Raises
    ------
    ShapemeshError
        Features that do not fit the layout, NaN or infinite values, or a mesh
        whose parts are joined by less than an edge.
    """
    F = check_features(features, layout, nv)
    w = angle_weights(F, layout, angle_weight)
    sched = schedule(layout, nv, root)
    with np.errstate(invalid="ignore", divide="ignore"):  # degenerate candidates lose on cost
        return run_schedule(sched, F, layout.n_lengths, w, iters)


def run_schedule(sched: Schedule, F: np.ndarray, P_len: int, w: np.ndarray, iters: int) -> np.ndarray:
    """Lay out ``N`` meshes by ``sched``: ``F (N, D)`` their features, ``P_len`` the number of lengths,
    ``w (N,)`` the angle weights, ``iters`` local refinement steps per wave. Returns the vertices, ``(N, nv, 3)``."""
    N = F.shape[0]
    X = np.zeros((3, 1, N, sched.nv))
    a, b, c = sched.roots.T
    dab, dac, dbc = (F[:, f] for f in sched.roots_f.T)
    X[0, 0, :, b] = dab.T  # (roots, meshes): the advanced indices come first
    xc = (dac ** 2 - dbc ** 2 + dab ** 2) / (2 * dab)
    X[0, 0, :, c] = xc.T
    X[1, 0, :, c] = np.sqrt(np.maximum(dac ** 2 - xc ** 2, 0.0)).T
    for s in sched.steps:  # one vectorised wave at a time
        if s.kind == "B":
            _place_pairs(X, s, F, P_len, w, iters)
        else:
            _place(X, s.unit, F, P_len, w, iters if s.kind == "A" else iters + 2)
    return np.ascontiguousarray(np.moveaxis(X[:, 0], 0, -1))
