"""The results page of make reproduce (shapemesh/report.py): its tables, from fabricated run files.

No training: the run folder is made by hand, with the JSON files the
commands write and model files of untrained tiny networks that carry a
training history. Facts checked: each table's rows say what the files say;
the words (a collapsed run, the verdict on the default) follow the figures;
a missing or damaged file is one error that names it. The whole page is
made by tests/test_reproduce.py (slow).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from shapemesh import report
from shapemesh.errors import ShapemeshError
from shapemesh.geometry.features import feature_layout
from shapemesh.mesh.grid import grid_faces
from shapemesh.nn.checkpoint import load_plain, save_model
from shapemesh.nn.models import AutoencoderConfig, FeatureAutoencoder, IntegrationNet, IntegratorConfig
from shapemesh.report import spike_ratio, write_report

N = 4


def model_file(path, training: dict) -> None:
    """An untrained 4x4 autoencoder model file whose training record is ``training``."""
    layout, F = feature_layout(grid_faces(N)), grid_faces(N)
    frame = {"layout": layout, "faces": F, "size": N, "align": "grid", "mean_length": 0.5}
    icfg = IntegratorConfig(n_in=layout.dim, n_vertices=25, hidden=4, layers=1)
    inner = path.with_name("_int.pt")
    save_model(inner, "integrator", IntegrationNet(icfg), icfg, frame)
    acfg = AutoencoderConfig(n_in=layout.dim, hidden=4, layers=1, latent=2)
    save_model(path, "autoencoder", FeatureAutoencoder(acfg), acfg,
               frame | {"integrator": load_plain(inner), "training": training})
    inner.unlink()


def history(val_loss, keep_best: bool, latent: int = 8) -> dict:
    epochs = list(range(1, len(val_loss) + 1))
    best = int(np.argmin(val_loss)) + 1
    return {"fit": {"epochs": len(val_loss), "keep_best": keep_best}, "recipe_settings": {"latent": latent},
            "history": {"epoch": epochs, "val_loss": list(val_loss), "best_epoch": best if keep_best else None}}


SMOOTH = list(np.linspace(1.0, 0.1, 12))                   # never above its best: spikes 1.00
SPIKED = [1.0, 0.5, 0.3, 0.2, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.9, 0.8]  # ends at 8x its best


@pytest.fixture
def run(tmp_path):
    r = tmp_path / "run"
    r.mkdir()
    model_file(r / "ae4.pt", history(SMOOTH, keep_best=True))
    model_file(r / "ae4-thesis.pt", history(SPIKED, keep_best=False, latent=256))
    (r / "reconstruct4.json").write_text(json.dumps(
        {"mean_error": 0.004, "median_error": 0.003, "max_error": 0.02, "over_0.5%": 3, "meshes": 40}))
    (r / "reconstruct4-thesis.json").write_text(json.dumps(
        {"mean_error": 0.03, "median_error": 0.025, "max_error": 0.1, "over_0.5%": 40, "meshes": 40}))
    return r


def rows_of(lines: list[str], first_cell: str) -> list[list[str]]:
    """The cells of every table row of ``lines`` whose first cell is ``first_cell``."""
    return [[c.strip() for c in line.strip("|").split("|")] for line in "\n".join(lines).splitlines()
            if line.startswith(f"| {first_cell} |")]


def test_spike_ratio_closed_form():
    assert spike_ratio(list(np.linspace(1, 0.1, 30))) == 1.0      # never above its best: 1 (each epoch a new best)
    v = [4, 3, 2, 1, 1, 1, 1, 1, 1, 1, 0.5, 1.5, 0.5]
    assert spike_ratio(v) == pytest.approx(3.0)                  # epoch 12: 1.5 over the best so far, 0.5
    assert spike_ratio([9] * 5 + [100] * 5) == 1.0               # spikes before epoch 10 do not count
    assert spike_ratio([None, 1.0] + [0.5] * 10) == 1.0          # an epoch without a validation loss is skipped


def test_numbers_and_tables():
    assert report._sci(1.234e-5) == "1.23e-5" and report._sci(0) == "0" and report._sci(float("nan")) == "-"
    assert report._sci(None) == "-" and report._sci(3.0e12, 1) == "3.0e+12"
    assert report._table(["a", "b"], [["1", "2"]]).splitlines() == ["| a | b |", "|---|---|", "| 1 | 2 |"]


def test_shape_space_table_says_what_the_files_say(run):
    lines = report._shape_space_section(run, [N])
    thesis, improved = rows_of(lines, "4x4")
    # grid, recipe, latent, epochs, best epoch, spikes, mean, median, max, over 0.5%, goal met
    assert improved == ["4x4", "improved", "8", "12", "12", "1.00", "0.40%", "0.30%", "2.00%", "3 / 40", "yes"]
    assert thesis == ["4x4", "thesis", "256", "13", "5", "9.00", "3.00%", "2.50%", "10.00%", "40 / 40", "no"]


def test_a_collapsed_thesis_run_is_said_and_a_kept_best_is_not(run):
    text = report._collapse(run, N)
    assert text.startswith("This run's 4x4 autoencoder at the thesis's settings spiked at epoch 12 and never "
                           "recovered: its validation loss ended at 0.8, against 0.1 at its best (epoch 5)")
    assert "so it decodes every latent vector to nearly the mean shape" in text  # ended above 0.5
    assert report._collapse(run, N, "ae{n}") == ""                               # keep_best: its best epoch


def _constraint_report(residual, stretch, method="project", status="met"):
    return {"residual_max_over_diagonal": residual, "method": method, "status": status, "input_roughness": 0.1,
            "roughness": 0.12, "seconds": 0.5,
            "distortion": {"stretch": stretch, "dihedral_change_max_degrees": 4.0, "bending_energy_before": 2.0,
                           "bending_energy_after": 3.0}}


def test_constraint_tables_and_pictures(run, tmp_path):
    from matplotlib.image import imsave

    for folder, stretch in (("constrain4", 1.05), ("constrain4-latent", 1.10), ("constrain4-thesis", 1.50)):
        (run / folder).mkdir()
        for case, residual in (("point_dx0.3", 1e-12), ("plane_x-1.1", 3e-11)):
            (run / folder / f"{case}.json").write_text(json.dumps(_constraint_report(residual, stretch)))
    imsave(run / "constrain4" / "plane_x-1.1.png", np.random.default_rng(0).random((8, 24, 3)))
    page = tmp_path / "page" / "results.md"
    figs = report._Figures(tmp_path / "page" / "figs", page)
    lines = report._constrain_section(run, [N], figs)
    one_point, = rows_of(lines, "one point")
    plane, = rows_of(lines, "line on plane")
    assert one_point == ["one point", "+0.3", "1.00e-12", "1.500", "1.100 / 0.120", "project, met", "1.00e-12",
                         "1.050", "4.0", "1.50", "0.100 / 0.120", "0.50"]
    assert plane[:2] == ["line on plane", "-1.1"] and plane[6] == "3.00e-11"
    text = "\n".join(lines)
    assert "Largest residual of the default, over every case and size: 3.00e-11 of the diagonal" in text
    assert "spiked at epoch 12 and never recovered" in text                        # the thesis model collapsed
    assert "![4x4 line on plane, -1.1: input, latent search, result](figs/constrain4_plane_x-1.1.png)" in text
    assert (tmp_path / "page" / "figs" / "constrain4_plane_x-1.1.png").read_bytes() == \
        (run / "constrain4" / "plane_x-1.1.png").read_bytes()


def _summary(within_goal: dict) -> dict:
    return {p: {"met": 3, "cases": 3, "distorted": 3 - w, "approximate": 0, "within_goal": w, "median_stretch": 1.1,
                "median_bending_ratio": 1.2, "median_dihedral": 5.0, "median_seconds": 0.25}
            for p, w in within_goal.items()}


def test_scenario_table_and_the_words_follow_the_figures(run):
    rows = []
    for case, project, latent in (("lift 10%", 1.30, 1.10), ("squeeze 5%", 1.05, 1.20), ("row 0", 1.02, 1.02)):
        for pipeline, stretch in (("project", project), ("latent", latent), ("auto", min(project, latent)),
                                  ("thesis", 2.0)):
            rows.append({"mesh": "val0", "scenario": case.split()[0], "case": case.split()[-1], "pipeline": pipeline,
                         "stretch": stretch, "status": "met", "bending_ratio": 1.0, "dihedral_max": 3.0})
    summary = _summary({"project": 2, "thesis": 0, "latent": 2, "auto": 3})
    (run / "scenarios4.json").write_text(json.dumps({"summary": summary, "rows": rows}))
    lines = report._scenario_section(run, [N])
    text = "\n".join(lines)
    assert rows_of(lines, "default: auto") == [["default: auto", "3 / 3", "0", "0", "3", "1.100", "1.20", "5.0",
                                                "0.25"]]
    assert rows_of(lines, "val0")[0][:5] == ["val0", "lift 10%", "1.300", "1.100", "1.100 (met)"]
    assert ("The learned space stretched the mesh less than the projection in 1 cases (lift 10%) and more in 1 "
            "(squeeze 5%)") in text
    assert "The default, auto, kept 3: as many as the better of the two or more" in text
    assert report._verdict(_summary({"project": 3, "thesis": 0, "latent": 1, "auto": 2})).startswith(
        "The default, auto, kept 2, fewer than the better pipeline (3): here the default should be revisited.")


def test_missing_and_damaged_files_are_one_error_each(run, tmp_path):
    with pytest.raises(ShapemeshError, match="is not a folder: run `make reproduce` first"):
        write_report(tmp_path / "nothing", [N], tmp_path / "r.md", tmp_path / "f")
    with pytest.raises(ShapemeshError, match="^sizes is empty$"):
        write_report(run, [], tmp_path / "r.md", tmp_path / "f")
    with pytest.raises(ShapemeshError, match=r"grids4.h5 is missing: run `make reproduce` \(or the step that makes it\)"):
        write_report(run, [N], tmp_path / "r.md", tmp_path / "f")
    (run / "reconstruct4.json").write_text("{not json")
    with pytest.raises(ShapemeshError, match=r"reconstruct4.json is not valid JSON \(Expecting property name"):
        report._shape_space_section(run, [N])
    (run / "constrain4").mkdir()
    with pytest.raises(ShapemeshError, match="constrain4 has no constraint reports: run make reproduce"):
        report._cases(run / "constrain4")
    assert not (tmp_path / "r.md").exists()
