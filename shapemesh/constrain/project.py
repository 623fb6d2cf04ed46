"""The exact projection: meet linear constraints exactly, keeping lengths, angles and a smooth change.

Minimises over the vertices ``x`` and a rigid motion ``m`` of the reference
mesh ``Y`` ::

    |r(x)|^2 + anchor |x - m(Y)|^2 + smooth |D2 (x - m(Y))|^2

where ``r`` are the length and angle residuals against target features and
``D2`` the second differences along grid lines. The constraints are linear,
so each constrained vertex moves only in the directions they leave free
(:meth:`Constraints.free_basis`): they hold to round-off at every step. The
motion ``m`` makes both pulls blind to rigid motions, so a mesh that a rigid
motion fits to its constraints is moved, not bent; it is refitted (closed
form, :func:`~shapemesh.constrain.rigid.procrustes`) after every step, which
lowers the same cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from shapemesh.constrain.constraints import Constraints
from shapemesh.constrain.rigid import Motion, procrustes
from shapemesh.geometry.features import FeatureLayout, compute_features, feature_layout
from shapemesh.integrate.residuals import BatchJacobian, angle_weights, residuals
from shapemesh.integrate.sparse import BandedSPD

# Small: with the rigid motion free it only settles what the features leave free.
ANCHOR = 1e-4
# Where rigid motions are not free (--motion translation or none), the pull
# towards the input is what holds the mesh in place: quadmesh.obj with its
# arched edge pushed to the ground tipped 40 degrees at 1e-4, 6 at 1e-2.
ANCHOR_HELD = 1e-2
# Weight of a smooth change against the features' weight 1. Without it a
# large squeeze is absorbed by the corner quads (4x4: roughness 0.54 where
# the latent mesh had 0.15); at 1 the change spreads along the grid lines
# (0.19) for a feature RMS 2-3 times larger (docs/benchmarks.md).
SMOOTH = 1.0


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
            tol: float = 1e-7) -> Projection:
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
    motion : {'rigid', 'translation', 'none'}
        What ``m`` may be.

    Returns
    -------
    Projection
    """
    layout = layout or feature_layout(F)
    Y = np.asarray(V0, dtype=np.float64)
    nv = len(Y)
    X = compute_features(Y, layout) if target is None else np.asarray(target, float)
    w = angle_weights(X[None], layout)
    x = constraints.meet(Y if start is None else start)
    a, s = float(anchor), float(smooth)
    D2 = second_differences(lines, nv) if s and lines is not None and len(lines) else None
    DY = None if D2 is None else (D2 @ Y.reshape(-1)).reshape(-1, 3)

    def fit(x):
        DX = None if D2 is None else (D2 @ x.reshape(-1)).reshape(-1, 3)
        return procrustes(x, Y, weight=a, DX=DX, DY=DY, dweight=s if D2 is not None else 0.0, kind=motion)

    def cost_of(x, r, m):
        e = (x - m(Y)).reshape(-1)
        c = r @ r + a * (e @ e)
        if D2 is not None:
            De = D2 @ e
            c += s * (De @ De)
        return c

    rows, cols, vals = constraints.free_basis(nv)
    nfree = int(cols.max(initial=-1)) + 1
    m = fit(x)
    r = residuals(x[None], X[None], layout, w)[0]
    if nfree == 0:  # every coordinate fixed: the constraints are the answer
        return Projection(V=x, motion=m, iterations=0, feature_rms=float(np.sqrt(r @ r / len(r))))
    T = sp.csr_matrix((vals, (rows, cols)), shape=(3 * nv, nfree))
    Q = None if D2 is None else (T.T @ (D2.T @ D2) @ T).tocsr()
    jac = BatchJacobian(layout, nv)
    cost = cost_of(x, r, m)
    # A warm start measures a step's gain against the cost it started from, not the cost left.
    floor = tol * cost if start is not None else 0.0
    mu, it, solver = 1e-6, 0, None
    for it in range(1, max_iter + 1):
        J = jac(x[None], w) @ T
        e = (x - m(Y)).reshape(-1)
        g = J.T @ r + T.T @ (a * e + (0 if D2 is None else s * (D2.T @ (D2 @ e))))
        H = J.T @ J
        if Q is not None:
            H = H + s * Q
        H = H.tocoo()
        solver = solver or BandedSPD(H)
        diag = H.diagonal() + a
        scale = diag.mean()
        while True:
            dy = solver.solve(H, diag + mu * scale, -g)
            if dy is not None:
                xn = constraints.meet(x + (T @ dy).reshape(nv, 3))
                rn = residuals(xn[None], X[None], layout, w)[0]
                cn = cost_of(xn, rn, m)
                if cn <= cost:
                    break
            mu *= 10
            if mu > 1e12:
                break
        if dy is None or cn > cost:
            break
        m = fit(xn)                      # the closed-form best motion: lowers the cost further
        cn = cost_of(xn, rn, m)
        done = cost - cn <= max(tol * cost, floor, 1e-300) or np.abs(dy).max() <= 1e-15 * (1 + np.abs(x).max())
        x, r, cost = xn, rn, cn
        mu = max(mu / 10, 1e-12)
        if done:
            break
    return Projection(V=x, motion=m, iterations=it, feature_rms=float(np.sqrt((r @ r) / len(r))))
