"""The facts SPEC section 1 lists for the Alexa-Wardetzky Laplacian and its modes."""

import numpy as np
import pytest
import scipy.linalg

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.laplacian import polygon_laplacian, smooth_modes
from shapemesh.mesh.grid import flat_grid, grid_faces, vertex_index


def perturbed_grid(n, rng, in_plane=0.3, z=0.0):
    """Flat grid with interior vertices moved in-plane by up to ``in_plane`` of the
    spacing (the boundary, hence the area, stays), plus random heights ``z``."""
    V = flat_grid(n)
    h = 2.0 / n
    i, j = np.divmod(np.arange(V.shape[0]), n + 1)
    interior = (i > 0) & (i < n) & (j > 0) & (j < n)
    V[interior, :2] += rng.uniform(-in_plane, in_plane, (interior.sum(), 2)) * h
    V[:, 2] += z * rng.standard_normal(V.shape[0])
    return V, interior


def triangulated(n, rng):
    """Grid faces split along a random diagonal each."""
    tris = []
    for a, b, c, d in grid_faces(n):
        tris += [[a, b, c], [a, c, d]] if rng.random() < 0.5 else [[a, b, d], [b, c, d]]
    return np.array(tris)


def random_rotation(rng):
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def fan_mesh(rng, z=0.0):
    """A quad, three triangles and a pentagon around one interior vertex (0)."""
    angles = np.arange(8) * np.pi / 4
    ring = np.stack([np.cos(angles), np.sin(angles), np.zeros(8)], axis=1)
    ring[:, :2] *= rng.uniform(0.8, 1.2, (8, 1))
    V = np.vstack([[0.0, 0.0, 0.0], ring])
    V[:, 2] += z * rng.standard_normal(9)
    F = [[0, 1, 2, 3], [0, 3, 4], [0, 4, 5, 6, 7], [0, 7, 8], [0, 8, 1]]
    return V, F


def cotan_laplacian(V, T):
    """Positive cotangent Laplacian, one triangle at a time: L_ij = -(cot a + cot b)/2."""
    n = V.shape[0]
    L = np.zeros((n, n))
    for tri in T:
        for corner in range(3):
            o, i, j = tri[corner], tri[(corner + 1) % 3], tri[(corner + 2) % 3]
            u, v = V[i] - V[o], V[j] - V[o]
            cot = np.dot(u, v) / np.linalg.norm(np.cross(u, v))
            L[i, j] -= cot / 2
            L[j, i] -= cot / 2
    L -= np.diag(L.sum(axis=1))
    return L


def zero_eigenvalue_count(W):
    w = np.linalg.eigvalsh(W.toarray())
    return int(np.sum(np.abs(w) < 1e-10 * np.abs(w).max())), w


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def two_component_mesh(rng):
    V1, _ = perturbed_grid(3, rng, z=0.2)
    V2, _ = perturbed_grid(4, rng, z=0.2)
    V2 += [5.0, 0.0, 1.0]
    F = np.vstack([grid_faces(3), grid_faces(4) + V1.shape[0]])
    return np.vstack([V1, V2]), F, V1.shape[0]


# ---------------------------------------------------------------- W and M

@pytest.mark.parametrize("lam", [0.5, 2.0])
def test_W_symmetric_psd_and_kills_constants(rng, lam):
    for V, F in [(perturbed_grid(5, rng, z=0.3)[0], grid_faces(5)), fan_mesh(rng, z=0.3)]:
        W, M = polygon_laplacian(V, F, lam)
        assert W.shape == M.shape == (V.shape[0],) * 2
        assert abs(W - W.T).max() == 0
        np.testing.assert_allclose(W @ np.ones(V.shape[0]), 0, atol=1e-12)
        assert np.linalg.eigvalsh(W.toarray()).min() > -1e-12


@pytest.mark.parametrize("lam", [0.1, 0.5, 2.0, 10.0])
def test_one_zero_eigenvalue_per_component(rng, lam):
    V, F = perturbed_grid(4, rng, z=0.3)[0], grid_faces(4)
    assert zero_eigenvalue_count(polygon_laplacian(V, F, lam)[0])[0] == 1
    V, F, _ = two_component_mesh(rng)
    count, _ = zero_eigenvalue_count(polygon_laplacian(V, F, lam)[0])
    assert count == 2


