"""Training on two processes: ``torchrun --nproc-per-node 2 -m shapemesh train integrator`` (gloo, CPU).

A tiny 4x4 dataset and a few epochs: the wiring (one set of files, the
checkpoint's format, resume on one process), and a loss that matches a
one-process run's (the two compute the same steps, up to the order of
floating-point sums). Every run is a subprocess, so torch.distributed never
starts in the test process.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest
import torch

from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.nn.checkpoint import load_model, read_checkpoint
from shapemesh.nn.device import resolve_device
from shapemesh.nn.distributed import Group, launched, world_size

TORCHRUN_ENV = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE", "GROUP_RANK", "MASTER_ADDR", "MASTER_PORT",
                "TORCHELASTIC_RUN_ID")
OPTS = ["--batch-size", "64", "--device", "cpu"]


def _env():
    env = {k: v for k, v in os.environ.items() if k not in TORCHRUN_ENV}
    env["OMP_NUM_THREADS"] = "1"  # what torchrun gives each of its processes: the one-process runs alike
    return env


def _shapemesh(*args, nproc: int = 1, cwd=None):
    """``shapemesh ARGS`` in a subprocess; with nproc > 1 under torchrun (standalone: localhost, a free port)."""
    launcher = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}"] \
        if nproc > 1 else [sys.executable]
    return subprocess.run([*launcher, "-m", "shapemesh", *map(str, args)], capture_output=True, text=True,
                          env=_env(), cwd=cwd, timeout=120)


def _losses(path):
    with open(path) as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    path = tmp_path_factory.mktemp("ddp") / "grid4.h5"
    write_dataset(path, GenSettings(size=4, count=300, val=50, seed=7))
    featurize_dataset(path)
    return path


@pytest.mark.slow
def test_two_processes_train_like_one(data, tmp_path):
    """The improved recipe (augmented batches) on two processes: one set of files, a loadable model,
    the one-process run's losses, one progress report."""
    two, one = tmp_path / "two", tmp_path / "one"
    two.mkdir(), one.mkdir()
    r = _shapemesh("train", "integrator", data, "-o", two / "m.pt", "--epochs", 3, *OPTS, nproc=2)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in two.iterdir()) == ["m.ckpt", "m.losses.csv", "m.losses.png", "m.pt"]
    assert r.stdout.count("wrote ") == 1  # rank 1 is silent
    model = load_model(two / "m.pt", kind="integrator")
    assert model.training["fit"]["epochs"] == 3
    ckpt = read_checkpoint(two / "m.ckpt")
    assert not any(k.startswith("module.") for k in ckpt["model"])  # the bare module's weights
    assert ckpt["model"].keys() == model.module.state_dict().keys()

    r = _shapemesh("train", "integrator", data, "-o", one / "m.pt", "--epochs", 3, *OPTS)
    assert r.returncode == 0, r.stderr
    a, b = _losses(two / "m.losses.csv"), _losses(one / "m.losses.csv")
    assert len(a) == len(b) == 3
    for x, y in zip(a, b):
        assert x["lr"] == y["lr"]  # the same steps and schedule
        assert x["train_loss"] == pytest.approx(y["train_loss"], rel=1e-3)
        assert x["val_loss"] == pytest.approx(y["val_loss"], rel=1e-3)
    assert model.training["val_mse"] == pytest.approx(load_model(one / "m.pt").training["val_mse"], rel=1e-3)


@pytest.mark.slow
def test_two_process_checkpoint_resumes_on_one(data, tmp_path):
    """Two epochs on two processes, the third on one process with --resume: the losses of three on one.

    250 training meshes in batches of 249: each epoch's last batch has one mesh, so one rank has none
    (it steps with a weight-0 row).
    """
    opts = ["--recipe", "thesis", "--batch-size", "249", "--device", "cpu"]
    r = _shapemesh("train", "integrator", data, "-o", tmp_path / "m.pt", "--epochs", 2, *opts, nproc=2)
    assert r.returncode == 0, r.stderr
    r = _shapemesh("train", "integrator", data, "-o", tmp_path / "m.pt", "--epochs", 3, *opts, "--resume")
    assert r.returncode == 0, r.stderr
    resumed = _losses(tmp_path / "m.losses.csv")
    assert [row["epoch"] for row in resumed] == [1, 2, 3]
    assert load_model(tmp_path / "m.pt").training["fit"]["epochs"] == 3

    r = _shapemesh("train", "integrator", data, "-o", tmp_path / "one.pt", "--epochs", 3, *opts)
    assert r.returncode == 0, r.stderr
    for x, y in zip(resumed, _losses(tmp_path / "one.losses.csv")):
        assert x["val_loss"] == pytest.approx(y["val_loss"], rel=1e-3)


def test_torchrun_environment(monkeypatch):
    """torchrun's variables are what makes a run distributed; CUDA asked for without a GPU is one clear error."""
    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(k, raising=False)
    assert not launched() and world_size() == 1
    monkeypatch.setenv("RANK", "1"), monkeypatch.setenv("WORLD_SIZE", "2"), monkeypatch.setenv("LOCAL_RANK", "1")
    assert launched() and world_size() == 2
    if not torch.cuda.is_available():
        assert resolve_device("auto").type == "cpu"
        with pytest.raises(ParameterError, match=r"^device cuda: CUDA is not available") as e:
            resolve_device("cuda")
        assert e.value.as_flag().startswith("--device cuda: CUDA is not available")
    elif torch.cuda.device_count() > 1:  # pragma: no cover (no GPU in CI): LOCAL_RANK's GPU
        assert resolve_device("cuda") == resolve_device("auto") == torch.device("cuda", 1)
    else:  # pragma: no cover
        with pytest.raises(ShapemeshError, match="no GPU of its own"):
            resolve_device("cuda")
    monkeypatch.setenv("WORLD_SIZE", "two")
    with pytest.raises(ShapemeshError, match="WORLD_SIZE"):
        world_size()


def test_shards_cover_the_batch():
    """Each rank's slice of a batch: contiguous, disjoint, covering it, sizes within one of each other."""
    for n in (0, 1, 5, 64, 65):
        for size in (1, 2, 3):
            parts = [Group(r, size, torch.device("cpu")).shard(n) for r in range(size)]
            assert [i for p in parts for i in range(n)[p]] == list(range(n))
            lengths = [p.stop - p.start for p in parts]
            assert max(lengths) - min(lengths) <= 1
