"""A user's mesh mapped into a model's frame and back, exactly."""

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.obj import read_obj
from shapemesh.user_mesh import fit_user_grid
from tests.conftest import DATA, random_rotation, smooth_grid


def user_frame_copy(V, F, seed):
    """Move, rotate, scale and renumber a canonical mesh, as a user's file would be."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))  # new index of each old vertex
    U = np.empty_like(V)
    U[perm] = 7.5 * V @ random_rotation(rng).T + [100, -20, 5]
    return U, perm[F]


def test_round_trip_and_invariance_to_the_user_frame():
    n = 5
    V = smooth_grid(n, seed=1)
    F = grid_faces(n)
    L = feature_layout(F)
    m0 = fit_user_grid(V, F, size=n, layout=L, mean_length=0.6)
    U, FU = user_frame_copy(V, F, seed=3)
    m1 = fit_user_grid(U, FU, size=n, layout=L, mean_length=0.6)
    # Back to the user's coordinates and numbering exactly.
    assert np.abs(m1.to_user_mesh(m1.model_vertices) - U).max() < 1e-10
    # Features in the model frame: the user's, scaled to the model's mean length.
    X = compute_features(m1.model_vertices, L)
    assert abs(X[:L.n_lengths].mean() - 0.6) < 1e-12
    # The model-frame mesh is the same whichever frame and numbering it came in,
    # up to the grid's own symmetry (the corner rule picks one of 8 numberings).
    A, B = m0.model_vertices, m1.model_vertices
    XA, XB = compute_features(A, L), compute_features(B, L)
    assert np.allclose(np.sort(XA[:L.n_lengths]), np.sort(XB[:L.n_lengths]), atol=1e-10)


def test_rhino_hypar_maps_into_a_model_frame():
    m = read_obj(DATA / "hypar.obj")
    L = feature_layout(grid_faces(8))
    g = fit_user_grid(m.V, m.quads(), size=8, layout=L, mean_length=0.4)
    assert abs(g.model_vertices.mean(0)).max() < 1e-12
    targets = g.points_to_model(m.V[:3])
    assert np.allclose(g.to_user(targets), m.V[:3])


def test_size_mismatch_is_refused():
    L = feature_layout(grid_faces(4))
    with pytest.raises(ShapemeshError, match="8x8 grid but the model was trained on 4x4"):
        m = read_obj(DATA / "hypar.obj")
        fit_user_grid(m.V, m.quads(), size=4, layout=L, mean_length=0.4)