def test_lam_zero_leaves_spurious_kernel_on_quads():
    # Why lam > 0: without it a quad's inner product is rank 2 on its 3-dim
    # space of edge differences, and W gains non-constant zero modes.
    count, _ = zero_eigenvalue_count(polygon_laplacian(flat_grid(4), grid_faces(4), 0.0)[0])
    assert count > 1


@pytest.mark.parametrize("lam", [0.5, 2.0])
def test_linear_precision_on_planar_irregular_meshes(rng, lam):
    V, interior = perturbed_grid(6, rng, in_plane=0.35)
    R, t = random_rotation(rng), rng.standard_normal(3)
    meshes = [(V @ R.T + t, grid_faces(6), interior)]
    Vf, Ff = fan_mesh(rng)
    meshes.append((Vf @ R.T + t, Ff, np.arange(9) == 0))
    for X, F, inner in meshes:
        W, _ = polygon_laplacian(X, F, lam)
        scale = abs(W).max()
        linear = np.column_stack([X, X @ rng.standard_normal(3) + 1.5])
        residual = W @ linear
        assert np.abs(residual[inner]).max() < 1e-12 * scale * np.abs(X).max()
        # not vacuous: boundary rows are far from zero
        assert np.abs(residual[~inner]).max() > 1e-3 * scale


@pytest.mark.parametrize("lam", [0.0, 0.5, 2.0, 7.0])
def test_equals_cotan_laplacian_on_triangles(rng, lam):
    V = perturbed_grid(5, rng, z=0.4)[0]
    T = triangulated(5, rng)
    W, _ = polygon_laplacian(V, T, lam)
    np.testing.assert_allclose(W.toarray(), cotan_laplacian(V, T), atol=1e-12)


def test_mass_sums_to_area(rng):
    V, _ = perturbed_grid(5, rng, in_plane=0.3)
    _, M = polygon_laplacian(V, grid_faces(5))
    assert M.nnz == V.shape[0] and np.isclose(M.sum(), 4.0, rtol=1e-13)

    V = perturbed_grid(5, rng, z=0.4)[0]
    F = grid_faces(5)
    _, M = polygon_laplacian(V, F)
    # vector area of a quad: half the cross product of its diagonals
    a = 0.5 * np.cross(V[F[:, 2]] - V[F[:, 0]], V[F[:, 3]] - V[F[:, 1]])
    assert np.isclose(M.sum(), np.linalg.norm(a, axis=1).sum(), rtol=1e-13)

    V, F = fan_mesh(rng, z=0.3)
    _, M = polygon_laplacian(V, F)
    area = sum(np.linalg.norm(0.5 * np.cross(V[f], V[np.roll(f, -1)]).sum(axis=0)) for f in F)
    assert np.isclose(M.sum(), area, rtol=1e-13)


@pytest.mark.parametrize("lam", [0.5, 2.0])
@pytest.mark.parametrize("side", [2.0, 0.3, 50.0])
def test_regular_grid_stencil_is_scale_invariant(lam, side):
    # On a planar mesh scaling by h multiplies E and B by h and |f| by h^2:
    # B B^T/|f| and C are unchanged, so W is too, and M scales by h^2.
    n = 4
    W, M = polygon_laplacian(flat_grid(n, side), grid_faces(n), lam)
    p = vertex_index(n, 2, 2)
    stencil = W[p].toarray().reshape(n + 1, n + 1)[1:4, 1:4]
    edge, diagonal, centre = -2 * lam, lam - 0.5, 2 + 4 * lam
    expected = np.array([[diagonal, edge, diagonal],
                         [edge, centre, edge],
                         [diagonal, edge, diagonal]])
    np.testing.assert_allclose(stencil, expected, atol=1e-12)
    assert W[p].nnz <= 9
    assert np.isclose(M[p, p], (side / n) ** 2)


