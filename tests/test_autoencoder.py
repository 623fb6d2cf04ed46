"""The feature autoencoder (shapemesh/nn/autoencoder.py): PCA underneath, its model file, encode and decode.

Facts checked: an untrained improved-recipe model is PCA's reconstruction
exactly; the model file stores the encodings' principal directions
(latent_pca) and its frozen integrator, and loads with
``torch.load(weights_only=True)`` to the same outputs; encode, decode and the
differentiable decoder agree with the module.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from shapemesh.data.store import open_dataset
from shapemesh.errors import ShapemeshError
from shapemesh.nn.augment import grid_symmetries
from shapemesh.nn.autoencoder import (
    RECIPES, decode_features, decoder_to_vertices, encode_features, integrator_of, latent_pca, principal_basis,
    reconstruction_loss,
)
from shapemesh.nn.checkpoint import load_model, load_plain, save_model
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder
from shapemesh.nn.integrator import predict_vertices
from shapemesh.nn.training_data import feature_statistics


@pytest.fixture(scope="module")
def features(tiny_dataset):
    with open_dataset(tiny_dataset) as ds:
        return ds.features().astype(np.float64), ds.layout(), ds.split("train")


# --- PCA underneath ----------------------------------------------------------------------------

def test_untrained_improved_autoencoder_is_pca_exactly():
    rng = np.random.default_rng(0)
    D, k = 12, 5
    S = rng.normal(size=(200, D)) @ rng.normal(size=(D, D))
    S -= S.mean(0)
    B = principal_basis(S, k)
    assert np.allclose(B.T @ B, np.eye(k), atol=1e-12)
    _, _, Wt = np.linalg.svd(S, full_matrices=False)          # the same subspace as the SVD's
    assert np.allclose(np.abs(B.T @ Wt[:k].T), np.eye(k), atol=1e-8)
    m = FeatureAutoencoder(AutoencoderConfig(n_in=D, hidden=16, layers=2, latent=k + 2, linear=True))
    m.start_at_pca(torch.as_tensor(B, dtype=torch.float32), residual=0.1)
    x = torch.as_tensor(S[:7], dtype=torch.float32)          # x_mean 0, x_scale 1: features are standardised
    with torch.no_grad():
        rec = m(x).double().numpy()
    assert np.allclose(rec, S[:7] @ B @ B.T, atol=1e-5)        # the projection onto the top k components


def test_improved_start_on_a_dataset_is_its_symmetric_pca(features):
    """What train_autoencoder builds before its first step (the improved recipe: the 16 images' statistics
    and principal directions): decoding an encoding gives the features' projection onto the top components,
    in raw units."""
    X, layout, train = features
    recipe = RECIPES["improved"]
    assert recipe.linear and recipe.augment
    sym = grid_symmetries(4, layout)
    mean, scale = feature_statistics(X[train], sym)
    k = 8
    B = principal_basis((X[train] - mean) / scale, k, sym)
    torch.manual_seed(0)
    m = FeatureAutoencoder(AutoencoderConfig(n_in=layout.dim, hidden=32, layers=2, latent=k, linear=True))
    with torch.no_grad():
        m.x_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        m.x_scale.copy_(torch.as_tensor(scale, dtype=torch.float32))
    m.start_at_pca(torch.as_tensor(B, dtype=torch.float32), residual=0.1)
    with torch.no_grad():
        x = torch.as_tensor(X[:5], dtype=torch.float32)
        rec = m.unnormalise(m(x)).double().numpy()
    S = (X[:5] - mean) / scale
    assert np.abs(rec - (mean + scale * (S @ B @ B.T))).max() < 1e-4 * np.abs(X).max()


def test_symmetrised_basis_is_the_basis_of_all_images(tiny_dataset):
    with open_dataset(tiny_dataset) as ds:
        X, layout = ds.features().astype(np.float64), ds.layout()
    sym = grid_symmetries(4, layout)
    mean, scale = feature_statistics(X, sym)
    images = np.concatenate([X[:, i] * g for i, g in zip(sym.feature_index, sym.feature_sign)])
    S = (images - mean) / scale
    assert np.allclose(S.mean(0), 0, atol=1e-9)                # the statistics are the images'
    w = np.linalg.eigvalsh(S.T @ S / len(S))[::-1]
    k = 1 + int(np.argmax((w[:-1] - w[1:])[:20] / w[0]))       # a cut at a gap: symmetric data has equal pairs
    B, B_images = principal_basis((X - mean) / scale, k, sym), principal_basis(S, k)
    assert np.allclose(B @ B.T, B_images @ B_images.T, atol=1e-6)  # the same subspace


def test_reconstruction_loss_is_mse_in_standardised_units():
    torch.manual_seed(0)
    m = FeatureAutoencoder(AutoencoderConfig(n_in=6, hidden=8, layers=1, latent=3))
    with torch.no_grad():
        m.x_mean.copy_(torch.arange(6.0))
        m.x_scale.copy_(torch.linspace(0.5, 3.0, 6))
    x = torch.randn(4, 6) * 3 + 2
    with torch.no_grad():
        expected = ((m(x) - (x - m.x_mean) / m.x_scale) ** 2).mean()
        assert torch.allclose(reconstruction_loss(m, x), expected)


# --- the model file ------------------------------------------------------------------------------

def test_latent_pca_is_stored_and_is_the_encodings_principal_axes(tiny_dataset, tiny_models):
    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        X, train = ds.features(), ds.split("train")
    stored = {key: np.asarray(v, dtype=np.float64) for key, v in ae.extra["latent_pca"].items()}
    k = ae.config.latent
    assert stored["mean"].shape == (k,) and stored["directions"].shape == (k, k) and stored["std"].shape == (k,)
    fresh = latent_pca(ae.module, X[train], "cpu")
    for key in ("mean", "directions", "std"):  # what the file holds is what the training data give
        assert np.allclose(stored[key], fresh[key], atol=1e-5), key
    D = stored["directions"]
    assert np.allclose(D @ D.T, np.eye(k), atol=1e-5)                     # orthonormal rows
    assert np.all(np.diff(stored["std"]) <= 1e-6)                        # by falling spread
    Z = encode_features(ae, X[train])
    assert np.allclose(Z.mean(0), stored["mean"], atol=1e-5)
    spread = ((Z - stored["mean"]) @ D.T).std(0, ddof=1)                 # the data's spread along each
    assert np.allclose(spread, stored["std"], rtol=1e-4, atol=1e-6)


def test_model_file_loads_without_pickle_and_round_trips(tiny_models, tmp_path):
    ae = load_model(tiny_models[1])
    plain = torch.load(tiny_models[1], weights_only=True)  # tensors and plain values only: no code runs
    assert plain["kind"] == "autoencoder" and plain["config"]["latent"] == ae.config.latent
    assert set(plain["state_dict"]) == set(ae.module.state_dict())
    x = torch.randn(6, ae.config.n_in) * 0.1 + ae.module.x_mean
    again = tmp_path / "again.pt"
    save_model(again, "autoencoder", ae.module, ae.config,
               {k: v for k, v in load_plain(tiny_models[1]).items()
                if k not in ("format", "version", "kind", "config", "state_dict")})
    b = load_model(again)
    with torch.no_grad():
        assert torch.equal(ae.module(x), b.module(x))
        assert torch.equal(ae.module.encode(x), b.module.encode(x))
    for k, v in torch.load(again, weights_only=True)["state_dict"].items():
        assert torch.equal(v, plain["state_dict"][k]), k


def test_the_frozen_integrator_is_embedded(tiny_models, tiny_dataset):
    ae, net = load_model(tiny_models[1]), load_model(tiny_models[0])
    inner = integrator_of(ae)
    assert inner.kind == "integrator"
    with open_dataset(tiny_dataset) as ds:
        X = ds.features(np.arange(4))
    assert np.array_equal(predict_vertices(inner, X), predict_vertices(net, X))
    with pytest.raises(ShapemeshError, match="is an integrator model; this needs an autoencoder"):
        integrator_of(net)


# --- encode, decode ------------------------------------------------------------------------------

def test_encode_decode_and_the_differentiable_decoder_agree(tiny_models, tiny_dataset):
    ae = load_model(tiny_models[1])
    inner = integrator_of(ae)
    with open_dataset(tiny_dataset) as ds:
        X = ds.features(np.arange(5))
    Z = encode_features(ae, X)
    assert Z.shape == (5, ae.config.latent) and Z.dtype == np.float64
    Xr = decode_features(ae, Z)
    with torch.no_grad():
        m = ae.module
        direct = m.unnormalise(m(torch.as_tensor(X, dtype=torch.float32))).double().numpy()
    assert Xr.shape == X.shape and np.allclose(Xr, direct, atol=1e-5)  # decode(encode(x)) is the module's output
    decode = decoder_to_vertices(ae, inner)
    z = torch.tensor(Z[1], dtype=torch.float32, requires_grad=True)
    feats, V = decode(z)
    assert feats.shape == (ae.config.n_in,) and V.shape == (25, 3)
    assert np.allclose(feats.detach().double().numpy(), Xr[1], atol=1e-5)
    assert np.allclose(V.detach().double().numpy(), predict_vertices(inner, Xr[1:2])[0], atol=1e-5)
    V.sum().backward()  # the latent search's gradient reaches z, and only z: the networks are frozen
    assert z.grad is not None and torch.isfinite(z.grad).all() and z.grad.abs().max() > 0
    assert not any(p.requires_grad for p in (*ae.module.parameters(), *inner.module.parameters()))
