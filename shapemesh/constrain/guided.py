"""The exact projection for every kind: penalty continuation, then a Newton projection onto the constraints.

Minimises, over the vertices ``x``, the auxiliary unknowns ``a`` of the
constraint rows (:class:`~shapemesh.constrain.kinds.Design`: planar faces'
normals and offsets) and the rigid motion ``m`` of the reference ``Y`` ::

    |r(x)|^2 + edges |(|e| - |e|_Y)|^2 + folds |theta - theta_Y|^2
      + anchor |x - m(Y)|^2 + smooth |D2 (x - m(Y))|^2 + hold |P (x - m(Y)) - aim|^2
                                                   (the shape-keeping terms of project, the same weights)
      + close |x - X_ref|^2 + fairness |D2 x|^2    (soft terms)

subject to the linear rows (points, planes: each vertex moves only in the
directions they leave free, as in :func:`~shapemesh.constrain.project.project`)
and the rows ``c(x, a) = 0`` at most quadratic. Two phases:

1. *Penalty continuation* (guided projection's regularised Gauss-Newton):
   damped Gauss-Newton (Levenberg-Marquardt, every step lowers the cost) on
   the energy plus ``rho |c|^2``, ``rho`` raised by 100 per stage from 1 to
   1e6 times the edge term's weight: the shape-keeping terms guide the mesh
   while the constraints tighten.
2. *Newton projection*: minimum-norm corrections ``J dz = -c`` (the
   smallest move, normals weighted by the mean edge so that all unknowns are
   lengths) until the rows hold to round-off. Edge bounds are an active set:
   an edge on or outside a bound gets its row, one inside none.

What is left after the projection is what could not be met: the caller
compares each kind's measure with its tolerance and says "infeasible".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from shapemesh.constrain.distortion import mesh_edges
from shapemesh.constrain.kinds import Design
from shapemesh.constrain.distortion import fold_hinges
from shapemesh.constrain.project import (ANCHOR, EDGES, FOLDS_QUADRATIC, HOLD, TURN_DAMP, Projection, pinned_turn,
                                         second_differences, turn_modes, woodbury_solve)
from shapemesh.constrain.rigid import UP, procrustes, up_vector
from shapemesh.geometry.features import FeatureLayout, compute_features, feature_layout, wrap_angle
from shapemesh.integrate.residuals import BatchJacobian, angle_weights, hinge_terms, residuals
from shapemesh.integrate.sparse import BandedSPD

# Penalty weights of the continuation, against the features' weight 1.
RHOS = (1.0, 1e2, 1e4, 1e6)
# Gauss-Newton steps per penalty stage at most.
STAGE_ITER = 15
STAGE_TOL = 1e-3
# The Newton projection stops when the rows hold to this fraction of the mean edge.
ROUNDOFF = 1e-13
NEWTON_ITER = 30
# The Newton projection gives up when STALL steps have not halved the largest row.
STALL = 5
# The Newton steps' damping, tried in turn, relative to the mean of J J^T's diagonal.
DAMPING = (1e-14, 1e-10, 1e-7, 1e-5, 1e-3, 1e-1, 10.0)
HOLD_BOUNDS = False


class _Basis:
    """The free directions ``T`` (3 nv, f) of the linear rows; a plain selection of coordinates (points and
    axis planes only, the common case) is applied by indexing, not by sparse products."""

    def __init__(self, T: sp.csr_matrix):
        self.T = T.copy()
        self.T.eliminate_zeros()
        c = self.T.tocoo()
        self.sel = None
        if len(c.data) == T.shape[1] and np.all(c.data == 1.0) and len(np.unique(c.row)) == len(c.row):
            sel = np.empty(T.shape[1], np.int64)
            sel[c.col] = c.row
            self.sel = sel

    def right(self, M):
        """``M @ T``."""
        return M.tocsr()[:, self.sel] if self.sel is not None else (M @ self.T).tocsr()

    def both(self, M):
        """``T^T M T``."""
        if self.sel is not None:
            return M.tocsr()[self.sel][:, self.sel]
        return (self.T.T @ M @ self.T).tocsr()

    def left(self, v):
        """``T^T v`` for vectors or dense (3 nv, k) arrays."""
        return v[self.sel] if self.sel is not None else self.T.T @ v

    def lift(self, dy):
        """``T dy``."""
        if self.sel is None:
            return self.T @ dy
        out = np.zeros(self.T.shape[0])
        out[self.sel] = dy
        return out


def face_index(F: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The rows of ``F`` that are ``faces`` (p, 4) (as vertex sets, any winding or first corner)."""
    key = np.sort(np.asarray(F, np.int64), axis=1)
    want = np.sort(np.asarray(faces, np.int64), axis=1)
    nv = int(max(key.max(initial=0), want.max(initial=0))) + 1
    code = lambda k: (k[:, 0] * nv + k[:, 1]) * nv * nv + k[:, 2] * nv + k[:, 3]  # noqa: E731
    return np.flatnonzero(np.isin(code(key), code(want)))


