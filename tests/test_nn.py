"""The integration network, its model file, the shared training loop and ``train integrator``.

Tiny data (4x4 grids, 300 meshes, a few epochs) so the whole file runs in
seconds on two cores.
"""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from shapemesh.errors import ShapemeshError
from shapemesh.nn.checkpoint import check_layout, load_model, load_plain, save_model
from shapemesh.nn.device import resolve_device
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder, IntegrationNet, IntegratorConfig
from shapemesh.nn.integrator import RECIPES, predict_vertices, train_integrator
from shapemesh.nn.train import FitConfig, History, fit, learning_rate, side_files
from tests.conftest import picture

FAST = dict(epochs=4, batch_size=64, device="cpu", progress=False)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny networks run faster on one thread, and two threads on two shared
    cores can be ten times slower when another job spins on them too."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _make(path, size, count, val, seed):
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    write_dataset(path, GenSettings(size=size, count=count, val=val, seed=seed))
    featurize_dataset(path)
    return path


@pytest.fixture(scope="module")
def data4(tmp_path_factory):
    return _make(tmp_path_factory.mktemp("nn") / "grid4.h5", 4, 300, 50, 7)


@pytest.fixture(scope="module")
def data3(tmp_path_factory):
    return _make(tmp_path_factory.mktemp("nn3") / "grid3.h5", 3, 30, 6, 1)


@pytest.fixture(scope="module")
def trained(data4, tmp_path_factory):
    """An improved-recipe integrator trained for a few epochs, and its summary."""
    out = tmp_path_factory.mktemp("model") / "int.pt"
    return out, train_integrator(data4, out, recipe="improved", **FAST)


def _weights(path):
    return torch.load(path, weights_only=True)["state_dict"]


