"""Issue 28's third fault sweep: each class fixed where it starts, tested by its examples.

One output policy (a default or side name never replaces a file its command did not make, an output replaced
during the work is not overwritten, temporary names that fit), names that are not UTF-8, the model store's
entries checked whole, exit codes under signals, worker pools capped and tied to their parent, gen's default
name, a resumed training on its own dataset only.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from shapemesh.cli import app
from shapemesh.errors import ShapemeshError
from shapemesh.fileio import OutputChanged, atomic_path, made_by, refuse_replacing_unmade
from shapemesh.mesh.obj import read_obj, write_obj
from tests.conftest import DATA, grid_text, runner


# --- one output policy ---------------------------------------------------------------------------------------------


def test_made_by_reads_each_kind_of_mark(tmp_path):
    from shapemesh.render import render_mesh

    m = read_obj(DATA / "hypar.obj")
    write_obj(tmp_path / "c.obj", m.V, m.quads(), header="shapemesh constrain x.obj (met)")
    assert made_by(tmp_path / "c.obj", "constrain") and not made_by(tmp_path / "c.obj", "interp")
    (tmp_path / "own.obj").write_text("# shapemesh constrainer, a user's tool\n")
    assert not made_by(tmp_path / "own.obj", "constrain")
    (tmp_path / "i.json").write_text(json.dumps({"written_by": "shapemesh interp", "a": 1}, indent=2))
    assert made_by(tmp_path / "i.json", "interp") and not made_by(tmp_path / "i.json", "explore")
    (tmp_path / "u.json").write_text('{"a": 1, "written_by": "shapemesh interp"}')  # not first: not ours
    assert not made_by(tmp_path / "u.json", "interp")
    render_mesh(m.V, m.quads(), tmp_path / "p.png")
    assert made_by(tmp_path / "p.png", "train")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.figure()
    plt.savefig(tmp_path / "mine.png")  # the user's own matplotlib picture
    plt.close("all")
    assert not made_by(tmp_path / "mine.png", "train")
    (tmp_path / "l.csv").write_text("epoch,train_loss,val_loss,lr,seconds\n1,2,3,4,5\n")
    assert made_by(tmp_path / "l.csv", "train", csv_header="epoch,train_loss,val_loss,lr,seconds")
    with pytest.raises(ShapemeshError, match="refusing to replace a file you did not name"):
        refuse_replacing_unmade(tmp_path / "own.obj", "constrain", "give -o OUT.obj")
    assert refuse_replacing_unmade(tmp_path / "none.obj", "constrain", "give -o") == tmp_path / "none.obj"


def test_constrain_default_name_replaces_only_its_own_output(tmp_path):
    src = tmp_path / "d.obj"
    shutil.copy(DATA / "hypar.obj", src)
    r = runner.invoke(app, ["constrain", str(src), "--fix-point", "0=0,0,0"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "d.constrained.obj"
    first = out.read_bytes()
    r = runner.invoke(app, ["constrain", str(src), "--fix-point", "0=0,0,1"])  # its own: replaced
    assert r.exit_code == 0 and out.read_bytes() != first
    out.write_text("# my edits\n" + src.read_text())
    mine = out.read_bytes()
    r = runner.invoke(app, ["constrain", str(src), "--fix-point", "0=0,0,0"])
    assert r.exit_code == 2 and out.read_bytes() == mine
    assert r.stderr.strip() == (f"error: {out} exists and was not written by 'shapemesh constrain': refusing to "
                                "replace a file you did not name (give -o OUT.obj, or remove it)")


def test_interp_replaces_its_own_side_files_not_the_users(tmp_path):
    a = tmp_path / "a.obj"
    a.write_text(grid_text(3, lambda i, j: 0.1 * i * j))
    out = tmp_path / "out"
    args = ["interp", str(a), str(a), "--steps", "2", "-o", str(out), "--png"]
    assert runner.invoke(app, args).exit_code == 0
    assert runner.invoke(app, args).exit_code == 0  # a rerun replaces its own files
    (out / "strip.png").write_bytes(b"\x89PNG\r\n\x1a\n my own picture")
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "output " + str(out / "strip.png") + " exists and was not written" in r.stderr
    assert (out / "strip.png").read_bytes().endswith(b"my own picture")


def test_an_output_replaced_during_the_work_is_left_as_it_is(tmp_path):
    """The featurize/gen race: gen renamed its 50 meshes onto x.h5, then featurize's rename put back the old
    6000 (gen had said it wrote them). Now the later rename sees the change and writes nothing."""
    p = tmp_path / "x.txt"
    p.write_text("old")
    with pytest.raises(OutputChanged, match=f"^{p} was replaced or changed by another program while this command "
                                            "ran: left it as it is and wrote nothing"):
        with atomic_path(p) as tmp:
            tmp.write_text("ours")
            other = tmp_path / "other"
            other.write_text("the other command's")
            os.replace(other, p)
    assert p.read_text() == "the other command's" and sorted(x.name for x in tmp_path.iterdir()) == ["x.txt"]
    # A file that appears meanwhile where there was none is kept too.
    q = tmp_path / "new.txt"
    with pytest.raises(OutputChanged):
        with atomic_path(q) as tmp:
            tmp.write_text("ours")
            q.write_text("theirs")
    assert q.read_text() == "theirs"


def test_within_a_command_the_output_is_watched_from_its_first_check(tmp_path):
    """The CLI runs each command in watched_outputs: a replacement after the output's check (before the write
    starts: integrate computes for minutes, then writes) is seen too; each command starts afresh."""
    from shapemesh.fileio import check_writable, watched_outputs

    p = tmp_path / "x.txt"
    p.write_text("old")
    with watched_outputs():
        check_writable(p)  # the command's check, before its work
        (tmp_path / "new").write_text("another command's")
        os.replace(tmp_path / "new", p)
        with pytest.raises(OutputChanged):
            with atomic_path(p) as tmp:
                tmp.write_text("ours")
    assert p.read_text() == "another command's"
    with watched_outputs():  # a later command: its own first check
        check_writable(p)
        for k in range(2):  # written twice (a checkpoint each epoch): each write starts from the last
            with atomic_path(p) as tmp:
                tmp.write_text(f"ours {k}")
    assert p.read_text() == "ours 1"


def test_featurize_in_place_does_not_undo_a_gen_that_finished_meanwhile(tmp_path, tiny_dataset):
    import contextlib

    from shapemesh.app.dataset import FeaturizeOptions, GenOptions, featurize, generate
    from shapemesh.data.generate import GenSettings
    from shapemesh.data.store import open_dataset

    x = tmp_path / "x.h5"
    shutil.copy(tiny_dataset, x)

    @contextlib.contextmanager
    def gen_meanwhile(total, description):
        def advance(k=1):
            if not (tmp_path / "done").exists():
                (tmp_path / "done").touch()
                generate(GenOptions(GenSettings(size=3, count=7, val=2), x))  # the other command's whole run
        yield advance

    with pytest.raises(OutputChanged):
        featurize(FeaturizeOptions(x), progress=gen_meanwhile)
    with open_dataset(x, check_features=False) as ds:
        assert ds.count == 7  # gen's dataset, as gen said


def test_a_legal_244_byte_name_is_written(tmp_path):
    name = "a" * 241 + ".h5"
    r = runner.invoke(app, ["gen", "--size", "3", "-n", "6", "-o", str(tmp_path / name)])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    obj = "b" * 240 + ".obj"  # featurize of an OBJ adds '.h5' to its temporary name
    (tmp_path / obj).write_text(grid_text(3))
    r = runner.invoke(app, ["featurize", str(tmp_path / obj), "-o", str(tmp_path / ("c" * 241 + ".h5"))])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("command", ["constrain", "integrate", "reconstruct", "explore"])
def test_file_names_that_are_not_utf8(tmp_path, tiny_models, command):
    """bad\\xff.obj gave UnicodeEncodeError writing the OBJ header; the byte is written as its escape."""
    src = Path(os.fsdecode(bytes(tmp_path) + b"/bad\xff.obj"))
    if command in ("reconstruct", "explore"):  # the tiny models' 4 x 4 grids
        src.write_text(grid_text(4, lambda i, j: 0.1 * i * j))
    else:
        shutil.copy(DATA / "hypar.obj", src)
    out = Path(os.fsdecode(bytes(tmp_path) + b"/out\xff"))
    args = {"constrain": ["constrain", str(src), "--fix-point", "0=0,0,0", "-o", f"{out}.obj"],
            "integrate": ["integrate", str(src), "-o", f"{out}.obj"],
            "reconstruct": ["reconstruct", str(src), "--model", str(tiny_models[1]), "-o", f"{out}.obj"],
            "explore": ["explore", str(src), "--model", str(tiny_models[1]), "--steps", "1", "--directions", "1",
                        "-o", str(out)]}[command]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    written = next(out.glob("*.obj")) if command == "explore" else Path(f"{out}.obj")
    first = written.read_text(encoding="utf-8").splitlines()[0]
    assert "bad\\xff.obj" in first and first.startswith(f"# shapemesh {command}")
    assert read_obj(written).V.shape == read_obj(src).V.shape


# --- the model store -----------------------------------------------------------------------------------------------


def _entry(home: Path, tiny_models, info: dict | None = None, integrator: bool = True) -> Path:
    d = home / "models" / "4x4-mix"
    d.mkdir(parents=True)
    shutil.copy(tiny_models[1], d / "autoencoder.pt")
    if integrator:
        shutil.copy(tiny_models[0], d / "integrator.pt")
    base = {"name": "4x4-mix", "size": 4, "family": "mix", "seed": 0, "recipe": {"count": 60},
            "integrator": {"val_mse": 0.1}, "autoencoder": {"val_vertex_mse": 0.2}, "seconds": 3.0,
            "built": "2026-12-17 10:00:00"}
    (d / "info.json").write_text(json.dumps(base if info is None else info))
    return d


@pytest.mark.parametrize("edit, why", [
    (lambda i: i.pop("seed"), "info.json has no 'seed'"),
    (lambda i: i["integrator"].pop("val_mse"), "info.json has no 'integrator.val_mse'"),
    (lambda i: i.__setitem__("seconds", "fast"), "info.json's 'seconds' is \"fast\""),
    (lambda i: i.__setitem__("size", 4.5), "info.json's 'size' is 4.5"),
    (lambda i: i.__setitem__("recipe", [1]), "info.json's 'recipe' is not a JSON object"),
])
def test_store_entry_with_a_damaged_info_json_is_one_line(tmp_path, monkeypatch, tiny_models, edit, why):
    """KeyError/TypeError/ValueError tracebacks in models list and models build."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    d = _entry(tmp_path, tiny_models)
    info = json.loads((d / "info.json").read_text())
    edit(info)
    (d / "info.json").write_text(json.dumps(info))
    r = runner.invoke(app, ["models", "list"])
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert r.stderr.strip().splitlines()[0] == (f"note: {d} is no built entry ({why}): 'shapemesh models build "
                                                "--size ... --force' rebuilds it")
    from shapemesh.store import entries

    assert entries() == []  # not offered as built: models build rebuilds it


