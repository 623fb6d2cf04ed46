"""shapemesh.integrate.sparse: the SPD solvers against dense and scipy solves."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.incidence import Incidence
from shapemesh.integrate.residuals import BatchJacobian, angle_weights
from shapemesh.integrate.sparse import (BandedSPD, FrontalCholesky, cholesky, inverse_lower, nested_dissection,
                                        summing_matrix)
from shapemesh.mesh.grid import grid_faces
from tests.test_gn import smooth_grid


def random_rows(lay, nv, M, seed):
    """Random Jacobian values on a grid's pattern and residuals: M random SPD systems
    ``J^T J + mu I`` with the sparsity of that grid's normal equations."""
    rng = np.random.default_rng(seed)
    BJ = BatchJacobian(lay, nv)
    return BJ, rng.standard_normal((M, BJ.nnz)), rng.standard_normal((M, lay.dim))


@pytest.mark.parametrize("n,leaf", [(3, None), (6, 8), (10, 12)])
def test_frontal_matches_a_dense_solve_on_random_systems(n, leaf):
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    M = 4
    BJ, vals, r = random_rows(lay, nv, M, seed=n)
    mu = np.array([1e-6, 1e-3, 1e-1, 10.0])
    dx, g = FrontalCholesky(lay, nv, leaf=leaf).solve(vals, r, mu)
    assert dx.shape == g.shape == (M, 3 * nv)
    for m in range(M):                                  # each mesh its own system
        J = BJ.matrix(vals[m:m + 1]).toarray()
        A = J.T @ J + mu[m] * np.eye(3 * nv)
        assert np.allclose(g[m], J.T @ r[m], atol=1e-12)
        ref = np.linalg.solve(A, -J.T @ r[m])
        assert np.abs(dx[m] - ref).max() < 1e-8 * np.abs(ref).max()


def test_frontal_matches_sparse_direct_on_gauss_newton_systems():
    n, N = 6, 3
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    V = smooth_grid(n, N, seed=5)
    target = compute_features(V, lay) + 0.01
    w = angle_weights(target, lay)
    BJ = BatchJacobian(lay, nv)
    r, vals = BJ.residuals_and_values(V, target, w)
    mu = np.array([1e-3, 1e-1, 1.0])
    dx, g = FrontalCholesky(lay, nv, leaf=8).solve(vals, r, mu)
    J = BJ.matrix(vals)
    A = (J.T @ J + sp.diags(np.repeat(mu, 3 * nv))).tocsc()
    g_ref = J.T @ r.ravel()
    assert np.allclose(g.ravel(), g_ref, atol=1e-12)
    assert np.allclose(dx.ravel(), -spl.spsolve(A, g_ref), rtol=1e-8, atol=1e-10)


def test_frontal_batch_equals_one_at_a_time():
    n = 5
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    _, vals, r = random_rows(lay, nv, 3, seed=1)
    mu = np.array([1e-2, 1.0, 3.0])
    solver = FrontalCholesky(lay, nv)
    dx, _ = solver.solve(vals, r, mu)
    for m in range(3):
        one, _ = solver.solve(vals[m:m + 1], r[m:m + 1], mu[m:m + 1])
        assert np.allclose(one[0], dx[m], rtol=1e-12, atol=1e-14)


def test_a_system_that_is_not_positive_definite_is_marked_not_raised():
    n = 3
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    _, vals, r = random_rows(lay, nv, 2, seed=2)
    mu = np.array([1.0, -1e6])                           # the second: hugely negative definite
    dx, _ = FrontalCholesky(lay, nv).solve(vals, r, mu)
    assert np.isfinite(dx[0]).all() and np.isnan(dx[1]).all()
    A = np.stack([np.eye(3), -np.eye(3)])
    L, fail = cholesky(A)
    assert list(fail) == [False, True] and np.array_equal(L[1], np.eye(3))


def test_nested_dissection_eliminates_every_vertex_once_and_separates():
    n = 12
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    inc = Incidence(lay, nv)
    I, kids, roots = nested_dissection(inc, leaf=10)
    assert np.array_equal(np.sort(np.concatenate(I)), np.arange(nv))
    # the vertices below each node's two children are not paired across
    def below(t):
        return np.concatenate([I[t]] + [below(c) for c in kids[t]])
    for t, ch in enumerate(kids):
        if len(ch) == 2:
            a, b = below(ch[0]), below(ch[1])
            side = np.zeros(nv, int)
            side[a], side[b] = 1, 2
            s = side[lay.pairs]
            assert not (((s[:, 0] == 1) & (s[:, 1] == 2)) | ((s[:, 0] == 2) & (s[:, 1] == 1))).any()
    assert len(roots) == 1


def test_helpers():
    rng = np.random.default_rng(0)
    L = np.tril(rng.standard_normal((4, 5, 5))) + 5 * np.eye(5)
    assert np.allclose(inverse_lower(L) @ L, np.eye(5))
    S = summing_matrix(np.array([2, 0, 2]), 3)
    assert np.array_equal(S @ np.array([1.0, 2.0, 4.0]), [2.0, 0.0, 5.0])


def test_banded_matches_a_dense_solve():
    n = 4
    nv = (n + 1) ** 2
    lay = feature_layout(grid_faces(n))
    BJ, vals, _ = random_rows(lay, nv, 1, seed=3)
    J = BJ.matrix(vals)
    H = (J.T @ J).tocoo()
    diag = H.diagonal() + 0.5
    b = np.random.default_rng(4).standard_normal(3 * nv)
    x = BandedSPD(H).solve(H, diag, b)
    A = H.toarray()
    A[np.diag_indices_from(A)] = diag
    assert np.allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
    assert BandedSPD(H).solve(H, -diag, b) is None        # not positive definite
