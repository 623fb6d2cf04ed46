"""Exploring under constraints: K feasible alternatives around a design.

A design constrained by :func:`~shapemesh.constrain.pipeline.constrain_mesh`
(its every hard kind met) is the centre ``x0``. Alternatives come from
*directions* stepped away from it, each step *projected* back onto the
constraints, and the K of them that lie farthest apart chosen:

directions
    ``tangent`` (no model; Yang et al. 2011 in spirit): the directions of
    least change of the projection's shape-keeping energy (lengths and angles,
    the mesh's edges, every fold, a smooth change, :func:`shape_hessian`)
    inside the null space of the constraints' Jacobian at ``x0``: the
    smallest eigenpairs of its Gauss-Newton Hessian ``H`` restricted to that
    null space, the free motions taken out. Points and planes are met by the
    free basis ``T`` (each vertex moves only in the directions they leave
    free); a planar face's normal and offset are eliminated per face (the
    left null vector of their 5 x 4 block), which leaves one linearised
    planarity row per face; edge bounds on or beyond their bound, curves and
    mirror pairs are rows as they are. The null space of the stacked rows
    (dense SVD: a few hundred unknowns at 16 x 16) and the small symmetric
    eigenproblem on it give directions orthonormal in the vertices'
    Euclidean metric.
    ``data`` / ``jacobian``: the learned space's (:func:`shapemesh.shape_space.latent_steps`),
    each step decoded and integrated.

projection
    each stepped (or decoded) mesh ``Y`` is projected onto the constraints
    in the energy's metric: ``min (x - Y)^T H (x - Y)`` subject to every row,
    by chord Newton steps on the KKT system at ``x0`` (one sparse
    factorisation, every candidate a back-substitution), finished by the
    exact Newton projection of :func:`~shapemesh.constrain.guided.project_design`
    (the rows' own Jacobians, the edge bounds' active set of the result; its minimum-norm steps), so
    every output holds to the tolerances of ``constrain``.

choice
    many random unit combinations of the first directions at a few step
    sizes; those that fail (a kind left unmet) or stretch an edge beyond
    ``max_stretch`` against the design are dropped, and K chosen by
    farthest-point sampling on the RMS vertex distance after rigid alignment
    (starting from the design itself: the first is the candidate farthest
    from it). Every random choice takes the seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from shapemesh.constrain.distortion import distortion, fold_hinges, mesh_edges
from shapemesh.constrain.guided import NEWTON_ITER, ROUNDOFF
from shapemesh.constrain.kinds import Design
from shapemesh.constrain.project import ANCHOR, EDGES, FOLDS_QUADRATIC, SMOOTH, second_differences
from shapemesh.constrain.rigid import MOTION
from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import compute_features, dihedral_angles, feature_layout
from shapemesh.integrate.residuals import BatchJacobian, angle_weights, hinge_terms
from shapemesh.mesh.grid import grid_faces, line_triples
from shapemesh.mesh.topology import GridMap

BASES = ("tangent", "data", "jacobian")
# Candidates turning a hinge by more than this (degrees) against the design are dropped (constrain's --max-fold).
MAX_FOLD = 20.0
# Step sizes of the tangent basis: the stretch of the straight step (the largest edge-length ratio, or its
# inverse, to the design), so steps of every direction go equally far in distortion.
TANGENT_STEPS = (1.02, 1.05, 1.1, 1.2)
# Step sizes of the learned bases: in units of each latent direction's scale (the data's standard deviations
# for 'data'; 5% of the grid's side of vertex motion, to first order, for 'jacobian').
LATENT_STEPS = (0.25, 0.5, 1.0, 2.0)
# Chord iterations of the projection at most; the exact Newton finish follows. The chord converges only
# linearly: on 16x16 with every face planar, stopping it at 1e-3 of the mean edge (at most 10 steps) and
# letting Newton go on took 2.3 s for 32 candidates where 1e-7 (40 steps) took 3.1 s and failed 6 of them.
CHORD_ITER = 10
# The chord stops at this fraction of the mean edge; the exact Newton finish goes on to round-off.
CHORD_TOL = 1e-3
# A singular value of the stacked rows below this fraction of the largest counts as zero (the null space).
RANK = 1e-10
# The normals' and offsets' weight in the projection's metric (against the vertices' energy Hessian).
AUX_METRIC = 1e-6


def motion_fields(x: np.ndarray, motion: str, up: np.ndarray) -> np.ndarray:
    """The infinitesimal motions free under ``motion``, as vertex fields (3 nv, r).

    'rigid': three translations and three rotations about the centroid; 'upright': three translations and the
    turn about ``up``; 'translation': three; 'none': none.
    """
    nv = len(x)
    c = x - x.mean(0)
    trans = [np.tile(e, nv) for e in np.eye(3)]
    if motion == "rigid":
        rot = [np.cross(e, c).reshape(-1) for e in np.eye(3)]
    elif motion == "upright":
        rot = [np.cross(up, c).reshape(-1)]
    else:
        rot = []
    fields = [] if motion == "none" else trans + rot
    return np.stack(fields, 1) if fields else np.zeros((3 * nv, 0))


def free_map(design: Design, nv: int) -> sp.csr_matrix:
    """``T`` (3 nv, f): the directions the points and planes leave free (orthonormal columns)."""
    rows, cols, vals = design.linear.free_basis(nv)
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * nv, int(cols.max(initial=-1)) + 1))


def fixed_rows(design: Design, x0: np.ndarray, length: float) -> Design:
    """``design`` with its edge bounds' active set frozen at ``x0``: edges on (or beyond) a bound there keep it as
    an equality, the others none. So the rows are the same set at every point (a chord method needs that)."""
    if not len(design.edges):
        return design
    e = np.linalg.norm(x0[design.edges[:, 0]] - x0[design.edges[:, 1]], axis=1)
    tol = 1e-9 * length
    up, down = e >= design.hi - tol, (e <= design.lo + tol) & (design.lo > 0)
    act = up | down
    b = np.where(up, design.hi, design.lo)[act]
    return replace(design, edges=design.edges[act], lo=b, hi=b)


def face_planes(design: Design, x: np.ndarray, origin: np.ndarray | None = None):
    """The planar faces' best-fit planes at ``x``: (aux (p, 4): unit normal and offset from ``origin``; origin
    (p, 3), by default the faces' centroids at ``x``)."""
    if not len(design.faces):
        return np.zeros((0, 4)), np.zeros((0, 3))
    aux, c = design.initial_aux(x)
    if origin is None:
        return aux, c
    aux[:, 3] = np.einsum("pc,pc->p", aux[:, :3], c - origin)
    return aux, origin


