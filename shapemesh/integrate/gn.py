"""Numerical integration: features -> vertex positions by sparse Gauss-Newton.

``integrate_gn`` (``--method gn``)
    Minimises ``|r(X)|^2`` (:mod:`shapemesh.integrate.residuals`: length
    residuals and weighted, wrapped angle residuals) over the vertex positions
    ``X`` of every mesh of a batch at once.

    * Start: the constructive layout (:mod:`shapemesh.integrate.construct`),
      computed from the features alone. On consistent features it is already
      the answer up to rounding, and Gauss-Newton only polishes it (often 0
      or 1 iteration).
    * Step: Gauss-Newton with Levenberg-Marquardt damping as the fallback:
      ``(J^T J + lambda s I) dx = -J^T r`` with ``s`` the median diagonal of
      ``J^T J`` at the start (a median, so one collapsed triangle of a poor
      start cannot inflate it); ``lambda`` follows Nielsen's gain-ratio rule:
      it shrinks toward pure Gauss-Newton while the quadratic model predicts
      the decrease well and grows after a poor or rejected step.
    * Linear algebra: the normal equations of all active meshes are solved
      together by a multifrontal Cholesky
      (:class:`shapemesh.integrate.sparse.FrontalCholesky`, numpy and scipy):
      one nested-dissection plan per layout, then per elimination-tree node
      one batched dense factorisation over the meshes; ``J^T J`` is assembled
      from the features' small outer products straight into the fronts.
    * Gauge: the residuals do not change under the 6 rigid motions, so ``J^T
      J`` is singular. A damping floor ``lambda >= 1e-10`` keeps the system
      positive definite; ``J^T r`` is orthogonal to the rigid motions, so the
      floor does not bias the step, and what rounding leaves of a rigid motion
      is projected out of every step. Results are centred (and rigidly aligned
      to ``flat`` when it is given).
    * Stopping, per mesh (finished meshes are frozen, the others go on): RMS
      residual <= ``tol`` x the mesh's median target length (exact), or an
      accepted step lowering the cost by less than ``ftol`` of it or shorter
      than ``xtol`` x that length (a least-squares minimum of inconsistent
      features), or ``lambda`` beyond 1e16 (no descent left), or the residual
      at the *rounding floor* of the features (below).
    * Rounding floor: features stored as float32 (``featurize``) are each off
      by up to half a float32 ulp, so even the true mesh leaves a residual of
      about ``|ulp * weight| / sqrt(12)``, and the least-squares minimum about
      ``sqrt(1 - (3 nv - 6) / D)`` of that (:func:`rounding_floor`; within
      +-5% on the 16x16 validation meshes). Iterating further only fits the
      rounding noise: three or four iterations, 8x the cost of float64 input.
      So a mesh whose residual norm reaches that expected minimum is done
      (one iteration for about two thirds of 16x16 meshes, two for most of
      the rest); one whose minimum happens to lie above it stops by ``ftol``.
    * Multi-start: a mesh whose first result is exact (RMS residual <=
      ``exact_tol`` x median length; float32 rounding of consistent features
      passes) is done. The others (inconsistent features, e.g. a decoder's
      output) are solved again from every other candidate and keep their best
      residual: constructive layouts grown from the other corners, the
      ``flat`` reference when given, and each array in ``starts`` (e.g. a
      network's output). Why: where a strip of the surface bends like a
      cylinder, the quads across the bend stay planar, so no angle tells which
      way the bend goes; the constructive layout then picks a side from weak
      second-order evidence, which noise can overturn, and a wrong fold is a
      local minimum Gauss-Newton does not leave. Layouts grown from other
      corners decide those folds elsewhere and in another order. Consistent
      batches pay for one start only.

``integrate_lm_thesis`` (``--method lm-thesis``)
    The thesis's baseline, kept for the side-by-side table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import FeatureLayout
from shapemesh.integrate import patches
from shapemesh.integrate.construct import constructive_layout, corner_roots, default_root
from shapemesh.integrate.pool import drop_pool, worker_pool
from shapemesh.integrate.residuals import BatchJacobian, angle_weights, check_features, residuals
from shapemesh.integrate.sparse import FrontalCholesky

LAMBDA_MIN = 1e-10


@dataclass
class GNResult:
    """Integrated meshes.

    Attributes
    ----------
    V : (N, nv, 3) array
        Vertex positions, centred (and rigidly aligned to ``flat`` if given).
    residual : (N,) array
        Final residual norm ``|r(V)|`` (lengths and weighted angles).
    iterations : (N,) int array
        Iterations of the start that won (0: the start was already exact).
    converged : (N,) bool array
        Whether that run met a stopping criterion before ``max_iter``.
    start : (N,) int array
        Which candidate won: an index into ``start_names``.
    start_names : tuple of str
    """

    V: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    start: np.ndarray
    start_names: tuple = ()


# --------------------------------------------------------------------------
# Damped Gauss-Newton over a batch


def rounding_floor(features, layout: FeatureLayout, nv: int, w) -> np.ndarray:
    """Expected residual norm of the least-squares fit to float32-rounded features.

    Each stored feature is within half a float32 ulp of its true value; taken
    as uniform over that interval, its error has standard deviation ``ulp /
    sqrt(12)`` (angle residuals carry the angle weight, as in
    :func:`~shapemesh.integrate.residuals.residuals`). The true mesh leaves
    that noise's norm; the least-squares fit absorbs the part in the span of
    the Jacobian's ``3 nv - 6`` columns, leaving ``sqrt(1 - (3 nv - 6) / D)``
    of it.

    Parameters
    ----------
    features : (N, D) array
        The features as stored (float32 values, any dtype).
    layout : FeatureLayout
    nv : int
    w : (N,) array
        Angle weights.

    Returns
    -------
    (N,) array
    """
    ulp = np.spacing(np.abs(np.asarray(features, dtype=np.float32))).astype(np.float64)
    ulp[:, layout.n_lengths:] *= np.asarray(w, dtype=np.float64)[:, None]
    kept = max(1 - (3 * nv - 6) / layout.dim, 0.0)
    return np.sqrt((ulp * ulp).sum(1) / 12 * kept)


@lru_cache(maxsize=64)
def _solvers(pairs_b: bytes, hinges_b: bytes, nv: int):
    layout = FeatureLayout(np.frombuffer(pairs_b, np.int32).reshape(-1, 2),
                           np.frombuffer(hinges_b, np.int32).reshape(-1, 4))
    return BatchJacobian(layout, nv), FrontalCholesky(layout, nv)


class _Problem:
    """Targets, weights, Jacobian pattern and factorisation plan of a batch."""

    def __init__(self, F: np.ndarray, layout: FeatureLayout, nv: int, w: np.ndarray):
        self.F, self.layout, self.nv, self.w = F, layout, nv, w
        self.scale = np.median(F[:, : layout.n_lengths], axis=1)
        self.floor = np.zeros(len(F))  # residual norm at which a mesh is done (rounding_floor)

    def _plan(self):
        # Planned on first use only (cached per layout): a batch whose starts are
        # exact never iterates, and the factorisation plan took 0.33 s at 64x64.
        return _solvers(np.ascontiguousarray(self.layout.pairs, np.int32).tobytes(),
                        np.ascontiguousarray(self.layout.hinges, np.int32).tobytes(), self.nv)

    @property
    def jac(self) -> BatchJacobian:
        return self._plan()[0]

    @property
    def frontal(self) -> FrontalCholesky:
        return self._plan()[1]

    def residuals(self, X, idx):
        return residuals(X, self.F[idx], self.layout, self.w[idx])


def _remove_rigid(X: np.ndarray, dX: np.ndarray) -> np.ndarray:
    """Project the infinitesimal rigid motions out of steps ``dX (N, nv, 3)``."""
    q = X - X.mean(1, keepdims=True)
    d = dX - dX.mean(1, keepdims=True)
    inertia = (np.einsum("nvi,nvi->n", q, q)[:, None, None] * np.eye(3)
               - np.einsum("nvi,nvj->nij", q, q))
    torque = np.cross(q, d).sum(1)
    omega = np.linalg.solve(inertia + 1e-300 * np.eye(3), torque[..., None])[..., 0]
    return d - np.cross(omega[:, None, :], q)


def _solve_batch(prob: _Problem, X0: np.ndarray, idx: np.ndarray, *, max_iter: int, tol: float,
                 ftol: float, xtol: float, lam0: float, rule: str = "nielsen", project: bool = True):
    """Damped Gauss-Newton from starts ``X0 (M, nv, 3)`` for meshes ``idx (M,)``.

    ``rule``: ``"nielsen"`` (gain-ratio damping, relative to the median
    diagonal of ``J^T J``) or ``"marquardt"`` (absolute ``lambda I``, x10 on a
    rejected step and /10 on an accepted one: the thesis's baseline).

    Returns ``X, cost (M,), iterations (M,), converged (M,)``.
    """
    with np.errstate(invalid="ignore", divide="ignore"):  # wild trial steps: rejected below
        return _solve_batch_impl(prob, X0, idx, max_iter=max_iter, tol=tol, ftol=ftol, xtol=xtol,
                                 lam0=lam0, rule=rule, project=project)


def _solve_batch_impl(prob, X0, idx, *, max_iter, tol, ftol, xtol, lam0, rule, project):
    X = np.array(X0, dtype=np.float64)
    M, nv = X.shape[0], prob.nv
    D = prob.layout.dim
    scale = prob.scale[idx]
    r = prob.residuals(X, idx)
    cost = 0.5 * (r * r).sum(1)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    lam = np.full(M, float(lam0))
    nu = np.full(M, 2.0)
    its = np.zeros(M, dtype=np.int64)
    floor = prob.floor[idx]
    active = (np.sqrt(2 * cost / D) > tol * scale) & (np.sqrt(2 * cost) > floor)
    converged = ~active
    diag_scale = np.ones(M)
    first = np.ones(M, bool)
    for _ in range(max_iter):
        a = np.flatnonzero(active)
        if a.size == 0:
            break
        ra, vals = prob.jac.residuals_and_values(X[a], prob.F[idx[a]], prob.w[idx[a]])
        # A start may hold coincident vertices (undefined angles): such rows drop out.
        ra = np.nan_to_num(ra, nan=0.0, posinf=0.0, neginf=0.0)
        vals = np.nan_to_num(vals, nan=0.0, posinf=0.0, neginf=0.0)
        if rule == "nielsen":
            # Typical diagonal of J^T J per mesh, fixed at the first iteration:
            # the median, not the mean, so one degenerate triangle of a poor
            # start (a huge angle gradient) does not freeze the whole mesh.
            if first[a].any():
                diag_scale[a] = np.where(first[a], np.maximum(prob.jac.diag_median(vals), 1e-300),
                                         diag_scale[a])
            first[a] = False
            mu = np.maximum(lam[a], LAMBDA_MIN) * diag_scale[a]
        else:
            mu = lam[a]
        dx, g = prob.frontal.solve(vals, ra, mu)
        dX = dx.reshape(len(a), nv, 3)
        if project:
            dX = _remove_rigid(X[a], dX)
            dx = dX.reshape(len(a), -1)
        Xt = X[a] + dX
        rt = prob.residuals(Xt, idx[a])
        ct = 0.5 * (rt * rt).sum(1)
        pred = 0.5 * (mu * (dx * dx).sum(1) - (g * dx).sum(1))
        gain = (cost[a] - ct) / np.maximum(pred, 1e-300)
        ok = np.isfinite(ct) & (ct < cost[a])
        its[a] += 1
        decrease = np.where(ok, cost[a] - ct, 0.0)
        # accept
        acc = a[ok]
        X[acc] = Xt[ok]
        r[acc] = rt[ok]
        old_cost = cost[a].copy()
        cost[acc] = ct[ok]
        if rule == "nielsen":
            shrink = np.maximum(1 / 3, 1 - (2 * np.clip(gain, 0, 1) - 1) ** 3)
            lam[a] = np.where(ok, np.maximum(lam[a] * shrink, LAMBDA_MIN), lam[a] * nu[a])
            nu[a] = np.where(ok, 2.0, nu[a] * 2)
        else:
            lam[a] = np.where(ok, lam[a] / 10, lam[a] * 10)
        # stopping
        rms = np.sqrt(2 * cost[a] / D)
        step = np.sqrt((dx * dx).mean(1))
        exact = (rms <= tol * scale[a]) | (np.sqrt(2 * cost[a]) <= floor[a])
        flat_cost = ok & (decrease <= ftol * old_cost)
        tiny_step = ok & (step <= xtol * scale[a])
        stuck = lam[a] > 1e16
        stop = exact | flat_cost | tiny_step | stuck
        converged[a] = stop
        active[a] = ~stop
    return X, cost, its, converged


# --------------------------------------------------------------------------
# Public entry points


def _check_starts(starts, N: int, nv: int, name: str) -> list[np.ndarray]:
    out = []
    for s_i, S in enumerate(starts or []):
        S = np.asarray(S, dtype=np.float64)
        if S.ndim == 2:
            S = np.broadcast_to(S, (N, nv, 3))
        if S.shape != (N, nv, 3):
            raise ShapemeshError(f"{name} {s_i} has shape {S.shape}, expected ({N}, {nv}, 3)")
        if not np.isfinite(S).all():
            raise ShapemeshError(f"{name} {s_i} contains NaN or infinite values")
        out.append(S)
    return out


def _first_start(F, layout, nv, w):
    """The constructive start and its name: in patches on large meshes (one root's
    errors grow with the mesh: 1e-8 to 1e-5 at 64x64, 0.3 at 128x128), from
    the default root (a corner) otherwise or where the layout does not cut
    into patches that can be laid out."""
    if nv >= patches.MIN_VERTICES:
        try:
            return patches.patch_layout(F, layout, nv, angle_weight=w), "patches"
        except ShapemeshError:
            pass
    root = default_root(layout, nv)
    return constructive_layout(F, layout, nv, root=root, angle_weight=w), f"constructive@{root}"


def _integrate_chunk(F, layout, nv, starts, flat, opts, progress=None):
    """integrate_gn on one chunk of meshes (also the body of a worker process)."""
    N = F.shape[0]
    w = opts["angle_weight"]
    prob = _Problem(F, layout, nv, w)
    if opts["floor"] is not None:
        prob.floor = opts["floor"]
    solve = dict(max_iter=opts["max_iter"], tol=opts["tol"], ftol=opts["ftol"], xtol=opts["xtol"])
    if opts["constructive"]:
        X0, name = _first_start(F, layout, nv, w)
        names = [name]
    else:  # the caller's first start instead (continuation from a neighbouring solution)
        (X0, *starts), names = starts, ["starts[0]"]
    X, cost, its, conv = _solve_batch(prob, X0, np.arange(N), lam0=1e-6, **solve)
    start = np.zeros(N, dtype=np.int64)
    todo = np.flatnonzero((np.sqrt(2 * cost / layout.dim) > opts["exact_tol"] * prob.scale)
                          & (np.sqrt(2 * cost) > prob.floor))
    if progress is not None:
        progress(N - len(todo))
    if opts["multistart"] and todo.size:
        roots = corner_roots(layout, nv, 4)
        # the first root's layout is tried already, unless the first start was the patches'
        others = roots[1:] if opts["constructive"] and names[0] != "patches" else roots
        cands = [(f"constructive@{r}", 1e-6, lambda r=r: constructive_layout(
            F[todo], layout, nv, root=r, angle_weight=w[todo])) for r in others] if opts["corners"] else []
        if flat is not None and opts["corners"]:
            cands.append(("flat", 1e-3, lambda: np.broadcast_to(flat, (len(todo), nv, 3))))
        first = 0 if opts["constructive"] else 1
        cands += [(f"starts[{k + first}]", 1e-6, lambda S=S: S[todo]) for k, S in enumerate(starts)]
        for c_i, (name, lam0, make) in enumerate(cands, start=1):
            Xc, cc, ic, vc = _solve_batch(prob, make(), todo, lam0=lam0, **solve)
            better = cc < cost[todo]
            t = todo[better]
            X[t], cost[t], its[t], conv[t], start[t] = Xc[better], cc[better], ic[better], vc[better], c_i
            names.append(name)
        if progress is not None:
            progress(N)
    return X, np.sqrt(2 * cost), its, conv, start, tuple(names)


def integrate_gn(features, layout: FeatureLayout, nv: int, *, starts=None, flat=None,
                 max_iter: int = 100, tol: float = 1e-10, ftol: float = 1e-10, xtol: float = 1e-12,
                 exact_tol: float = 1e-6, multistart: bool = True, corners: bool = True, angle_weight=None,
                 constructive: bool = True, float32_floor: bool | None = None, workers: int = 1,
                 progress=None) -> GNResult:
    """Integrate features into vertex positions (sparse Gauss-Newton).

    Parameters
    ----------
    features : (N, D) or (D,) array
        Lengths then angles in ``layout``'s order (``(D,)``: one mesh, N = 1).
    layout : FeatureLayout
    nv : int
        Number of vertices.
    starts : list of (N, nv, 3) or (nv, 3) arrays, optional
        Extra candidate starts (e.g. a network's output), tried for the meshes
        whose first result is not exact.
    flat : (nv, 3) array, optional
        The flat start grid: a candidate start for inexact meshes, and the
        frame the results are rigidly aligned to (the canonical ``grid`` frame).
    max_iter : int
        Iterations per start.
    tol : float
        Exact (and stop) when the RMS residual is at most ``tol`` x the mesh's
        median target length.
    ftol, xtol : float
        Stop at an accepted step that lowers the cost by less than ``ftol`` of
        it, or whose RMS length is below ``xtol`` x the median target length:
        a least-squares minimum of inconsistent features.
    exact_tol : float
        Meshes whose RMS residual after the first start exceeds ``exact_tol`` x
        the median target length get the other candidate starts (float32
        rounding of consistent features stays below it).
    multistart : bool
        Whether to try the other candidates at all.
    corners : bool
        Whether those include the constructive layouts from the other three
        corners and the flat grid; False tries only ``starts`` (for features
        known to be inconsistent, such as interpolation steps, where the extra
        starts cost five solves a mesh and rarely win).
    angle_weight : float or (N,) array, optional
        Default: each mesh's median target length (see
        :mod:`shapemesh.integrate.residuals`).
    constructive : bool
        Start from the constructive layout (True), or from ``starts[0]``
        (False: continuation, where a nearby solution is the start that
        stays in its basin).
    float32_floor : bool, optional
        Stop each mesh once its residual is down to what float32 rounding of
        its features leaves at the least-squares fit (:func:`rounding_floor`)
        rather than iterate into that noise. Default: when ``features`` is a
        float32 array (as ``featurize`` stores them).
    workers : int
        Processes to split the batch over (``2`` uses both cores of a 2-core
        machine). The pool is started on first use (seconds) and kept for
        later calls. Workers run single-threaded BLAS: many small dense
        factorisations gain nothing from threads, and threads that wait for
        cores others hold make them far slower.
    progress : callable, optional
        Called with the number of meshes done so far.

    Returns
    -------
    GNResult

    Raises
    ------
    ShapemeshError
        Features that do not fit the layout, NaN or infinite values, bad starts.
    """
    if float32_floor is None:
        float32_floor = np.asarray(features).dtype == np.float32
    F = check_features(features, layout, nv)
    N = F.shape[0]
    if flat is not None:
        flat = np.asarray(flat, dtype=np.float64)
        if flat.shape != (nv, 3) or not np.isfinite(flat).all():
            raise ShapemeshError(f"flat must be a finite ({nv}, 3) array, got shape {flat.shape}")
    starts = _check_starts(starts, N, nv, "start")
    if not constructive and not starts:
        raise ShapemeshError("constructive=False needs a start (starts[0])")
    if max_iter < 0 or workers < 1:
        raise ShapemeshError("max_iter must be >= 0 and workers >= 1")
    w = angle_weights(F, layout, angle_weight)
    if N == 0:
        empty = np.zeros(0, dtype=np.int64)
        return GNResult(np.zeros((0, nv, 3)), np.zeros(0), empty, empty.astype(bool), empty)
    floor = rounding_floor(F, layout, nv, w) if float32_floor else None
    opts = dict(max_iter=max_iter, tol=tol, ftol=ftol, xtol=xtol, exact_tol=exact_tol,
                multistart=multistart, corners=corners, constructive=constructive)
    part = lambda c: dict(opts, angle_weight=w[c], floor=None if floor is None else floor[c])  # noqa: E731
    chunks = _chunks(N, workers, progress, layout.dim)
    results = []
    if workers == 1 or len(chunks) == 1:
        done = 0
        for c in chunks:
            report = None if progress is None else (lambda base: (lambda k: progress(base + k)))(done)
            results.append(_integrate_chunk(F[c], layout, nv, [S[c] for S in starts], flat, part(c), report))
            done += len(c)
    else:
        size = min(workers, len(chunks))  # no idle processes: each costs its start-up and memory
        pool = worker_pool(size)
        try:
            futs = [pool.submit(_integrate_chunk, F[c], layout, nv, [S[c] for S in starts], flat, part(c))
                    for c in chunks]
            done = 0
            for c, f in zip(chunks, futs):
                results.append(f.result())
                done += len(c)
                if progress is not None:
                    progress(done)
        except BaseException:
            # Ctrl-C or a kill: stop the workers now, rather than wait (at exit) for
            # each to finish a chunk that may take minutes, or leave them running.
            drop_pool(size)  # the pool this call used (not the one of ``workers``, which may be another)
            raise
    X = np.concatenate([r[0] for r in results])
    X = X - X.mean(1, keepdims=True)
    if flat is not None:
        X = kabsch(X, flat - flat.mean(0))
    return GNResult(V=X, residual=np.concatenate([r[1] for r in results]),
                    iterations=np.concatenate([r[2] for r in results]),
                    converged=np.concatenate([r[3] for r in results]),
                    start=np.concatenate([r[4] for r in results]),
                    start_names=max((r[5] for r in results), key=len))


# A batch solve holds about this many bytes per mesh and feature (Jacobian values,
# trial steps, fronts: measured 360-410 on 8x8 and 16x16 grids).
BYTES_PER_FEATURE = 400
CHUNK_BYTES = 128 * 2 ** 20


def _chunks(N: int, workers: int, progress, dim: int = 0) -> list[np.ndarray]:
    """Split meshes for workers (two chunks each, to balance) or for progress.

    No chunk holds more than ``CHUNK_BYTES`` of solver state for features of
    length ``dim``, so memory stays bounded however many meshes come in (a
    batch gains nothing past a few dozen meshes anyway).
    """
    if workers == 1 and progress is None:
        n = 1
    elif workers == 1:
        n = min(N, max(1, math.ceil(N / 64)), 10)
    else:
        n = min(N, 2 * workers)
    if dim:
        n = max(n, math.ceil(N / max(8, CHUNK_BYTES // (BYTES_PER_FEATURE * dim))))
    return [c for c in np.array_split(np.arange(N), n) if c.size]


def integrate_lm_thesis(features, layout: FeatureLayout, start, *, max_iter: int = 400,
                        angle_weight=None) -> GNResult:
    """The thesis's baseline: plain Levenberg-Marquardt from a naive start.

    Our reading of "a MATLAB implementation of the Levenberg-Marquardt
    algorithm" from the flat grid: ``lsqnonlin``'s LM with its defaults, on the
    same residuals as :func:`integrate_gn`: damping ``lambda I`` with
    ``lambda = 1e-2`` at the start, x10 after a rejected step and /10 after an
    accepted one (Marquardt's schedule), no line search, no multi-start, no
    gauge handling beyond the damping; stop at a relative cost change or
    relative step below 1e-6 or after ``max_iter`` (400) iterations. The
    Jacobian is the analytic sparse one (MATLAB's finite differences change the
    run time, not the iterates to speak of).

    Parameters
    ----------
    features : (N, D) or (D,) array
    layout : FeatureLayout
    start : (nv, 3) array
        The naive start, the flat grid in the thesis.
    max_iter : int
    angle_weight : float or (N,) array, optional

    Returns
    -------
    GNResult
        ``V`` centred (no alignment), iterations, converged.
    """
    start = np.asarray(start, dtype=np.float64)
    if start.ndim != 2 or start.shape[1] != 3 or not np.isfinite(start).all():
        raise ShapemeshError(f"start must be a finite (nv, 3) array, got shape {start.shape}")
    nv = start.shape[0]
    F = check_features(features, layout, nv)
    N = F.shape[0]
    w = angle_weights(F, layout, angle_weight)
    prob = _Problem(F, layout, nv, w)
    X0 = np.broadcast_to(start, (N, nv, 3))
    X, cost, its, conv = _solve_batch(prob, X0, np.arange(N), max_iter=max_iter, tol=0.0,
                                      ftol=1e-6, xtol=1e-6, lam0=1e-2, rule="marquardt",
                                      project=False)
    return GNResult(V=X - X.mean(1, keepdims=True), residual=np.sqrt(2 * cost), iterations=its,
                    converged=conv, start=np.zeros(N, dtype=np.int64), start_names=("start",))


__all__ = ["GNResult", "integrate_gn", "integrate_lm_thesis", "rounding_floor"]
