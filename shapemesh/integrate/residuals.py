"""Residuals of vertex positions against target features, and their Jacobian.

For a mesh ``X (nv, 3)`` and target features ``(L, theta)`` (lengths then
angles, in the order of :class:`~shapemesh.geometry.features.FeatureLayout`)
the residual vector is ::

    r(X) = [ lengths(X) - L ;  w * wrap(angles(X) - theta) ]      (D,)

Angle weight ``w``
    Lengths are in model units (a side-2 grid: edges of ``2/n``), angles in
    radians. An angle error ``d theta`` at a hinge of size ``l`` displaces the
    wing vertices by about ``l * d theta``, so by default ``w`` is the median
    target length of the mesh: both halves of ``r`` then measure vertex
    displacement in model units, and the balance between them does not change
    with the grid resolution or the mesh's scale. (On consistent features the
    weight does not matter: the solution has ``r = 0``; it only decides what
    "best fit" means for inconsistent ones.)

Jacobian
    Distances: ``d|x_b - x_a| / dx_b = u = (x_b - x_a) / |x_b - x_a|``, ``-u``
    for ``x_a``. Dihedral angle at hinge ``(i, j, k, l)`` with diagonal
    ``e = x_j - x_i`` and normals ``N1 = (x_k - x_i) x e``, ``N2 = e x (x_l -
    x_i)`` (the convention of :mod:`shapemesh.geometry.features`): the wings
    move along their normals, ``d theta / dx_k = |e| N1 / |N1|^2`` and ``d
    theta / dx_l = |e| N2 / |N2|^2``; the diagonal's ends take the rest so that
    translations and rotations leave ``theta`` unchanged: with ``a_k = (x_k -
    x_i).e / |e|^2`` (and ``a_l`` alike), ``d theta / dx_i = (a_k - 1) g_k +
    (a_l - 1) g_l`` and ``d theta / dx_j = -a_k g_k - a_l g_l``. A wing's
    gradient has size 1 / (its distance from the diagonal's line); it is
    capped at ``1e4 / |e|`` so that a collapsed triangle in a poor start,
    where the angle is undefined, cannot swamp the normal equations (no real
    mesh comes near the cap).

For a batch of meshes the Jacobian is one block-diagonal ``scipy.sparse``
matrix, rows ``n * D + f`` (mesh ``n``, feature ``f``), columns ``n * 3 nv + 3
v + c`` (vertex ``v``, coordinate ``c``); its sparsity pattern is built once per
(layout, nv) and only the values change between iterations.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import FeatureLayout, compute_features, wrap_angle
from shapemesh.integrate.vec3 import cross, dot

# Keep the angle gradient finite at a degenerate (zero-area) triangle.
_TINY_AREA2 = 1e-300
_MIN_WING_HEIGHT = 1e-4


def check_features(features, layout: FeatureLayout, nv: int | None = None) -> np.ndarray:
    """Validate target features at the boundary; return them as ``(N, D)`` float64.

    Parameters
    ----------
    features : (N, D) or (D,) array
    layout : FeatureLayout
    nv : int, optional
        Vertex count the layout must fit.

    Raises
    ------
    ShapemeshError
        Wrong shape or length for the layout, NaN or infinite values, or
        non-positive lengths.
    """
    F = np.asarray(features, dtype=np.float64)
    if F.ndim == 1:
        F = F[None]
    if F.ndim != 2:
        raise ShapemeshError(f"features must be (N, D) or (D,), got shape {np.shape(features)}")
    if F.shape[1] != layout.dim:
        raise ShapemeshError(
            f"features have length {F.shape[1]} but the layout has {layout.n_lengths} lengths "
            f"and {layout.n_angles} angles ({layout.dim} in all)")
    if nv is not None:
        top = max(int(layout.pairs.max(initial=-1)), int(layout.hinges.max(initial=-1)))
        if top >= nv:
            raise ShapemeshError(f"the layout refers to vertex {top} but the mesh has {nv} vertices")
    bad = ~np.isfinite(F)
    if bad.any():
        n, f = np.argwhere(bad)[0]
        raise ShapemeshError(f"features contain NaN or infinite values (mesh {n}, feature {f})")
    L = F[:, : layout.n_lengths]
    if (L <= 0).any():
        n, f = np.argwhere(L <= 0)[0]
        raise ShapemeshError(f"lengths must be positive (mesh {n}, length {f} is {L[n, f]:g})")
    return F


def default_angle_weight(features: np.ndarray, layout: FeatureLayout) -> np.ndarray:
    """The default angle weight of each mesh: its median target length.

    Parameters
    ----------
    features : (N, D) array

    Returns
    -------
    w : (N,) array
    """
    return np.median(np.asarray(features)[..., : layout.n_lengths], axis=-1)


def angle_weights(features: np.ndarray, layout: FeatureLayout, angle_weight=None) -> np.ndarray:
    """Per-mesh angle weights ``(N,)``: the default, a scalar, or one per mesh."""
    F = np.asarray(features)
    N = F.shape[0] if F.ndim == 2 else 1
    if angle_weight is None:
        return np.broadcast_to(default_angle_weight(F.reshape(N, -1), layout), (N,)).copy()
    w = np.broadcast_to(np.asarray(angle_weight, dtype=np.float64), (N,)).copy()
    if not np.isfinite(w).all() or (w < 0).any():
        raise ShapemeshError("angle_weight must be finite and non-negative")
    return w


def residuals(V: np.ndarray, features: np.ndarray, layout: FeatureLayout, w) -> np.ndarray:
    """Residuals ``[lengths(V) - L ; w * wrap(angles(V) - theta)]``.

    Parameters
    ----------
    V : (N, nv, 3) array
    features : (N, D) array
        Target lengths then angles.
    layout : FeatureLayout
    w : (N,) array or float
        Angle weights.

    Returns
    -------
    r : (N, D) array
    """
    X = compute_features(V, layout)
    P = layout.n_lengths
    r = X - features
    r[..., P:] = np.asarray(w, dtype=np.float64)[..., None] * wrap_angle(r[..., P:])
    return r


def hinge_terms(xi, xj, xk, xl, grad: bool = True):
    """Dihedral angles and their gradients from coordinate-first corner arrays.

    Parameters
    ----------
    xi, xj, xk, xl : (3, ...) arrays
        Hinge corners (diagonal ``i-j``, wings ``k``, ``l``), coordinate first.
    grad : bool

    Returns
    -------
    theta : (...) array
    G : (4, 3, ...) array or None
        Gradient w.r.t. ``x_i, x_j, x_k, x_l``.
    """
    e = xj - xi
    dk = xk - xi
    dl = xl - xi
    n1 = cross(dk, e)
    n2 = cross(e, dl)
    e2 = dot(e, e)
    el = np.sqrt(e2)
    theta = np.arctan2(dot(e, cross(n1, n2)) / el, dot(n1, n2))
    if not grad:
        return theta, None
    # |d theta / dx_k| = 1 / (distance of x_k from the diagonal's line); capped
    # at 1e4 / |e| so that a collapsed triangle in a poor start (where the
    # angle is undefined) cannot swamp the normal equations.
    floor = (_MIN_WING_HEIGHT * e2) ** 2 + _TINY_AREA2
    gk = n1 * (el / np.maximum(dot(n1, n1), floor))
    gl = n2 * (el / np.maximum(dot(n2, n2), floor))
    ak = dot(dk, e) / e2
    al = dot(dl, e) / e2
    gi = gk * (ak - 1.0) + gl * (al - 1.0)
    gj = -(gk * ak + gl * al)
    return theta, np.stack([gi, gj, gk, gl])


def _coordinate_first(V: np.ndarray) -> np.ndarray:
    """(..., nv, 3) -> contiguous (3, ..., nv): gathers along the last axis are fast."""
    return np.ascontiguousarray(np.moveaxis(V, -1, 0))


def length_gradients(V: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Gradients of pair distances w.r.t. the two end vertices.

    Parameters
    ----------
    V : (..., nv, 3) array
    pairs : (P, 2) int array

    Returns
    -------
    G : (..., P, 2, 3) array
        ``G[..., p, 0]`` w.r.t. ``V[pairs[p, 0]]`` and ``G[..., p, 1]`` w.r.t.
        ``V[pairs[p, 1]]``.
    """
    d = V[..., pairs[:, 1], :] - V[..., pairs[:, 0], :]
    u = d / np.sqrt((d * d).sum(-1, keepdims=True))
    return np.stack([-u, u], axis=-2)


