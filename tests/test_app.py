"""The application layer called from Python, without the CLI: each command's function at tiny sizes."""

import contextlib
import json
import re

import numpy as np
import pytest

from shapemesh.app.dataset import FeaturizeOptions, GenOptions, RenderOptions, featurize, generate, render
from shapemesh.app.info import info
from shapemesh.app.integrate import EvalOptions, IntegrateOptions, evaluate_methods, integrate_meshes
from shapemesh.app.shape import (ConstrainOptions, ConstraintFlags, ExploreOptions, InterpOptions, ReconstructOptions,
                                 SolveOptions, constrain_file, explore_file, interpolate_files, reconstruct_file)
from shapemesh.app.train import Interrupted, check_checkpoint, train_integrator_file
from shapemesh.user_mesh import UserMesh
from shapemesh.data.generate import GenSettings
from shapemesh.data.store import open_dataset
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.obj import read_obj, write_obj
from tests.conftest import random_rotation, smooth_grid


def user_obj(path, n=4, seed=0, scale=3.0):
    """A smooth n x n grid, renumbered, rotated, scaled and moved, as a user's file would be."""
    rng = np.random.default_rng(seed)
    V, F = smooth_grid(n, seed), grid_faces(n)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = scale * V @ random_rotation(rng).T + [10.0, -2.0, 1.0]
    write_obj(path, U, perm[F])
    return path


class Counting:
    """A Progress callback that records what it was told."""

    def __init__(self):
        self.opened, self.advanced = [], 0

    @contextlib.contextmanager
    def __call__(self, total, description):
        self.opened.append((total, description))

        def advance(k=1):
            self.advanced += k

        yield advance


def test_generate_and_featurize_a_dataset(tmp_path):
    p = Counting()
    g = generate(GenOptions(GenSettings(size=3, count=12, val=2, seed=1), tmp_path / "d.h5"), progress=p)
    assert g.label == "3x3" and g.settings.val == 2 and p.opened == [(12, "gen 3x3")] and p.advanced == 12
    f = featurize(FeaturizeOptions(tmp_path / "d.h5"), progress=p)
    assert f.out == tmp_path / "d.h5" and f.count == 12 and f.mesh is None
    with open_dataset(f.out) as ds:
        assert ds.has_features and ds.features().shape == (12, f.layout.dim)
    with pytest.raises(ParameterError) as e:  # GenSettings' own checks, before any work
        generate(GenOptions(GenSettings(size=3, count=5, val=9), tmp_path / "e.h5"))
    assert "val" in str(e.value) and not (tmp_path / "e.h5").exists()


def test_featurize_an_obj_keeps_its_numbering(tmp_path):
    src = user_obj(tmp_path / "m.obj")
    f = featurize(FeaturizeOptions(src))
    assert f.out == tmp_path / "m.h5" and f.count == 1 and f.mesh.grid.size == (4, 4)
    with open_dataset(f.out) as ds:
        assert np.array_equal(ds.h5["grid/perm"][()], f.mesh.grid.perm)
        assert np.allclose(ds.vertices()[0], read_obj(src).V)


def test_info_rows(tiny_dataset, tmp_path):
    rows = dict(info(tiny_dataset))
    assert rows["meshes"] == "60" and rows["grid"].startswith("4x4")
    rows = dict(info(user_obj(tmp_path / "m.obj")))
    assert rows["vertices"] == "25" and rows["grid"] == "4x4 quads (rows x columns)"
    with pytest.raises(ParameterError, match="^weld merges the vertices"):
        info(tiny_dataset, weld=1e-6)