def test_store_entry_without_integrator_is_not_built(tmp_path, monkeypatch, tiny_models):
    """'already built' to models build, while other commands said to build it."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    _entry(tmp_path, tiny_models, integrator=False)
    from shapemesh.store import entries

    damaged: list = []
    assert entries(damaged=damaged) == [] and damaged[0][1] == "no integrator.pt"
    _entry(tmp_path / "ok", tiny_models)
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path / "ok"))
    assert [e["name"] for e in entries()] == ["4x4-mix"]
    r = runner.invoke(app, ["models", "list"])
    assert r.exit_code == 0 and "4x4-mix" in r.stdout


def test_the_store_model_is_named_not_none(tmp_path, monkeypatch, tiny_models):
    """'error: None is an integrator model' when the store's autoencoder file held an integrator."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path))
    d = _entry(tmp_path, tiny_models)
    shutil.copy(tiny_models[0], d / "autoencoder.pt")
    (tmp_path / "g.obj").write_text(grid_text(4))
    r = runner.invoke(app, ["reconstruct", str(tmp_path / "g.obj")])
    assert r.exit_code == 2
    assert r.stderr.strip().startswith(f"error: {d / 'autoencoder.pt'} is an integrator model; reconstruct needs")


@pytest.mark.parametrize("signal_name, code", [("INT", 130), ("TERM", 143)])
def test_models_build_under_a_signal_exits_with_its_code(monkeypatch, signal_name, code):
    """It exited 2 ('bad input')."""
    from shapemesh import store
    from shapemesh.cli.common import Terminated

    def interrupted(*a, **k):
        raise KeyboardInterrupt() if signal_name == "INT" else Terminated()

    monkeypatch.setattr(store, "build", interrupted)
    r = runner.invoke(app, ["models", "build", "--size", "3"])
    word = "interrupted" if signal_name == "INT" else "terminated"
    assert r.exit_code == code and r.stderr.strip() == f"error: {word}; the store's entry was left as it was"