def reduced_rows(design: Design, x0: np.ndarray, length: float) -> np.ndarray:
    """The constraints' Jacobian at ``x0`` in the vertices alone (k, 3 nv), dense.

    A planar face's four rows ``n . v_i - d`` and its unit row ``|n|^2`` share the face's normal and offset;
    the left null vector ``w`` of their (5, 4) block in those unknowns gives the one combination free of them:
    the linearised planarity of the face, ``sum_i w_i n . dv_i = 0``. Every other row (active edge bounds,
    curves, mirror pairs) is a row in the vertices already. Points and planes are not here: the free basis
    :func:`free_map` meets them.
    """
    d = fixed_rows(design, x0, length)
    p = len(d.faces)
    aux, origin = face_planes(d, x0)
    _, Jx, Ja = d.rows(x0, aux, length, origin=origin)
    Jx = Jx.toarray()
    if not p:
        return Jx
    Q = x0[d.faces] - origin[:, None]                                    # (p, 4, 3)
    blk = np.zeros((p, 5, 4))
    blk[:, :4, :3], blk[:, :4, 3] = Q, -1.0
    blk[:, 4, :3] = length * aux[:, :3]
    U, _, _ = np.linalg.svd(blk)                                         # (p, 5, 5)
    w = U[:, :, 4]                                                       # the left null vector of each block
    rows = np.zeros((p, Jx.shape[1]))
    for k in range(4):  # four corners, each a vectorised scatter over faces
        cols = 3 * d.faces[:, k, None] + np.arange(3)
        np.add.at(rows, (np.arange(p)[:, None], cols), w[:, k, None] * aux[:, :3])
    return np.concatenate([rows, Jx[5 * p:]])


