"""shapemesh.integrate.residuals: the residual vector and its Jacobian.

Mathematical facts: zero on a mesh's own features, the analytic Jacobian
against finite differences and autograd, blindness to rigid motions (values
and gradients), the batch Jacobian block-diagonal.
"""

import numpy as np
import pytest

from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.residuals import (BatchJacobian, angle_gradients, angle_weights, jacobian,
                                           length_gradients, residuals)
from shapemesh.integrate.vec3 import cross, dot
from shapemesh.mesh.grid import grid_faces
from tests.conftest import random_rotation
from tests.test_gn import smooth_grid


def test_residual_is_zero_on_a_meshs_own_features():
    n = 4
    V = smooth_grid(n, 3, seed=0)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay)
    r = residuals(V, F, lay, angle_weights(F, lay))
    assert r.shape == (3, lay.dim) and np.abs(r).max() < 1e-13


def test_residual_and_jacobian_are_invariant_under_rigid_motion():
    """Lengths and dihedral angles do not see a rotation or translation: the residual
    is unchanged and the Jacobian rotates with the mesh (J' = J (I x R^T))."""
    n = 3
    V = smooth_grid(n, 1, seed=6)[0]
    lay = feature_layout(grid_faces(n))
    target = compute_features(V, lay)[None] + 0.02
    w = np.array([0.6])
    R = random_rotation(np.random.default_rng(1))
    M = V @ R.T + np.array([0.3, -1.0, 2.0])
    assert np.abs(residuals(M[None], target, lay, w) - residuals(V[None], target, lay, w)).max() < 1e-12
    J, JM = jacobian(V, lay, w).toarray(), jacobian(M, lay, w).toarray()
    nv = len(V)
    assert np.abs(JM - J @ np.kron(np.eye(nv), R.T)).max() < 1e-9


def test_angle_residual_wraps_at_pi():
    """A target angle just across +-pi from the mesh's is a small residual, not 2 pi."""
    n = 2
    V = smooth_grid(n, 1, seed=3)
    lay = feature_layout(grid_faces(n))
    F = compute_features(V, lay)
    shifted = F.copy()
    shifted[:, lay.n_lengths:] += 2 * np.pi
    assert np.abs(residuals(V, shifted, lay, np.ones(1))).max() < 1e-12


def test_jacobian_matches_finite_differences():
    n = 3
    V = smooth_grid(n, 1, seed=1)[0]
    lay = feature_layout(grid_faces(n))
    target = compute_features(V, lay)[None] + 0.01
    w = np.array([0.7])
    J = jacobian(V, lay, w).toarray()
    x = V.ravel()
    eps = 1e-6

    def r(xv):
        return residuals(xv.reshape(1, -1, 3), target, lay, w)[0]

    Jfd = np.stack([(r(x + eps * e) - r(x - eps * e)) / (2 * eps) for e in np.eye(x.size)], 1)
    assert np.abs(J - Jfd).max() < 1e-6 * max(1.0, np.abs(J).max())


def test_jacobian_matches_torch_autograd():
    torch = pytest.importorskip("torch")
    n = 2
    V = smooth_grid(n, 1, seed=2)[0]
    lay = feature_layout(grid_faces(n))
    Jt = torch.autograd.functional.jacobian(
        lambda t: compute_features(t, lay), torch.tensor(V, dtype=torch.float64))
    Jt = Jt.reshape(lay.dim, -1).numpy()
    J = jacobian(V, lay, 1.0).toarray()
    assert np.abs(J - Jt).max() < 1e-10


def test_gradients_are_blind_to_rigid_motions():
    V = smooth_grid(3, 1, seed=3)[0]
    lay = feature_layout(grid_faces(3))
    G = angle_gradients(V, lay.hinges)                       # (H, 4, 3)
    assert np.abs(G.sum(1)).max() < 1e-9                     # translations
    torque = np.cross(V[lay.hinges], G).sum(1)               # rotations
    assert np.abs(torque).max() < 1e-9
    GL = length_gradients(V, lay.pairs)
    assert np.abs(GL.sum(1)).max() < 1e-12


def test_batch_jacobian_is_block_diagonal():
    V = smooth_grid(2, 3, seed=4)
    lay = feature_layout(grid_faces(2))
    w = np.array([0.3, 0.5, 0.7])
    J = BatchJacobian(lay, 9)(V, w)
    assert J.shape == (3 * lay.dim, 3 * 27)
    for n in range(3):
        block = J[n * lay.dim:(n + 1) * lay.dim].toarray()
        single = jacobian(V[n], lay, w[n]).toarray()
        assert np.allclose(block[:, n * 27:(n + 1) * 27], single)
        assert np.abs(np.delete(block, np.s_[n * 27:(n + 1) * 27], 1)).max() == 0


def test_batch_jacobian_columns_name_each_value():
    """``cols`` gives the column of each value: the length rows' are their two vertices' coordinates."""
    lay = feature_layout(grid_faces(2))
    BJ = BatchJacobian(lay, 9)
    a, b = lay.pairs[0]
    assert list(BJ.cols[:6]) == [3 * a, 3 * a + 1, 3 * a + 2, 3 * b, 3 * b + 1, 3 * b + 2]
    assert BJ.cols.size == BJ.nnz == 6 * lay.n_lengths + 12 * lay.n_angles


def test_coordinate_first_products_match_numpy():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((2, 3, 4, 5))
    assert np.allclose(cross(a, b), np.moveaxis(np.cross(np.moveaxis(a, 0, -1), np.moveaxis(b, 0, -1)), -1, 0))
    assert np.allclose(dot(a, b), (a * b).sum(0))
