"""Shared fixtures: small smooth meshes and tiny datasets, made on the fly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shapemesh.geometry.align import random_rotation  # noqa: F401 (the tests import it from here)

DATA = Path(__file__).parent / "data"


def smooth_grid(n: int, seed: int = 0, amp: float = 0.3) -> np.ndarray:
    """A flat n x n grid bent by a few low-frequency waves: ((n+1)^2, 3)."""
    from shapemesh.mesh.grid import flat_grid

    rng = np.random.default_rng(seed)
    V = flat_grid(n)
    x, y = V[:, 0], V[:, 1]
    for _ in range(3):
        a, b, p = rng.normal(size=3)
        V[:, 2] += amp * rng.normal() * np.sin(a * x + b * y + p)
        V[:, 0] += 0.1 * amp * rng.normal() * np.cos(b * x - a * y)
    return V


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """A featurized 4x4 dataset of 60 meshes (10 val)."""
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    path = tmp_path_factory.mktemp("data") / "tiny4.h5"
    write_dataset(path, GenSettings(size=4, count=60, val=10, seed=3))
    featurize_dataset(path)
    return path


@pytest.fixture(scope="session")
def tiny_models(tiny_dataset, tmp_path_factory):
    """A tiny integrator and autoencoder for tiny_dataset (a few epochs: wiring, not quality)."""
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.integrator import train_integrator

    d = tmp_path_factory.mktemp("models")
    train_integrator(tiny_dataset, d / "int.pt", epochs=3, batch_size=20, recipe="thesis", device="cpu",
                     progress=False)
    train_autoencoder(tiny_dataset, d / "int.pt", d / "ae.pt", epochs=3, batch_size=20, latent=8, hidden=32,
                      layers=2, device="cpu", progress=False)
    return d / "int.pt", d / "ae.pt"


@pytest.fixture(autouse=True)
def _empty_model_store(tmp_path_factory, monkeypatch):
    """Every test sees its own empty model store, never the user's."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path_factory.mktemp("store")))
