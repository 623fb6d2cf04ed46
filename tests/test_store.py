"""The model store: build, list, find; atomic, and safe to build twice at once."""

import json
import threading

import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.errors import ShapemeshError
from shapemesh.store import BuildRecipe, build, default_autoencoder, entries, entry_path, home
from tests.conftest import DATA

runner = CliRunner()
TINY = BuildRecipe(count=120, val=20, int_epochs=2, ae_epochs=2, latent=8)


def test_home_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path / "h"))
    assert home() == tmp_path / "h"
    monkeypatch.delenv("SHAPEMESH_HOME")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert home() == tmp_path / "cache" / "shapemesh"


@pytest.mark.slow
def test_build_list_and_use(tmp_path, monkeypatch):
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    with pytest.raises(ShapemeshError, match="no 3x3 model in the model store .* 'shapemesh models build --size 3'"):
        default_autoencoder(3)
    e = build(3, recipe=TINY, seed=1, progress=False)
    folder = entry_path(3)
    assert sorted(p.name for p in folder.iterdir()) == ["autoencoder.losses.png", "autoencoder.pt", "info.json",
                                                       "integrator.losses.png", "integrator.pt"]
    assert e["size"] == 3 and e["recipe"]["count"] == 120 and e["integrator"]["val_mse"] > 0
    assert [x["name"] for x in entries()] == ["3x3-mix"]
    assert default_autoencoder(3) == folder / "autoencoder.pt"
    # Nothing left behind: no temporary folders beside the entry.
    assert sorted(p.name for p in folder.parent.iterdir()) == ["3x3-mix", "3x3-mix.lock"]
    # A second build of the same entry does nothing; --force rebuilds, and the same seed gives the same model.
    before = (folder / "autoencoder.pt").read_bytes()
    assert build(3, recipe=TINY, seed=1, progress=False)["built"] == e["built"]
    import torch

    w0 = torch.load(folder / "autoencoder.pt", weights_only=True)
    build(3, recipe=TINY, seed=1, progress=False, force=True)
    w1 = torch.load(folder / "autoencoder.pt", weights_only=True)
    assert all(torch.equal(w0["state_dict"][k], w1["state_dict"][k]) for k in w0["state_dict"])
    assert len(before) > 0
    r = runner.invoke(app, ["models", "list", "--json", "-"])
    assert r.exit_code == 0 and json.loads(r.stdout)[0]["name"] == "3x3-mix"
    r = runner.invoke(app, ["models", "path", "--size", "3"])
    assert r.exit_code == 0 and r.stdout.strip() == str(folder / "autoencoder.pt")


@pytest.mark.slow
def test_two_builds_at_once_do_the_work_once(tmp_path, monkeypatch):
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    said, results = [], []

    def one():
        results.append(build(2, recipe=TINY, progress=False, say=said.append))

    threads = [threading.Thread(target=one) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2 and results[0]["built"] == results[1]["built"]
    assert sum("already built" in s for s in said) == 1
    assert sum(s.startswith("[1/3]") for s in said) == 1


@pytest.mark.slow
def test_constrain_latent_takes_the_store_model(tmp_path, monkeypatch):
    """`models build --size 8` then `constrain --method latent` on hypar.obj needs no --model."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path / "home"))
    r = runner.invoke(app, ["models", "build", "--size", "8", "--count", "240", "--int-epochs", "1",
                            "--ae-epochs", "1"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "o.obj"
    r = runner.invoke(app, ["constrain", "--method", "latent", "--fix-plane", "x=0.3", "--row", "0",
                            str(DATA / "hypar.obj"), "-o", str(out), "--report", str(tmp_path / "r.json")])
    assert r.exit_code in (0, 3), r.output
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["method"] == "latent" and rep["model"] == "model store" and rep["residual_max_over_diagonal"] == 0


@pytest.mark.parametrize("args, message", [
    (["models", "build", "--size", "8x9x2"], "expected N or MxN, e.g. --size 8 or --size 12x7"),
    (["models", "build", "--size", "eight"], "expected N or MxN"),
    (["models", "build", "--size", "1x1"], "--size must be between 2 and 64 for the store's recipe (got 1x1)"),
    (["models", "build", "--size", "1"], "--size must be between 2 and 64"),
    (["models", "build", "--size", "4", "--family", "cones"], "unknown family 'cones'"),
    (["models", "build", "--size", "4", "--count", "100"], "--count must exceed 210"),
    (["models", "build", "--size", "4", "--int-epochs", "0"], "the epochs must be at least 1"),
    (["models", "path", "--size", "5"], "no 5x5 model in the model store"),
])
def test_bad_store_commands(args, message):
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and message in r.output, r.output


def test_empty_store_lists_how_to_build():
    r = runner.invoke(app, ["models", "list"])
    assert r.exit_code == 0 and "is empty; build a model with 'shapemesh models build --size 8'" in r.output


@pytest.mark.slow
def test_what_a_killed_build_left_is_not_listed_and_is_cleared(tmp_path, monkeypatch):
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    folder = tmp_path / "models"
    (folder / ".build-2x2-mix-999").mkdir(parents=True)
    (folder / ".build-2x2-mix-999" / "data.h5").write_bytes(b"half a dataset")
    (folder / ".old-2x2-mix-998").mkdir()
    (folder / ".old-2x2-mix-998" / "info.json").write_text("{}")
    assert entries() == []
    e = build(2, recipe=TINY, progress=False)          # the damaged old entry is rebuilt, not offered
    assert e["size"] == 2 and (folder / "2x2-mix" / "autoencoder.pt").is_file()
    assert sorted(p.name for p in folder.iterdir()) == ["2x2-mix", "2x2-mix.lock"]


@pytest.mark.slow
def test_a_model_of_another_family_is_used_when_the_default_is_not_built(tmp_path, monkeypatch):
    """A store with only an eigen model (built before mix became the default) still serves it."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    build(2, family="eigen", recipe=TINY, seed=0, progress=False)
    assert default_autoencoder(2) == entry_path(2, "eigen") / "autoencoder.pt"
    with pytest.raises(ShapemeshError, match="no 2x2 model in the model store"):
        default_autoencoder(2, family="mix")
