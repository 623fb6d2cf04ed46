"""Features -> vertices by an exact solver (shapemesh/integrate/api.py): frames, starts and errors.

Facts checked: gn and lm-thesis give back a mesh from its exact features, in
the canonical frame the dataset uses; gn from a given start ends exact; one
feature vector is a batch of one; progress counts every mesh; the networks'
methods are not this module's, and lm-thesis without a grid is refused with a
message that says so. The four methods' dispatch: tests/test_integration.py.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import canonical_frame, kabsch, pca_align
from shapemesh.integrate.api import SOLVERS, Integration, integrate
from shapemesh.mesh.grid import flat_grid
from tests.conftest import grid_frame_meshes

N = 4


@pytest.fixture(scope="module")
def meshes():
    """Three smooth 4x4 meshes in the grid frame, their float64 features and layout."""
    return grid_frame_meshes(N)


def test_the_solvers_are_the_exact_two():
    assert SOLVERS == ("gn", "lm-thesis")


@pytest.mark.parametrize("method", ["gn", "lm-thesis"])
def test_exact_features_give_the_mesh_back_in_the_grid_frame(meshes, method):
    V, X, layout = meshes
    done = []
    r = integrate(X, layout, V.shape[1], method=method, size=N, progress=done.append)
    assert isinstance(r, Integration) and r.method == method and r.V.shape == V.shape and r.seconds >= 0
    assert r.residual is not None and r.residual.shape == (3,)
    assert sum(done) == 3                                                   # progress: every mesh, once
    assert np.allclose(r.V, canonical_frame(r.V, "grid", reference=flat_grid(N)), atol=1e-9)  # in the frame
    tol = 1e-8 if method == "gn" else 1e-4  # gn is exact; the thesis's LM stops at its own tolerance
    assert np.abs(kabsch(r.V, V) - V).max() < tol
    if method == "gn":
        assert np.abs(r.V - V).max() < 1e-8 and r.residual.max() < 1e-8


def test_one_feature_vector_is_a_batch_of_one(meshes):
    V, X, layout = meshes
    r = integrate(X[1], layout, V.shape[1], size=N)
    assert r.V.shape == (1, 25, 3) and np.abs(r.V[0] - V[1]).max() < 1e-8


def test_float32_features_as_featurize_stores_them(meshes):
    V, X, layout = meshes
    r = integrate(X.astype(np.float32), layout, V.shape[1], size=N)
    assert np.abs(r.V - V).max() < 1e-4 * np.abs(V).max()  # exact to the features' float32 rounding


def test_pca_frame_for_any_mesh(meshes):
    V, X, layout = meshes
    r = integrate(X, layout, V.shape[1], align="pca")  # no grid size: the principal-axes frame
    assert np.allclose(pca_align(r.V), r.V, atol=1e-9)
    assert np.abs(kabsch(r.V, V) - V).max() < 1e-8


def test_gn_from_a_given_start_ends_exact(meshes):
    """A start near the mesh (the network's answer, for net+gn) ends at the mesh, in the grid frame."""
    V, X, layout = meshes
    rng = np.random.default_rng(0)
    r = integrate(X, layout, V.shape[1], size=N, start=V + 0.02 * rng.normal(size=V.shape))
    assert r.method == "gn" and r.residual.max() < 1e-8 and np.abs(r.V - V).max() < 1e-8


def test_the_networks_methods_and_lm_thesis_without_a_grid_are_refused(meshes):
    V, X, layout = meshes
    with pytest.raises(ShapemeshError, match=r"unknown method 'net'; choose one of gn, lm-thesis$"):
        integrate(X, layout, 25, method="net", size=N)  # shapemesh.integration's, above the networks
    with pytest.raises(ShapemeshError, match="lm-thesis starts from the flat grid, so it needs a grid mesh"):
        integrate(X, layout, 25, method="lm-thesis")  # no size: not known to be a grid
