"""The trainers' shared preamble and input standardisation (shapemesh.nn.training_data)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.nn.augment import grid_symmetries
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder, IntegrationNet, IntegratorConfig
from shapemesh.nn.training_data import (column_moments, feature_statistics, load_training_data, pick_recipe,
                                        standardise_inputs, writable_model_path)


def test_moments_are_those_of_the_whole_array_in_float64():
    A = np.random.default_rng(0).normal(3.0, 2.0, size=(1000, 5)).astype(np.float32)
    m1, m2 = column_moments(A, chunk=77)
    assert m1.dtype == np.float64
    assert np.allclose(m1, A.astype(np.float64).mean(0), rtol=1e-12)
    assert np.allclose(m2, (A.astype(np.float64) ** 2).mean(0), rtol=1e-12)


def test_standardisation_round_trips_and_standardises(tiny_dataset):
    """The model's buffers standardise the training features (mean 0, std 1) and give them back exactly."""
    data = load_training_data(tiny_dataset, augment=False)
    Xt = data.X[data.train_idx].astype(np.float64)
    model = FeatureAutoencoder(AutoencoderConfig(n_in=Xt.shape[1], hidden=8, layers=1, latent=4))
    mean, scale = standardise_inputs(model, Xt)
    m, sc = feature_statistics(Xt)
    assert np.array_equal(mean, m) and np.array_equal(scale, sc)
    assert np.array_equal(model.x_mean.numpy(), mean.astype(np.float32))
    assert np.array_equal(model.x_scale.numpy(), scale.astype(np.float32))
    X = torch.as_tensor(Xt, dtype=torch.float32)
    S = model.normalise(X).double().numpy()
    assert np.allclose(S.mean(0), 0, atol=1e-4) and np.allclose(S.std(0), 1, atol=1e-3)
    assert torch.allclose(model.unnormalise(model.normalise(X)), X, rtol=1e-5, atol=1e-6)


def test_integrator_and_autoencoder_share_one_standardisation(tiny_dataset):
    data = load_training_data(tiny_dataset, augment=True)
    Xt = data.X[data.train_idx]
    D, nv = Xt.shape[1], data.V.shape[1]
    net = IntegrationNet(IntegratorConfig(n_in=D, n_vertices=nv, hidden=8, layers=1))
    ae = FeatureAutoencoder(AutoencoderConfig(n_in=D, hidden=8, layers=1, latent=4))
    standardise_inputs(net, Xt, data.sym)
    standardise_inputs(ae, Xt.astype(np.float64), data.sym)
    assert torch.equal(net.x_mean, ae.x_mean) and torch.equal(net.x_scale, ae.x_scale)


def test_symmetric_statistics_are_those_of_all_images(tiny_dataset):
    data = load_training_data(tiny_dataset, augment=True)
    Xt = data.X[data.train_idx].astype(np.float64)
    sym = data.sym
    images = np.concatenate([Xt[:, i] * s for i, s in zip(sym.feature_index, sym.feature_sign)])
    mean, scale = feature_statistics(Xt, sym)
    assert np.allclose(mean, images.mean(0), atol=1e-10)
    assert np.allclose(scale, np.where(images.std(0) > 1e-6 * images.std(0).max(), images.std(0), 1.0), rtol=1e-8)


def test_preamble_reads_the_split_and_the_symmetries(tiny_dataset):
    from shapemesh.data.store import open_dataset

    plain = load_training_data(tiny_dataset, augment=False)
    with open_dataset(tiny_dataset) as ds:
        assert np.array_equal(plain.train_idx, ds.split("train")) and np.array_equal(plain.val_idx, ds.split("val"))
        assert np.array_equal(plain.X, ds.features()) and plain.count == ds.count == 60
    assert plain.sym is None and plain.size == (4, 4) and plain.align == "grid"
    sym = load_training_data(tiny_dataset, augment=True).sym
    assert np.array_equal(sym.feature_index, grid_symmetries(4, plain.layout).feature_index)


def test_preamble_refuses_what_a_network_cannot_learn_from(tmp_path):
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    raw = tmp_path / "raw.h5"
    write_dataset(raw, GenSettings(size=3, count=10, val=2))
    with pytest.raises(ShapemeshError, match="featurize"):
        load_training_data(raw, augment=False)
    featurize_dataset(raw)
    assert len(load_training_data(raw, augment=False).train_idx) == 8
    import h5py

    with h5py.File(raw, "r+") as f:
        f["features"][0, 0] = np.nan
    with pytest.raises(ShapemeshError, match="NaN or infinite"):
        load_training_data(raw, augment=False)


def test_recipe_and_output_path_checks(tmp_path):
    recipes = {"thesis": 1, "improved": 2}
    assert pick_recipe("thesis", recipes) == ("thesis", 1) and pick_recipe(object, recipes)[0] == "custom"
    with pytest.raises(ParameterError, match="recipe must be one of thesis, improved") as e:
        pick_recipe("best", recipes)
    assert e.value.as_flag() == "--recipe must be one of thesis, improved (got 'best')"
    assert writable_model_path(tmp_path / "m.pt") == tmp_path / "m.pt"
    with pytest.raises(ShapemeshError, match="does not exist"):
        writable_model_path(tmp_path / "no" / "m.pt")