def test_integrate_meshes_streams_blocks_like_one_block(tiny_dataset, tmp_path):
    """A dataset integrated 5 meshes at a time gives the one-block result, written in order."""
    whole = integrate_meshes(IntegrateOptions(tiny_dataset, tmp_path / "whole.h5", limit=13))
    p = Counting()
    parts = integrate_meshes(IntegrateOptions(tiny_dataset, tmp_path / "blocks.h5", limit=13), block=5, progress=p)
    assert whole.count == parts.count == 13 and p.opened == [(13, "integrate (gn)")] and p.advanced == 13
    with open_dataset(whole.out) as a, open_dataset(parts.out) as b:
        assert np.abs(a.vertices() - b.vertices()).max() < 1e-12
        assert np.array_equal(b.h5["source_index"][()], np.arange(13))
        assert np.allclose(b.h5["residual"][()], parts.residual)


def test_integrate_meshes_of_a_users_obj_comes_back_in_its_numbering(tmp_path):
    src = user_obj(tmp_path / "m.obj")
    r = integrate_meshes(IntegrateOptions(src, tmp_path / "back.obj"))
    U, W = read_obj(src).V, read_obj(tmp_path / "back.obj").V
    d = lambda X: np.linalg.norm(X[:, None] - X[None], axis=2)  # noqa: E731 - rigid motions aside
    assert r.count == 1 and np.abs(d(U) - d(W)).max() < 1e-5 * np.abs(d(U)).max()


def test_integrate_meshes_speaks_parameter_names(tiny_dataset, tmp_path):
    with pytest.raises(ParameterError, match="^limit must be at least 1"):
        integrate_meshes(IntegrateOptions(tiny_dataset, tmp_path / "x.h5", limit=0))
    with pytest.raises(ParameterError, match="^workers must be 0"):
        integrate_meshes(IntegrateOptions(tiny_dataset, tmp_path / "x.h5", workers=-1))
    said = []
    integrate_meshes(IntegrateOptions(tiny_dataset, tmp_path / "x.h5", limit=1, workers=64), say=said.append)
    assert said == ["--workers 64: using 1 (there is 1 mesh)"]


def test_evaluate_methods(tiny_dataset, tmp_path):
    e = evaluate_methods(EvalOptions(tiny_dataset, ("gn",), limit=3, json_out=tmp_path / "e.json"))
    assert [s.method for s in e.scores] == ["gn"] and e.scores[0].meshes == 3
    assert json.loads((tmp_path / "e.json").read_text()) == e.rows
    with pytest.raises(ShapemeshError, match="need --model"):
        evaluate_methods(EvalOptions(tiny_dataset, ("net",)))


def test_render(tiny_dataset, tmp_path):
    assert render(RenderOptions(tiny_dataset, tmp_path / "r.png", count=2)).out.stat().st_size > 0
    with pytest.raises(ParameterError, match="^count must be at least 1"):
        render(RenderOptions(tiny_dataset, tmp_path / "s.png", count=0))


def test_user_mesh_recognises_once_and_fits_a_frame(tmp_path):
    u = UserMesh.read(user_obj(tmp_path / "m.obj"))
    assert u.size == (4, 4) and u.require_grid() is u.grid
    from shapemesh.geometry.features import feature_layout

    fit = u.fit(size=4, layout=feature_layout(grid_faces(4)), mean_length=0.5)
    assert np.allclose(fit.to_user_mesh(fit.model_vertices), u.V)
    strip = UserMesh.from_arrays(np.random.default_rng(0).normal(size=(10, 3)), np.array([[0, 1, 2, 3],
                                 [1, 4, 5, 2], [4, 6, 7, 5], [6, 8, 9, 7]]))
    assert strip.grid is not None and strip.size == (1, 4)
    ring = UserMesh.from_arrays(smooth_grid(4), np.delete(grid_faces(4), 5, axis=0))  # a hole
    assert ring.grid is None and ring.size is None
    with pytest.raises(ShapemeshError, match="not an M x N quad grid"):
        ring.require_grid()