def test_invariant_under_rigid_motion_and_scaling(rng):
    V, F = fan_mesh(rng, z=0.3)
    W, M = polygon_laplacian(V, F)
    W2, M2 = polygon_laplacian(3.0 * V @ random_rotation(rng).T + [1.0, -2.0, 4.0], F)
    np.testing.assert_allclose(W2.toarray(), W.toarray(), atol=1e-12)
    np.testing.assert_allclose(M2.toarray(), 9.0 * M.toarray(), rtol=1e-12)


def test_array_and_list_faces_agree(rng):
    V = perturbed_grid(3, rng, z=0.3)[0]
    F = grid_faces(3)
    W1, M1 = polygon_laplacian(V, F)
    W2, M2 = polygon_laplacian(V, [list(f) for f in F])
    assert abs(W1 - W2).max() == 0 and abs(M1 - M2).max() == 0


def test_bad_input_raises_shapemesh_error(rng):
    V, F = flat_grid(2), grid_faces(2)
    with pytest.raises(ShapemeshError, match=r"\(n, 3\)"):
        polygon_laplacian(V[:, :2], F)
    with pytest.raises(ShapemeshError, match="NaN"):
        polygon_laplacian(np.where(V == V[0], np.nan, V), F)
    with pytest.raises(ShapemeshError, match="indices"):
        polygon_laplacian(V, F + 1)
    with pytest.raises(ShapemeshError, match="at least 3"):
        polygon_laplacian(V, [[0, 1]])
    with pytest.raises(ShapemeshError, match="zero vector area"):
        polygon_laplacian(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), [[0, 1, 2]])
    with pytest.raises(ShapemeshError, match="lam"):
        polygon_laplacian(V, F, -1.0)
    with pytest.raises(ShapemeshError, match="no face"):
        smooth_modes(np.vstack([V, [[5.0, 5.0, 5.0]]]), F)


# ---------------------------------------------------------------- modes

def check_modes(V, F, values, modes, components):
    W, M = polygon_laplacian(V, F)
    k = values.size
    assert modes.shape == (V.shape[0], k)
    np.testing.assert_allclose(modes.T @ (M @ modes), np.eye(k), atol=1e-10)
    assert np.all(np.diff(values) >= 0) and values[0] > 1e-8
    np.testing.assert_allclose(W @ modes, (M @ modes) * values, atol=1e-9 * values.max())
    # the constants (per component) are gone: every mode is M-orthogonal to them
    np.testing.assert_allclose(components.T @ (M @ modes), 0, atol=1e-10)


def test_modes_of_small_grid_are_capped_and_orthonormal():
    V, F = flat_grid(4), grid_faces(4)
    values, modes = smooth_modes(V, F)
    assert values.shape == (24,)
    check_modes(V, F, values, modes, np.ones((25, 1)))
    values5, modes5 = smooth_modes(V, F, count=5)
    np.testing.assert_allclose(values5, values[:5], rtol=1e-10)


def test_modes_drop_one_constant_per_component(rng):
    V, F, n1 = two_component_mesh(rng)
    values, modes = smooth_modes(V, F)
    n = V.shape[0]
    assert values.shape == (n - 2,)
    indicators = np.zeros((n, 2))
    indicators[:n1, 0] = indicators[n1:, 1] = 1
    check_modes(V, F, values, modes, indicators)


def test_mixed_polygon_mesh_modes(rng):
    V, F = fan_mesh(rng, z=0.3)
    values, modes = smooth_modes(V, F, count=3)
    assert values.shape == (3,)
    check_modes(V, F, values, modes, np.ones((9, 1)))


def test_dense_and_sparse_paths_agree(rng):
    # an irregular mesh, so the eigenvalues are simple and modes defined up to sign
    V = perturbed_grid(12, rng, in_plane=0.3, z=0.1)[0]
    F = grid_faces(12)
    dense = smooth_modes(V, F, count=30, method="dense")
    sparse = smooth_modes(V, F, count=30, method="sparse")
    np.testing.assert_allclose(sparse[0], dense[0], rtol=1e-8)
    signs = np.sign(np.sum(dense[1] * sparse[1], axis=0))
    np.testing.assert_allclose(sparse[1] * signs, dense[1], atol=1e-7)
    check_modes(V, F, *sparse, np.ones((V.shape[0], 1)))
    assert scipy.linalg.norm(sparse[1] - dense[1]) < 1e-6  # same sign convention too