def _same_weights(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# ----------------------------------------------------------------- training

@pytest.mark.slow
@pytest.mark.parametrize("recipe", ["thesis", "improved"])
def test_loss_falls(data4, tmp_path, recipe):
    from shapemesh.render import plot_losses

    s = train_integrator(data4, tmp_path / "m.pt", recipe=recipe, plot=plot_losses, **(FAST | {"epochs": 6}))
    rows = np.genfromtxt(tmp_path / "m.losses.csv", delimiter=",", names=True)
    assert rows["epoch"].tolist() == [1, 2, 3, 4, 5, 6]
    assert rows["train_loss"][-1] < 0.5 * rows["train_loss"][0]
    assert rows["val_loss"][-1] < rows["val_loss"][0]
    # The summary's figure is the validation loss (same MSE over the same meshes).
    assert s["val_mse"] == pytest.approx(rows["val_loss"][-1], rel=1e-4)
    assert s["ratio"] == pytest.approx(s["val_mse"] / s["mean_shape_mse"])
    picture(tmp_path / "m.losses.png")  # drawn by the plot given (the commands give render.plot_losses)
    assert (tmp_path / "m.ckpt").exists()


def test_improved_beats_mean_shape(trained):
    _, s = trained
    assert s["ratio"] < 0.5


@pytest.mark.slow
def test_same_seed_same_weights_other_seed_other_weights(data4, tmp_path):
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        train_integrator(data4, tmp_path / f"{name}.pt", seed=seed, **(FAST | {"epochs": 2}))
    assert _same_weights(_weights(tmp_path / "a.pt"), _weights(tmp_path / "b.pt"))
    assert not _same_weights(_weights(tmp_path / "a.pt"), _weights(tmp_path / "c.pt"))


def test_resume_continues_the_same_run_exactly(data4, tmp_path):
    # The improved recipe: its lr schedule depends on the step, so a resume
    # that lost track of where it was would end elsewhere.
    train_integrator(data4, tmp_path / "whole.pt", recipe="improved", **FAST)

    def interrupt(epoch, history):
        if epoch == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_integrator(data4, tmp_path / "cut.pt", recipe="improved", on_epoch=interrupt, **FAST)
    assert not (tmp_path / "cut.pt").exists() and (tmp_path / "cut.ckpt").exists()
    seen = []
    train_integrator(data4, tmp_path / "cut.pt", recipe="improved", resume=True,
                     on_epoch=lambda e, h: seen.append(e), **FAST)
    assert seen == [3, 4]  # only the epochs that were missing
    assert _same_weights(_weights(tmp_path / "whole.pt"), _weights(tmp_path / "cut.pt"))
    whole = np.genfromtxt(tmp_path / "whole.losses.csv", delimiter=",", names=True)
    cut = np.genfromtxt(tmp_path / "cut.losses.csv", delimiter=",", names=True)
    for col in ("epoch", "train_loss", "val_loss", "lr"):
        assert np.array_equal(whole[col], cut[col])


def test_resume_refuses_a_checkpoint_of_other_settings(data4, tmp_path):
    train_integrator(data4, tmp_path / "m.pt", **(FAST | {"epochs": 1}))
    with pytest.raises(ShapemeshError, match="other settings.*lr"):
        train_integrator(data4, tmp_path / "m.pt", lr=5e-4, resume=True, **(FAST | {"epochs": 1}))


def test_resume_without_checkpoint_starts_afresh_and_finished_run_only_rewrites(data4, tmp_path):
    train_integrator(data4, tmp_path / "m.pt", resume=True, **(FAST | {"epochs": 1}))
    first = _weights(tmp_path / "m.pt")
    ran = []
    train_integrator(data4, tmp_path / "m.pt", resume=True, on_epoch=lambda e, h: ran.append(e),
                     **(FAST | {"epochs": 1}))
    assert ran == [] and _same_weights(first, _weights(tmp_path / "m.pt"))


def test_fit_trains_the_autoencoder_too(data4, tmp_path):
    """One loop for every network: the autoencoder's reconstruction loss falls under fit."""
    from shapemesh.data.store import open_dataset

    with open_dataset(data4) as ds:
        X = torch.as_tensor(ds.features())
    torch.manual_seed(0)
    ae = FeatureAutoencoder(AutoencoderConfig(n_in=X.shape[1], hidden=64, layers=2, latent=16))
    ae.x_mean.copy_(X.mean(0))
    ae.x_scale.copy_(X.std(0))

    def loss(model, x):
        return torch.nn.functional.mse_loss(model(x), model.normalise(x))

    h = fit(ae, loss, (X[:250],), (X[250:],), FitConfig(epochs=5, batch_size=50), out=tmp_path / "ae.pt",
            device=torch.device("cpu"), progress=False)
    assert isinstance(h, History) and h.train_loss[-1] < h.train_loss[0] and h.val_loss[-1] < h.val_loss[0]


def test_learning_rate_schedule():
    c = FitConfig(lr=1e-3, schedule="cosine", warmup=0.1, final_lr=0.01)
    lrs = [learning_rate(c, s, 1000) for s in range(1000)]
    assert lrs[0] == pytest.approx(1e-5) and max(lrs) == pytest.approx(1e-3)
    assert int(np.argmax(lrs)) == 99 and lrs[-1] == pytest.approx(1e-5, rel=0.01)
    assert all(a >= b for a, b in zip(lrs[99:], lrs[100:]))
    assert {learning_rate(FitConfig(lr=2e-3), s, 10) for s in range(10)} == {2e-3}


@pytest.mark.parametrize("bad", [dict(epochs=0), dict(batch_size=0), dict(lr=-1.0), dict(lr=float("nan"))])
def test_bad_training_settings_are_refused(data4, tmp_path, bad):
    with pytest.raises(ShapemeshError):
        train_integrator(data4, tmp_path / "m.pt", **(FAST | bad))


def test_unknown_recipe_and_unfeaturized_data_are_refused(data4, tmp_path):
    from shapemesh.data.generate import GenSettings, write_dataset

    with pytest.raises(ShapemeshError, match="recipe must be one of"):
        train_integrator(data4, tmp_path / "m.pt", recipe="bogus", **FAST)
    write_dataset(tmp_path / "raw.h5", GenSettings(size=3, count=10, val=2))
    with pytest.raises(ShapemeshError, match="featurize"):
        train_integrator(tmp_path / "raw.h5", tmp_path / "m.pt", **FAST)


# ---------------------------------------------------------------- model file

def test_model_file_round_trips(trained, data4):
    from shapemesh.data.store import open_dataset

    out, s = trained
    raw = torch.load(out, weights_only=True)  # plain tensors and values only
    assert raw["kind"] == "integrator" and raw["config"]["hidden"] == RECIPES["improved"].network.hidden
    m = load_model(out, "cpu", kind="integrator")
    assert not m.module.training
    with open_dataset(data4) as ds:
        assert m.layout.equals(ds.layout()) and np.array_equal(m.faces, ds.faces)
        assert m.size == (4, 4) and m.align == ds.settings["align"]
        X, V, val = ds.features(), ds.vertices(), ds.split("val")
    P = predict_vertices(m, X[val])
    assert P.shape == (len(val), 25, 3) and P.dtype == np.float64
    assert float(((P - V[val]) ** 2).mean()) == pytest.approx(s["val_mse"], rel=1e-6)
    assert np.allclose(predict_vertices(m, X[val[0]]), P[0], atol=1e-5)  # one mesh, (D,) in, (nv, 3) out
    # Saved again and reloaded: identical predictions, identical normalisation.
    save_model(out.with_name("again.pt"), "integrator", m.module, m.config,
               {"layout": m.layout, "faces": m.faces, "size": m.size, "align": m.align} | m.extra)
    m2 = load_model(out.with_name("again.pt"))
    assert np.array_equal(predict_vertices(m2, X[val]), P)
    assert torch.equal(m2.module.x_scale, m.module.x_scale) and m.module.x_scale.std() > 0


def test_autoencoder_model_file_round_trips(data4, tmp_path):
    from shapemesh.data.store import open_dataset

    with open_dataset(data4) as ds:
        layout, faces = ds.layout(), ds.faces
    cfg = AutoencoderConfig(n_in=layout.dim, hidden=32, layers=2, latent=8)
    torch.manual_seed(0)
    ae = FeatureAutoencoder(cfg)
    frame = {"layout": layout, "faces": faces, "size": 4, "align": "grid", "mean_length": 0.5}
    icfg = IntegratorConfig(n_in=layout.dim, n_vertices=25, hidden=16, layers=2)
    save_model(tmp_path / "int.pt", "integrator", IntegrationNet(icfg), icfg, frame)
    save_model(tmp_path / "ae.pt", "autoencoder", ae, cfg, frame | {"integrator": load_plain(tmp_path / "int.pt")})
    m = load_model(tmp_path / "ae.pt")
    x = torch.randn(5, layout.dim)
    assert m.kind == "autoencoder" and m.module.encode(x).shape == (5, 8)
    assert torch.equal(m.module(x), ae(x))
    with pytest.raises(ShapemeshError, match="autoencoder model; this needs an integrator"):
        load_model(tmp_path / "ae.pt", kind="integrator")
    with pytest.raises(ShapemeshError, match="integrator"):
        predict_vertices(m, np.zeros((1, layout.dim)))


class _Payload:
    def __reduce__(self):
        import os

        return (os.system, ("touch pwned-by-pickle",))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_pickle_carrying_code_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with open("evil.pt", "wb") as f:
        pickle.dump({"format": "shapemesh-model", "state_dict": _Payload()}, f)
    torch.save({"format": "shapemesh-model", "config": replace}, "evil2.pt")  # a function inside
    for name in ("evil.pt", "evil2.pt"):
        with pytest.raises(ShapemeshError, match="refused.*code"):
            load_model(name)
    assert not (tmp_path / "pwned-by-pickle").exists()


def test_bad_model_files_are_refused(tmp_path, trained):
    out, _ = trained
    (tmp_path / "text.pt").write_text("not a model\n")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    d = torch.load(out, weights_only=True)
    del d["layout"]
    torch.save(d, tmp_path / "nolayout.pt")
    (tmp_path / "cut.pt").write_bytes(out.read_bytes()[:5000])
    for name, match in (("missing.pt", "not found"), ("text.pt", "not a model file"),
                        ("other.pt", "not a shapemesh model"), ("nolayout.pt", "missing layout"),
                        ("cut.pt", "not a model file")):
        with pytest.raises(ShapemeshError, match=match):
            load_model(tmp_path / name)
    with pytest.raises(ShapemeshError, match="training checkpoint"):
        load_model(side_files(out)["ckpt"])


def test_dataset_of_another_size_is_refused(trained, data3):
    from shapemesh.data.store import open_dataset

    m = load_model(trained[0])
    with open_dataset(data3) as ds:
        layout, X = ds.layout(), ds.features()
    with pytest.raises(ShapemeshError) as e:
        check_layout(m, layout, size=3)
    assert str(e.value) == ("model was trained on 4x4 grids (230 features); this data has 3x3 grids "
                            f"({layout.dim} features)")
    with pytest.raises(ShapemeshError, match="trained on 4x4 grids"):
        predict_vertices(m, X)
    check_layout(m, m.layout, size=4)  # its own layout passes


def test_same_size_other_numbering_is_refused(trained):
    from shapemesh.geometry.features import FeatureLayout

    m = load_model(trained[0])
    perm = np.random.default_rng(0).permutation(25)
    other = FeatureLayout(np.sort(perm[m.layout.pairs], axis=1).astype(np.int32),
                          perm[m.layout.hinges].astype(np.int32))
    with pytest.raises(ShapemeshError, match="different feature layout"):
        check_layout(m, other, size=4)


def test_model_file_describes_itself(trained):
    from shapemesh.nn.checkpoint import describe_model

    rows = describe_model(trained[0])
    assert rows["kind"] == "integrator" and rows["grid"].startswith("4x4")
    assert "recipe" in rows and "validation MSE" in rows
    assert load_model(trained[0]).extra["mean_length"] > 0


# -------------------------------------------------------------------- device

def test_devices(monkeypatch):
    assert resolve_device("cpu") == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ShapemeshError, match="CUDA is not available"):
        resolve_device("cuda")
    with pytest.raises(ShapemeshError, match="unknown device"):
        resolve_device("tpu")