def test_interpolate_files_writes_the_steps(tmp_path):
    a, b = user_obj(tmp_path / "a.obj", seed=1), user_obj(tmp_path / "b.obj", seed=2)
    i = interpolate_files(InterpOptions(a, b, tmp_path / "out", steps=3))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["interp.json", "step_000.obj", "step_001.obj",
                                                                   "step_002.obj"]
    assert np.array_equal(read_obj(tmp_path / "out" / "step_000.obj").V, read_obj(a).V)
    assert json.loads((tmp_path / "out" / "interp.json").read_text()) == i.record
    assert i.summary().startswith(f"wrote 3 steps to {tmp_path / 'out'}/ in ")
    with pytest.raises(ParameterError, match="^steps must be at least 2"):
        interpolate_files(InterpOptions(a, b, tmp_path / "out2", steps=1))


def test_constrain_file_meets_a_point(tmp_path):
    src = user_obj(tmp_path / "m.obj")
    V = read_obj(src).V
    target = V[0] + [0.0, 0.0, 0.05]
    point = ConstraintFlags(fix_point=(f"0={target[0]},{target[1]},{target[2]}",))
    c = constrain_file(ConstrainOptions(src, flags=point, report=tmp_path / "r.json"))
    assert c.out == tmp_path / "m.constrained.obj" and c.r.status in ("met", "distorted")
    assert np.linalg.norm(read_obj(c.out).V[0] - target) < 1e-6
    assert json.loads((tmp_path / "r.json").read_text())["method"] == "project"  # auto, no model: the projection
    with pytest.raises(ParameterError, match="^max_stretch must be a number >= 1"):
        constrain_file(ConstrainOptions(src, solver=SolveOptions(max_stretch=0.5)))


def test_constrain_result_is_what_the_command_prints_and_reports(tmp_path):
    """The result's summary() is the command's line (the CLI prints it), its to_json() the report as written;
    a distorted result's verdict_error() is the command's exit-3 error."""
    from typer.testing import CliRunner

    from shapemesh.cli import app

    src = user_obj(tmp_path / "m.obj")
    far = ConstraintFlags(fix_point=("0=40,40,40", "1=-40,-40,-40"))  # two vertices pulled far apart
    c = constrain_file(ConstrainOptions(src, flags=far, out=tmp_path / "a.obj", report=tmp_path / "a.json",
                                        solver=SolveOptions(method="project")))
    assert c.status == "distorted" and c.verdict_error().exit_code == 3
    assert json.loads(json.dumps(c.to_json()))["report"] == json.loads((tmp_path / "a.json").read_text())
    r = CliRunner().invoke(app, ["constrain", str(src), "--fix-point", "0=40,40,40", "--fix-point", "1=-40,-40,-40",
                                 "--method", "project", "-o",
                                 str(tmp_path / "b.obj"), "--report", str(tmp_path / "a.json")])
    assert r.exit_code == 3 and str(c.verdict_error()) in " ".join(r.output.split())

    def timeless(line, out):  # the solve's seconds, the one figure that differs between two runs
        return re.sub(r"; [0-9.]+ s; ", "; T s; ", line.replace(str(out), "OUT"))

    assert timeless(c.summary(), tmp_path / "a.obj") == timeless(r.stdout.strip(), tmp_path / "b.obj")
    assert " s; " in c.summary() and "; T s; " in timeless(c.summary(), tmp_path / "a.obj")
    assert c.summary().endswith(f" s; {tmp_path / 'a.json'}")
    empty = constrain_file(ConstrainOptions(src, out=tmp_path / "e.obj"))
    assert empty.summary().endswith(" (no constraints given: the output is the input)")
    assert empty.verdict_error() is None