def shape_hessian(x0: np.ndarray, F: np.ndarray, grid: GridMap, *, smooth: float = SMOOTH,
                  anchor: float = ANCHOR, edges: float = EDGES, folds: float = FOLDS_QUADRATIC) -> sp.csr_matrix:
    """The projection's shape-keeping energy's Gauss-Newton Hessian at ``x0`` (3 nv, 3 nv), sparse::

        J_r^T J_r + edges J_e^T J_e + folds w^2 J_f^T J_f + smooth D2^T D2 + anchor I

    ``r`` the length and angle residuals (weighted as the projection weighs them), ``e`` the mesh's edge
    lengths, ``f`` every fold (both diagonal splits of each quad, every edge between two quads), ``D2`` the
    second differences along grid lines: the terms of :func:`~shapemesh.constrain.guided.project_design`."""
    nv = len(x0)
    layout = feature_layout(F)
    X = compute_features(x0, layout)
    w = angle_weights(X[None], layout)
    blocks = [BatchJacobian(layout, nv)(x0[None], w)]
    if edges:
        Es = mesh_edges(F)
        d = x0[Es[:, 1]] - x0[Es[:, 0]]
        u = np.sqrt(edges) * d / np.linalg.norm(d, axis=1, keepdims=True)
        cols = np.c_[3 * Es[:, [0]] + np.arange(3), 3 * Es[:, [1]] + np.arange(3)]
        blocks.append(sp.csr_matrix((np.c_[-u, u].ravel(), (np.repeat(np.arange(len(Es)), 6), cols.ravel())),
                                    shape=(len(Es), 3 * nv)))
    if folds:
        Hf = fold_hinges(F)[0]
        G = hinge_terms(*(x0[Hf[:, k]].T for k in range(4)), grad=True)[1]      # (4 corners, 3, h)
        cols = 3 * Hf.T[:, None, :] + np.arange(3)[None, :, None]
        rows = np.broadcast_to(np.arange(len(Hf)), G.shape)
        blocks.append(sp.csr_matrix(((np.sqrt(folds) * float(w[0]) * G).ravel(), (rows.ravel(), cols.ravel())),
                                    shape=(len(Hf), 3 * nv)))
    J = sp.vstack(blocks).tocsr()
    H = (J.T @ J).tocsr() + anchor * sp.identity(3 * nv, format="csr")
    if smooth:
        D2 = second_differences(grid.perm[line_triples(grid.size)], nv)
        H = H + smooth * (D2.T @ D2)
    return H.tocsr()


@dataclass
class TangentSpace:
    """The least-energy feasible directions at a design.

    Attributes
    ----------
    directions : (k, nv, 3) array
        Orthonormal (Euclidean, over all coordinates), each in the null space of the linearised constraints,
        none a free motion; signs chosen so each rises along ``up`` on average (so a renumbered or moved
        design gives the same).
    eigenvalues : (k,) array
        The energy's curvature along each (ascending).
    dimension : int
        The null space's dimension (free motions taken out).
    removed_motions : int
        How many free motions lay in it and were taken out.
    """

    directions: np.ndarray
    eigenvalues: np.ndarray
    dimension: int
    removed_motions: int


def tangent_space(x0: np.ndarray, F: np.ndarray, design: Design, grid: GridMap, k: int, *, smooth: float = SMOOTH,
                  anchor: float = ANCHOR, motion: str = MOTION, up=(0.0, 0.0, 1.0)) -> TangentSpace:
    """The ``k`` directions of least shape-energy change that keep the linearised constraints at ``x0``.

    Parameters
    ----------
    x0 : (nv, 3) array
        The design, meeting ``design``'s hard constraints.
    F : (m, 4) int array, design : Design, grid : GridMap
    k : int
        How many directions (at most the null space's dimension).
    smooth, anchor : float
        The energy's weights (the projection's).
    motion : str
        The free motions (:func:`motion_fields`), taken out of the null space.
    up : (3,) array
        The up direction (for the signs).

    Returns
    -------
    TangentSpace
    """
    x0 = np.asarray(x0, float)
    nv = len(x0)
    up = np.asarray(up, float)
    E = mesh_edges(F)
    L = float(np.linalg.norm(x0[E[:, 0]] - x0[E[:, 1]], axis=1).mean())
    T = free_map(design, nv)
    Td = T.toarray()
    G = reduced_rows(design, x0, L) @ Td if T.shape[1] else np.zeros((0, 0))
    if G.shape[0]:
        _, s, Vt = np.linalg.svd(G, full_matrices=True)
        rank = int((s > RANK * max(s[0], 1e-300)).sum())
        N = Vt[rank:].T                                                  # (f, dim) orthonormal
    else:
        N = np.eye(T.shape[1])
    removed = 0
    B = motion_fields(x0, motion, up)
    if N.shape[1] and B.shape[1]:
        Qb, _ = np.linalg.qr(B)
        C = (Td @ N).T @ Qb                                              # the motions' parts in the null space
        U, s, _ = np.linalg.svd(C, full_matrices=False)
        inside = U[:, s > 1 - 1e-8]                                      # whole motions lying in it
        removed = inside.shape[1]
        if removed:
            P = sl.null_space(inside.T)                                  # the rest of the null space
            N = N @ P
    dim = N.shape[1]
    if dim == 0:
        raise ShapemeshError("the constraints leave the design no freedom but rigid motions: nothing to explore")
    if k > dim:
        k = dim
    H = shape_hessian(x0, F, grid, smooth=smooth, anchor=anchor)
    HN = (T.T @ H @ T) @ N
    w, Y = np.linalg.eigh(N.T @ HN)                                      # ascending
    D = (Td @ (N @ Y[:, :k])).T.reshape(k, nv, 3)
    rise = D @ up
    sign = np.sign(rise.sum(1) + 1e-9 * np.sign((rise ** 3).sum(1)))
    D *= np.where(sign == 0, 1.0, sign)[:, None, None]
    return TangentSpace(directions=D, eigenvalues=w[:k], dimension=dim, removed_motions=removed)