def test_train_under_sigterm_says_terminated_and_exits_143(tmp_path):
    from shapemesh.app.train import Interrupted
    from shapemesh.cli.common import Terminated

    e = Interrupted.of(tmp_path / "m.pt", Terminated())
    assert e.exit_code == 143 and str(e).startswith("terminated; ")
    e = Interrupted.of(tmp_path / "m.pt", KeyboardInterrupt())
    assert e.exit_code == 130 and str(e).startswith("interrupted; ")


# --- counts, pools -------------------------------------------------------------------------------------------------


def test_pools_are_capped_at_the_cores():
    from shapemesh.integrate.pool import cores, pool_size

    assert pool_size(100_000) == cores() and pool_size(1) == 1 and pool_size(0) == 1


def test_reconstruct_with_100000_workers_uses_the_cores(tiny_dataset, tiny_models, monkeypatch):
    """It started one process per mesh."""
    from shapemesh import shape_space
    from shapemesh.app import shape
    from shapemesh.integrate.pool import cores

    seen = []
    real = shape_space.reconstruct_dataset

    def spy(V, X, model, *, workers=1, **k):
        seen.append(workers)
        return real(V, X, model, workers=1, **k)

    monkeypatch.setattr(shape_space, "reconstruct_dataset", spy)  # the app imports it where it is used
    shape.reconstruct_file(shape.ReconstructOptions(tiny_dataset, model=tiny_models[1], limit=3, workers=100_000,
                                                    method="net", device="cpu"))
    assert seen == [min(cores(), 3)]


