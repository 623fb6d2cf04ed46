"""Constrained shapes: latent-space L-BFGS (the thesis), then an exact projection.

1. *Latent search* (thesis 4.4): from the encoding ``l0`` of the input mesh,
   L-BFGS minimises ``|l - l0|^2 + w * sum_v |v(l) - v0|^2`` for fixed points
   (``C_point``) and ``|l - l0|^2 + w * sum_v (n . v(l) - d)^2`` for planes
   (``C_plane``; the thesis's ``(v_p - v0_p)^2`` with ``n`` a coordinate axis),
   ``v(l)`` being the decoded, integrated mesh. It finds a shape of the learned
   space near the constraints, but meets them only as well as that space
   allows.
2. *Projection* (ours, on by default): the constraints are linear in the
   vertices, so the fixed coordinates are eliminated and Levenberg-Marquardt
   over the free ones fits the decoded shape's own lengths and angles. The
   constraints then hold to round-off, and the shape moves only as much as
   they force.

Constraints are given in the user's coordinates and vertex numbering; the
projection runs there too (an axis-aligned plane of the user's stays one),
and the latent search runs in the model's frame with the targets mapped into
it.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import FeatureLayout, compute_features, feature_layout
from shapemesh.integrate.residuals import angle_weights, jacobian, residuals
from shapemesh.mesh.grid import line_triples
from shapemesh.mesh.obj import MAX_COORDINATE

AXES = {"x": 0, "y": 1, "z": 2}
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


@dataclass
class Constraints:
    """Coordinates of vertices fixed to values, in the user's frame and numbering.

    Attributes
    ----------
    index : (k,) int array
        Vertex indices (0-based, the input OBJ's).
    mask : (k, 3) bool array
        Which coordinates of each vertex are fixed.
    value : (k, 3) float array
        Their values (entries where ``mask`` is False are unused).
    kind : list of str
        'point' or 'plane' per entry, for reports.
    label : list of str
        How the user wrote each constraint.
    """

    index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    mask: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), bool))
    value: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    kind: list = field(default_factory=list)
    label: list = field(default_factory=list)

    def __len__(self):
        return len(self.index)

    def add(self, index, mask, value, kind: str, label: str):
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        k = len(index)
        self.index = np.r_[self.index, index]
        self.mask = np.r_[self.mask, np.broadcast_to(mask, (k, 3))]
        self.value = np.r_[self.value, np.broadcast_to(np.asarray(value, float), (k, 3))]
        self.kind += [kind] * k
        self.label += [label] * k

    def check(self, nv: int) -> "Constraints":
        """Indices in range and no coordinate fixed to two different values."""
        if len(self) == 0:
            raise ShapemeshError("no constraints: give --fix-point I=x,y,z or --fix-plane x=VALUE with --row/--vertices")
        bad = (self.index < 0) | (self.index >= nv)
        if bad.any():
            raise ShapemeshError(f"vertex {self.index[bad][0]} is out of range: the mesh has {nv} vertices (0..{nv - 1})")
        fixed: dict[tuple[int, int], tuple[float, str]] = {}
        for i, m, v, lab in zip(self.index.tolist(), self.mask, self.value, self.label):
            for c in np.flatnonzero(m):
                key = (i, int(c))
                if key in fixed and not np.isclose(fixed[key][0], v[c], rtol=0, atol=1e-12 * (1 + abs(v[c]))):
                    raise ShapemeshError(f"contradictory constraints: vertex {i} {'xyz'[c]} is fixed to "
                                         f"{fixed[key][0]:g} by '{fixed[key][1]}' and to {v[c]:g} by '{lab}'")
                fixed[key] = (float(v[c]), lab)
        return self

    def fixed_coordinates(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices ``3 v + c`` of the fixed coordinates and their values (unique)."""
        flat = (3 * self.index[:, None] + np.arange(3))[self.mask]
        vals = self.value[self.mask]
        flat, first = np.unique(flat, return_index=True)
        return flat, vals[first]

    def residual(self, V: np.ndarray) -> np.ndarray:
        """(k,) distance of each constrained vertex from its target (point or plane)."""
        d = np.where(self.mask, V[self.index] - self.value, 0.0)
        return np.sqrt((d * d).sum(1))


def parse_fix_point(text: str, option: str = "--fix-point") -> tuple[int, np.ndarray]:
    """``'12=1.5,0,-2'`` -> (12, [1.5, 0, -2]); ``option`` names the flag in the error."""
    m = re.fullmatch(rf"\s*(\d+)\s*=\s*({_NUM})\s*,\s*({_NUM})\s*,\s*({_NUM})\s*", text)
    if not m:
        raise ShapemeshError(f"{option} {text!r}: expected I=x,y,z, e.g. {option} 12=0.5,1.0,0.2")
    return _vertex(m.group(1), option, text), np.array([_value(m.group(k), option, text) for k in (2, 3, 4)])


def _vertex(digits: str, option: str, text: str) -> int:
    i = int(digits)
    if i >= 2 ** 62:  # beyond any mesh, and beyond int64 arithmetic
        raise ShapemeshError(f"{option} {text!r}: vertex {digits} is out of range")
    return i


def _value(number: str, option: str, text: str) -> float:
    """A coordinate, finite and within what an OBJ file may hold."""
    v = float(number)
    if not abs(v) <= MAX_COORDINATE:
        raise ShapemeshError(f"{option} {text!r}: {number} is out of range (coordinates up to "
                             f"{MAX_COORDINATE:g} in magnitude)")
    return v


def parse_fix_plane(text: str) -> tuple[int, float]:
    """``'x=0.3'`` -> (0, 0.3)."""
    m = re.fullmatch(rf"\s*([A-Za-z]+)\s*=\s*({_NUM})\s*", text)
    if not m:
        raise ShapemeshError(f"--fix-plane {text!r}: expected AXIS=VALUE, e.g. --fix-plane x=0.3")
    axis = m.group(1).lower()
    if axis not in AXES:
        raise ShapemeshError(f"--fix-plane {text!r}: unknown axis {m.group(1)!r}; use x, y or z")
    return AXES[axis], _value(m.group(2), "--fix-plane", text)


def parse_vertices(text: str) -> np.ndarray:
    """``'1,2,5'`` -> [1, 2, 5]."""
    if not re.fullmatch(r"\s*\d+\s*(,\s*\d+\s*)*", text or ""):
        raise ShapemeshError(f"--vertices {text!r}: expected comma-separated vertex indices, e.g. 0,1,2")
    return np.array([_vertex(t.strip(), "--vertices", text) for t in text.split(",")], dtype=np.int64)


# --------------------------------------------------------------------------
# the exact projection


class _BandedSPD:
    """Solves ``A x = b`` for symmetric positive definite ``A`` of one sparsity pattern.

    A grid's normal equations are banded once the unknowns are put in reverse
    Cuthill-McKee order (computed once per pattern); LAPACK's banded Cholesky
    then takes a few ms at 16x16, where SuperLU's general sparse LU took 20-35.
    """

    def __init__(self, A: sp.coo_matrix):
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        self.p = reverse_cuthill_mckee(A.tocsr(), symmetric_mode=True)
        self.ip = np.empty_like(self.p)
        self.ip[self.p] = np.arange(len(self.p))

    def solve(self, A: sp.coo_matrix, diagonal: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The solution with ``A``'s diagonal replaced by ``diagonal``; None if not positive definite."""
        import scipy.linalg as sla

        r, c = self.ip[A.row], self.ip[A.col]
        low = r > c
        n = A.shape[0]
        bw = int((r[low] - c[low]).max(initial=0))
        ab = np.zeros((bw + 1, n))
        np.add.at(ab, ((r - c)[low], c[low]), A.data[low])
        ab[0, self.ip] = diagonal
        try:
            y = sla.solveh_banded(ab, b[self.p], lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            return None
        x = np.empty_like(y)
        x[self.p] = y
        return x


# Small: it only settles what the features leave free (the rigid motion).
ANCHOR = 1e-4
# Weight of a smooth change against the decoded features' weight 1. Without
# it, a large squeeze is absorbed by the corner quads (4x4: roughness 0.54
# where the latent mesh had 0.15); at 1 the change spreads along the grid
# lines (0.19) for a feature RMS 2-3 times larger (measured in
# docs/benchmarks.md).
SMOOTH = 1.0


@dataclass
class Projection:
    V: np.ndarray
    iterations: int
    feature_rms: float  # RMS residual against the target features after projection


def project(V0: np.ndarray, F: np.ndarray, constraints: Constraints, *, target=None, layout: FeatureLayout = None,
            anchor: float = ANCHOR, smooth: float = 0.0, lines=None, max_iter: int = 100,
            tol: float = 1e-7) -> Projection:
    """Meet ``constraints`` exactly, staying as close as possible to ``target`` features.

    Minimises ``|w * (features(V) - target)|^2 + anchor * |V - V0|^2 +
    smooth * |D2 (V - V0)|^2`` over the
    coordinates the constraints leave free (the fixed ones are eliminated, so
    they hold to round-off). Lengths and angles do not see rigid motions; the
    small ``anchor`` term picks, among equally good shapes, the one that moves
    least from ``V0``, instead of letting the mesh swing about the constrained
    vertices.

    Parameters
    ----------
    V0 : (nv, 3) array
        Start (e.g. the latent search's mesh), user frame and numbering.
    F : (m, 4) int array
    constraints : Constraints
    target : (D,) array, optional
        Lengths and angles to keep; default: those of ``V0``.
    layout : FeatureLayout, optional
        Default: ``feature_layout(F)``.
    anchor : float
        Weight of the pull towards ``V0`` (per coordinate, against the
        features' weight 1).
    smooth : float
        Weight of ``|D2 (V - V0)|^2``, the second differences of the change
        along the grid lines ``lines``: it spreads a change instead of letting
        a few quads take it, and leaves affine changes (rigid motions) free.
    lines : (k, 3) int array, optional
        Three consecutive vertices along a grid line, per row
        (:func:`shapemesh.mesh.grid.line_triples`, in ``V0``'s numbering).

    Returns
    -------
    Projection
        ``V`` meets every constraint to round-off.
    """
    layout = layout or feature_layout(F)
    nv = len(V0)
    V = np.array(V0, dtype=np.float64)
    X = compute_features(V, layout) if target is None else np.asarray(target, float)
    w = angle_weights(X[None], layout)
    fixed, vals = constraints.fixed_coordinates(nv)
    x = V.reshape(-1)
    x0 = x.copy()
    x[fixed] = vals
    free = np.setdiff1d(np.arange(3 * nv), fixed)
    # The residuals are lengths and angles weighted into length units, so
    # ``anchor`` is dimensionless: the mesh's scale does not change its say.
    a = float(anchor)
    # Smoothness of the change: second differences of (V - V0) along grid
    # lines, zero for any affine change (so rigid motions stay free of it).
    Q = None
    if smooth and lines is not None and len(lines):
        t = np.asarray(lines, dtype=np.int64)
        k = len(t)
        rows = np.repeat(np.arange(3 * k), 3)
        cols = (3 * t[:, None, :] + np.arange(3)[None, :, None]).reshape(-1)  # (k, xyz, abc)
        D = sp.csr_matrix((np.tile([1.0, -2.0, 1.0], 3 * k), (rows, cols)), shape=(3 * k, 3 * nv))
        Q = (float(smooth) * (D.T @ D)).tocsr()
        Qff = Q[free][:, free]

    def cost_of(x, r):
        d = x[free] - x0[free]
        c = r @ r + a * (d @ d)
        if Q is not None:
            e = x - x0
            c += e @ (Q @ e)
        return c

    r = residuals(x.reshape(1, nv, 3), X[None], layout, w)[0]
    cost = cost_of(x, r)
    mu = 1e-6
    it = 0
    solver = None
    for it in range(1, max_iter + 1):
        J = jacobian(x.reshape(1, nv, 3), layout, w).tocsc()[:, free]
        JtJ = J.T @ J
        g = J.T @ r + a * (x[free] - x0[free])
        if Q is not None:
            JtJ = JtJ + Qff
            g = g + (Q @ (x - x0))[free]
        JtJ = JtJ.tocoo()
        solver = solver or _BandedSPD(JtJ)
        diag = JtJ.diagonal() + a
        scale = diag.mean()
        while True:
            dx = solver.solve(JtJ, diag + mu * scale, -g)
            if dx is not None:
                xn = x.copy()
                xn[free] += dx
                rn = residuals(xn.reshape(1, nv, 3), X[None], layout, w)[0]
                cn = cost_of(xn, rn)
                if cn <= cost:
                    break
            mu *= 10
            if mu > 1e12:
                break
        if dx is None or cn > cost:
            break
        done = cost - cn <= tol * max(cost, 1e-300) or np.abs(dx).max() <= 1e-15 * (1 + np.abs(x).max())
        x, r, cost = xn, rn, cn
        mu = max(mu / 10, 1e-12)
        if done:
            break
    return Projection(V=x.reshape(nv, 3), iterations=it, feature_rms=float(np.sqrt((r @ r) / len(r))))


# --------------------------------------------------------------------------
# the latent search

# The thesis's w in C_point and C_plane; it gives no value. On the 8x8
# experiments w = 100 leaves 5-10% of the mesh's diagonal unmet, w = 1e4 0.3-1%
# (at about the same time), so the projection then has little left to do and
# the shape stays as smooth as the input (docs/benchmarks.md).
WEIGHT = 1e4



@dataclass
class LatentSearch:
    z: np.ndarray
    V: np.ndarray          # (nv, 3) decoded mesh, model frame, canonical numbering
    features: np.ndarray   # (D,) decoded features
    iterations: int
    cost: float
    evaluations: int = 0   # decoder calls (L-BFGS line searches take several per iteration)


def latent_search(decode, z0: np.ndarray, index: np.ndarray, normal: np.ndarray, offset: np.ndarray, *,
                  weight: float = WEIGHT, max_iter: int = 200) -> LatentSearch:
    """The thesis's L-BFGS in latent space.

    Parameters
    ----------
    decode : callable((latent,) tensor) -> ((D,) features tensor, (nv, 3) vertices tensor)
        The autoencoder's decoder followed by the integration network, model frame.
    z0 : (latent,) array
        The input mesh's encoding (the start and the ``|l - l0|^2`` anchor).
    index : (k,) int array
        Constrained vertices (canonical numbering).
    normal : (k, c, 3) array, offset : (k, c) array
        Each constrained vertex must satisfy ``normal[i, j] . v = offset[i, j]``
        for its ``c`` rows (a point: three, a plane: one, unused rows zero), in
        the model's frame: for a point this is the thesis's ``|v - v0|^2``, for
        an axis plane its ``(v_p - v0_p)^2``.
    weight : float
        The thesis's ``w``.
    """
    import torch
    from scipy.optimize import minimize

    # In the networks' own float32. In float64 the line search ends cleanly
    # instead of on float32 noise, but at the same minimum (the same cost to 6
    # digits on the 8x8 experiments) and three times slower.
    dtype = torch.float32
    threads = torch.get_num_threads()
    # One latent vector at a time: threads cost more than they give.
    torch.set_num_threads(1)
    z0t = torch.as_tensor(z0, dtype=dtype)
    N = torch.as_tensor(normal, dtype=dtype)
    d = torch.as_tensor(offset, dtype=dtype)
    idx = torch.as_tensor(index, dtype=torch.long)

    def cost(z):
        X, V = decode(z)
        return ((z - z0t) ** 2).sum() + weight * ((torch.einsum("kcj,kj->kc", N, V[idx]) - d) ** 2).sum(), X, V

    def fun(zn):
        z = torch.as_tensor(zn, dtype=dtype).requires_grad_(True)
        c = cost(z)[0]
        (g,) = torch.autograd.grad(c, z)
        return float(c.detach()), g.double().numpy()

    # scipy's L-BFGS rather than torch.optim.LBFGS: the same method, but the
    # latter's first use imports torch._dynamo, three seconds of every
    # `shapemesh constrain` call.
    try:
        res = minimize(fun, np.asarray(z0, np.float64), jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter, "maxcor": 20, "gtol": 1e-9, "ftol": 1e-12})
    finally:
        torch.set_num_threads(threads)
    with torch.no_grad():
        c, X, V = cost(torch.as_tensor(res.x, dtype=dtype))
    return LatentSearch(z=res.x.astype(np.float64), V=V.numpy().astype(np.float64),
                        features=X.numpy().astype(np.float64), iterations=int(res.nit), cost=float(c),
                        evaluations=int(res.nfev))


def timed(fn, *args, **kw):
    t = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t


# --------------------------------------------------------------------------
# the whole job, as `shapemesh constrain` runs it


@dataclass
class ConstrainResult:
    """A constrained mesh and what it took.

    Attributes
    ----------
    V : (nv, 3) array
        The result, in the input's coordinates and numbering.
    V_latent : (nv, 3) array
        The latent search's mesh (the thesis's result), same frame.
    report : dict
        Plain values: per-constraint targets and residuals before and after the
        projection, distances moved, iterations, times.
    """

    V: np.ndarray
    V_latent: np.ndarray
    report: dict


def roughness(V: np.ndarray, n: int) -> float:
    """RMS second difference along grid rows and columns over the mean edge length.

    A smoothness measure: a straight, evenly spaced grid line scores 0; a
    kink adds its turning. ``V`` in canonical numbering, ((n+1)^2, 3).
    """
    G = V.reshape(n + 1, n + 1, 3)
    d2 = np.concatenate([(G[:, 2:] - 2 * G[:, 1:-1] + G[:, :-2]).reshape(-1, 3),
                         (G[2:] - 2 * G[1:-1] + G[:-2]).reshape(-1, 3)])
    h = np.concatenate([np.linalg.norm(np.diff(G, axis=0), axis=2).ravel(),
                        np.linalg.norm(np.diff(G, axis=1), axis=2).ravel()]).mean()
    return float(np.sqrt((d2 ** 2).sum(1).mean()) / h)


def _constraint_rows(constraints: Constraints, grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constraints as rows ``n . v = d`` in the model's frame, padded to 3 per vertex."""
    k = len(constraints)
    normal = np.zeros((k, 3, 3))
    offset = np.zeros((k, 3))
    for c in range(3):
        n = grid.R[:, c]  # the user's axis c, seen from the model's frame
        on = constraints.mask[:, c]
        normal[on, c] = n
        offset[on, c] = grid.scale * constraints.value[on, c] + n @ grid.t
    return grid.canonical_index(constraints.index), normal, offset


def _per_constraint(constraints: Constraints, V: np.ndarray) -> list[dict]:
    res = constraints.residual(V)
    return [{"constraint": lab, "kind": kind, "vertex": int(i),
             "target": [float(v) if m else None for v, m in zip(val, mask)],
             "achieved": [float(x) for x in V[i]], "residual": float(r)}
            for lab, kind, i, val, mask, r in zip(constraints.label, constraints.kind, constraints.index,
                                                  constraints.value, constraints.mask, res)]


def constrain_mesh(V: np.ndarray, F: np.ndarray, model, constraints: Constraints, *, weight: float = WEIGHT,
                   project_exactly: bool = True, anchor: float = ANCHOR, smooth: float = SMOOTH,
                   keep_detail: bool = True, max_iter: int = 200) -> ConstrainResult:
    """Constrain a user's grid mesh with an autoencoder: latent search, then projection.

    Parameters
    ----------
    V : (nv, 3) array, F : (m, 4) int array
        The input mesh, in the user's frame and numbering (an n x n grid, n the
        model's).
    model : LoadedModel
        An autoencoder (its integrator embedded).
    constraints : Constraints
        In the user's coordinates and numbering.
    weight : float
        The thesis's ``w``.
    project_exactly : bool
        Run the projection after the latent search.
    anchor : float
        The projection's pull towards the latent search's mesh (:func:`project`).
    smooth : float
        The projection's weight on a smooth change (:func:`project`); 0 keeps
        only the decoded lengths and angles.
    keep_detail : bool
        Search over ``decode(l) + (V_in - decode(l0))``: the learned space
        moves the input, and what the autoencoder cannot reproduce of it (a
        mesh unlike the training data keeps its own shape) stays. False is the
        thesis's search over ``decode(l)`` itself, where even unconstrained
        the result is the autoencoder's reconstruction, not the input.
    """
    import torch

    from shapemesh.mesh.user_grid import fit_user_grid
    from shapemesh.nn.autoencoder import decoder_to_vertices, encode_features, integrator_of

    if weight <= 0 or not np.isfinite(weight):
        raise ShapemeshError(f"--weight must be a positive number (got {weight})")
    constraints.check(len(V))
    t_all = time.perf_counter()
    integrator = integrator_of(model)
    grid = fit_user_grid(V, F, size=model.size, layout=model.layout, mean_length=float(model.extra["mean_length"]),
                         align=model.align)
    X_in = compute_features(grid.model_vertices, model.layout)
    z0 = encode_features(model, X_in[None])[0]
    idx, normal, offset = _constraint_rows(constraints, grid)
    decode = decoder_to_vertices(model, integrator)
    if keep_detail:
        with torch.no_grad():
            detail = (torch.as_tensor(grid.model_vertices, dtype=torch.float32)
                      - decode(torch.as_tensor(z0, dtype=torch.float32))[1])
        decoded = decode

        def decode(z):
            X, W = decoded(z)
            return X, W + detail

    ls, t_latent = timed(latent_search, decode, z0, idx, normal, offset, weight=weight, max_iter=max_iter)
    V_latent = grid.to_user_mesh(ls.V)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    report = {"mesh": {"vertices": len(V), "grid": f"{grid.n}x{grid.n}", "bbox_diagonal": diag},
              "weight": weight, "keep_detail": keep_detail, "latent": {"iterations": ls.iterations, "evaluations": ls.evaluations, "seconds": t_latent, "cost": ls.cost,
                                           "constraints": _per_constraint(constraints, V_latent)}}
    V_out = V_latent
    if project_exactly:
        lines = grid.grid.perm[line_triples(grid.n)]  # grid lines in the input's numbering
        P, t_proj = timed(project, V_latent, F, constraints, anchor=anchor, smooth=smooth, lines=lines)
        V_out = P.V
        report["projection"] = {"iterations": P.iterations, "seconds": t_proj, "smooth": smooth, "anchor": anchor,
                                "feature_rms": P.feature_rms, "constraints": _per_constraint(constraints, V_out)}
    for name, W in (("latent", V_latent), ("projection", V_out if project_exactly else None)):
        if W is None:
            continue
        r = constraints.residual(W)
        d = np.linalg.norm(W - V, axis=1)
        report[name].update(residual_max=float(r.max()), residual_mean=float(r.mean()),
                            residual_max_over_diagonal=float(r.max() / diag),
                            moved_max=float(d.max()), moved_rms=float(np.sqrt((d ** 2).mean())),
                            roughness=roughness(grid.grid.to_canonical(W), grid.n))
    report["input_roughness"] = roughness(grid.grid.to_canonical(V), grid.n)
    report["seconds"] = time.perf_counter() - t_all
    return ConstrainResult(V=V_out, V_latent=V_latent, report=report)