class Projector:
    """Projects meshes onto a design's constraints in the shape energy's metric (chord Newton on the KKT
    system at ``x0``, one factorisation), finished exactly by the Newton projection of ``project_design``.

    Parameters
    ----------
    x0 : (nv, 3) array
        The design (meeting every hard constraint).
    F, design, grid
    smooth, anchor : float
        The metric's energy (:func:`shape_hessian`).
    """

    def __init__(self, x0, F, design: Design, grid: GridMap, *, smooth: float = SMOOTH, anchor: float = ANCHOR):
        self.x0 = np.asarray(x0, float)
        self.F, self.design, self.grid = F, design, grid
        nv = len(self.x0)
        E = mesh_edges(F)
        self.L = float(np.linalg.norm(self.x0[E[:, 0]] - self.x0[E[:, 1]], axis=1).mean())
        self.fixed = fixed_rows(design, self.x0, self.L)
        self.T = free_map(design, nv)
        self.p = len(design.faces)
        # Offsets measured from the faces' centroids at the design: the same frame for every candidate.
        aux, self.origin = face_planes(design, self.x0)
        c, Jx, Ja = self.fixed.rows(self.x0, aux, self.L, origin=self.origin)
        self.k = len(c)
        self.H = shape_hessian(self.x0, F, grid, smooth=smooth, anchor=anchor)
        self.TH = (self.T.T @ self.H).tocsr()          # the pull's gradient: T^T H (x - Y), every coordinate
        H = (self.TH @ self.T).tocsr()
        f, na = self.T.shape[1], 4 * self.p
        self.f, self.na = f, na
        A = sp.hstack([Jx @ self.T, Ja]).tocsr() if self.k else sp.csr_matrix((0, f + na))
        scale = float(H.diagonal().mean()) if f else 1.0
        Ma = sp.identity(na, format="csr") * (AUX_METRIC * scale * self.L ** 2)
        K = sp.bmat([[H, None, A[:, :f].T], [None, Ma, A[:, f:].T], [A[:, :f], A[:, f:], None]], format="csc")
        # A tiny negative shift on the multipliers' block: rows that repeat one another (a vertex on two
        # curves) keep the factorisation regular and change nothing else.
        K = K - sp.block_diag([sp.csr_matrix((f + na, f + na)), 1e-12 * scale * sp.identity(self.k)], format="csc")
        self.lu = sla.splu(K) if K.shape[0] else None

    def project(self, Y: np.ndarray, chord_iter: int = CHORD_ITER, finish: bool = True):
        """Project meshes ``Y`` (N, nv, 3); returns the projections (N, nv, 3) and each one's largest row
        residual over the mean edge (N,) after the exact finish (the tolerance of ``constrain`` is 1e-9; NaN
        where the projection diverged: the step went too far for the constraints). With ``finish`` False: the
        chord's projections, NaN where it diverged, the planar faces' planes (a list) for :meth:`finish`, and
        whether the chord came within :data:`CHORD_TOL` of the rows (N,)."""
        Y = np.asarray(Y, float)
        lin, nv = self.design.linear, len(self.x0)
        X = np.stack([lin.meet(y) for y in Y]) if len(Y) else np.zeros((0, nv, 3))
        aux = [face_planes(self.design, x, self.origin)[0] for x in X]
        ok = np.ones(len(Y), bool)
        near = np.zeros(len(Y), bool)   # the chord came within CHORD_TOL of the rows
        if self.lu is not None:
            f, na = self.f, self.na
            active = np.ones(len(Y), bool)
            first = None
            for it in range(chord_iter):
                idx = np.flatnonzero(active)
                if not len(idx):
                    break
                C = np.stack([self.fixed.rows(X[i], aux[i], self.L, origin=self.origin, jacobian=False)[0]
                              for i in idx])                                                          # (n, k)
                top = np.abs(C).max(1, initial=0.0)
                if first is None:
                    first = np.maximum(top, self.L)
                # Done at round-off; diverging (a step too far for a chord on these rows): left to fail.
                bad = ~np.isfinite(top) | (top > 10 * first[idx])
                ok[idx[bad]] = False
                # The pull is quadratic: after the first step only the rows' curvature is left to iterate on,
                # down to where the exact Newton finish takes over.
                done = ((top <= CHORD_TOL * self.L) & (it > 0)) | bad
                G = np.stack([self.TH @ (X[i] - Y[i]).reshape(-1) for i in idx])                         # (n, f)
                rhs = np.concatenate([-G.T, np.zeros((na, len(idx))), -C.T])
                rhs[:, bad] = 0.0
                dz = self.lu.solve(rhs)
                for j, i in enumerate(idx):
                    if bad[j]:
                        continue
                    X[i] = X[i] + (self.T @ dz[:f, j]).reshape(nv, 3)   # along the free basis: points and planes hold
                    if self.p:
                        aux[i] = aux[i] + dz[f:f + na, j].reshape(-1, 4)
                active[idx[done]] = False
                near[idx[done & ~bad]] = True
        else:
            near[:] = True
        if not finish:
            X[~ok] = np.nan
            return (np.stack([lin.meet(x) for x in X]) if len(X) else X), aux, near
        out, res = np.full_like(X, np.nan), np.full(len(X), np.nan)
        for i, x in enumerate(X):
            if ok[i] and np.isfinite(x).all():
                out[i], res[i] = self.finish(lin.meet(x), aux[i])
        return out, res

    def finish(self, x: np.ndarray, aux: np.ndarray) -> tuple[np.ndarray, float]:
        """The exact Newton projection from ``x`` (the design's own rows and active set): minimum-norm
        corrections (the normals weighted by the mean edge, as in
        :func:`~shapemesh.constrain.guided.project_design`) until the rows hold to round-off.
        Returns (x, the largest row over the mean edge)."""
        if not self.design.nonlinear:
            return x, 0.0
        nv, f, L = len(x), self.f, self.L
        metric = np.r_[np.ones(f), np.tile([L * L, L * L, L * L, 1.0], self.p)]
        best = (np.inf, x, aux)
        des = self.design
        sticky = np.zeros(len(des.edges), bool)
        for step in range(NEWTON_ITER + 1):
            if len(des.edges):
                # Edge bounds as a growing active set: an edge that reaches (or nearly reaches) a bound keeps
                # an equality row on it from then on, so the set cannot flip back and forth between steps.
                e = np.linalg.norm(x[des.edges[:, 0]] - x[des.edges[:, 1]], axis=1)
                up = e >= des.hi * (1 - 1e-9)
                down = (e <= des.lo * (1 + 1e-9)) & (des.lo > 0)
                sticky |= up | down
                b = np.where(np.abs(e - des.hi) <= np.abs(e - des.lo), des.hi, des.lo)[sticky]
                rows_of = replace(des, edges=des.edges[sticky], lo=b, hi=b)
            else:
                rows_of = des
            c, Jx, Ja = rows_of.rows(x, aux, L, origin=self.origin)
            top = float(np.abs(c).max(initial=0.0))
            if top < best[0]:
                best = (top, x, aux)
            elif step > 5 and top > 0.5 * best[0]:
                break  # no longer converging: the rows contradict each other here
            if top <= ROUNDOFF * L or step == NEWTON_ITER:
                break
            J = sp.hstack([Jx @ self.T, Ja]).tocsr()
            Jm = J @ sp.diags(1 / metric)
            A = (Jm @ J.T).tocsc()
            A = A + sp.diags(np.full(A.shape[0], 1e-14 * (float(A.diagonal().mean()) or 1.0)))
            try:
                lam = sla.splu(A, permc_spec="MMD_AT_PLUS_A").solve(c)
            except RuntimeError:
                break
            dz = -(Jm.T @ lam)
            x = self.design.linear.meet(x + (self.T @ dz[:f]).reshape(nv, 3))
            if self.p:
                aux = aux + dz[f:].reshape(-1, 4)
        _, x, aux = best
        c = des.rows(x, aux, L, origin=self.origin, jacobian=False)[0]  # the design's own rows: bounds as they are
        return x, float(np.abs(c).max(initial=0.0)) / L


