"""integrate and eval through the CLI: exact reconstructions, kept numbering, errors."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.data.store import open_dataset
from shapemesh.geometry.align import kabsch
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.obj import read_obj, write_obj
from tests.conftest import DATA, random_rotation, smooth_grid

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def rel_error(V, T):
    return np.abs(kabsch(V, T) - T).max() / np.linalg.norm(T.max(0) - T.min(0))


@pytest.mark.parametrize("name", ["hypar.obj", "quadmesh.obj"])
def test_rhino_obj_round_trip_is_exact_and_keeps_numbering(tmp_path, name):
    out = tmp_path / "out.obj"
    r = run("integrate", DATA / name, "--method", "gn", "-o", out, "--workers", 1)
    assert r.exit_code == 0, r.output
    a, b = read_obj(DATA / name), read_obj(out)
    assert [list(f) for f in a.faces] == [list(f) for f in b.faces]
    assert rel_error(b.V, a.V) < 1e-9


def test_own_shell_any_frame_and_numbering(tmp_path):
    rng = np.random.default_rng(5)
    V = smooth_grid(6, seed=9, amp=0.5)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = 40 * V @ random_rotation(rng).T + [1e3, 2e3, 5]
    write_obj(tmp_path / "shell.obj", U, perm[grid_faces(6)][:, ::-1])
    r = run("integrate", tmp_path / "shell.obj", "-o", tmp_path / "back.obj", "--workers", 1)
    assert r.exit_code == 0, r.output
    assert rel_error(read_obj(tmp_path / "back.obj").V, U) < 1e-9


def test_dataset_integration_and_eval(tmp_path, tiny_dataset):
    out = tmp_path / "gn.h5"
    r = run("integrate", tiny_dataset, "--split", "val", "-o", out, "--workers", 1)
    assert r.exit_code == 0, r.output
    with open_dataset(out) as res, open_dataset(tiny_dataset) as ds:
        T = ds.vertices(ds.split("val"))
        V = res.vertices()
        # Canonical frame, the same as gen's: no alignment needed to compare.
        assert ((V - T) ** 2).mean(axis=(1, 2)).max() < 1e-12
    j = tmp_path / "scores.json"
    r = run("eval", tiny_dataset, "--methods", "gn,lm-thesis", "--json", j, "--workers", 1)
    assert r.exit_code == 0, r.output
    rows = {row["method"]: row for row in json.loads(j.read_text())}
    assert rows["gn"]["mse_aligned"] < 1e-12 and rows["gn"]["outliers"] == 0
    assert rows["lm-thesis"]["meshes"] == 10
    # Per-mesh errors, in split order: their mean and max are the table's.
    per = np.asarray(rows["lm-thesis"]["per_mesh_mse_aligned"])
    assert len(per) == 10
    assert np.isclose(per.mean(), rows["lm-thesis"]["mse_aligned"]) and per.max() == rows["lm-thesis"]["max_mse_aligned"]


@pytest.mark.parametrize("args, message", [
    (["integrate", "{d}", "--method", "magic", "-o", "{t}/o.h5"], "unknown --method 'magic'"),
    (["integrate", "{d}", "--method", "net", "-o", "{t}/o.h5"], "no 4x4 model in the model store"),
    (["integrate", "{d}", "-o", "{t}/o.obj"], "an .obj output holds one mesh"),
    (["integrate", "{d}", "--index", "999", "-o", "{t}/o.obj"], "--index 999 is out of range: split 'all'"),
    (["integrate", "{d}", "--split", "test", "-o", "{t}/o.h5"], "no split 'test'"),
    (["integrate", "{t}/raw.h5", "-o", "{t}/o.h5"], "no features yet"),
    (["integrate", "{d}", "-o", "{t}/o.txt"], "must end in"),
    (["eval", "{d}", "--methods", "gn,best"], "unknown --method 'best'"),
    (["eval", "{d}", "--methods", "net"], "need --model"),
])
def test_bad_input(tmp_path, tiny_dataset, args, message):
    from shapemesh.data.generate import GenSettings, write_dataset

    write_dataset(tmp_path / "raw.h5", GenSettings(size=3, count=5, val=1))
    before = sorted(p.name for p in tmp_path.iterdir())
    r = run(*[a.format(d=tiny_dataset, t=tmp_path) for a in args])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_net_on_a_user_obj_works_in_the_users_units(tmp_path, tiny_models):
    """The network sees the training data's scale whatever the OBJ's units: results scale with the input."""
    V = smooth_grid(4, seed=3, amp=0.4)
    F = grid_faces(4)
    outs = {}
    for k in (1.0, 50.0):
        write_obj(tmp_path / f"m{k}.obj", k * V, F)
        for method in ("net", "net+gn"):
            out = tmp_path / f"{method}{k}.obj"
            r = run("integrate", tmp_path / f"m{k}.obj", "--method", method, "--model", tiny_models[0], "-o", out)
            assert r.exit_code == 0, r.output
            outs[method, k] = read_obj(out).V
    assert np.abs(outs["net", 50.0] - 50 * outs["net", 1.0]).max() < 1e-4 * 50
    assert rel_error(outs["net+gn", 50.0], 50 * V) < 1e-9  # exact, in the user's units