@dataclass
class GuidedProjection(Projection):
    """:class:`~shapemesh.constrain.project.Projection` plus the rows' state.

    Attributes
    ----------
    aux : (p, 4) array
        The planar faces' unit normals and offsets.
    row_residual : float
        The largest |row| after the Newton projection (length units).
    newton_steps : int
    """

    aux: np.ndarray = None
    row_residual: float = 0.0
    newton_steps: int = 0


def project_design(V0: np.ndarray, F: np.ndarray, design: Design, *, target=None, layout: FeatureLayout | None = None,
                   anchor: float = ANCHOR, smooth: float = 0.0, lines=None, start: np.ndarray | None = None,
                   motion: str = "rigid", up=UP, hold: float | None = None, edges: float | None = None,
                   folds: float | None = None, rhos=None, stage_iter: int | None = None, tol: float = 1e-7
                   ) -> GuidedProjection:
    """Meet every constraint of ``design`` exactly, as close as possible to ``V0``'s shape.

    Parameters
    ----------
    V0 : (nv, 3) array
        The reference mesh ``Y``.
    F : (m, 4) int array
    design : Design
        In ``V0``'s frame and numbering.
    target, layout, anchor, smooth, lines, motion, up, hold, edges, folds
        As :func:`~shapemesh.constrain.project.project`'s, the same shape-keeping terms
        (features, the mesh's edges, every fold, a smooth change, the change's own turn held
        relative to what fixed points demand); ``lines`` are needed for ``smooth`` and the
        design's fairness. A planar face's own folds (its diagonal splits) are flat by the
        constraint: their targets are 0, so the shape-keeping terms don't fight it.
    start : (nv, 3) array, optional
        Where to start (a warm start: the previous solution of a drag).
    rhos : sequence of float, optional
        The penalty continuation [default: :data:`RHOS`].
    stage_iter : int, optional
        Gauss-Newton steps per stage at most [default: :data:`STAGE_ITER`].

    Returns
    -------
    GuidedProjection
    """
    layout = layout or feature_layout(F)
    rhos = RHOS if rhos is None else rhos
    stage_iter = STAGE_ITER if stage_iter is None else stage_iter
    Y = np.asarray(V0, dtype=np.float64)
    nv = len(Y)
    X = compute_features(Y, layout) if target is None else np.array(target, float)
    w = angle_weights(X[None], layout)
    flat = face_index(F, design.faces) if len(design.faces) else np.zeros(0, np.int64)
    # A planar face's own hinges: features 2f and 2f + 1 (the layout's first 2 m hinges), folds f and m + f.
    X[layout.n_lengths + np.r_[2 * flat, 2 * flat + 1]] = 0.0
    nfeat = len(X)
    ew = float(EDGES if edges is None else edges)
    Es = mesh_edges(F) if ew else np.zeros((0, 2), np.int64)
    E0 = np.linalg.norm(Y[Es[:, 1]] - Y[Es[:, 0]], axis=1)
    fw = float(FOLDS_QUADRATIC if folds is None else folds)
    Hf = fold_hinges(F)[0] if fw else np.zeros((0, 4), np.int64)
    fscale = np.sqrt(fw) * float(w[0])
    theta0 = hinge_terms(*(Y[Hf[:, k]].T for k in range(4)), grad=False)[0] if fw else np.zeros(0)
    if fw and len(flat):
        theta0[np.r_[flat, len(F) + flat]] = 0.0
    jac = BatchJacobian(layout, nv)

    def resid(x):
        r = [residuals(x[None], X[None], layout, w)[0]]
        if ew:
            r.append(np.sqrt(ew) * (np.linalg.norm(x[Es[:, 1]] - x[Es[:, 0]], axis=1) - E0))
        if fw:
            r.append(fscale * wrap_angle(hinge_terms(*(x[Hf[:, k]].T for k in range(4)), grad=False)[0] - theta0))
        return np.concatenate(r)

    def jacobian(x):
        blocks = [jac(x[None], w)]
        if ew:
            d = x[Es[:, 1]] - x[Es[:, 0]]
            u = np.sqrt(ew) * d / np.linalg.norm(d, axis=1, keepdims=True)
            cols = np.c_[3 * Es[:, [0]] + np.arange(3), 3 * Es[:, [1]] + np.arange(3)]
            blocks.append(sp.csr_matrix((np.c_[-u, u].ravel(), (np.repeat(np.arange(len(Es)), 6), cols.ravel())),
                                        shape=(len(Es), 3 * nv)))
        if fw:
            G = hinge_terms(*(x[Hf[:, k]].T for k in range(4)), grad=True)[1]   # (4 corners, 3, h)
            cols = 3 * Hf.T[:, None, :] + np.arange(3)[None, :, None]
            rows = np.broadcast_to(np.arange(len(Hf)), G.shape)
            blocks.append(sp.csr_matrix(((fscale * G).ravel(), (rows.ravel(), cols.ravel())),
                                        shape=(len(Hf), 3 * nv)))
        return blocks[0] if len(blocks) == 1 else sp.vstack(blocks).tocsr()
    lin = design.linear
    x = lin.meet(Y if start is None else np.asarray(start, float))
    E = mesh_edges(F)  # the mean edge: the unit of every tolerance
    L = float(np.linalg.norm(Y[E[:, 0]] - Y[E[:, 1]], axis=1).mean())
    a_w, s_w, f_w, c_w = float(anchor), float(smooth), float(design.fairness), float(design.close_weight)
    D2 = second_differences(lines, nv) if lines is not None and len(lines) and (s_w or f_w) else None
    DTD = None if D2 is None else (D2.T @ D2).tocsr()
    DY = None if D2 is None else (D2 @ Y.reshape(-1)).reshape(-1, 3)
    ref = None if design.close_to is None else np.asarray(design.close_to, float).reshape(-1)

    up = up_vector(up)
    b_w = float(HOLD if hold is None else hold)

    def fit(x):
        DX = None if D2 is None else (D2 @ x.reshape(-1)).reshape(-1, 3)
        return procrustes(x, Y, weight=a_w, DX=DX, DY=DY, dweight=s_w if D2 is not None else 0.0, kind=motion,
                          up=up)

    # The fixed points (vertices whose rows fix all three coordinates): the turn they demand is
    # theirs, not a free motion, so the change's turn is held relative to it (as in project).
    pv, A, bA, _ = lin.by_vertex()
    full = (np.linalg.svd(A, compute_uv=False)[:, -1] > 1e-9 if len(pv) and A.shape[1] >= 3
            else np.zeros(len(pv), bool))
    pins = pv[full]
    pin_at = np.einsum("mck,mk->mc", np.linalg.pinv(A[full]), bA[full]) if full.any() else np.zeros((0, 3))

    def turns(m):
        """(P, weight, aim): the turns, their weights, and the held turns the fixed points demand."""
        Z = m(Y)
        P, wt, held_turn = turn_modes(Z, motion, up, hold=b_w, damp=TURN_DAMP * max(1.0, ew))
        R = pinned_turn(Z[pins], pin_at)
        c = Z[pins].mean(0) if len(pins) else Z.mean(0)
        aim = np.where(held_turn, P.T @ ((Z - c) @ R.T + c - Z).reshape(-1), 0.0)
        return P, wt, aim

    def energy(x, r, m, P):
        e = (x - m(Y)).reshape(-1)
        Pe = P[0].T @ e - P[2]
        c = r @ r + a_w * (e @ e) + P[1] @ (Pe * Pe)
        if D2 is not None:
            if s_w:
                De = D2 @ e
                c += s_w * (De @ De)
            if f_w:
                Dx = D2 @ x.reshape(-1)
                c += f_w * (Dx @ Dx)
        if c_w:
            d = x.reshape(-1) - ref
            c += c_w * (d @ d)
        return c

    rows, cols, vals = lin.free_basis(nv)
    nfree = int(cols.max(initial=-1)) + 1
    T = _Basis(sp.csr_matrix((vals, (rows, cols)), shape=(3 * nv, nfree)))
    aux, origin = design.initial_aux(x) if len(design.faces) else (np.zeros((0, 4)), np.zeros((0, 3)))
    naux = aux.size
    # Normals are dimensionless: scaled by the mean edge in the metric, every unknown is a length.
    metric = np.r_[np.ones(nfree), np.tile([L * L, L * L, L * L, 1.0], len(aux))]
    m = fit(x)
    P = turns(m)
    r = resid(x)

    held = None

    def constraint_rows(x, aux, jacobian=True):
        c, Jx, Ja = design.rows(x, aux, L, origin=origin, held=held, jacobian=jacobian)
        if not jacobian:
            return c, None, None
        return c, T.right(Jx), Ja

    def step(x, aux, dz):
        xn = lin.meet(x + T.lift(dz[:nfree]).reshape(nv, 3))
        an = aux + dz[nfree:].reshape(aux.shape) if naux else aux
        return xn, an

    it = 0
    if nfree + naux:
        Hs = a_w * sp.identity(3 * nv, format="csr")
        if DTD is not None:
            Hs = Hs + (s_w + f_w) * DTD
        if c_w:
            Hs = Hs + c_w * sp.identity(3 * nv, format="csr")
        Hs = T.both(Hs)
        solver = None
        p = len(aux)
        # Per face, the vertex-coordinate pairs of its Schur block (p, 4, 4, 3, 3), and each face corner's
        # coordinates (p, 4, 3).
        fc = 3 * design.faces[:, :, None] + np.arange(3)                               # (p, 4, 3)
        sch_r = np.broadcast_to(fc[:, :, None, :, None], (p, 4, 4, 3, 3)).reshape(-1)
        sch_c = np.broadcast_to(fc[:, None, :, None, :], (p, 4, 4, 3, 3)).reshape(-1)
        face_coord = fc.reshape(-1)
        # The penalty measured against the stiffest shape term (the edges'), so that it leads in the end.
        stiff = max(1.0, ew)
        for k_rho, rho in enumerate(stiff * np.asarray(rhos, float)):
            # The stages before the last only lead the way: a loose stop (STAGE_TOL) is enough there.
            stop = tol if k_rho == len(rhos) - 1 else max(tol, STAGE_TOL)
            c, Jcx, Jca = constraint_rows(x, aux)
            cost = energy(x, r, m, P) + rho * (c @ c)
            mu = 1e-6
            for _ in range(stage_iter):
                it += 1
                J = T.right(jacobian(x))
                e = (x - m(Y)).reshape(-1)
                gx = a_w * e + P[0] @ (P[1] * (P[0].T @ e - P[2]))
                U = T.left(P[0])         # the turns' low-rank part of the Hessian: U diag(P[1]) U^T
                if D2 is not None:
                    if s_w:
                        gx = gx + s_w * (DTD @ e)
                    if f_w:
                        gx = gx + f_w * (DTD @ x.reshape(-1))
                if c_w:
                    gx = gx + c_w * (x.reshape(-1) - ref)
                gv = J.T @ r + T.left(gx) + rho * (Jcx.T @ c)
                ga = rho * (Jca.T @ c)
                Hx = (J.T @ J + Hs + rho * (Jcx.T @ Jcx)).tocsr()
                # The auxiliary unknowns (a face's normal and offset) meet only their own face's rows:
                # their block is 4 x 4 per face, eliminated exactly (a Schur complement), so the
                # banded solve sees the vertices alone.
                # Face f's block, in closed form: its four rows (v_k, -1) and its unit row (L n, 0).
                q = np.concatenate([x[design.faces] - origin[:, None], -np.ones((p, 4, 1))], 2)  # (p, 4, 4)
                nl = np.concatenate([L * aux[:, :3], np.zeros((p, 1))], 1)             # (p, 4)
                Baa = rho * (np.einsum("pki,pkj->pij", q, q) + nl[:, :, None] * nl[:, None, :])
                # Levenberg-Marquardt damping blind to the frame: one scale for the vertices (the mean
                # of their curvatures), and per face one for its normal (its block's trace) and one
                # for its offset, so that a turned or moved mesh takes the same steps.
                dxd = Hx.diagonal()
                sv = float(dxd.mean()) if len(dxd) else 1.0
                sa = np.c_[np.repeat(np.einsum("pii->p", Baa[:, :3, :3])[:, None] / 3, 3, 1), Baa[:, 3, 3]]
                accepted = False
                while mu <= 1e12:
                    Bd = Baa + (mu * sa)[:, :, None] * np.eye(4)
                    Binv = np.linalg.inv(Bd) if p else Baa
                    # The coupling of face f's vertex v_k and its unknowns is rho n_f (q_k, -1)^T,
                    # so the Schur complement adds rho^2 (q_k^T Binv_f q_l) n_f n_f^T to the
                    # block of vertices (v_k, v_l): assembled in closed form, per face.
                    if p:
                        G = np.einsum("pki,pij,plj->pkl", q, Binv, q)                  # (p, 4, 4)
                        nn = aux[:, :3, None] * aux[:, None, :3]                       # (p, 3, 3)
                        blocks = (rho * rho) * G[:, :, :, None, None] * nn[:, None, None]
                        Sc = T.both(sp.csr_matrix((blocks.reshape(-1), (sch_r, sch_c)), shape=(3 * nv, 3 * nv)))
                        S = (Hx - Sc).tocoo()
                        y = np.einsum("pij,pj->pi", Binv, ga.reshape(p, 4))            # Binv ga, per face
                        Wga = T.left(np.bincount(
                            face_coord, (rho * np.einsum("pki,pi->pk", q, y)[:, :, None]
                                         * aux[:, None, :3]).reshape(-1), 3 * nv))
                    else:
                        S, Wga = Hx.tocoo(), 0.0
                    solver = solver or BandedSPD(S)
                    dv = woodbury_solve(solver, S, S.diagonal() + mu * sv, -gv + Wga, U, P[1])
                    if dv is None:  # not positive definite: more damping
                        mu *= 10
                        continue
                    if p:
                        dvf = T.lift(dv).reshape(nv, 3)[design.faces]                    # (p, 4, 3)
                        coupled = rho * np.einsum("pki,pk->pi", q, np.einsum("pkc,pc->pk", dvf, aux[:, :3]))
                        da = np.einsum("pij,pj->pi", Binv, -ga.reshape(p, 4) - coupled).reshape(-1)
                    else:
                        da = np.zeros(0)
                    dz = np.r_[dv, da]
                    xn, an = step(x, aux, dz)
                    rn = resid(xn)
                    cn_rows, _, _ = constraint_rows(xn, an, jacobian=False)
                    cn = energy(xn, rn, m, P) + rho * (cn_rows @ cn_rows)
                    if np.isfinite(cn) and cn <= cost:
                        accepted = True
                        break
                    mu *= 10
                if not accepted:
                    break
                # The closed-form best motion lowers the pulls further; it does not see the turns'
                # term, which depends on it, so it is kept only where the energy falls.
                m2 = fit(xn)
                P2 = turns(m2)
                if energy(xn, rn, m2, P2) <= energy(xn, rn, m, P):
                    m, P = m2, P2
                done = (cost - cn <= stop * max(cost, 1e-300)
                        or np.abs(dz).max() <= 1e-15 * (1 + np.abs(x).max()))
                x, aux, r = xn, an, rn
                c, Jcx, Jca = constraint_rows(x, aux)
                cost = energy(x, r, m, P) + rho * (c @ c)
                mu = max(mu / 10, 1e-12)
                if done:
                    break
    # Newton projection: minimum-norm corrections onto c = 0. An edge that meets a bound keeps its
    # row from then on (held on that bound), so the active set only grows and cannot cycle.
    if len(design.edges) and HOLD_BOUNDS:
        held = design.bound_side(x)
    c, Jcx, Jca = constraint_rows(x, aux)
    Jc = sp.hstack([Jcx, Jca]).tocsr()
    steps = 0
    best = (np.abs(c).max(initial=0.0), x, aux)
    history = [best[0]]
    while len(c) and np.abs(c).max() > ROUNDOFF * L and steps < NEWTON_ITER and Jc.shape[1]:
        steps += 1
        Jm = Jc @ sp.diags(1 / metric)
        A0 = (Jm @ Jc.T).tocsc()
        base = float(A0.diagonal().mean()) or 1.0
        before, held0 = c @ c, held
        # Damped where the rows are nearly dependent (a taut chain of edges): the undamped
        # minimum-norm step first, more damping only if it does not lower |c|.
        for delta in DAMPING:
            try:
                lam = sla.splu(A0 + sp.diags(np.full(A0.shape[0], delta * base)),
                               permc_spec="MMD_AT_PLUS_A").solve(c)
            except RuntimeError:
                continue
            xn, an = step(x, aux, -(Jm.T @ lam))
            if held0 is not None:
                held = np.where(held0 != 0, held0, design.bound_side(xn))
            cn, Jcx, Jca = constraint_rows(xn, an)
            if cn @ cn < before:
                break
            held = held0
        else:
            break                        # no step lowers |c|: the rows contradict each other
        x, aux, c = xn, an, cn
        Jc = sp.hstack([Jcx, Jca]).tocsr()
        top = np.abs(c).max(initial=0.0)
        if top < best[0]:
            best = (top, x, aux)
        history.append(top)
        if len(history) > STALL and history[-1] > 0.5 * history[-1 - STALL]:
            break                        # creeping: rows that meet only in the limit, or not at all
    top, x, aux = best
    r = resid(x)[:nfeat]
    m = fit(x)
    return GuidedProjection(V=x, motion=m, iterations=it, feature_rms=float(np.sqrt((r @ r) / len(r))), aux=aux,
                            row_residual=float(top), newton_steps=steps)