def own_diagonal(x: np.ndarray) -> float:
    """The bounding-box diagonal of ``x`` in its own principal axes: blind to where the mesh lies and how it is
    turned (a box in the file's axes grows and shrinks as the mesh turns)."""
    c = x - x.mean(0)
    _, _, Vt = np.linalg.svd(c, full_matrices=False)
    p = c @ Vt.T
    return float(np.linalg.norm(p.max(0) - p.min(0)))


def pairwise_distance(W: np.ndarray, diag: float) -> np.ndarray:
    """(N, N) RMS vertex distances after the best rigid alignment, over ``diag`` (symmetrised)."""
    n = len(W)
    i, j = np.triu_indices(n, 1)
    A = kabsch(W[i], W[j])
    d = np.sqrt(((A - W[j]) ** 2).sum(-1).mean(-1)) / diag
    out = np.zeros((n, n))
    out[i, j] = out[j, i] = d
    return out


def farthest_points(Wc: np.ndarray, x0: np.ndarray, k: int, diag: float) -> tuple[list[int], np.ndarray]:
    """Farthest-point sampling of ``k`` of the meshes ``Wc`` (N, nv, 3), starting from ``x0`` (not chosen).

    Returns the chosen indices in order, and the (N, N) distance matrix (over ``diag``). Ties go to the lower
    index (the candidates' own order, seeded)."""
    D = pairwise_distance(np.concatenate([x0[None], Wc]), diag)
    near = D[0, 1:].copy()
    chosen: list[int] = []
    for _ in range(min(k, len(Wc))):
        c = int(np.argmax(near))
        chosen.append(c)
        near = np.minimum(near, D[c + 1, 1:])
        near[chosen] = -1.0
    return chosen, D[1:, 1:]


