"""The exact projection: meet linear constraints exactly, keeping lengths, angles and a smooth change.

Minimises over the vertices ``x`` and a rigid motion ``m`` of the reference
mesh ``Y`` ::

    |r(x)|^2 + anchor |x - m(Y)|^2 + smooth |D2 (x - m(Y))|^2

where ``r`` are the length and angle residuals against target features and
``D2`` the second differences along grid lines. The constraints are linear,
so each constrained vertex moves only in the directions they leave free
(:meth:`Constraints.free_basis`): they hold to round-off at every step. The
motion ``m`` (of the kind the user allowed: by default translations and
turns about the up axis) makes both pulls blind to those motions, so a mesh
that such a motion fits to its constraints is moved, not bent; it is refitted
(closed form, :func:`~shapemesh.constrain.rigid.procrustes`) after every step,
which lowers the same cost.

The lengths and angles are blind to every rigid motion, allowed or not, and
a Gauss-Newton step sees a turn only to first order (a linearised turn is a
turn and a stretch), so the change itself is given no turn of its own ::

    + hold |P (x - m(Y))|^2

with ``P`` the infinitesimal turns of ``m(Y)`` about its centroid: turns are
``m``'s, and ``m`` takes only the allowed ones (for 'upright' about the up
axis). Without it a feature-keeping solve tips the mesh rather than bend it
(quadmesh.obj with its arched edge on the ground turned 63 degrees, the
hypar 36 with ``motion='none'``), and an upright fit drifted 6 degrees off
the vertical through linearised turns. Translations are the anchor's, so a
local edit stays local (holding the translation too moved the rest of a
raised crown down).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from shapemesh.constrain.constraints import Constraints
from shapemesh.constrain.rigid import UP, Motion, procrustes, rotation, turn_axes, up_vector
from shapemesh.geometry.align import proper_rotation
from shapemesh.geometry.features import FeatureLayout, compute_features, feature_layout, wrap_angle
from shapemesh.constrain.distortion import fold_hinges
from shapemesh.errors import ShapemeshError, mention
from shapemesh.integrate.residuals import BatchJacobian, angle_weights, hinge_terms, residuals
from shapemesh.integrate.sparse import BandedSPD

# Small: with the rigid motion free it only settles what the features leave free.
ANCHOR = 1e-4
# With --motion none the pull towards the input is what holds the mesh's
# place (its turns are held by HOLD): a local edit stays local.
ANCHOR_HELD = 1e-2
# Weight of a smooth change against the features' weight 1. Without it a
# large squeeze is absorbed by the corner quads (4x4: roughness 0.54 where
# the latent mesh had 0.15); at 1 the change spreads along the grid lines
# (0.19) for a feature RMS 2-3 times larger (docs/benchmarks.md). 10 with
# EDGES and FOLDS below: chosen together on benchmarks/bench_peers.py's 45
# cases (docs/benchmarks.md, "Against the peers"): from the old (1, 0, 0),
# whose raised crowns stretched to a median 1.08/1.18/1.42 (ShapeOp
# 1.02/1.03/1.10), the grid smooth 0.1-100, edges 0-10000, folds 0-300 gave
# 1.018/1.033/1.095 with folds 3.7/8.3/24.4 degrees (ShapeOp 7.6/15.3/21.4).
# Heavier folds (100) fold less (22.0) but stretch more (1.120); none met both
# with the fold term quadratic. With FOLD_SOFT below (and FOLDS 30):
# 1.016/1.026/1.092 with folds 3.9/8.4/18.7.
SMOOTH = 10.0
# Weight of a term that keeps the mesh's own edges (face sides) at their
# lengths, beside the features (whose lengths include face diagonals and
# lengths across two faces, which resist bending as much as stretching).
# 6000 with FOLD_SOFT and FOLDS 60 met the crowns as well (1.013/1.025/1.091,
# folds 3.8/8.2/18.7), but crumpled the hypar's crown raised 3 m (edge
# ratios 0.61..1.41, fold 96 degrees; here 0.997..1.418, 38).
EDGES = 3000.0
# Weight of a term that keeps every fold (both diagonal splits of every quad,
# and every edge between two quads: what the verdict measures) at its angle,
# in length units as the features' angles are. 30 with FOLD_SOFT (60 with
# the fold term quadratic).
FOLDS = 30.0
# The weight of the fold term where it stays quadratic: the guided
# projection (constrain's nonlinear kinds) and explore's shape energy, both
# chosen and measured with it (docs/benchmarks.md).
FOLDS_QUADRATIC = 60.0
# The fold term's residual is ``d sqrt(1 + (d / FOLD_SOFT)^2)`` for a fold
# change ``d`` (its energy ``d^2 + d^4 / FOLD_SOFT^2``): quadratic for small
# folds, quartic beyond FOLD_SOFT (radians of 20 degrees), so the largest
# folds (a raised crown's cone at its top; what the verdict measures) cost
# more than many small ones. On bench_peers' 45 cases (docs/benchmarks.md):
# the 20% crown's median fold 24.4 -> 18.7 degrees (ShapeOp 21.4) at
# stretch 1.092 (ShapeOp 1.103); weighting the hinges by their length or by
# discrete shells' |e| / sqrt(area) instead moved it by under 1.2 degrees.
# A continuation: the solve runs with the quadratic fold term until it stops,
# then goes on with the soft one from there (FOLD_START_TOL). Soft from the
# start crumpled some cases (a fold of 140 degrees on the planar COMPAS
# shell's 20% crown, 65 with the quadratic term alone).
FOLD_SOFT = np.radians(20.0)
# The quadratic start stops where a step lowers its cost by under this
# fraction (not the solve's tol): run to tol, the soft term then took 1789
# steps over the 45 cases against 1204 with the quadratic term alone, and
# the planar shell's 20% crown folded 75 degrees; from 1e-3 1420 steps, the
# largest fold of the 45 38 degrees (65 with the quadratic term alone), the
# crowns as above (those with EDGES 6000, FOLDS 60; the defaults: 1251 steps,
# largest fold 38).
FOLD_START_TOL = 1e-3
# Weight of the change's turn (its least-squares rigid turn, in length units,
# against the features' weight 1 and the edges' EDGES): large, so that what
# the motion does not allow does not happen (issue 24's tipping cases: tilt
# up to 0.03 degree at 1e4, under 0.005 at 1e5 and 1e7), but finite, so that
# constraints which themselves demand a tilt are met by bending, with the
# verdict saying so. Turns that fixed points demand (a side lifted, the
# other held) are the constraints', not a free motion: the turn is held
# relative to theirs (:func:`pinned_turn`).
HOLD = 1e7
# The same for the turns the motion allows: they are the motion's to take
# (its closed-form refit), so a step takes them only slowly. At 0 a
# linearised turn about z of 36-81 degrees in a step dragged the held turns
# along (canopy_12x7 with its sagging edge levelled: tilt 13 degrees); with
# the shape terms of weight ~1 both 1e-2 and 1 held, with EDGES at 3000 1e-2
# no longer did (tilt 10.6 with row 0 on the ground) and 30 and 3000 did; so
# it scales with the heaviest shape term: TURN_DAMP max(1, edges).
TURN_DAMP = 1e-2


def turn_modes(Z: np.ndarray, motion: str = "rigid", up=UP, hold: float = HOLD,
               damp: float = TURN_DAMP) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal infinitesimal turns of ``Z`` (nv, 3) about its centroid, and the weight of each.

    Returns
    -------
    P : (3 nv, k) array
        The turns ``motion`` allows first (weight ``damp``), then the rest
        of the turns (weight ``hold``); k = 3, fewer for a mesh on a line.
    weight : (k,) array
    held : (k,) bool array
        The turns ``motion`` does not allow.
    """
    u = up_vector(up)
    free = turn_axes(motion, u)
    if free.shape[1] == 1:
        e1 = np.cross(u, np.eye(3)[np.argmin(np.abs(u))])
        e1 /= np.linalg.norm(e1)
        axes = np.stack([u, e1, np.cross(u, e1)])
    else:
        axes = np.eye(3)
    held = np.arange(3) >= free.shape[1]
    w = np.where(held, hold, damp)
    r = Z - Z.mean(0)
    Q, Rq = np.linalg.qr(np.stack([np.cross(ax, r).reshape(-1) for ax in axes], 1))
    keep = np.abs(np.diag(Rq)) > 1e-12 * max(np.abs(Rq).max(), 1e-300)  # a mesh on a line turns about two axes
    return Q[:, keep], w[keep], held[keep]


