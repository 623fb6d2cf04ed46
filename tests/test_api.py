"""Features -> vertices by any method (shapemesh/integrate/api.py): dispatch, frames and errors.

Facts checked: gn and lm-thesis give back a mesh from its exact features, in
the canonical frame the dataset uses; net is the network's batched answer
untouched; net+gn starts there and ends exact; one feature vector is a batch
of one; progress counts every mesh; unknown methods and a method without what
it needs are refused with a message that says so.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import canonical_frame, kabsch, pca_align
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.api import METHODS, Integration, integrate
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.nn.checkpoint import load_model
from shapemesh.nn.integrator import predict_vertices
from tests.conftest import smooth_grid

N = 4


@pytest.fixture(scope="module")
def meshes():
    """Three smooth 4x4 meshes in the grid frame, their float64 features and layout."""
    layout = feature_layout(grid_faces(N))
    V = canonical_frame(np.stack([smooth_grid(N, seed=s) for s in range(3)]), "grid", reference=flat_grid(N))
    return V, compute_features(V, layout), layout


def test_methods_are_the_four():
    assert METHODS == ("gn", "lm-thesis", "net", "net+gn")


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


def test_net_is_the_networks_answer_and_net_gn_ends_exact(tiny_dataset, tiny_models):
    from shapemesh.data.store import open_dataset

    model = load_model(tiny_models[0])
    with open_dataset(tiny_dataset) as ds:
        idx = ds.split("val")[:3]
        X, T, layout = ds.features(idx), ds.vertices(idx), ds.layout()
    done = []
    net = integrate(X, layout, 25, method="net", size=N, model=model, progress=done.append)
    assert net.residual is None and sum(done) == 3
    assert np.array_equal(net.V, predict_vertices(model, X))  # the batched forward pass, not realigned
    refined = integrate(X, layout, 25, method="net+gn", size=N, model=model)
    assert refined.residual is not None and refined.residual.max() < 1e-4
    assert np.abs(refined.V - T).max() < 1e-4 * np.abs(T).max()  # exact (to float32 features), in T's frame
    assert np.abs(refined.V - T).max() < np.abs(net.V - T).max()


def test_unknown_method_and_missing_needs_are_refused(meshes, tiny_models):
    V, X, layout = meshes
    with pytest.raises(ShapemeshError, match=r"unknown method 'magic'; choose one of gn, lm-thesis, net, net\+gn"):
        integrate(X, layout, 25, method="magic", size=N)
    for method in ("net", "net+gn"):
        with pytest.raises(ShapemeshError,
                           match=rf"^method {re.escape(method)} needs an integration network: pass model INT.pt$"):
            integrate(X, layout, 25, method=method, size=N)
    with pytest.raises(ShapemeshError, match="lm-thesis starts from the flat grid, so it needs a grid mesh"):
        integrate(X, layout, 25, method="lm-thesis")  # no size: not known to be a grid
    layout3 = feature_layout(grid_faces(3))
    X3 = compute_features(smooth_grid(3)[None], layout3)
    with pytest.raises(ShapemeshError, match="model was trained on 4x4 grids"):
        integrate(X3, layout3, 16, method="net", size=3, model=load_model(tiny_models[0]))