@dataclass
class Candidates:
    """Stepped meshes before projection, and what they came from."""

    Y: np.ndarray            # (N, nv, 3) in the design's frame and numbering
    coefficients: np.ndarray  # (N, m) the unit combination of the directions
    step: np.ndarray          # (N,) its step size


def random_combinations(rng: np.random.Generator, m: int, steps, per_step: int) -> tuple[np.ndarray, np.ndarray]:
    """``per_step`` random unit combinations of ``m`` directions at each step size: (N, m), (N,)."""
    c = rng.standard_normal((len(steps) * per_step, m))
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    return c, np.repeat(np.asarray(steps, float), per_step)


def step_to_stretch(x0: np.ndarray, F: np.ndarray, D: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Per direction ``D[n]`` (N, nv, 3) the step ``t`` at which the straight step ``x0 + t D[n]`` first stretches
    or shrinks an edge by the factor ``s[n]`` (exactly: the least positive root over the edges of
    ``|e + t de| = s |e|`` and ``= |e| / s``). Low-energy directions keep lengths to first order, so a
    first-order rule would step them far too long."""
    E = mesh_edges(F)
    e = x0[E[:, 1]] - x0[E[:, 0]]                                         # (e, 3)
    de = D[:, E[:, 1]] - D[:, E[:, 0]]                                    # (N, e, 3)
    a = np.einsum("nec,nec->ne", de, de)
    b = np.einsum("ec,nec->ne", e, de)
    ee = np.einsum("ec,ec->e", e, e)
    s = np.asarray(s, float)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        grow = (-b + np.sqrt(b * b + a * (s * s - 1) * ee)) / a               # the positive root: always real
        c = (1 - 1 / (s * s)) * ee
        disc = b * b - a * c
        shrink = np.where((disc >= 0) & (b < 0), (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
    t = np.minimum(np.where(a > 0, grow, np.inf), np.where(a > 0, shrink, np.inf)).min(1)
    return np.where(np.isfinite(t), t, 0.0)


def tangent_candidates(x0, F, ts: TangentSpace, rng, steps=TANGENT_STEPS, per_step: int = 8) -> Candidates:
    """The tangent directions' random unit combinations ``d``, each stepped to ``x0 + t d`` with ``t`` the step
    whose straight line reaches the stretch ``s`` (:func:`step_to_stretch`): every step size is a distortion."""
    c, s = random_combinations(rng, len(ts.directions), steps, per_step)
    D = np.einsum("nm,mvc->nvc", c, ts.directions)
    t = step_to_stretch(x0, F, D, s)
    return Candidates(Y=x0 + t[:, None, None] * D, coefficients=c, step=s)


@dataclass
class Alternatives:
    """K feasible alternatives around a design.

    Attributes
    ----------
    V : (K, nv, 3) array
        In the input's frame and numbering, each meeting every hard constraint.
    design : (nv, 3) array
        The constrained design they surround.
    reports : list of dict
        Per alternative: ``distortion`` (against the input, as ``constrain`` reports it), ``change`` (against the
        design), ``residuals`` (per kind), ``roughness``, ``distance_from_design``, ``coefficients``, ``step``.
    summary : dict
        Candidates tried, failed (infeasible) and dropped (stretched beyond ``max_stretch``), the diversity
        (mean pairwise RMS vertex distance after rigid alignment over the design's diagonal,
        :func:`own_diagonal`), times.
    """

    V: np.ndarray
    design: np.ndarray
    reports: list
    summary: dict


def evaluate(V_in, x0, W, F, grid: GridMap, design: Design) -> list[dict]:
    """Per mesh of ``W``: distortion against the input and against the design, per-kind residuals, roughness."""
    from shapemesh.constrain.pipeline import residuals_by_kind, roughness

    Fc = grid_faces(grid.size)
    Vc, Xc = grid.to_canonical(V_in), grid.to_canonical(x0)
    out = []
    for w in W:
        Wc = grid.to_canonical(w)
        dist, change = distortion(Vc, Wc, Fc), distortion(Xc, Wc, Fc)
        for d in (dist, change):
            d["worst_edge"] = [int(grid.perm[k]) for k in d["worst_edge"]]
        res, worst = residuals_by_kind(design, w, F)
        out.append({"distortion": dist, "change": change, "residuals": res, "met": worst is None,
                    "roughness": roughness(Wc, grid.size)})
    return out


def choose(V_in, x0, Y, F, grid, design, projector: Projector, k: int, max_stretch: float | None,
           coefficients=None, step=None, seconds: dict | None = None, max_fold: float | None = None) -> Alternatives:
    """Project the candidates ``Y``, drop the failed, the over-stretched and the over-folded (a hinge turned by
    more than ``max_fold`` degrees against the design), choose ``k`` by farthest points.

    The chord projects every candidate (one factorisation); the exact finish, the costly part, runs only on
    those the farthest-point choice reaches: a candidate it rejects (a kind left unmet, or beyond a limit once
    exact) is skipped and the choice goes on, so the K are the farthest points of the accepted ones."""
    t = time.perf_counter()
    seconds = dict(seconds or {})
    W, aux, close = projector.project(Y, finish=False)
    seconds["projection"] = time.perf_counter() - t
    t = time.perf_counter()
    E = mesh_edges(F)
    hinges = feature_layout(F).hinges
    a0 = dihedral_angles(x0, hinges)
    L0 = np.linalg.norm(x0[E[:, 1]] - x0[E[:, 0]], axis=1)

    def limits(w):
        """(stretch, fold) of one mesh against the design."""
        ratio = np.linalg.norm(w[E[:, 1]] - w[E[:, 0]], axis=1) / L0
        d = dihedral_angles(w, hinges) - a0
        return (float(np.maximum(ratio, 1 / ratio).max()),
                float(np.degrees(np.abs(np.arctan2(np.sin(d), np.cos(d))).max(initial=0.0))))

    finite = np.isfinite(W).all((1, 2))
    sf = np.array([limits(w) if f else (np.inf, np.inf) for w, f in zip(W, finite)]).reshape(-1, 2)
    over_s = lambda v: max_stretch is not None and v > max_stretch  # noqa: E731
    over_f = lambda v: max_fold is not None and v > max_fold  # noqa: E731
    # Limits judged before the finish only where the chord came close (within 1e-3 of the mean edge: the finish
    # moves those by no more); the others are judged once exact.
    stretched = finite & close & np.array([over_s(v) for v in sf[:, 0]], bool)
    folded = finite & close & ~stretched & np.array([over_f(v) for v in sf[:, 1]], bool)
    failed = ~finite
    pool = np.flatnonzero(finite & ~stretched & ~folded)
    seconds["measure"] = time.perf_counter() - t
    t = time.perf_counter()
    diag = own_diagonal(x0)
    D = pairwise_distance(np.concatenate([x0[None], W[pool]]), diag) if len(pool) else np.zeros((1, 1))
    near = D[0, 1:].copy()
    chosen, finished, res = [], {}, {}
    t_finish = 0.0
    while len(chosen) < k and len(near) and near.max() >= 0:
        c = int(np.argmax(near))
        i = int(pool[c])
        tf = time.perf_counter()
        w, r = projector.finish(W[i], aux[i])
        t_finish += time.perf_counter() - tf
        near[c] = -1.0
        if not (np.isfinite(w).all() and r <= 1e-9):
            failed[i] = True
            continue
        st, fo = limits(w)
        if over_s(st) or over_f(fo):
            (stretched if over_s(st) else folded)[i] = True
            continue
        finished[i], res[i] = w, r
        chosen.append(c)
        near = np.minimum(near, np.where(near < 0, -1.0, D[c + 1, 1:]))
    seconds["finish"] = t_finish
    seconds["choice"] = time.perf_counter() - t - t_finish
    pick = pool[chosen]
    Wk = np.stack([finished[int(i)] for i in pick]) if len(pick) else np.zeros((0,) + x0.shape)
    kk = len(pick)
    Dk = pairwise_distance(np.concatenate([x0[None], Wk]), diag) if kk else np.zeros((1, 1))
    diversity = float(Dk[1:, 1:][np.triu_indices(kk, 1)].mean()) if kk > 1 else 0.0
    t = time.perf_counter()
    reports = evaluate(V_in, x0, Wk, F, grid, design)
    seconds["report"] = time.perf_counter() - t
    out = []
    for n, i in enumerate(pick):
        r = dict(reports[n], distance_from_design=float(Dk[0, n + 1]), candidate=int(i),
                 residual_over_mean_edge=float(res[int(i)]))
        if coefficients is not None:
            r["coefficients"] = np.asarray(coefficients[i]).tolist()
            r["step"] = float(step[i])
        out.append(r)
    summary = {"candidates": len(Y), "failed": int(failed.sum()), "over_stretched": int(stretched.sum()),
               "over_folded": int(folded.sum()), "max_fold": max_fold,
               "feasible": int(len(Y) - failed.sum() - stretched.sum() - folded.sum()), "chosen": kk,
               "diversity": diversity, "max_stretch": max_stretch, "seconds": seconds}
    return Alternatives(V=Wk, design=x0, reports=out, summary=summary)


def explore_design(V_in: np.ndarray, x0: np.ndarray, F: np.ndarray, design: Design, grid: GridMap, *,
                   basis: str = "tangent", k: int = 8, seed: int = 0, directions: int = 8, steps=None,
                   per_step: int = 8, max_stretch: float | None = None, max_fold: float | None = MAX_FOLD,
                   motion: str = MOTION, up=(0.0, 0.0, 1.0),
                   smooth: float = SMOOTH, anchor: float = ANCHOR, model=None) -> Alternatives:
    """K feasible alternatives around a constrained design.

    Parameters
    ----------
    V_in : (nv, 3) array
        The user's input (distortion is reported against it as ``constrain`` reports it).
    x0 : (nv, 3) array
        The design: ``V_in`` constrained (every hard kind of ``design`` met).
    F : (m, 4) int array, design : Design, grid : GridMap
    basis : {'tangent', 'data', 'jacobian'}
        The directions: the least-energy feasible directions (no model), or the learned space's.
    k : int
        How many alternatives.
    seed : int
        The random combinations' seed.
    directions : int
        How many directions to combine.
    steps : sequence of float, optional
        Step sizes [default :data:`TANGENT_STEPS`: first-order stretches; :data:`LATENT_STEPS`: multiples of
        the latent directions' scales].
    per_step : int
        Random combinations per step size.
    max_stretch : float, optional
        Drop candidates stretching (or shrinking) an edge of the design beyond this factor.
    max_fold : float, optional
        Drop candidates turning a hinge (a quad's diagonal fold or an edge between quads) by more than this
        many degrees against the design: a planar quad folded onto itself is planar, but no alternative.
    motion, up
        The free motions (taken out of the tangent directions).
    smooth, anchor
        The shape energy's weights (directions' and projection's metric).
    model : LoadedModel
        An autoencoder, for the learned bases.

    Returns
    -------
    Alternatives
    """
    if basis not in BASES:
        raise ShapemeshError(f"basis must be one of {', '.join(BASES)} (got {basis!r})")
    if k < 1 or directions < 1 or per_step < 1:
        raise ShapemeshError("k, directions and per_step must be at least 1")
    t0 = time.perf_counter()
    x0 = np.asarray(x0, float)
    rng = np.random.default_rng(seed)
    seconds = {}
    t = time.perf_counter()
    projector = Projector(x0, F, design, grid, smooth=smooth, anchor=anchor)
    seconds["factorisation"] = time.perf_counter() - t
    t = time.perf_counter()
    info = {"basis": basis, "seed": seed}
    if basis == "tangent":
        ts = tangent_space(x0, F, design, grid, directions, smooth=smooth, anchor=anchor, motion=motion, up=up)
        cand = tangent_candidates(x0, F, ts, rng, TANGENT_STEPS if steps is None else steps, per_step)
        info.update(eigenvalues=ts.eigenvalues.tolist(), null_space_dimension=ts.dimension,
                    motions_removed=ts.removed_motions, directions=len(ts.directions))
    else:
        from shapemesh.shape_space import latent_steps

        if model is None:
            raise ShapemeshError(f"basis {basis!r} needs an autoencoder model")
        m = min(directions, model.config.latent - 1)
        c, s = random_combinations(rng, m, LATENT_STEPS if steps is None else steps, per_step)
        Y, rec = latent_steps(x0, F, model, c * s[:, None], basis=basis, grid=grid)
        cand = Candidates(Y=Y, coefficients=c, step=s)
        info.update(directions=m, reconstruction_error=rec)
    seconds["directions_and_steps"] = time.perf_counter() - t
    good = np.isfinite(cand.Y).all((1, 2))
    alt = choose(V_in, x0, cand.Y[good], F, grid, design, projector, k, max_stretch,
                 coefficients=cand.coefficients[good], step=cand.step[good], seconds=seconds, max_fold=max_fold)
    alt.summary["failed"] += int((~good).sum())
    alt.summary["candidates"] = len(cand.Y)
    alt.summary["seconds"]["total"] = time.perf_counter() - t0
    alt.summary.update(info)
    return alt
