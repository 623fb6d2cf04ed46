"""Features -> vertices by any of the four methods (shapemesh/integration.py): the dispatch and its errors.

Facts checked: the methods are the four; gn and lm-thesis are the exact
solver's answers unchanged; net is the network's batched answer untouched;
net+gn starts there and ends exact; unknown methods and a method without what
it needs are refused with a message that says so.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate import api
from shapemesh.integration import METHODS, integrate
from shapemesh.mesh.grid import grid_faces
from shapemesh.nn.checkpoint import load_model
from shapemesh.nn.integrator import predict_vertices
from tests.conftest import grid_frame_meshes, smooth_grid

N = 4


@pytest.fixture(scope="module")
def meshes():
    """Three smooth 4x4 meshes in the grid frame, their float64 features and layout."""
    return grid_frame_meshes(N)


def test_methods_are_the_four():
    assert METHODS == ("gn", "lm-thesis", "net", "net+gn")


@pytest.mark.parametrize("method", ["gn", "lm-thesis"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_exact_methods_are_the_solvers_answers(meshes, method, dtype):
    V, X, layout = meshes
    done = []
    r = integrate(X.astype(dtype), layout, V.shape[1], method=method, size=N, progress=done.append)
    e = api.integrate(X.astype(dtype), layout, V.shape[1], method=method, size=N)
    assert r.method == method and sum(done) == 3
    assert np.array_equal(r.V, e.V) and np.array_equal(r.residual, e.residual)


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
    layout3 = feature_layout(grid_faces(3))
    X3 = compute_features(smooth_grid(3)[None], layout3)
    with pytest.raises(ShapemeshError, match="model was trained on 4x4 grids"):
        integrate(X3, layout3, 16, method="net", size=3, model=load_model(tiny_models[0]))