def test_modules_have_the_thesis_shapes():
    net = IntegrationNet(IntegratorConfig(n_in=230, n_vertices=25))
    linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
    assert [l.out_features for l in linears] == [128] * 8 + [75] and linears[0].in_features == 230
    assert sum(isinstance(m, torch.nn.ELU) for m in net.modules()) == 8
    assert net(torch.zeros(2, 230)).shape == (2, 25, 3)
    ae = FeatureAutoencoder(AutoencoderConfig(n_in=230))
    assert [l.out_features for l in ae.encoder.modules() if isinstance(l, torch.nn.Linear)] == [512] * 5 + [256]
    assert [l.out_features for l in ae.decoder.modules() if isinstance(l, torch.nn.Linear)] == [512] * 5 + [230]
    assert RECIPES["thesis"].network.hidden == 128 and RECIPES["thesis"].network.layers == 8


# ----------------------------------------------------------------------- CLI

@pytest.fixture
def cli():
    from shapemesh.cli.train import train_app

    app = typer.Typer()
    app.add_typer(train_app, name="train")
    return lambda *args: CliRunner().invoke(app, [str(a) for a in args])


def test_cli_trains_and_writes_files(cli, data4, tmp_path):
    out = tmp_path / "int.pt"
    r = cli("train", "integrator", data4, "-o", out, "--epochs", 2, "--batch-size", 64, "--device", "cpu",
            "--recipe", "improved", "--seed", 1)
    assert r.exit_code == 0, r.output
    assert "validation MSE" in r.output
    for p in (out, *side_files(out).values()):
        assert p.exists()
    assert load_model(out).training["fit"]["epochs"] == 2
    losses = (tmp_path / "int.losses.csv").read_bytes()
    r = cli("train", "integrator", data4, "-o", out, "--epochs", 2, "--batch-size", 64, "--device", "cpu",
            "--recipe", "improved", "--seed", 1, "--resume")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "int.losses.csv").read_bytes() == losses  # a finished run: no epoch trained again

    # --resume of a run stopped after epoch 1 trains epoch 2 only, and ends where the whole run ended.
    cut = tmp_path / "cut.pt"

    def stop(epoch, history):
        if epoch == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_integrator(data4, cut, epochs=2, batch_size=64, device="cpu", recipe="improved", seed=1,
                         progress=False, on_epoch=stop)
    first = (tmp_path / "cut.losses.csv").read_text().splitlines()
    assert len(first) == 2  # the header and epoch 1
    r = cli("train", "integrator", data4, "-o", cut, "--epochs", 2, "--batch-size", 64, "--device", "cpu",
            "--recipe", "improved", "--seed", 1, "--resume")
    assert r.exit_code == 0, r.output
    rows = (tmp_path / "cut.losses.csv").read_text().splitlines()
    assert rows[:2] == first and [row.split(",")[0] for row in rows[1:]] == ["1", "2"]  # epoch 1 kept as it was
    assert load_model(cut).training["history"]["epoch"] == [1, 2]
    assert _same_weights(_weights(out), _weights(cut))