def test_counts_that_cannot_fit_name_the_flag_and_the_most_that_fits(monkeypatch):
    from shapemesh.app import common
    from shapemesh.errors import ParameterError

    monkeypatch.setattr(common, "available_memory", lambda: 10 * 100 * common.BYTES_PER_VERTEX)  # 10 meshes of 100
    with pytest.raises(ParameterError, match=r"^steps 11 is too many: its 11 meshes need about .* give at most 10$"):
        common.check_count("steps", 11, 11, 100)
    common.check_count("steps", 10, 10, 100)  # fits
    with pytest.raises(ParameterError, match=r"one OBJ file each \(at most 10000\); give at most 10000$"):
        common.check_count("steps", 10_001, 10_001, 0)
    monkeypatch.setattr(common, "available_memory", lambda: 1 << 40)
    with pytest.raises(ParameterError, match="give at most 1249$"):
        common.check_count("steps", 100_000, 4 * 200_001, 25, per=8)
    common.check_count("steps", 1249, 4 * 2499, 25, per=8)


# --- gen's default name; train --resume on its own data ------------------------------------------------------------


def test_gen_without_o_writes_a_default_named_dataset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["gen", "--size", "3", "-n", "6"])
    assert r.exit_code == 0 and r.stdout.strip().splitlines()[-1].startswith("wrote grids3.h5: 6 meshes of 3x3")
    r = runner.invoke(app, ["gen", "--size", "4x2", "-n", "6"])
    assert r.exit_code == 0 and (tmp_path / "grids2x4.h5").is_file()
    assert runner.invoke(app, ["gen", "--size", "3", "-n", "7"]).exit_code == 0  # gen's own: replaced
    (tmp_path / "grids5.h5").write_text("my notes")
    r = runner.invoke(app, ["gen", "--size", "5", "-n", "6"])
    assert r.exit_code == 2 and (tmp_path / "grids5.h5").read_text() == "my notes"
    assert r.stderr.strip() == ("error: grids5.h5 exists and was not made by 'shapemesh gen' (not a shapemesh "
                                "dataset): refusing to replace a file you did not name (give -o OUT.h5, or remove it)")


@pytest.mark.slow
def test_resume_on_another_dataset_of_the_same_shape_is_refused(tmp_path, tiny_dataset):
    from shapemesh.app.dataset import GenOptions, generate
    from shapemesh.data.generate import GenSettings
    from shapemesh.data.featurize import featurize_dataset

    other = tmp_path / "other.h5"
    generate(GenOptions(GenSettings(size=4, count=60, val=10, seed=9), other))
    featurize_dataset(other)
    out = tmp_path / "m.pt"
    fit = ["--epochs", "2", "--batch-size", "20", "--recipe", "thesis", "--device", "cpu"]
    assert runner.invoke(app, ["train", "integrator", str(tiny_dataset), "-o", str(out), *fit]).exit_code == 0
    r = runner.invoke(app, ["train", "integrator", str(other), "-o", str(out), "--resume", *fit])
    assert r.exit_code == 2
    assert r.stderr.strip() == (f"error: {out.with_suffix('.ckpt')} belongs to a run on another dataset (its meshes "
                                "or features differ from these): train without --resume to start over on this one, "
                                "or give the run's dataset")
    r = runner.invoke(app, ["train", "integrator", str(tiny_dataset), "-o", str(out), "--resume", *fit])
    assert r.exit_code == 0, r.output


def test_a_picture_of_too_many_steps_is_refused_up_front(tmp_path):
    a = tmp_path / "a.obj"
    a.write_text(grid_text(3))
    r = runner.invoke(app, ["interp", str(a), str(a), "--steps", "200", "--png", "-o", str(tmp_path / "s")])
    assert r.exit_code == 2 and not (tmp_path / "s").exists()
    assert r.stderr.strip() == ("error: --steps 200 is too many to draw: --png draws at most 256 meshes (it would be "
                                "400); give fewer, or leave out --png")