def angle_gradients(V: np.ndarray, hinges: np.ndarray) -> np.ndarray:
    """Gradients of the dihedral angles w.r.t. the four hinge vertices.

    Parameters
    ----------
    V : (..., nv, 3) array
    hinges : (H, 4) int array
        ``(i, j, k, l)`` as in :mod:`shapemesh.geometry.features`.

    Returns
    -------
    G : (..., H, 4, 3) array
        Gradient w.r.t. ``V[i], V[j], V[k], V[l]`` in that order; the four sum
        to zero (translation) and ``sum x_v x G_v = 0`` (rotation).
    """
    C = _coordinate_first(V)
    _, G = hinge_terms(*(C[..., hinges[:, a]] for a in range(4)))
    return np.moveaxis(G, (0, 1), (-2, -1))


class BatchJacobian:
    """The block-diagonal sparse Jacobian of :func:`residuals` over a batch.

    The sparsity pattern of one mesh (6 entries per length row, 12 per angle
    row, in vertex-then-coordinate order) is built once; :meth:`__call__`
    fills in the values for any number of meshes.

    Attributes
    ----------
    cols : (nnz,) int array
        The column (``3 v + c``) of each Jacobian value of one mesh, in
        pattern order: the 6 of each length row, then the 12 of each angle row.

    Parameters
    ----------
    layout : FeatureLayout
    nv : int
        Vertices per mesh.
    """

    def __init__(self, layout: FeatureLayout, nv: int):
        self.layout = layout
        self.nv = nv
        self._pairs = layout.pairs.astype(np.int64)
        self._hinges = layout.hinges.astype(np.int64)
        xyz = np.arange(3)
        cols_len = (3 * self._pairs[:, :, None] + xyz).reshape(-1)
        cols_ang = (3 * self._hinges[:, :, None] + xyz).reshape(-1)
        self.cols = np.concatenate([cols_len, cols_ang])
        self.nnz = self.cols.size
        self.D = layout.dim
        self._P = len(self._pairs)
        row_nnz = np.concatenate([np.full(self._P, 6), np.full(len(self._hinges), 12)])
        self._indptr = np.concatenate([[0], np.cumsum(row_nnz)])

    def residuals_and_values(self, V: np.ndarray, features: np.ndarray, w):
        """Residuals ``(N, D)`` and Jacobian values in pattern order ``(N, nnz)``."""
        N = V.shape[0]
        C = _coordinate_first(V)                         # (3, N, nv)
        a, b = self._pairs[:, 0], self._pairs[:, 1]
        d = C[:, :, b] - C[:, :, a]
        L = np.sqrt(dot(d, d))
        u = d / L
        h = self._hinges
        theta, G = hinge_terms(C[:, :, h[:, 0]], C[:, :, h[:, 1]], C[:, :, h[:, 2]], C[:, :, h[:, 3]])
        w = np.asarray(w, dtype=np.float64).reshape(N, 1)
        r = np.concatenate([L - features[:, :self._P],
                            w * wrap_angle(theta - features[:, self._P:])], 1)
        gL = np.stack([-u, u]).transpose(2, 3, 0, 1).reshape(N, -1)        # (N, P * 6)
        gA = (G * w).transpose(2, 3, 0, 1).reshape(N, -1)                  # (N, H * 12)
        return r, np.concatenate([gL, gA], axis=1)

    def diag_median(self, data: np.ndarray) -> np.ndarray:
        """Median over the columns of the diagonal of ``J^T J``, per mesh ``(N,)``."""
        N, n = data.shape[0], 3 * self.nv
        idx = (self.cols[None, :] + n * np.arange(N)[:, None]).ravel()
        d = np.bincount(idx, weights=(data * data).ravel(), minlength=N * n).reshape(N, n)
        return np.median(d, axis=1)

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """The ``(N D, N 3 nv)`` CSR matrix of values ``data (N, nnz)``."""
        N = data.shape[0]
        cols = (self.cols[None, :] + (3 * self.nv) * np.arange(N)[:, None]).ravel()
        indptr = np.concatenate(
            [(self._indptr[:-1][None, :] + self.nnz * np.arange(N)[:, None]).ravel(), [self.nnz * N]])
        return sp.csr_matrix((data.ravel(), cols, indptr), shape=(N * self.D, N * 3 * self.nv))

    def __call__(self, V: np.ndarray, w) -> sp.csr_matrix:
        """The Jacobian of the batch ``V (N, nv, 3)``: ``(N D, N 3 nv)`` CSR."""
        V = np.asarray(V, dtype=np.float64)
        _, data = self.residuals_and_values(V, np.zeros((V.shape[0], self.D)), w)
        return self.matrix(data)


def jacobian(V: np.ndarray, layout: FeatureLayout, w) -> sp.csr_matrix:
    """The block-diagonal Jacobian of :func:`residuals` for ``V (N, nv, 3)``.

    Convenience wrapper around :class:`BatchJacobian` (which a solver keeps to
    reuse the sparsity pattern).
    """
    V = np.asarray(V, dtype=np.float64)
    if V.ndim == 2:
        V = V[None]
    return BatchJacobian(layout, V.shape[1])(V, np.broadcast_to(np.asarray(w, float), (V.shape[0],)))