@pytest.mark.parametrize("args, message", [
    (["--epochs", "0"], "error: --epochs must be at least 1 (got 0)"),
    (["--batch-size", "-3"], "error: --batch-size must be at least 1 (got -3)"),
    (["--lr", "0"], "error: --lr must be a positive number (got 0.0)"),
    (["--recipe", "fancy"], "Invalid value for '--recipe': 'fancy' is not one of 'thesis', 'improved'"),
    (["--device", "gpu"], "Invalid value for '--device': 'gpu' is not one of 'auto', 'cpu', 'cuda'"),
])
def test_cli_bad_options_exit_2(cli, data4, tmp_path, args, message):
    """The option's own check answers (typer's "No such option" would name the flag too)."""
    r = cli("train", "integrator", data4, "-o", tmp_path / "m.pt", *args)
    text = " ".join(r.output.replace("│", " ").split())  # typer frames its usage errors
    assert r.exit_code == 2 and message in text, r.output
    assert not (tmp_path / "m.pt").exists()


def test_cli_user_errors_are_one_line(cli, data4, tmp_path, monkeypatch):
    r = cli("train", "integrator", tmp_path / "nope.h5", "-o", tmp_path / "m.pt")
    assert r.exit_code == 2 and "not found" in r.output and "Traceback" not in r.output
    r = cli("train", "integrator", data4, "-o", tmp_path / "m.txt")
    assert r.exit_code == 2 and "must end in .pt" in r.output
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    r = cli("train", "integrator", data4, "-o", tmp_path / "m.pt", "--device", "cuda")
    assert r.exit_code == 2 and "CUDA is not available" in r.output
