"""The CLI as a user runs it: exit codes, messages, outputs, and nothing half-written."""

import re

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.data.store import open_dataset
from tests.conftest import DATA, picture

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_version_and_help():
    r = run("--version")
    assert r.exit_code == 0 and r.output.startswith("shapemesh ")
    r = runner.invoke(app, ["--help"], env={"COLUMNS": "120"})
    commands = re.findall(r"^│ (\w+) {2,}", r.output, flags=re.M)  # the first word of each row of the Commands box
    for name in ("gen", "featurize", "info", "render"):
        assert name in commands, r.output


def test_gen_featurize_info_render(tmp_path):
    d = tmp_path / "d.h5"
    r = run("gen", "--size", 4, "-n", 30, "--val", 5, "-o", d, "--seed", 2)
    assert r.exit_code == 0, r.output
    r = run("featurize", d)
    assert r.exit_code == 0, r.output
    with open_dataset(d) as ds:
        assert ds.features().shape == (30, 230) and len(ds.split("val")) == 5
    r = run("info", d)
    assert r.exit_code == 0 and "230 (150 lengths, 80 angles)" in r.output
    r = run("render", d, "-o", tmp_path / "s.png", "--count", 3)
    assert r.exit_code == 0, r.output
    picture(tmp_path / "s.png")


def test_featurize_obj_and_info_of_rhino_meshes(tmp_path):
    out = tmp_path / "q.h5"
    r = run("featurize", DATA / "quadmesh.obj", "-o", out)
    assert r.exit_code == 0, r.output
    with open_dataset(out) as ds:
        assert ds.size == (9, 9) and ds.features().shape == (1, 1240)
        assert np.array_equal(ds.vertices()[0], __import__("shapemesh.mesh.obj", fromlist=["x"]).read_obj(
            DATA / "quadmesh.obj").V)
    r = run("info", DATA / "hypar.obj")
    assert r.exit_code == 0 and "8x8 quads" in r.output and "row 0" in r.output


@pytest.mark.parametrize("args, message", [
    (["gen", "--size", 1, "-n", 5, "-o", "{t}/x.h5"], "--size must be at least 2"),
    (["gen", "--size", 4, "-n", 0, "-o", "{t}/x.h5"], "-n must be at least 1"),
    (["gen", "--size", 4, "-n", 5, "-o", "{t}/x.txt"], "must end in .h5"),
    (["gen", "--size", 4, "-n", 5, "-o", "{t}/nofolder/x.h5"], "does not exist"),
    (["gen", "--size", 4, "-n", 5, "--align", "best", "-o", "{t}/x.h5"], "--align must be one of"),
    (["featurize", "{t}/missing.h5"], "not found"),
    (["featurize", "{t}/bad.obj"], "bad.obj:2: not a number"),
    (["featurize", "{t}/tri.obj"], "is a triangle"),
    (["featurize", "{t}/notes.txt"], "unknown file type .txt"),
    (["info", "{t}/fake.h5"], "not an HDF5 file"),
    (["render", "{t}/bad.obj", "-o", "{t}/p.png"], "bad.obj:2"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, message):
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 x 0\n")
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n")
    (tmp_path / "notes.txt").write_text("hi")
    (tmp_path / "fake.h5").write_text("not hdf5")
    before = sorted(p.name for p in tmp_path.iterdir())
    r = run(*[a.format(t=tmp_path) if isinstance(a, str) else a for a in args])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.output
    assert "Traceback" not in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_failed_featurize_leaves_the_dataset_untouched(tmp_path):
    d = tmp_path / "d.h5"
    run("gen", "--size", 3, "-n", 10, "--val", 2, "-o", d)
    import h5py

    with h5py.File(d, "r+") as f:
        f["vertices"][3, 0, 0] = np.nan
    before = d.read_bytes()
    r = run("featurize", d)
    assert r.exit_code == 2 and "mesh 3 has NaN" in r.output
    assert d.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["d.h5"]