def test_the_shape_options_are_checked_once_naming_the_field(tmp_path):
    """Each options dataclass checks its fields in check() (ParameterError naming the field); replace() checks
    again; explore's two modes share one check of -k and the directions."""
    with pytest.raises(ParameterError, match="^method must be one of auto, project, latent"):
        SolveOptions(method="guess").check()
    with pytest.raises(ParameterError, match="^max_fold must be a number of degrees >= 0"):
        SolveOptions().replace(max_fold=-1.0)
    with pytest.raises(ParameterError, match="^up must be one of x, y, z"):
        SolveOptions(up="w").check()
    with pytest.raises(ShapemeshError, match="go with --method latent"):
        ConstrainOptions(tmp_path / "m.obj", solver=SolveOptions(method="project", keep_detail=False)).check()
    with pytest.raises(ShapemeshError, match="--method project uses no model"):
        ConstrainOptions(tmp_path / "m.obj", model=tmp_path / "ae.pt", solver=SolveOptions(method="project")).check()
    walk = ExploreOptions(tmp_path / "m.obj", tmp_path / "o")
    assert not walk.alternatives and walk.settings == {"k": None, "basis": "data", "directions": 4}
    alt = walk.replace(flags=ConstraintFlags(hold=("corners",)))
    assert alt.alternatives and alt.settings == {"k": 8, "basis": "tangent", "directions": 8}
    for options in (walk, alt):
        with pytest.raises(ParameterError, match="^directions must be at least 1"):
            options.replace(directions=0)
    with pytest.raises(ParameterError, match="^k must be at least 1"):
        walk.replace(k=0)  # -k alone means alternatives
    with pytest.raises(ParameterError, match="^basis must be one of data, jacobian \\(got 'foo'\\)"):
        walk.replace(basis="foo")
    with pytest.raises(ParameterError, match="^basis must be one of data, jacobian, tangent \\(got 'foo'\\)"):
        walk.replace(basis="foo", k=2)
    with pytest.raises(ParameterError, match="^steps must be at least 2"):
        InterpOptions(tmp_path / "a.obj", tmp_path / "b.obj", tmp_path / "o", steps=1).check()
    with pytest.raises(ParameterError, match="^split must be val, train or all"):
        ReconstructOptions(tmp_path / "d.h5", split="test").check()
    assert ReconstructOptions(tmp_path / "m.obj", split="test").check()  # a mesh has no split


def test_reconstruct_and_explore_files(tiny_models, tiny_dataset, tmp_path):
    _, ae = tiny_models
    rc = reconstruct_file(ReconstructOptions(tiny_dataset, model=ae, limit=4, out=tmp_path / "rec.h5",
                                             json_path=tmp_path / "rec.json"))
    assert rc.error.shape == (4,) and rc.record["meshes"] == 4
    assert json.loads((tmp_path / "rec.json").read_text()) == rc.record
    with open_dataset(tmp_path / "rec.h5") as ds:
        assert np.allclose(ds.h5["error"][()], rc.error)
    src = user_obj(tmp_path / "m.obj")
    rm = reconstruct_file(ReconstructOptions(src, model=ae))
    assert rm.mesh is not None and rm.record["error"] == [rm.mesh.error]
    e = explore_file(ExploreOptions(src, tmp_path / "walk", model=ae, directions=2, steps=1))
    assert e.names == [["d1_-1.obj", "d1_+0.obj", "d1_+1.obj"], ["d2_-1.obj", "d2_+0.obj", "d2_+1.obj"]]
    assert all((tmp_path / "walk" / n).is_file() for row in e.names for n in row)
    with pytest.raises(ParameterError, match="^directions must be below the model's latent size"):
        explore_file(ExploreOptions(src, tmp_path / "walk2", model=ae, directions=99))


def test_train_integrator_file_refuses_an_earlier_runs_checkpoint(tiny_dataset, tmp_path):
    out = tmp_path / "int.pt"
    s = train_integrator_file(tiny_dataset, out, epochs=1, batch_size=20, recipe="thesis", device="cpu")
    assert out.is_file() and s["epochs"] == 1
    with pytest.raises(ShapemeshError, match="--resume"):
        check_checkpoint(out, resume=False, restart=False)