def pinned_turn(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The turn (3, 3) that fixed points demand: ``source`` (p, 3) onto ``target`` (p, 3), least squares.

    Three points or more not on a line: the best rotation (Kabsch); two (or
    all on a line): the least turn taking their direction to the targets';
    fewer: none.
    """
    if len(source) < 2:
        return np.eye(3)
    a, b = source - source.mean(0), target - target.mean(0)
    sa = np.linalg.svd(a, compute_uv=False)
    sb = np.linalg.svd(b, compute_uv=False)
    if sa[1] > 1e-9 * sa[0] and sb[1] > 1e-9 * sb[0]:
        return proper_rotation(a.T @ b)
    k = int(np.argmax(np.linalg.norm(a, axis=1)))
    u, v = a[k] / np.linalg.norm(a[k]), b[k] / max(np.linalg.norm(b[k]), 1e-300)
    axis, c = np.cross(u, v), float(u @ v)
    if np.linalg.norm(axis) < 1e-15:
        return np.eye(3)  # the same direction (or exactly reversed: no least turn; none taken)
    return rotation(axis / np.linalg.norm(axis) * np.arctan2(np.linalg.norm(axis), c))


def second_differences(lines: np.ndarray, nv: int) -> sp.csr_matrix:
    """``D2`` (3 k, 3 nv): ``x_a - 2 x_b + x_c`` for each grid-line triple ``(a, b, c)``, per coordinate."""
    t = np.asarray(lines, dtype=np.int64)
    k = len(t)
    rows = np.repeat(np.arange(3 * k), 3)
    cols = (3 * t[:, None, :] + np.arange(3)[None, :, None]).reshape(-1)  # (k, xyz, abc)
    return sp.csr_matrix((np.tile([1.0, -2.0, 1.0], 3 * k), (rows, cols)), shape=(3 * k, 3 * nv))


@dataclass
class Projection:
    """The projection's result.

    Attributes
    ----------
    V : (nv, 3) array
        Meets every constraint to round-off (axis constraints exactly).
    motion : Motion
        The rigid motion of the reference that ``V`` was pulled towards.
    iterations : int
    feature_rms : float
        RMS of the weighted length and angle residuals against the target.
    """

    V: np.ndarray
    motion: Motion
    iterations: int
    feature_rms: float


def project(V0: np.ndarray, F: np.ndarray, constraints: Constraints, *, target=None,
            layout: FeatureLayout | None = None, anchor: float = ANCHOR, smooth: float = 0.0, lines=None,
            start: np.ndarray | None = None, motion: str = "rigid", max_iter: int = 100,
            tol: float = 1e-7, up=UP, hold: float | None = None, edges: float | None = None,
            folds: float | None = None) -> Projection:
    """Meet ``constraints`` exactly, as close as possible to ``V0``'s shape (up to a rigid motion).

    Parameters
    ----------
    V0 : (nv, 3) array
        The reference mesh ``Y`` (the input, or the latent search's mesh).
    F : (m, 4) int array
    constraints : Constraints
        In ``V0``'s frame and numbering.
    target : (D,) array, optional
        Lengths and angles to keep; default ``V0``'s.
    layout : FeatureLayout, optional
        Default: ``feature_layout(F)``.
    anchor : float
        Weight of ``|x - m(Y)|^2`` per coordinate, against the features'
        weight 1 (both in length units, so it does not depend on the mesh's
        scale).
    smooth : float
        Weight of ``|D2 (x - m(Y))|^2``: spreads a change along the grid lines
        instead of letting a few quads take it.
    lines : (k, 3) int array, optional
        Grid-line triples (:func:`shapemesh.mesh.grid.line_triples`) in
        ``V0``'s numbering; needed for ``smooth``.
    start : (nv, 3) array, optional
        Where to start (default ``V0``); moved onto the constraints first. A
        warm start (a drag step from the previous solution) stops once a step
        gains less than ``tol`` of the cost it started from: near the
        solution the cost is nearly flat along the directions the anchor
        alone holds, and creeping along them (1% of 1e-10 a step) changes
        no length or angle that matters.
    motion : {'upright', 'rigid', 'translation', 'none'}
        What ``m`` may be (the change's own turn is held by ``hold``).
    up : {'x', 'y', 'z'} or (3,) array
        The vertical, for 'upright'.
    hold : float, optional
        Weight of the change's turn (see the module notes); default ``HOLD``.
    edges : float, optional
        Weight of ``sum_e (|e| - |e|_Y)^2`` over the mesh's edges (default ``EDGES``).
    folds : float, optional
        Weight of ``sum_h w^2 (d_h^2 + d_h^4 / FOLD_SOFT^2)``, ``d_h = theta_h - theta_h(Y)``,
        over every fold (:func:`~shapemesh.constrain.distortion.fold_hinges`;
        ``w`` the features' angle weight), default ``FOLDS``.

    Returns
    -------
    Projection
    """
    topo = _topology(np.ascontiguousarray(F, dtype=np.int64).tobytes(), len(F))
    layout = layout or topo[0]
    Y = np.asarray(V0, dtype=np.float64)
    nv = len(Y)
    X = compute_features(Y, layout) if target is None else np.asarray(target, float)
    w = angle_weights(X[None], layout)
    ew = float(EDGES if edges is None else edges)
    E = topo[1] if ew else np.zeros((0, 2), np.int64)
    E0 = np.linalg.norm(Y[E[:, 1]] - Y[E[:, 0]], axis=1)
    nfeat = len(X)
    fw = float(FOLDS if folds is None else folds)
    Hf = topo[2] if fw else np.zeros((0, 4), np.int64)
    fscale = np.sqrt(fw) * float(w[0])

    def fold_terms(x, grad):
        theta, G = hinge_terms(*(x[Hf[:, k]].T for k in range(4)), grad=grad)
        return theta, G

    theta0 = fold_terms(Y, False)[0]
    soft = [np.inf]  # the fold term's FOLD_SOFT: quadratic first (the module notes at FOLD_SOFT)

    def resid(x):
        r = [residuals(x[None], X[None], layout, w)[0]]
        if ew:
            r.append(np.sqrt(ew) * (np.linalg.norm(x[E[:, 1]] - x[E[:, 0]], axis=1) - E0))
        if fw:
            d = wrap_angle(fold_terms(x, False)[0] - theta0)
            r.append(fscale * d * np.sqrt(1 + (d / soft[0]) ** 2))
        return np.concatenate(r)

    def jacobian(x):
        blocks = [jac(x[None], w)]
        if ew:
            d = x[E[:, 1]] - x[E[:, 0]]
            u = np.sqrt(ew) * d / np.linalg.norm(d, axis=1, keepdims=True)
            cols = np.c_[3 * E[:, [0]] + np.arange(3), 3 * E[:, [1]] + np.arange(3)]
            blocks.append(sp.csr_matrix((np.c_[-u, u].ravel(), (np.repeat(np.arange(len(E)), 6), cols.ravel())),
                                        shape=(len(E), 3 * nv)))
        if fw:
            theta, G = fold_terms(x, True)                   # (4 corners, 3, h)
            q = (wrap_angle(theta - theta0) / soft[0]) ** 2
            G = G * ((1 + 2 * q) / np.sqrt(1 + q))           # d/dd of d sqrt(1 + d^2 / soft^2)
            cols = 3 * Hf.T[:, None, :] + np.arange(3)[None, :, None]
            rows = np.broadcast_to(np.arange(len(Hf)), G.shape)
            blocks.append(sp.csr_matrix(((fscale * G).ravel(), (rows.ravel(), cols.ravel())),
                                        shape=(len(Hf), 3 * nv)))
        return blocks[0] if len(blocks) == 1 else sp.vstack(blocks).tocsr()

    x = constraints.meet(Y if start is None else start)
    _refuse_collapsed(x, F, Y, constraints, motion)
    a, s = float(anchor), float(smooth)
    D2 = second_differences(lines, nv) if s and lines is not None and len(lines) else None
    DY = None if D2 is None else (D2 @ Y.reshape(-1)).reshape(-1, 3)

    def fit(x):
        DX = None if D2 is None else (D2 @ x.reshape(-1)).reshape(-1, 3)
        return procrustes(x, Y, weight=a, DX=DX, DY=DY, dweight=s if D2 is not None else 0.0, kind=motion, up=up)

    b = float(HOLD if hold is None else hold)

    # The fixed points: vertices whose rows fix all three coordinates (from the
    # rows, not the items, so that any renumbering of the rows is followed).
    pv, A, bA, _ = constraints.by_vertex()
    full = np.linalg.svd(A, compute_uv=False)[:, -1] > 1e-9 if len(pv) and A.shape[1] >= 3 else np.zeros(len(pv), bool)
    pins = pv[full]
    pin_at = np.einsum("mck,mk->mc", np.linalg.pinv(A[full]), bA[full]) if full.any() else np.zeros((0, 3))

    def turns(m):
        """(P, weight, aim): the turns, their weights, and the held turns the fixed points demand."""
        Z = m(Y)
        P, wt, held = turn_modes(Z, motion, up, hold=b, damp=TURN_DAMP * max(1.0, ew))
        R = pinned_turn(Z[pins], pin_at)
        c = Z[pins].mean(0) if len(pins) else Z.mean(0)
        aim = np.where(held, P.T @ ((Z - c) @ R.T + c - Z).reshape(-1), 0.0)
        return P, wt, aim

    def cost_of(x, r, m, P):
        e = (x - m(Y)).reshape(-1)
        c = r @ r + a * (e @ e)
        if D2 is not None:
            De = D2 @ e
            c += s * (De @ De)
        Pe = P[0].T @ e - P[2]
        c += P[1] @ (Pe * Pe)
        return c

    rows, cols, vals = constraints.free_basis(nv)
    nfree = int(cols.max(initial=-1)) + 1
    m = fit(x)
    P = turns(m)
    r = resid(x)
    if nfree == 0:  # every coordinate fixed: the constraints are the answer
        return Projection(V=x, motion=m, iterations=0, feature_rms=float(np.sqrt(r[:nfeat] @ r[:nfeat] / nfeat)))
    T = sp.csr_matrix((vals, (rows, cols)), shape=(3 * nv, nfree))
    Q = None if D2 is None else (T.T @ (D2.T @ D2) @ T).tocsr()
    jac = BatchJacobian(layout, nv)
    cost = cost_of(x, r, m, P)
    # A warm start measures a step's gain against the cost it started from, not the cost left.
    floor = tol * cost if start is not None else 0.0
    mu, nu, it, solver = 1e-6, 2.0, 0, None
    for it in range(1, max_iter + 1):
        J = jacobian(x) @ T
        e = (x - m(Y)).reshape(-1)
        pull = a * e + (0 if D2 is None else s * (D2.T @ (D2 @ e))) + P[0] @ (P[1] * (P[0].T @ e - P[2]))
        g = J.T @ r + T.T @ pull
        U = T.T @ P[0]                   # the turns' low-rank part of the Hessian: b U U^T
        H = J.T @ J
        if Q is not None:
            H = H + s * Q
        H = H.tocoo()
        solver = solver or BandedSPD(H)
        diag = H.diagonal() + a
        scale = diag.mean()
        while True:
            dy = woodbury_solve(solver, H, diag + mu * scale, -g, U, P[1])
            if dy is not None:
                xn = constraints.meet(x + (T @ dy).reshape(nv, 3))
                rn = resid(xn)
                cn = cost_of(xn, rn, m, P)
                if cn <= cost:
                    break
            mu, nu = mu * nu, nu * 2
            if mu > 1e12:
                break
        if dy is None or cn > cost:
            break
        # Nielsen's damping update from the gain ratio (actual over predicted
        # decrease; predicted: -g.dy + mu scale |dy|^2 for the damped model):
        # the old /10 on success, *10 on failure was rejected at about every
        # other step and crept along at mu 0.1-1 (86 steps, 176 solves on the
        # planar shell's crown). Measured in CPU time it saves only 4% a step
        # over bench_peers' 45 cases (the same number of steps); results within
        # 0.7 degrees of fold (docs/benchmarks.md).
        rho = (cost - cn) / max(-(g @ dy) + mu * scale * (dy @ dy), 1e-300)
        mu_next, nu = mu * max(1 / 3, 1 - (2 * min(rho, 1.0) - 1) ** 3), 2.0
        # The closed-form best motion lowers the pulls further; it does not
        # see the turns' term, which depends on it, so it is kept only where
        # the whole cost falls.
        m2 = fit(xn)
        P2 = turns(m2)
        c2 = cost_of(xn, rn, m2, P2)
        if c2 <= cn:
            m, P, cn = m2, P2, c2
        stop = tol if soft[0] == FOLD_SOFT or not fw else FOLD_START_TOL
        done = cost - cn <= max(stop * cost, floor, 1e-300) or np.abs(dy).max() <= 1e-15 * (1 + np.abs(x).max())
        x, r, cost = xn, rn, cn
        mu = max(mu_next, 1e-12)
        if done and soft[0] != FOLD_SOFT and fw:
            soft[0] = FOLD_SOFT
            r = resid(x)
            cost = cost_of(x, r, m, P)
            done = False
        if done:
            break
    return Projection(V=x, motion=m, iterations=it, feature_rms=float(np.sqrt((r[:nfeat] @ r[:nfeat]) / nfeat)))


def _refuse_collapsed(x: np.ndarray, F: np.ndarray, Y: np.ndarray, constraints: Constraints, motion: str) -> None:
    """Refuse a start where meeting the constraints put both ends of an edge at one point.

    Lengths, angles and folds have no direction there (an edge's direction,
    a triangle's normal), so the solve cannot leave it: three rows of the
    hypar put onto one plane meet at its middle column, the row of a flat
    grid onto a plane across it (the grid held, ``motion='none'``) at a point.
    """
    E = _edges(F)
    L = np.linalg.norm(x[E[:, 1]] - x[E[:, 0]], axis=1)
    L0 = np.linalg.norm(Y[E[:, 1]] - Y[E[:, 0]], axis=1)
    bad = np.flatnonzero(L <= 1e-9 * L0)
    if not len(bad):
        return
    i, j = (int(v) for v in E[bad[0]])
    labels = sorted({constraints.items[k]["label"] for k in constraints.item[np.isin(constraints.vertex, [i, j])]
                     if "label" in constraints.items[k]})
    held = (f"; with motion '{motion}' the mesh cannot turn to meet them, let it ({mention('motion')} upright or rigid)"
            if motion in ("none", "translation") else "")
    raise ShapemeshError(f"the constraints put both ends of edge {i}-{j} at one point"
                         + (f" ({', '.join(repr(t) for t in labels)})" if labels else "")
                         + f": {len(bad)} edge{'s' * (len(bad) > 1)} of the mesh collapse where the constraints meet "
                         f"it; constrain fewer vertices onto one plane, or planes that cross the rows{held}")


@lru_cache(maxsize=16)
def _topology(faces: bytes, m: int) -> tuple[FeatureLayout, np.ndarray, np.ndarray]:
    """``F``'s feature layout, edges and fold hinges, kept for the next call on the same faces.

    A drag in the live service projects one mesh many times; at 16x16 these
    took 17 ms of a warm step's ~100.
    """
    F = np.frombuffer(faces, dtype=np.int64).reshape(m, 4)
    E, Hf = _edges(F), fold_hinges(F)[0]
    E.flags.writeable = Hf.flags.writeable = False
    return feature_layout(F), E, Hf


def _edges(F: np.ndarray) -> np.ndarray:
    """(E, 2) the unique sides of the faces."""
    F = np.asarray(F, dtype=np.int64)
    E = np.stack([F, np.roll(F, -1, axis=1)], -1).reshape(-1, 2)
    return np.unique(np.sort(E, axis=1), axis=0)


def woodbury_solve(solver: BandedSPD, H, diagonal: np.ndarray, rhs: np.ndarray, U: np.ndarray,
                   weight: np.ndarray):
    """``(H + U diag(weight) U^T) x = rhs`` (``H``'s diagonal replaced), by Woodbury over the banded solve.

    ``U`` (n, k) is the low-rank part (the turns' term), ``weight`` (k,) its weights. None where the
    matrix is not positive definite, so the caller damps more. Shared by this projection and the
    guided one (:mod:`shapemesh.constrain.guided`).
    """
    use = weight > 0
    U, weight = U[:, use], weight[use]
    if U.shape[1] == 0:
        return solver.solve(H, diagonal, rhs)
    Z = solver.solve(H, diagonal, np.column_stack([rhs, U]))
    if Z is None:
        return None
    z, ZU = Z[:, 0], Z[:, 1:]
    S = np.diag(1 / weight) + U.T @ ZU
    try:
        return z - ZU @ np.linalg.solve(S, U.T @ z)
    except np.linalg.LinAlgError:
        return None
