"""The application boundary of gen, featurize, info, render, integrate, eval, models and report: each command's
options (frozen, checked once, errors naming the field) and result (summary: what the CLI prints; to_json)."""

from __future__ import annotations

import dataclasses
import io
import json

import pytest
from rich.console import Console
from typer.testing import CliRunner

from shapemesh.app.dataset import FeaturizeOptions, GenOptions, GenSettings, featurize, generate
from shapemesh.app.info import InfoOptions, describe
from shapemesh.app.integrate import EvalOptions, IntegrateOptions, evaluate_methods, integrate_meshes
from shapemesh.app.models import BuildOptions, ListOptions, list_models, parse_size
from shapemesh.app.report import parse_rects, parse_sizes
from shapemesh.cli import app
from shapemesh.errors import ParameterError, ShapemeshError
from tests.conftest import DATA

runner = CliRunner()


def cli(*args, **env):
    r = runner.invoke(app, [str(a) for a in args], env=env or None)
    assert r.exit_code == 0, r.output
    return r.stdout


def plain(width: int = 80) -> Console:
    return Console(file=io.StringIO(), width=width, color_system=None)


def test_the_cli_prints_the_results_summary(tmp_path):
    """The CLI's stdout is the app result's summary, for the same options: one text, one home."""
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    g = generate(GenOptions(settings=GenSettings(size=3, count=12, val=2, seed=1), out=a))
    assert cli("gen", "--size", 3, "-n", 12, "--val", 2, "--seed", 1, "-o", b) == g.summary().replace(str(a), str(b)) + "\n"
    f = featurize(FeaturizeOptions(src=a))
    assert cli("featurize", b) == f.summary().replace(str(a), str(b)) + "\n"
    assert f.summary() == f"wrote {a}: 12 x {f.layout.dim} float32 features ({f.layout.n_lengths} lengths, " \
                          f"{f.layout.n_angles} angles)"
    o = featurize(FeaturizeOptions(src=DATA / "hypar.obj", out=tmp_path / "h.h5", float64=True))
    assert "of hypar.obj (" in o.summary() and o.to_json()["dtype"] == "float64"
    assert cli("info", DATA / "hypar.obj", COLUMNS="100") == describe(InfoOptions(DATA / "hypar.obj")).summary(
        plain(100)) + "\n"
    r = integrate_meshes(IntegrateOptions(src=a, out=tmp_path / "i.h5", limit=3))
    assert r.summary().startswith(f"wrote {tmp_path / 'i.h5'}: 3 mesh(es) by gn in ") and r.to_json()["count"] == 3


def test_eval_summary_is_the_table_the_json_or_both(tmp_path, tiny_dataset):
    e = evaluate_methods(EvalOptions(data=tiny_dataset, methods=("gn",), limit=2))
    text = e.summary(plain())
    assert text.splitlines()[0].startswith(f"{tiny_dataset} (val, 2 meshes)") and "│ gn " in text
    assert not text.endswith("\n")  # cli.common.result adds the line's end, as console.print did
    j = evaluate_methods(EvalOptions(data=tiny_dataset, methods=("gn",), limit=2, json_out="-"))
    assert json.loads(j.summary()) == j.rows and j.rows[0]["method"] == "gn"
    w = evaluate_methods(EvalOptions(data=tiny_dataset, methods=("gn",), limit=2, json_out=tmp_path / "e.json"))
    assert w.summary(plain()).endswith(f"\nwrote {tmp_path / 'e.json'}") and json.loads((tmp_path / "e.json").read_text())
    json.dumps(w.to_json())


def test_options_are_frozen_and_checked_once_naming_the_field(tmp_path):
    o = IntegrateOptions(src=tmp_path / "x.h5", out=tmp_path / "y.h5")
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.limit = 3
    for field, bad in (("limit", 0), ("workers", -1)):
        with pytest.raises(ParameterError) as e:
            o.replace(**{field: bad})
        assert e.value.param == field
    with pytest.raises(ShapemeshError, match="unknown --method 'nope'"):
        o.replace(method="nope")
    with pytest.raises(ShapemeshError, match="--methods is empty"):
        EvalOptions(data=tmp_path / "x.h5", methods=()).check()
    with pytest.raises(ParameterError) as e:
        GenOptions(settings=GenSettings(size=3, count=0)).check()
    assert e.value.param == "count"
    with pytest.raises(ShapemeshError, match="--count must exceed 210"):
        BuildOptions(size=4, count=5).check()
    assert BuildOptions(size=4, int_epochs=7).recipe().int_epochs == 7


def test_models_and_report_read_the_command_lines_spellings(tmp_path, monkeypatch):
    assert parse_size("8") == (8, 8) and parse_size("12x7") == (12, 7)
    with pytest.raises(ShapemeshError, match=r"--size 'abc': expected N or MxN"):
        parse_size("abc")
    assert parse_sizes("4, 8 16") == (4, 8, 16) and parse_rects("12x7,20x6") == ("12x7", "20x6")
    with pytest.raises(ShapemeshError, match="grid sizes are at least 2"):
        parse_sizes("4 1")
    with pytest.raises(ShapemeshError, match=r"--rect '12by7': expected MxN"):
        parse_rects("12by7")
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path / "store"))
    empty = list_models()
    assert empty.summary() == f"the model store ({tmp_path / 'store'}) is empty; build a model with 'shapemesh " \
                              "models build --size 8'"
    assert list_models(ListOptions(json="-")).summary() == "[]"
    written = list_models(ListOptions(json=str(tmp_path / "m.json")))
    assert written.summary() == f"wrote {tmp_path / 'm.json'}: 0 entries" and json.loads((tmp_path / "m.json").read_text()) == []
