"""Bad input to every command: one line on stderr, a non-zero exit, no traceback, nothing written.

Each case of :data:`CASES` runs one command line through typer's CliRunner on
a folder of deliberately broken files (:func:`bad`) and checks that

* the exit code is the one expected (2 for bad input; 1 for out of memory),
* stdout is empty and stderr is exactly one line, ``error: ...``, holding the
  expected text, with no traceback,
* no file was created anywhere, and an output that already existed (every
  ``-o``, ``--json``, ``--report`` and ``--png`` target is created beforehand)
  and every input still hold their bytes.

docs/bad-input.md lists every case with the message it gives.
"""

from __future__ import annotations

import os
import pickle
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from shapemesh.cli import app

runner = CliRunner()
PREVIOUS = b"a previous output: a failed command must not touch it\n"
OUTPUT_FLAGS = ("-o", "--out", "--json", "--report", "--png")


def grid_text(n: int, z=lambda i, j: 0.1 * i * j) -> str:
    """An n x n grid OBJ in the canonical numbering."""
    lines = [f"v {j} {i} {z(i, j)}" for i in range(n + 1) for j in range(n + 1)]
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j + 1
            lines.append(f"f {a} {a + 1} {a + n + 2} {a + n + 1}")
    return "\n".join(lines) + "\n"


class _Code:
    """Unpickling this runs a shell command: what a malicious model file would do."""

    def __reduce__(self):
        return (os.system, ("touch pwned",))


@pytest.fixture(scope="module")
def bad(tmp_path_factory, tiny_dataset, tiny_models) -> Path:
    """A folder of broken inputs, beside good ones to combine them with."""
    b = tmp_path_factory.mktemp("bad")
    g4 = grid_text(4)
    texts = {
        "g3.obj": grid_text(3), "g4.obj": g4, "g5.obj": grid_text(5),
        "empty.obj": "", "only_vertices.obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\n",
        "number.obj": g4.replace("v 1 0 0.0", "v 1 zero 0", 1),
        "two_coords.obj": g4.replace("v 1 0 0.0", "v 1 0", 1),
        "nan.obj": g4.replace("v 1 0 0.0", "v nan 0 0", 1),
        "inf.obj": g4.replace("v 1 0 0.0", "v 1 -inf 0", 1),
        "huge.obj": g4.replace("v 1 0 0.0", "v 1e400 0 0", 1),
        "far.obj": g4.replace("v 1 0 0.0", "v 1e300 0 0", 1),
        "token.obj": g4.replace("f 1 2 7 6", "f 1 2 seven 6", 1),
        "index0.obj": g4.replace("f 1 2 7 6", "f 1 2 7 0", 1),
        "range.obj": g4.replace("f 1 2 7 6", "f 1 2 99 6", 1),
        "relative.obj": g4.replace("f 1 2 7 6", "f 1 2 7 -99", 1),
        "bigindex.obj": g4.replace("f 1 2 7 6", "f 1 2 7 99999999999999999999999", 1),
        "short_face.obj": g4.replace("f 1 2 7 6", "f 1 2", 1),
        "twice.obj": g4.replace("f 1 2 7 6", "f 1 2 7 2", 1),
        "tri.obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n",
        "pent.obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv -1 .5 0\nf 1 2 3 4 5\n",
        "mixed.obj": g4 + "v 9 9 9\nf 25 24 26\n",
        "nonmanifold.obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 1 -1 0\nv 0 -1 0\nv 1 0 1\nv 0 0 1\n"
                           "f 1 2 3 4\nf 1 2 5 6\nf 1 2 7 8\n",
        "strip.obj": "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nv 1 1 0\nv 2 1 0\nf 1 2 5 4\nf 2 3 6 5\n",  # a 1x2 grid
        "ell.obj": "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nv 1 1 0\nv 2 1 0\nv 0 2 0\nv 1 2 0\n"
                   "f 1 2 5 4\nf 2 3 6 5\nf 4 5 8 7\n",  # an L of three quads: no grid
        "unused.obj": g4 + "v 9 9 9\n",
        "collapsed.obj": "\n".join("v 0 0 0" if line.startswith("v ") else line for line in g4.splitlines()),
        "notes.txt": "hello", "text.h5": "not HDF5", "text.pt": "not a model",
    }
    for name, text in texts.items():
        (b / name).write_text(text)
    (b / "binary.obj").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    (b / "folder.obj").mkdir()

    def h5(name, edit, src=tiny_dataset):
        shutil.copy(src, b / name)
        with h5py.File(b / name, "r+") as f:
            edit(f)

    def replace(f, name, value):
        del f[name]
        f[name] = value

    with h5py.File(b / "foreign.h5", "w") as f:
        f["x"] = np.zeros(3)
    h5("old.h5", lambda f: f.attrs.__setitem__("schema_version", 0))
    h5("nan_vertices.h5", lambda f: f["vertices"].__setitem__((2, 3, 0), np.inf))
    h5("nan_features.h5", lambda f: f["features"].__setitem__((2, 3), np.nan))
    h5("collapsed_mesh.h5", lambda f: f["vertices"].__setitem__(1, 0.0))
    h5("bad_faces.h5", lambda f: replace(f, "faces", np.where(f["faces"][()] == 0, 999, f["faces"][()])))
    h5("bad_split.h5", lambda f: replace(f, "split/val", np.array([5, 999])))
    h5("bad_features.h5", lambda f: replace(f, "features", np.zeros((60, 7), np.float32)))
    h5("bad_settings.h5", lambda f: f.attrs.__setitem__("settings", "{not json"))
    h5("text_vertices.h5", lambda f: replace(f, "vertices", f["vertices"][()].astype("S8")))
    h5("no_meshes.h5", lambda f: [replace(f, k, np.zeros((0,) + f[k].shape[1:], f[k].dtype))
                                  for k in ("vertices", "features", "split/train", "split/val")])
    h5("no_val.h5", lambda f: f.__delitem__("split/val"))
    h5("no_train.h5", lambda f: replace(f, "split/train", np.zeros(0, np.int64)))
    raw = tiny_dataset.read_bytes()
    (b / "truncated.h5").write_bytes(raw[:len(raw) // 2])
    with h5py.File(b / "raw.h5", "w") as f:  # a dataset before featurize
        for k in ("vertices", "faces", "split/train", "split/val"):
            with h5py.File(tiny_dataset) as src:
                f[k] = src[k][()]
                f.attrs.update(src.attrs)
    h5("size3.h5", lambda f: None, src=_dataset3(b))

    int_pt, ae_pt = tiny_models
    torch.save({"weights": _Code()}, b / "code.pt")          # torch.save of an object that runs code
    with open(b / "code_pickle.pt", "wb") as f:              # a plain pickle that runs code
        pickle.dump(_Code(), f)
    torch.save({"a": torch.zeros(3)}, b / "foreign.pt")
    torch.save([1, 2, 3], b / "list.pt")
    m = int_pt.read_bytes()
    (b / "truncated.pt").write_bytes(m[:len(m) // 2])
    shutil.copy(int_pt.with_suffix(".ckpt"), b / "checkpoint.pt")
    d = torch.load(int_pt, weights_only=True)
    torch.save(d | {"version": 2}, b / "future.pt")
    torch.save(d | {"state_dict": {k: v[..., :1] for k, v in d["state_dict"].items()}}, b / "damaged.pt")
    _second_round(b, tiny_dataset, tiny_models, h5, replace, g4)
    return b


def _second_round(b: Path, tiny_dataset: Path, tiny_models, h5, replace, g4: str) -> None:
    """The broken files of issue 15's cases."""
    int_pt, ae_pt = tiny_models
    # interp's inputs in its output folder; an OBJ beside a dataset of its name
    (b / "st").mkdir()
    (b / "st" / "step_000.obj").write_text(g4)
    (b / "st" / "step_002.obj").write_text(grid_text(4, lambda i, j: 0.2 * i * j))
    (b / "mine").mkdir()
    (b / "mine" / "step_001.obj").write_text(g4)  # a user's own mesh, where interp would write a step
    (b / "grids.obj").write_text(g4)
    from shapemesh.data.store import write_meshes

    with h5py.File(tiny_dataset) as f:
        write_meshes(b / "_integrated.h5", f["vertices"][:2], f["faces"][()], size=4,
                     settings={"integrated_from": "tiny4.h5", "method": "gn"})
    shutil.copy(tiny_dataset, b / "grids.h5")
    (b / "dir.pt").mkdir()
    (b / "dir.h5").mkdir()
    (b / "csv_folder.losses.csv").mkdir()
    # an unwelded export: each quad with its own four corners
    lines, faces = [], []
    for i in range(4):
        for j in range(4):
            for di, dj in ((0, 0), (0, 1), (1, 1), (1, 0)):
                lines.append(f"v {j + dj} {i + di} {0.1 * (i + di) * (j + dj)}")
            k = len(lines)
            faces.append(f"f {k - 3} {k - 2} {k - 1} {k}")
    (b / "unwelded.obj").write_text("\n".join(lines + faces) + "\n")

    # model files that do not hang together
    d = torch.load(int_pt, weights_only=True)
    a = torch.load(ae_pt, weights_only=True)
    torch.save({k: v for k, v in d.items() if k != "mean_length"}, b / "no_mean.pt")
    first = next(iter(d["state_dict"]))
    torch.save(d | {"state_dict": d["state_dict"] | {first: d["state_dict"][first] * np.nan}}, b / "nan_weights.pt")
    torch.save(a | {"state_dict": {k: v * np.nan if v.is_floating_point() else v for k, v in a["state_dict"].items()}},
               b / "nan_ae.pt")
    torch.save(d | {"config": d["config"] | {"hidden": 200_000}}, b / "huge.pt")
    torch.save(d | {"config": d["config"] | {"layers": 10 ** 12}}, b / "huge_layers.pt")
    from shapemesh.nn.checkpoint import load_plain, save_model
    from shapemesh.nn.models import IntegrationNet, IntegratorConfig

    with h5py.File(b / "size3.h5") as f:
        from shapemesh.geometry.features import FeatureLayout
        layout3 = FeatureLayout(f["layout/pairs"][()], f["layout/hinges"][()])
        faces3 = f["faces"][()]
    cfg3 = IntegratorConfig(n_in=layout3.dim, n_vertices=16, hidden=8, layers=1)
    save_model(b / "_int3.pt", "integrator", IntegrationNet(cfg3), cfg3,
               {"layout": layout3, "faces": faces3, "size": 3, "align": "grid", "mean_length": 0.5})
    torch.save(a | {"integrator": load_plain(b / "_int3.pt")}, b / "ae_mixed.pt")
    (b / "_int3.pt").unlink()

    # training checkpoints: one good, then damaged in every way a checkpoint can be
    ckpt = torch.load(int_pt.with_suffix(".ckpt"), weights_only=True)
    shutil.copy(int_pt.with_suffix(".ckpt"), b / "ck_good.ckpt")
    shutil.copy(ae_pt.with_suffix(".ckpt"), b / "ck_ae.ckpt")
    (b / "ck_text.ckpt").write_text("not a checkpoint")
    raw = int_pt.with_suffix(".ckpt").read_bytes()
    (b / "ck_truncated.ckpt").write_bytes(raw[:len(raw) // 2])
    shutil.copy(int_pt, b / "ck_model.ckpt")
    w0 = next(iter(ckpt["model"]))
    variants = {
        "missing": {k: v for k, v in ckpt.items() if k != "optimizer"},
        "negative": ckpt | {"epoch": -1},
        "string_epoch": ckpt | {"epoch": "3"},
        "nan": ckpt | {"model": ckpt["model"] | {w0: ckpt["model"][w0] * np.nan}},
        "rng": ckpt | {"rng": {"torch": torch.zeros(5), "shuffle": ckpt["rng"]["shuffle"]}},
        "history": ckpt | {"history": {k: v[:1] if isinstance(v, list) else v for k, v in ckpt["history"].items()}},
        "list_model": ckpt | {"model": [1, 2]},
        "shapes": ckpt | {"model": ckpt["model"] | {w0: ckpt["model"][w0][..., :1]}},
        "moments": ckpt | {"optimizer": ckpt["optimizer"] | {"state": {
            k: {n: (t[..., :1] if t.ndim else t) for n, t in st.items()}
            for k, st in ckpt["optimizer"]["state"].items()}}},
    }
    for name, body in variants.items():
        torch.save(body, b / f"ck_{name}.ckpt")

    # HDF5 data kept outside the file
    (b / "secret.bin").write_bytes(np.ones((60, 25, 3)).tobytes())

    def external(f):
        del f["vertices"]
        f.create_dataset("vertices", (60, 25, 3), "f8", external=[(str(b / "secret.bin"), 0, 60 * 25 * 3 * 8)])

    h5("external.h5", external)

    def virtual(f):
        del f["vertices"]
        layout = h5py.VirtualLayout(shape=(60, 25, 3), dtype="f8")
        layout[:] = h5py.VirtualSource(str(tiny_dataset), "vertices", shape=(60, 25, 3))
        f.create_virtual_dataset("vertices", layout)

    h5("virtual.h5", virtual)
    h5("far_vertices.h5", lambda f: f["vertices"].__setitem__(2, f["vertices"][2] * 1e200))
    # features that are not their vertices'
    h5("shuffled.h5", lambda f: replace(f, "features", f["features"][()][::-1]))
    h5("degrees.h5", lambda f: f["features"].__setitem__(
        (slice(None), slice(150, None)), np.degrees(f["features"][:, 150:])))
    h5("reversed.h5", lambda f: replace(f, "features", f["features"][()][:, ::-1]))


def _dataset3(b: Path) -> Path:
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    p = b / "_d3.h5"
    write_dataset(p, GenSettings(size=3, count=20, val=4))
    featurize_dataset(p)
    return p


def C(command, case, args, message, code=2, marks=()):
    return pytest.param(args, message, code, id=f"{command}: {case}", marks=marks)



# {b}: the folder of broken files; {d}: the tiny 4x4 dataset; {i}, {a}: its integrator and autoencoder;
# {o}: an empty output folder.
CASES = [
    # gen
    C("gen", "-n 0", "gen --size 4 -n 0 -o {o}/x.h5", "-n must be at least 1 (got 0)"),
    C("gen", "-n negative", "gen --size 4 -n -3 -o {o}/x.h5", "-n must be at least 1 (got -3)"),
    C("gen", "--size 1", "gen --size 1 -n 5 -o {o}/x.h5", "--size must be at least 2 (or MxN with sides at least 1 "
      "and 2; got 1x1)"),
    C("gen", "--val above -n", "gen --size 4 -n 5 --val 6 -o {o}/x.h5", "--val must lie in 0..5 (got 6)"),
    C("gen", "--modes 0", "gen --size 4 -n 5 --modes 0 -o {o}/x.h5", "--modes must be at least 1"),
    C("gen", "--amplitude nan", "gen --size 4 -n 5 --amplitude nan -o {o}/x.h5",
      "--amplitude must be >= 0 and finite (got nan)"),
    C("gen", "--inplane negative", "gen --size 4 -n 5 --inplane -1 -o {o}/x.h5", "--inplane must be >= 0 and finite (got -1.0)"),
    C("gen", "--decay inf", "gen --size 4 -n 5 --decay inf -o {o}/x.h5", "--decay must be >= 0 and finite (got inf)"),
    C("gen", "--lam 0", "gen --size 4 -n 5 --lam 0 -o {o}/x.h5", "--lam must be > 0 and finite (got 0.0)"),
    C("gen", "--seed negative", "gen --size 4 -n 5 --seed -1 -o {o}/x.h5", "--seed must be 0 or more (got -1)"),
    C("gen", "--align unknown", "gen --size 4 -n 5 --align best -o {o}/x.h5", "--align must be one of grid, pca"),
    C("gen", "output not .h5", "gen --size 4 -n 5 -o {o}/x.obj", "must end in .h5 or .hdf5"),
    C("gen", "output folder missing", "gen --size 4 -n 5 -o {o}/no/x.h5", "folder {o}/no does not exist"),
    C("gen", "too large for memory", "gen --size 100000 -n 5 -o {o}/x.h5", "out of memory", code=1),

    # featurize: files
    C("featurize", "missing file", "featurize {b}/missing.obj", "file not found: {b}/missing.obj"),
    C("featurize", "a folder", "featurize {b}/folder.obj", "is a folder, not a file"),
    C("featurize", "unknown file type", "featurize {b}/notes.txt", "unknown file type .txt"),
    C("featurize", "a model file", "featurize {i}", "featurize reads a dataset (.h5) or a quad mesh (.obj)"),
    C("featurize", "output not .h5", "featurize {b}/g4.obj -o {o}/x.obj", "must end in .h5 or .hdf5"),
    # featurize: malformed OBJ, with the line number
    C("featurize", "empty OBJ", "featurize {b}/empty.obj", "empty.obj: no faces"),
    C("featurize", "OBJ without faces", "featurize {b}/only_vertices.obj", "no faces (an OBJ mesh needs 'f' lines)"),
    C("featurize", "not a number", "featurize {b}/number.obj", "number.obj:2: not a number in vertex line"),
    C("featurize", "two coordinates", "featurize {b}/two_coords.obj", "two_coords.obj:2: a vertex needs three"),
    C("featurize", "NaN coordinate", "featurize {b}/nan.obj", "nan.obj:2: vertex coordinate is NaN or infinite"),
    C("featurize", "infinite coordinate", "featurize {b}/inf.obj", "inf.obj:2: vertex coordinate is NaN or inf"),
    C("featurize", "coordinate 1e400", "featurize {b}/huge.obj", "huge.obj:2: vertex coordinate is NaN or inf"),
    C("featurize", "coordinate 1e300", "featurize {b}/far.obj", "far.obj:2: vertex coordinate out of range (above 1e+30"),
    C("featurize", "bad index token", "featurize {b}/token.obj", "token.obj:26: bad vertex index 'seven'"),
    C("featurize", "index 0", "featurize {b}/index0.obj", "index0.obj:26: vertex index 0 (OBJ indices start at 1)"),
    C("featurize", "index out of range", "featurize {b}/range.obj", "range.obj:26: vertex index 99 but the file has 25"),
    C("featurize", "relative index too far", "featurize {b}/relative.obj", "relative.obj:26: relative index -99"),
    C("featurize", "index beyond int64", "featurize {b}/bigindex.obj", "bigindex.obj:26: vertex index 9999"),
    C("featurize", "face of two vertices", "featurize {b}/short_face.obj", "short_face.obj:26: a face needs at least"),
    C("featurize", "vertex twice in a face", "featurize {b}/twice.obj", "twice.obj:26: face uses a vertex twice"),
    C("featurize", "not UTF-8", "featurize {b}/binary.obj", "is not a text OBJ file (not UTF-8)"),
    # featurize: meshes that are not quad meshes
    C("featurize", "triangle", "featurize {b}/tri.obj", "tri.obj:4: face 1 is a triangle"),
    C("featurize", "n-gon", "featurize {b}/pent.obj", "pent.obj:6: face 1 is a 5-gon"),
    C("featurize", "quads and a triangle", "featurize {b}/mixed.obj", "mixed.obj:43: face 17 is a triangle"),
    C("featurize", "non-manifold", "featurize {b}/nonmanifold.obj", "nonmanifold.obj: the mesh is not manifold: an edge is shared by more than two"),
    C("featurize", "unused vertex", "featurize {b}/unused.obj", "unused.obj: vertex 25 belongs to no face"),
    C("featurize", "collapsed mesh", "featurize {b}/collapsed.obj", "the mesh is degenerate: vertices 0 and 1 of face 1"),
    # featurize: HDF5
    C("featurize", "not HDF5", "featurize {b}/text.h5", "text.h5 is not an HDF5 file"),
    C("featurize", "foreign HDF5", "featurize {b}/foreign.h5", "not a shapemesh dataset (no schema_version attribute)"),
    C("featurize", "older schema version", "featurize {b}/old.h5", "has schema version 0; this shapemesh reads version 1"),
    C("featurize", "truncated HDF5", "featurize {b}/truncated.h5", "cannot be opened as HDF5 (truncated or damaged?)"),
    C("featurize", "infinite vertex", "featurize {b}/nan_vertices.h5 -o {o}/x.h5", "mesh 2 has NaN or infinite vertices"),
    C("featurize", "collapsed mesh in a dataset", "featurize {b}/collapsed_mesh.h5 -o {o}/x.h5",
      "mesh 1 is degenerate (coincident vertices"),
    C("featurize", "faces out of range", "featurize {b}/bad_faces.h5 -o {o}/x.h5", "its faces do not fit its 25 vertices"),
    C("featurize", "split out of range", "featurize {b}/bad_split.h5 -o {o}/x.h5", "split/val must list mesh indices"),
    C("featurize", "no meshes", "featurize {b}/no_meshes.h5 -o {o}/x.h5", "not a valid shapemesh dataset: it holds no "
      "meshes"),
    C("featurize", "vertices not numbers", "featurize {b}/text_vertices.h5 -o {o}/x.h5",
      "'vertices' must hold floats and 'faces' integers"),
    C("featurize", "settings not JSON", "featurize {b}/bad_settings.h5 -o {o}/x.h5", "'settings' attribute is not JSON"),

    # info
    C("info", "missing file", "info {b}/missing.h5", "file not found"),
    C("info", "unknown file type", "info {b}/notes.txt", "unknown file type .txt"),
    C("info", "malformed OBJ", "info {b}/number.obj", "number.obj:2: not a number"),
    C("info", "not HDF5", "info {b}/text.h5", "is not an HDF5 file"),
    C("info", "older schema version", "info {b}/old.h5", "has schema version 0"),
    C("info", "truncated HDF5", "info {b}/truncated.h5", "truncated or damaged"),
    C("info", "features of the wrong shape", "info {b}/bad_features.h5", "'features' must be (60, 230) floats"),
    C("info", "pickle carrying code (torch.save)", "info {b}/code.pt", "is refused: it holds pickled code or objects"),
    C("info", "pickle carrying code (pickle.dump)", "info {b}/code_pickle.pt", "is refused: it holds pickled code"),
    C("info", "not a torch file", "info {b}/text.pt", "is not a model file (not a torch file, or damaged)"),
    C("info", "truncated model", "info {b}/truncated.pt", "is not a model file (not a torch file, or damaged)"),
    C("info", "a dict, not a model", "info {b}/foreign.pt", "foreign.pt is not a shapemesh model file"),
    C("info", "a list, not a model", "info {b}/list.pt", "is not a model file (holds a list, not a dict)"),
    C("info", "a training checkpoint", "info {b}/checkpoint.pt", "it looks like a training checkpoint"),
    C("info", "newer model version", "info {b}/future.pt", "is a version 2 model file; this shapemesh reads version 1"),
    C("info", "weights not fitting the config", "info {b}/damaged.pt", "is a damaged model file"),

    # render
    C("render", "missing file", "render {b}/missing.obj -o {o}/p.png", "file not found"),
    C("render", "malformed OBJ", "render {b}/number.obj -o {o}/p.png", "number.obj:2: not a number"),
    C("render", "triangles", "render {b}/tri.obj -o {o}/p.png", "face 1 is a triangle"),
    C("render", "infinite vertex", "render {b}/nan_vertices.h5 --index 2 -o {o}/p.png", "NaN or infinite"),
    C("render", "--index out of range", "render {d} --index 60 -o {o}/p.png", "mesh index out of range: the file holds 60"),
    C("render", "--index negative", "render {d} --index -1 -o {o}/p.png", "mesh index out of range"),
    C("render", "--count 0", "render {d} --count 0 -o {o}/p.png", "--count must be at least 1 (got 0)"),
    C("render", "output not .png", "render {d} -o {o}/p.jpg", "must end in .png"),
    C("render", "a model file", "render {i} -o {o}/p.png", "render draws .obj meshes and .h5 datasets"),

    # integrate
    C("integrate", "unknown --method", "integrate {d} --method magic -o {o}/x.h5", "unknown --method 'magic'"),
    C("integrate", "net without --model", "integrate {d} --method net -o {o}/x.h5",
      "no 4x4 model in the model store"),
    C("integrate", "--model missing", "integrate {d} --method net --model {b}/missing.pt -o {o}/x.h5",
      "model file not found"),
    C("integrate", "unused --model missing", "integrate {b}/g4.obj --model {b}/missing.pt -o {o}/x.obj",
      "model file not found"),
    C("integrate", "--model carrying code", "integrate {d} --method net --model {b}/code.pt -o {o}/x.h5",
      "is refused: it holds pickled code"),
    C("integrate", "--model a dataset", "integrate {d} --method net --model {d} -o {o}/x.h5", "is not a model file"),
    C("integrate", "--model an autoencoder", "integrate {d} --method net --model {a} -o {o}/x.h5",
      "is an autoencoder model; this needs an integrator model"),
    C("integrate", "OBJ grid size not the model's", "integrate {b}/g5.obj --method net --model {i} -o {o}/x.obj",
      "model was trained on 4x4 grids (230 features); this data has 5x5 grids (368 features)"),
    C("integrate", "dataset grid size not the model's", "integrate {b}/size3.h5 --method net+gn --model {i} -o {o}/x.h5",
      "model was trained on 4x4 grids (230 features); this data has 3x3 grids (124 features)"),
    C("integrate", "grid of another size with net", "integrate {b}/strip.obj --method net --model {i} -o {o}/x.obj",
      "model was trained on 4x4 grids (230 features); this data has 1x2 grids (21 features)"),
    C("integrate", "non-grid mesh with net", "integrate {b}/ell.obj --method net --model {i} -o {o}/x.obj",
      "model was trained on 4x4 grids (230 features); this data has 34 features"),
    C("integrate", "non-grid mesh with lm-thesis", "integrate {b}/ell.obj --method lm-thesis -o {o}/x.obj",
      "--method lm-thesis starts from the flat grid, so it needs a grid mesh"),
    C("integrate", "triangles", "integrate {b}/tri.obj -o {o}/x.obj", "face 1 is a triangle"),
    C("integrate", "non-manifold", "integrate {b}/nonmanifold.obj -o {o}/x.obj", "not manifold"),
    C("integrate", "collapsed mesh", "integrate {b}/collapsed.obj -o {o}/x.obj", "the mesh is degenerate"),
    C("integrate", "NaN coordinate", "integrate {b}/nan.obj -o {o}/x.obj", "nan.obj:2: vertex coordinate is NaN"),
    C("integrate", "NaN feature", "integrate {b}/nan_features.h5 -o {o}/x.h5",
      "features contain NaN or infinite values (mesh 2, feature 3)"),
    C("integrate", "no features yet", "integrate {b}/raw.h5 -o {o}/x.h5", "has no features yet: run 'shapemesh featurize"),
    C("integrate", "not HDF5", "integrate {b}/text.h5 -o {o}/x.h5", "is not an HDF5 file"),
    C("integrate", "older schema version", "integrate {b}/old.h5 -o {o}/x.h5", "has schema version 0"),
    C("integrate", "truncated HDF5", "integrate {b}/truncated.h5 -o {o}/x.h5", "truncated or damaged"),
    C("integrate", "features of the wrong shape", "integrate {b}/bad_features.h5 -o {o}/x.h5",
      "'features' must be (60, 230) floats"),
    C("integrate", "no meshes", "integrate {b}/no_meshes.h5 -o {o}/x.h5", "it holds no meshes"),
    C("integrate", "many meshes to one .obj", "integrate {d} -o {o}/x.obj", "an .obj output holds one mesh but 60"),
    C("integrate", "--index out of range", "integrate {d} --index 60 -o {o}/x.obj", "--index 60 is out of range"),
    C("integrate", "--index negative", "integrate {d} --index -1 -o {o}/x.obj", "--index -1 is out of range"),
    C("integrate", "--limit 0", "integrate {d} --limit 0 -o {o}/x.h5", "--limit must be at least 1 (got 0)"),
    C("integrate", "--limit and --index", "integrate {d} --limit 3 --index 0 -o {o}/x.h5", "give one of them"),
    C("integrate", "unknown --split", "integrate {d} --split test -o {o}/x.h5", "has no split 'test' (it has: train, val)"),
    C("integrate", "--workers negative", "integrate {d} --workers -1 -o {o}/x.h5", "--workers must be 0 (auto) or more"),
    C("integrate", "unknown --device", "integrate {d} --method net --model {i} --device tpu -o {o}/x.h5",
      "unknown device 'tpu'"),
    C("integrate", "output not .h5/.obj", "integrate {d} -o {o}/x.txt", "must end in .h5 or .hdf5 or .obj"),
    C("integrate", "output is the input", "integrate {b}/g4.obj -o {b}/g4.obj", "is also an input"),

    # eval
    C("eval", "missing file", "eval {b}/missing.h5", "dataset file not found"),
    C("eval", "an OBJ", "eval {b}/g4.obj", "is not an HDF5 file"),
    C("eval", "no features yet", "eval {b}/raw.h5", "has no features yet"),
    C("eval", "older schema version", "eval {b}/old.h5", "has schema version 0"),
    C("eval", "infinite true vertex", "eval {b}/nan_vertices.h5 --split all", "mesh 2 has NaN or infinite vertices"),
    C("eval", "NaN feature", "eval {b}/nan_features.h5 --split all", "features contain NaN or infinite values"),
    C("eval", "unknown method", "eval {d} --methods gn,best", "unknown --method 'best'"),
    C("eval", "empty --methods", "eval {d} --methods ,", "--methods is empty"),
    C("eval", "net without --model", "eval {d} --methods net", "methods net and net+gn need --model INT.pt"),
    C("eval", "unused --model missing", "eval {d} --model {b}/missing.pt", "model file not found"),
    C("eval", "grid size not the model's", "eval {b}/size3.h5 --methods net --model {i}",
      "model was trained on 4x4 grids (230 features); this data has 3x3 grids"),
    C("eval", "--model carrying code", "eval {d} --methods net --model {b}/code_pickle.pt", "is refused"),
    C("eval", "--limit 0", "eval {d} --limit 0", "--limit must be at least 1 (got 0)"),
    C("eval", "unknown --split", "eval {d} --split test", "has no split 'test'"),
    C("eval", "no validation split", "eval {b}/no_val.h5", "has no split 'val' (it has: train)"),
    C("eval", "empty split", "eval {b}/no_train.h5 --split train", "split 'train' is empty"),
    C("eval", "--json not .json", "eval {d} --json {o}/s.txt", "must end in .json"),

    # train integrator
    C("train integrator", "missing dataset", "train integrator {b}/missing.h5 -o {o}/m.pt", "dataset file not found"),
    C("train integrator", "not HDF5", "train integrator {b}/text.h5 -o {o}/m.pt", "is not an HDF5 file"),
    C("train integrator", "older schema version", "train integrator {b}/old.h5 -o {o}/m.pt", "has schema version 0"),
    C("train integrator", "truncated HDF5", "train integrator {b}/truncated.h5 -o {o}/m.pt", "truncated or damaged"),
    C("train integrator", "no features yet", "train integrator {b}/raw.h5 -o {o}/m.pt", "has no features yet"),
    C("train integrator", "infinite vertex", "train integrator {b}/nan_vertices.h5 -o {o}/m.pt",
      "features or vertices contain NaN or infinite values"),
    C("train integrator", "no training meshes", "train integrator {b}/no_train.h5 -o {o}/m.pt", "has no training meshes"),
    C("train integrator", "no validation split", "train integrator {b}/no_val.h5 -o {o}/m.pt", "has no split 'val'"),
    C("train integrator", "split out of range", "train integrator {b}/bad_split.h5 -o {o}/m.pt",
      "split/val must list mesh indices in 0..59"),
    C("train integrator", "--epochs 0", "train integrator {d} --epochs 0 -o {o}/m.pt", "--epochs must be at least 1"),
    C("train integrator", "--batch-size 0", "train integrator {d} --batch-size 0 -o {o}/m.pt",
      "--batch-size must be at least 1 (got 0)"),
    C("train integrator", "--lr 0", "train integrator {d} --lr 0 -o {o}/m.pt", "--lr must be a positive number (got 0.0)"),
    C("train integrator", "--lr nan", "train integrator {d} --lr nan -o {o}/m.pt", "--lr must be a positive number"),
    C("train integrator", "diverging --lr", "train integrator {d} --lr 1e30 --epochs 2 --batch-size 20 -o {o}/m.pt",
      "training diverged at epoch 1"),
    C("train integrator", "output not .pt", "train integrator {d} -o {o}/m.h5", "must end in .pt"),
    C("train integrator", "output folder missing", "train integrator {d} -o {o}/no/m.pt", "does not exist"),
    C("train integrator", "an OBJ as data", "train integrator {b}/g4.obj -o {o}/m.pt", "is not an HDF5 file"),

    # train autoencoder
    C("train autoencoder", "--integrator missing", "train autoencoder {d} --integrator {b}/missing.pt -o {o}/a.pt",
      "model file not found"),
    C("train autoencoder", "--integrator carrying code", "train autoencoder {d} --integrator {b}/code.pt -o {o}/a.pt",
      "is refused"),
    C("train autoencoder", "--integrator not a torch file", "train autoencoder {d} --integrator {b}/text.pt -o {o}/a.pt",
      "is not a model file"),
    C("train autoencoder", "--integrator an autoencoder", "train autoencoder {d} --integrator {a} -o {o}/a.pt",
      "is an autoencoder model; this needs an integrator model"),
    C("train autoencoder", "--integrator a checkpoint", "train autoencoder {d} --integrator {b}/checkpoint.pt "
      "-o {o}/a.pt", "it looks like a training checkpoint"),
    C("train autoencoder", "grid size not the integrator's", "train autoencoder {b}/size3.h5 --integrator {i} "
      "-o {o}/a.pt", "model was trained on 4x4 grids (230 features)"),
    C("train autoencoder", "NaN feature", "train autoencoder {b}/nan_features.h5 --integrator {i} -o {o}/a.pt",
      "features or vertices contain NaN or infinite values"),
    C("train autoencoder", "no training meshes", "train autoencoder {b}/no_train.h5 --integrator {i} -o {o}/a.pt",
      "has no training meshes"),
    C("train autoencoder", "--latent 0", "train autoencoder {d} --integrator {i} --latent 0 -o {o}/a.pt",
      "--latent, --hidden and --layers must be at least 1"),
    C("train autoencoder", "--epochs 0", "train autoencoder {d} --integrator {i} --epochs 0 -o {o}/a.pt",
      "--epochs must be at least 1"),
    C("train autoencoder", "--lr nan", "train autoencoder {d} --integrator {i} --lr nan -o {o}/a.pt",
      "--lr must be a positive number"),
    C("train autoencoder", "output is the integrator", "train autoencoder {d} --integrator {i} -o {i}",
      "is also an input"),

    # interp
    C("interp", "A missing", "interp {b}/missing.obj {b}/g4.obj --model {i} -o {o}/s", "OBJ file not found"),
    C("interp", "B malformed", "interp {b}/g4.obj {b}/number.obj --model {i} -o {o}/s", "number.obj:2: not a number"),
    C("interp", "A triangles", "interp {b}/tri.obj {b}/g4.obj --model {i} -o {o}/s", "face 1 is a triangle"),
    C("interp", "A not a grid", "interp {b}/ell.obj {b}/g4.obj --model {i} -o {o}/s",
      "not a quad grid: 5 corner vertices, a grid has 4"),
    C("interp", "A a grid of another size", "interp {b}/strip.obj {b}/g4.obj --model {i} -o {o}/s",
      "A is a 1x2 grid but the model was trained on 4x4 grids"),
    C("interp", "A non-manifold", "interp {b}/nonmanifold.obj {b}/g4.obj --model {i} -o {o}/s", "not manifold"),
    C("interp", "B collapsed", "interp {b}/g4.obj {b}/collapsed.obj --model {i} -o {o}/s", "the mesh is degenerate"),
    C("interp", "B of another size", "interp {b}/g4.obj {b}/g5.obj --model {i} -o {o}/s",
      "B is a 5x5 grid but A (and the model) are 4x4"),
    C("interp", "grid size not the model's", "interp {b}/g5.obj {b}/g5.obj --model {i} -o {o}/s",
      "A is a 5x5 grid but the model was trained on 4x4 grids"),
    C("interp", "--steps 1", "interp {b}/g4.obj {b}/g4.obj --model {i} --steps 1 -o {o}/s",
      "--steps must be at least 2 (A and B themselves), got 1"),
    C("interp", "--steps 0", "interp {b}/g4.obj {b}/g4.obj --model {i} --steps 0 -o {o}/s", "--steps must be at least 2"),
    C("interp", "unknown --space", "interp {b}/g4.obj {b}/g4.obj --model {i} --space magic -o {o}/s",
      "unknown --space 'magic'"),
    C("interp", "latent space without an autoencoder", "interp {b}/g4.obj {b}/g4.obj --model {i} --space latent "
      "-o {o}/s", "--space latent needs an autoencoder model"),
    C("interp", "--method lm-thesis", "interp {b}/g4.obj {b}/g4.obj --model {i} --method lm-thesis -o {o}/s",
      "--method must be gn, net or net+gn for interpolation"),
    C("interp", "net without --model", "interp {b}/g4.obj {b}/g4.obj --method net -o {o}/s",
      "no 4x4 model in the model store"),
    C("interp", "--model carrying code", "interp {b}/g4.obj {b}/g4.obj --model {b}/code.pt -o {o}/s", "is refused"),
    C("interp", "--model not a torch file", "interp {b}/g4.obj {b}/g4.obj --model {b}/text.pt -o {o}/s",
      "is not a model file"),
    C("interp", "-o an existing file", "interp {b}/g4.obj {b}/g4.obj --model {i} -o {b}/notes.txt",
      "exists and is not a folder"),

    # reconstruct and explore (the learned shape space)
    C("reconstruct", "an integrator as --model", "reconstruct {b}/g4.obj --model {i}",
      "is an integrator model; reconstruct needs an autoencoder"),
    C("reconstruct", "grid size not the model's", "reconstruct {b}/g3.obj --model {a}",
      "the mesh is a 3x3 grid but the model was trained on 4x4 grids"),
    C("reconstruct", "no model in the store", "reconstruct {b}/g4.obj", "no 4x4 model in the model store"),
    C("reconstruct", "--method gn", "reconstruct {d} --model {a} --method gn", "--method must be net+gn or net"),
    C("reconstruct", "--split test", "reconstruct {d} --model {a} --split test", "--split must be val, train or all"),
    C("reconstruct", "output is the input", "reconstruct {d} --model {a} -o {d}", "is also an input"),
    C("reconstruct", "--weld on a dataset", "reconstruct {d} --model {a} --weld 0.1",
      "--weld merges the vertices of an OBJ mesh"),
    C("explore", "--directions 0", "explore {b}/g4.obj --model {a} --directions 0 -o {o}/e",
      "--directions must be at least 1"),
    C("explore", "--steps 0", "explore {b}/g4.obj --model {a} --steps 0 -o {o}/e", "--steps must be at least 1"),
    C("explore", "--extent -1", "explore {b}/g4.obj --model {a} --extent -1 -o {o}/e",
      "--extent must be a positive number"),
    C("explore", "--basis random", "explore {b}/g4.obj --model {a} --basis random -o {o}/e",
      "--basis must be one of data, jacobian"),
    C("explore", "an integrator as --model", "explore {b}/g4.obj --model {i} -o {o}/e",
      "is an integrator model; explore needs an autoencoder"),
    C("explore", "-o a file", "explore {b}/g4.obj --model {a} -o {b}/g4.obj", "exists and is not a folder"),
    # constrain
    C("constrain", "missing mesh", "constrain {b}/missing.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "OBJ file not found"),
    C("constrain", "triangles", "constrain {b}/tri.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj", "is a triangle"),
    C("constrain", "not a grid", "constrain {b}/ell.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "not a quad grid: 5 corner vertices, a grid has 4"),
    C("constrain", "grid of another size", "constrain {b}/strip.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "the mesh is a 1x2 grid but the model was trained on 4x4 grids"),
    C("constrain", "non-manifold", "constrain {b}/nonmanifold.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "not manifold"),
    C("constrain", "collapsed mesh", "constrain {b}/collapsed.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "the mesh is degenerate"),
    C("constrain", "grid size not the model's", "constrain {b}/g5.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj",
      "the mesh is a 5x5 grid but the model was trained on 4x4 grids"),
    C("constrain", "an integrator as --model", "constrain {b}/g4.obj --model {i} --fix-point 0=0,0,0 -o {o}/c.obj",
      "an integrator model; --method auto needs an autoencoder"),
    C("constrain", "--model carrying code", "constrain {b}/g4.obj --model {b}/code.pt --fix-point 0=0,0,0 "
      "-o {o}/c.obj", "is refused"),
    C("constrain", "two planes without selections", "constrain {b}/g4.obj --fix-plane x=0 --fix-plane y=1 --row 0 "
      "-o {o}/c.obj", "2 --fix-plane options have no selection of their own"),
    C("constrain", "vertex on two parallel planes", "constrain {b}/g4.obj --fix-plane 1,1,0=0:row=0 "
      "--fix-plane 1,1,0=1:column=0 -o {o}/c.obj", "vertex 0 is on two parallel planes"),
    C("constrain", "--method latent without a model", "constrain {b}/g4.obj --method latent --fix-point 0=0,0,1 "
      "-o {o}/c.obj", "no 4x4 model in the model store"),
    C("constrain", "--fix-point two numbers", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0 -o {o}/c.obj",
      "--fix-point '0=0,0': expected I=x,y,z"),
    C("constrain", "--fix-point not numbers", "constrain {b}/g4.obj --model {a} --fix-point 0=a,b,c -o {o}/c.obj",
      "expected I=x,y,z"),
    C("constrain", "--fix-point nan", "constrain {b}/g4.obj --model {a} --fix-point 0=nan,0,0 -o {o}/c.obj",
      "expected I=x,y,z"),
    C("constrain", "--fix-point negative vertex", "constrain {b}/g4.obj --model {a} --fix-point -1=0,0,0 "
      "-o {o}/c.obj", "expected I=x,y,z"),
    C("constrain", "--fix-point vertex out of range", "constrain {b}/g4.obj --model {a} --fix-point 25=0,0,0 "
      "-o {o}/c.obj", "vertex 25 is out of range: the mesh has 25 vertices (0..24)"),
    C("constrain", "--fix-point 1e400", "constrain {b}/g4.obj --model {a} --fix-point 0=1e400,0,0 -o {o}/c.obj",
      "--fix-point '0=1e400,0,0': 1e400 is out of range (coordinates up to 1e+30 in magnitude)"),
    C("constrain", "--fix-point 1e300", "constrain {b}/g4.obj --model {a} --fix-point 0=1e300,0,0 -o {o}/c.obj",
      "1e300 is out of range"),
    C("constrain", "--fix-point vertex beyond int64", "constrain {b}/g4.obj --model {a} "
      "--fix-point 99999999999999999999999=0,0,0 -o {o}/c.obj",
      "vertex 99999999999999999999999 is out of range"),
    C("constrain", "--fix-plane 1e300", "constrain {b}/g4.obj --model {a} --fix-plane x=1e300 --row 0 -o {o}/c.obj",
      "1e300 is out of range"),
    C("constrain", "--move-point huge", "constrain {b}/g4.obj --model {a} --move-point 0=1e31,0,0 -o {o}/c.obj",
      "--move-point '0=1e31,0,0': 1e31 is out of range"),
    C("constrain", "contradictory points", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --fix-point 0=1,0,0 "
      "-o {o}/c.obj", "contradictory constraints: vertex 0 x is fixed to 0 by '--fix-point 0=0,0,0' and to 1"),
    C("constrain", "point against plane", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --fix-plane x=1 "
      "--row 0 -o {o}/c.obj", "contradictory constraints: vertex 0 x is fixed to 0"),
    C("constrain", "--fix-plane unknown axis", "constrain {b}/g4.obj --model {a} --fix-plane w=1 --row 0 -o {o}/c.obj",
      "unknown axis 'w'; use x, y or z"),
    C("constrain", "--fix-plane syntax", "constrain {b}/g4.obj --model {a} --fix-plane x<1 --row 0 -o {o}/c.obj",
      "--fix-plane 'x<1': expected AXIS=VALUE"),
    C("constrain", "--fix-plane nan", "constrain {b}/g4.obj --model {a} --fix-plane x=nan --row 0 -o {o}/c.obj",
      "expected AXIS=VALUE"),
    C("constrain", "--fix-plane without rows", "constrain {b}/g4.obj --model {a} --fix-plane x=1 -o {o}/c.obj",
      "--fix-plane needs exactly one of --row R"),
    C("constrain", "--row and --vertices", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --row 0 --vertices 1,2 "
      "-o {o}/c.obj", "--fix-plane needs exactly one of"),
    C("constrain", "--row out of range", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --row 5 -o {o}/c.obj",
      "--row 5 is out of range: the mesh has rows 0..4"),
    C("constrain", "--row negative", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --row -1 -o {o}/c.obj",
      "--row -1 is out of range"),
    C("constrain", "--vertices out of range", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --vertices 1,99 "
      "-o {o}/c.obj", "vertex 99 is out of range"),
    C("constrain", "--vertices syntax", "constrain {b}/g4.obj --model {a} --fix-plane x=1 --vertices 1;2 -o {o}/c.obj",
      "--vertices '1;2': expected comma-separated vertex indices"),
    C("constrain", "--row without --fix-plane", "constrain {b}/g4.obj --model {a} --row 0 -o {o}/c.obj",
      "go with a --fix-plane AXIS=VALUE"),
    C("constrain", "--weight negative", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --weight -1 -o {o}/c.obj",
      "--weight must be a positive number"),
    C("constrain", "--weight nan", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 --weight nan -o {o}/c.obj",
      "--weight must be a positive number"),
    C("constrain", "output not .obj", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.txt",
      "must end in .obj"),
    C("constrain", "--report not .json", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj "
      "--report {o}/r.txt", "must end in .json"),
    C("constrain", "--png not .png", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {o}/c.obj "
      "--png {o}/p.jpg", "must end in .png"),
    C("constrain", "output is the input", "constrain {b}/g4.obj --model {a} --fix-point 0=0,0,0 -o {b}/g4.obj",
      "is also an input"),

    # issue 15: outputs that are inputs, or files the command did not make
    C("interp", "-o the inputs' folder", "interp {b}/st/step_000.obj {b}/st/step_002.obj --model {i} -o {b}/st",
      "output {b}/st/step_000.obj is also an input ({b}/st/step_000.obj): choose another -o folder"),
    C("interp", "-o a folder with a mesh interp did not write", "interp {b}/g4.obj {b}/g4.obj --model {i} "
      "-o {b}/mine", "output {b}/mine/step_001.obj exists and was not written by 'shapemesh interp': choose another"),
    C("featurize", "OBJ beside a dataset of its name", "featurize {b}/grids.obj",
      "{b}/grids.h5 exists and is not the output of an earlier 'featurize grids.obj' (a dataset of 60 meshes): "
      "give -o OUT.h5"),
    C("train integrator", "-o a folder", "train integrator {d} -o {b}/dir.pt", "cannot write {b}/dir.pt: it is a folder"),
    C("integrate", "-o a dataset integrate did not write", "integrate {d} -o {b}/grids.h5",
      "output {b}/grids.h5 exists and is a shapemesh dataset of 60 meshes, not meshes from 'shapemesh integrate': "
      "refusing to replace it (remove it, or choose another name)"),
    C("gen", "-o someone else's HDF5 file", "gen --size 4 -n 5 -o {b}/foreign.h5",
      "output {b}/foreign.h5 exists and is an HDF5 file that is no shapemesh dataset, not a shapemesh dataset"),
    C("train integrator", "-o an autoencoder", "train integrator {d} -o {b}/ae_mixed.pt",
      "output {b}/ae_mixed.pt exists and is an autoencoder model, not an integrator model: refusing to replace it"),
    C("train autoencoder", "-o someone else's torch file", "train autoencoder {d} --integrator {i} -o {b}/foreign.pt",
      "output {b}/foreign.pt exists and is a torch file that is no shapemesh model, not an autoencoder model"),
    C("train integrator", "OUT.losses.csv a folder", "train integrator {d} -o {b}/csv_folder.pt",
      "cannot write {b}/csv_folder.losses.csv: it is a folder"),
    C("gen", "-o a folder", "gen --size 4 -n 5 -o {b}/dir.h5", "cannot write {b}/dir.h5: it is a folder"),
    # issue 15: damaged checkpoints on --resume, and a bare rerun beside one
    C("train integrator", "rerun beside a checkpoint", "train integrator {d} -o {b}/ck_good.pt",
      "{b}/ck_good.ckpt holds an earlier run's checkpoint (epoch 3 of 3): run with --resume to continue it, "
      "or --restart to start over"),
    C("train autoencoder", "rerun beside a checkpoint", "train autoencoder {d} --integrator {i} -o {b}/ck_ae.pt",
      "{b}/ck_ae.ckpt holds an earlier run's checkpoint (epoch 3 of 3): run with --resume"),
    C("train integrator", "rerun beside a damaged checkpoint", "train integrator {d} -o {b}/ck_text.pt",
      "ck_text.ckpt holds a file that is no valid checkpoint: run with --resume"),
    C("train integrator", "--resume and --restart", "train integrator {d} -o {o}/m.pt --resume --restart",
      "--resume continues OUT.ckpt and --restart replaces it: give one of them"),
    C("train integrator", "--resume: checkpoint not a torch file", "train integrator {d} -o {b}/ck_text.pt --resume",
      "ck_text.ckpt is not a training checkpoint (not a torch file, or damaged)"),
    C("train integrator", "--resume: truncated checkpoint", "train integrator {d} -o {b}/ck_truncated.pt --resume",
      "ck_truncated.ckpt is not a training checkpoint (not a torch file, or damaged)"),
    C("train integrator", "--resume: a model file as checkpoint", "train integrator {d} -o {b}/ck_model.pt --resume",
      "ck_model.ckpt is not a shapemesh training checkpoint (it is a model file)"),
    C("train integrator", "--resume: checkpoint missing a part", "train integrator {d} -o {b}/ck_missing.pt --resume",
      "ck_missing.ckpt is a damaged training checkpoint (missing optimizer): remove it, or train with --restart"),
    C("train integrator", "--resume: negative epoch", "train integrator {d} -o {b}/ck_negative.pt --resume",
      "ck_negative.ckpt is a damaged training checkpoint (its epoch -1 is not a count of epochs)"),
    C("train integrator", "--resume: epoch not a number", "train integrator {d} -o {b}/ck_string_epoch.pt --resume",
      "its epoch '3' is not a count of epochs"),
    C("train integrator", "--resume: NaN weights", "train integrator {d} -o {b}/ck_nan.pt --resume",
      "its weights hold NaN or infinite values"),
    C("train integrator", "--resume: random state damaged", "train integrator {d} -o {b}/ck_rng.pt --resume",
      "its random-number state 'torch' is not a generator's"),
    C("train integrator", "--resume: history too short", "train integrator {d} -o {b}/ck_history.pt --resume",
      "its history does not list 3 epochs"),
    C("train integrator", "--resume: weights a list", "train integrator {d} -o {b}/ck_list_model.pt --resume",
      "its model is a list, not a dict"),
    C("train integrator", "--resume: weights of other shapes", "train integrator {d} -o {b}/ck_shapes.pt --resume --recipe thesis "
      "--epochs 3 --batch-size 20 --device cpu", "ck_shapes.ckpt is a damaged training checkpoint (Error(s) in "
      "loading state_dict"),
    C("train integrator", "--resume: optimizer moments of other shapes", "train integrator {d} -o {b}/ck_moments.pt "
      "--resume --recipe thesis --epochs 3 --batch-size 20 --device cpu", "ck_moments.ckpt is a damaged training checkpoint "
      "(optimizer state exp_avg is"),
    # issue 15: model files checked whole
    C("info", "integrator without mean_length", "info {b}/no_mean.pt",
      "no_mean.pt is not a complete shapemesh integrator model file (missing mean_length)"),
    C("integrate", "--model without mean_length", "integrate {b}/g4.obj --method net --model {b}/no_mean.pt "
      "-o {o}/x.obj", "(missing mean_length)"),
    C("constrain", "autoencoder embedding another size's integrator", "constrain {b}/g4.obj --model {b}/ae_mixed.pt "
      "--fix-point 0=0,0,0 -o {o}/c.obj", "ae_mixed.pt is a damaged model file (it embeds an integration network "
      "for 3x3 grids (124 features), but the autoencoder is for 4x4 grids (230 features))"),
    C("integrate", "NaN weights", "integrate {b}/g4.obj --method net --model {b}/nan_weights.pt -o {o}/x.obj",
      "nan_weights.pt is a damaged model file (its weights hold NaN or infinite values"),
    C("constrain", "NaN autoencoder", "constrain {b}/g4.obj --model {b}/nan_ae.pt --fix-point 0=0,0,0 -o {o}/c.obj",
      "nan_ae.pt is a damaged model file (its weights hold NaN or infinite values"),
    C("info", "huge config", "info {b}/huge.pt", "huge.pt is a damaged model file (its config declares more than "
      "500,000,000 weights)"),
    C("info", "config out of range", "info {b}/huge_layers.pt", "its config's layers = 1000000000000 is out of range"),
    # issue 15: far coordinates, data outside the file
    C("render", "coordinates near 1e200", "render {b}/far_vertices.h5 --index 2 -o {o}/p.png",
      "far_vertices.h5: mesh 2 has coordinates out of range (above 1e+30 in size)"),
    C("info", "HDF5 external storage", "info {b}/external.h5", "external.h5 is refused: its dataset 'vertices' keeps "
      "its data in another file ({b}/secret.bin, HDF5 external storage)"),
    C("featurize", "HDF5 external storage", "featurize {b}/external.h5 -o {o}/x.h5", "external.h5 is refused"),
    C("render", "HDF5 external storage", "render {b}/external.h5 -o {o}/p.png", "external.h5 is refused"),
    C("info", "HDF5 virtual dataset", "info {b}/virtual.h5", "virtual.h5 is refused: its dataset 'vertices' is a "
      "virtual dataset, made of data in other files"),
    C("train integrator", "HDF5 virtual dataset", "train integrator {b}/virtual.h5 -o {o}/m.pt", "is refused"),
    # issue 15: unwelded exports
    C("interp", "unwelded export", "interp {b}/unwelded.obj {b}/g4.obj --model {i} -o {o}/s",
      "not an M x N quad grid: 64 vertices and 16 faces (an M x N grid has (M+1)(N+1) vertices and M N faces) "
      "(39 vertices coincide with another: the file looks unwelded"),
    C("constrain", "unwelded export", "constrain {b}/unwelded.obj --fix-point 0=0,0,0 -o {o}/c.obj",
      "the file looks unwelded, each face with its own corners, as some CAD exports write it; --weld"),
    C("featurize", "--weld negative", "featurize {b}/unwelded.obj --weld -1 -o {o}/x.h5",
      "--weld must be a positive number (got -1.0)"),
    C("featurize", "--weld too large", "featurize {b}/unwelded.obj --weld 1.5 -o {o}/x.h5",
      "unwelded.obj:65: with --weld 1.5, face 1 loses a corner (two of its vertices merge): give a smaller"),
    C("integrate", "--weld for a dataset", "integrate {d} --weld 0.01 -o {o}/x.h5",
      "--weld merges the vertices of an OBJ mesh"),
    # issue 15: features that are not their vertices'
    C("train integrator", "features of other meshes", "train integrator {b}/shuffled.h5 -o {o}/m.pt",
      "shuffled.h5: the stored features are not those of the vertices (mesh 0, feature 0"),
    C("train autoencoder", "angles in degrees", "train autoencoder {b}/degrees.h5 --integrator {i} -o {o}/a.pt",
      "degrees.h5: the stored features are not those of the vertices (mesh 0, feature 150"),
    C("eval", "features in reversed order", "eval {b}/reversed.h5",
      "reversed.h5: the stored features are not those of the vertices"),
    C("eval", "features of other meshes", "eval {b}/shuffled.h5 --split all", "the stored features are not those of"),
]


def unframe(text: str) -> str:
    """typer's framed usage error as one line of text."""
    return " ".join(text.replace("│", " ").replace("╭", " ").replace("╰", " ").replace("─", " ").split())


def snapshot(*folders: Path) -> dict[str, bytes | None]:
    """Every file under ``folders`` and its bytes (None for a folder)."""
    out = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            out[str(p)] = None if p.is_dir() else p.read_bytes()
    return out


def expand(template: str, **paths) -> list[str]:
    return [tok.format(**paths) for tok in template.split()]


def _previous(argv, target: Path, bad: Path, tiny_dataset: Path, tiny_models) -> bytes:
    """An earlier output of the kind the command writes (a command replaces no file of another kind)."""
    suffix = target.suffix.lower()
    if suffix in (".h5", ".hdf5"):
        return (bad / "_integrated.h5" if argv[0] == "integrate" else tiny_dataset).read_bytes()
    if suffix == ".pt":
        return tiny_models[1 if argv[:2] == ["train", "autoencoder"] else 0].read_bytes()
    return PREVIOUS


@pytest.mark.parametrize("args, message, code", CASES)
def test_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    paths = dict(b=bad, d=tiny_dataset, i=tiny_models[0], a=tiny_models[1], o=tmp_path)
    argv = expand(args, **paths)
    # Every output target that can exist already does: a failed command must leave it as it was.
    for flag, target in zip(argv, argv[1:]):
        t = Path(target)
        if flag in OUTPUT_FLAGS and t.parent.is_dir() and not t.exists():
            if argv[0] in ("interp", "explore"):  # their -o is a folder
                t.mkdir()
            else:
                t.write_bytes(_previous(argv, t, bad, tiny_dataset, tiny_models))
    before = snapshot(tmp_path, bad, tiny_dataset.parent, tiny_models[0].parent)
    r = runner.invoke(app, argv)
    lines = r.stderr.strip().splitlines()
    record_property("message", r.stderr.strip())
    record_property("exit_code", r.exit_code)
    assert r.exit_code == code, r.stderr + r.stdout
    assert r.stdout == "" and len(lines) == 1, r.stderr + r.stdout
    assert lines[0].startswith("error: ") and message.format(**paths) in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert snapshot(tmp_path, bad, tiny_dataset.parent, tiny_models[0].parent) == before
    assert not (tmp_path / "pwned").exists() and not Path("pwned").exists()


@pytest.mark.parametrize("argv", [
    ["featurize", "{b}/g4.obj", "-o", "{o}/x.h5"],
    ["info", "{b}/g4.obj"],
    ["render", "{b}/g4.obj", "-o", "{o}/p.png"],
    ["integrate", "{b}/g4.obj", "-o", "{o}/x.obj"],
    ["eval", "{d}"],
    ["train", "integrator", "{d}", "-o", "{o}/m.pt"],
    ["integrate", "{d}", "--method", "net", "--model", "{i}", "-o", "{o}/x.h5"],
    ["interp", "{b}/g4.obj", "{b}/g4.obj", "--model", "{i}", "-o", "{o}/s"],
    ["constrain", "{b}/g4.obj", "--model", "{a}", "--fix-point", "0=0,0,0", "-o", "{o}/c.obj"],
], ids=["featurize", "info", "render", "integrate", "eval", "train integrator", "integrate --model",
        "interp --model", "constrain --model"])
def test_unreadable_files(bad, tiny_dataset, tiny_models, tmp_path, monkeypatch, record_property, argv):
    """A file the user may not read (simulated: the tests may run as root, who reads everything).

    typer checks a path argument's read permission itself, so this is its usage error (exit 2, a framed
    message naming the argument and the path), not shapemesh's one line; :func:`shapemesh.fileio.existing_file`
    says the same in one line for paths that reach the library another way.
    """
    paths = dict(b=bad, d=tiny_dataset, i=tiny_models[0], a=tiny_models[1], o=tmp_path)
    argv = [a.format(**paths) for a in argv]
    victim = argv[argv.index("--model") + 1] if "--model" in argv else argv[1 if argv[0] != "train" else 2]
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: str(p) != victim and real_access(p, mode, **kw))
    r = runner.invoke(app, argv)
    text = unframe(r.stderr)
    record_property("message", text)
    record_property("exit_code", r.exit_code)
    assert r.exit_code == 2 and f"{victim}' is not readable" in text and "Traceback" not in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_unreadable_file_in_the_library(tmp_path, monkeypatch):
    from shapemesh.errors import ShapemeshError
    from shapemesh.mesh.obj import read_obj

    p = tmp_path / "m.obj"
    p.write_text(grid_text(2))
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda q, mode, **kw: str(q) != str(p) and real_access(q, mode, **kw))
    with pytest.raises(ShapemeshError, match=f"OBJ file is not readable: {p}"):
        read_obj(p)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads every file")
def test_unreadable_file_for_real(tmp_path):
    p = tmp_path / "secret.obj"
    p.write_text(grid_text(2))
    p.chmod(0)
    r = runner.invoke(app, ["info", str(p)])
    assert r.exit_code == 2 and "is not readable" in unframe(r.stderr)


@pytest.mark.parametrize("argv, option", [
    (["gen", "--size", "four", "-n", "5", "-o", "{o}/x.h5"], "--size"),
    (["train", "integrator", "{d}", "--recipe", "best", "-o", "{o}/m.pt"], "--recipe"),
    (["train", "autoencoder", "{d}", "--integrator", "{i}", "--schedule", "magic", "-o", "{o}/a.pt"], "--schedule"),
    (["train", "integrator", "{d}", "--device", "tpu", "-o", "{o}/m.pt"], "--device"),
], ids=["gen --size four", "--recipe best", "--schedule magic", "train --device tpu"])
def test_usage_errors_name_the_option(tiny_dataset, tiny_models, tmp_path, record_property, argv, option):
    """Values typer itself parses (a number, a fixed choice) get its usage message: exit 2, the option named."""
    paths = dict(d=tiny_dataset, i=tiny_models[0], o=tmp_path)
    r = runner.invoke(app, [a.format(**paths) for a in argv])
    record_property("message", unframe(r.stderr))
    record_property("exit_code", r.exit_code)
    assert r.exit_code == 2 and f"Invalid value for '{option}'" in r.stderr and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is there")
@pytest.mark.parametrize("argv", [
    ["integrate", "{d}", "--method", "net", "--model", "{i}", "--device", "cuda", "-o", "{o}/x.h5"],
    ["train", "integrator", "{d}", "--device", "cuda", "-o", "{o}/m.pt"],
    ["interp", "{b}/g4.obj", "{b}/g4.obj", "--model", "{i}", "--device", "cuda", "-o", "{o}/s"],
], ids=["integrate", "train", "interp"])
def test_cuda_asked_for_but_missing(bad, tiny_dataset, tiny_models, tmp_path, record_property, argv):
    paths = dict(b=bad, d=tiny_dataset, i=tiny_models[0], o=tmp_path)
    r = runner.invoke(app, [a.format(**paths) for a in argv])
    record_property("message", r.stderr.strip())
    record_property("exit_code", r.exit_code)
    assert r.exit_code == 2 and "--device cuda: CUDA is not available on this machine" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_featurize_repairs_damaged_features(bad, tmp_path):
    """The message for damaged features says 'run shapemesh featurize again': that must work."""
    d = tmp_path / "d.h5"
    shutil.copy(bad / "bad_features.h5", d)
    r = runner.invoke(app, ["featurize", str(d)])
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(app, ["info", str(d)])
    assert r.exit_code == 0 and "230 (150 lengths, 80 angles)" in r.stdout


def test_byte_order_mark_and_form_feed(tmp_path):
    """A BOM (Windows editors) is not part of the first statement; a form feed does not shift line numbers."""
    from shapemesh.errors import ShapemeshError
    from shapemesh.mesh.obj import read_obj

    p = tmp_path / "bom.obj"
    p.write_bytes(b"\xef\xbb\xbf" + grid_text(2).encode())
    assert read_obj(p).V.shape == (9, 3)
    p.write_text("# a\x0c comment\nv 0 0 0\nv 1 x 0\n")
    with pytest.raises(ShapemeshError, match=r"bom.obj:3: not a number"):
        read_obj(p)


def test_integrate_streams_a_dataset_in_blocks(tiny_dataset, tmp_path, monkeypatch):
    """integrate writes a dataset BLOCK meshes at a time (bounded memory); the result is the one-block result."""
    from shapemesh.app import integrate as app_integrate
    from shapemesh.data.store import open_dataset

    whole, blocks = tmp_path / "whole.h5", tmp_path / "blocks.h5"
    assert runner.invoke(app, ["integrate", str(tiny_dataset), "--limit", "23", "-o", str(whole)]).exit_code == 0
    monkeypatch.setattr(app_integrate, "BLOCK", 5)
    r = runner.invoke(app, ["integrate", str(tiny_dataset), "--limit", "23", "-o", str(blocks)])
    assert r.exit_code == 0 and "wrote" in r.stderr and "23 mesh(es)" in r.stderr, r.stderr
    with open_dataset(whole) as a, open_dataset(blocks) as b:
        assert np.abs(a.vertices() - b.vertices()).max() < 1e-12
        assert np.array_equal(a.h5["source_index"][()], b.h5["source_index"][()])
        assert a.h5["residual"].shape == b.h5["residual"].shape == (23,)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["blocks.h5", "whole.h5"]


# ---------------------------------------------------------------------------
# Issue 15: faults (a full disk, a folder that cannot be written) and what a
# first run leaves behind (checkpoints, unwelded exports, big files). Each test
# records the command, the case and the message for docs/bad-input.md.

def _record(record_property, command, case, r_or_text, code):
    text = r_or_text if isinstance(r_or_text, str) else r_or_text.stderr.strip()
    record_property("command", command)
    record_property("case", case)
    record_property("message", text)
    record_property("exit_code", code)
    return text


_FULL_DISK = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead of killing
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from shapemesh.cli import main
sys.argv = ["shapemesh", *sys.argv[2:]]
main()
"""


def test_disk_full_during_gen_is_one_line(tiny_dataset, tmp_path, record_property):
    """The disk fills up halfway (a file-size limit stands in for it): one line, exit 1, no crash, nothing left.

    Room for the first block is there (so the check before the work passes); the write fails later, inside
    HDF5, which used to print its error stack, h5py's tracebacks, and end in a segmentation fault.
    """
    import subprocess
    import sys

    out = tmp_path / "x.h5"
    shutil.copy(tiny_dataset, out)  # an earlier dataset, to be kept
    previous = out.read_bytes()
    r = subprocess.run([sys.executable, "-c", _FULL_DISK, "1500000", "gen", "--size", "4", "-n", "6000", "-o",
                        str(out)], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    text = _record(record_property, "gen", "disk full halfway (a 1.5 MB file-size limit)", r, r.returncode)
    assert r.returncode == 1 and text.splitlines() == [f"error: cannot write {out}: file too large"], r.stderr
    assert "Traceback" not in r.stderr and "HDF5" not in r.stderr
    assert out.read_bytes() == previous and sorted(p.name for p in tmp_path.iterdir()) == ["x.h5"]


def test_no_room_for_a_dataset_is_refused_before_the_work(tmp_path, monkeypatch, record_property):
    from collections import namedtuple

    from shapemesh import fileio

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(fileio.shutil, "disk_usage", lambda p: usage(10 ** 6, 10 ** 6 - 1000, 1000))
    out = tmp_path / "out"
    out.mkdir()
    r = runner.invoke(app, ["gen", "--size", "4", "-n", "500", "-o", str(out / "x.h5")])
    text = _record(record_property, "gen", "no room on the disk", r, r.exit_code)
    assert r.exit_code == 1 and text == (f"error: cannot write {out}/x.h5: it needs about 308.3 KB but only "
                                         f"1.0 KB are free in {out}")
    assert list(out.iterdir()) == []


def _no_space(monkeypatch, target):
    """Every write through ``target`` (a function taking the path first) fails as on a full disk."""
    import errno

    def full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(*target, full)


def test_disk_full_during_train_names_the_output(tiny_dataset, tmp_path, monkeypatch, record_property):
    """torch.save's own failure was a RuntimeError traceback; the checkpoint is written by Python now."""
    _no_space(monkeypatch, (Path, "write_bytes"))
    r = runner.invoke(app, ["train", "integrator", str(tiny_dataset), "-o", str(tmp_path / "m.pt"), "--epochs", "1",
                            "--batch-size", "20", "--device", "cpu"])
    text = _record(record_property, "train integrator", "disk full", r, r.exit_code)
    assert r.exit_code == 1 and text.splitlines()[-1] == (f"error: cannot write {tmp_path}/m.ckpt: no space left on "
                                                          "device (the disk is full)"), r.stderr
    assert "Traceback" not in r.stderr and list(tmp_path.iterdir()) == []


def test_disk_full_during_featurize_names_the_output_not_the_input(tiny_dataset, tmp_path, monkeypatch,
                                                                   record_property):
    import shutil as sh

    out = tmp_path / "x.h5"
    shutil.copy(tiny_dataset, out)
    previous = out.read_bytes()
    _no_space(monkeypatch, (sh, "copyfile"))  # the error names the source, as copyfile's does
    r = runner.invoke(app, ["featurize", str(tiny_dataset), "-o", str(out)])
    text = _record(record_property, "featurize", "disk full (-o)", r, r.exit_code)
    assert r.exit_code == 1 and text == f"error: cannot write {out}: no space left on device (the disk is full)"
    assert out.read_bytes() == previous and sorted(p.name for p in tmp_path.iterdir()) == ["x.h5"]


def test_unwritable_output_folder_is_refused_before_the_work(tiny_dataset, tmp_path, monkeypatch, record_property):
    """Simulated (the tests may run as root, who writes everywhere): train refuses at once, not after every epoch."""
    out = tmp_path / "out"
    out.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if str(p) == str(out) and mode & os.W_OK
                        else real_access(p, mode, **kw))
    r = runner.invoke(app, ["train", "integrator", str(tiny_dataset), "-o", str(out / "m.pt")])
    text = _record(record_property, "train integrator", "output folder not writable", r, r.exit_code)
    assert r.exit_code == 2 and text == f"error: cannot write {out}/m.pt: folder {out} is not writable"
    assert list(out.iterdir()) == []


def test_restart_starts_over_beside_a_checkpoint(tiny_dataset, tmp_path):
    args = ["train", "integrator", str(tiny_dataset), "-o", str(tmp_path / "m.pt"), "--epochs", "2",
            "--batch-size", "20", "--device", "cpu"]
    assert runner.invoke(app, args).exit_code == 0
    ckpt = (tmp_path / "m.ckpt").read_bytes()
    r = runner.invoke(app, args)  # a bare rerun: refused, the checkpoint kept
    assert r.exit_code == 2 and "--restart to start over" in r.stderr and (tmp_path / "m.ckpt").read_bytes() == ckpt
    assert runner.invoke(app, args + ["--resume"]).exit_code == 0  # a finished run: only the model is written again
    r = runner.invoke(app, args + ["--restart", "--seed", "5"])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "m.ckpt").read_bytes() != ckpt


def test_info_knows_checkpoints(tiny_models):
    r = runner.invoke(app, ["info", str(tiny_models[0].with_suffix(".ckpt"))])
    assert r.exit_code == 0, r.stderr
    for text in ("training checkpoint (integrator)", "epoch", "3 of 3", "--resume"):
        assert text in r.stdout


def test_workers_capped_at_the_cores_and_the_work(tiny_dataset, tmp_path, record_property):
    r = runner.invoke(app, ["integrate", str(tiny_dataset), "--limit", "1", "--workers", "64",
                            "-o", str(tmp_path / "x.h5")])
    _record(record_property, "integrate", "--workers 64 on 1 mesh", r.stderr.splitlines()[0], 0)
    assert r.exit_code == 0 and r.stderr.splitlines()[0] == "--workers 64: using 1 (there is 1 mesh)", r.stderr

    from shapemesh.cli.common import cap_workers

    cores = len(os.sched_getaffinity(0))
    assert cap_workers(100_000, 40) == min(cores, 40) and cap_workers(0, 40) == 0 and cap_workers(1, 40) == 1


def test_weld_reads_an_unwelded_export(bad, tmp_path):
    """Each quad with its own corners (as Rhino writes): --weld makes it the 4x4 grid it is."""
    r = runner.invoke(app, ["info", str(bad / "unwelded.obj"), "--weld", "1e-6"])
    assert r.exit_code == 0 and "4x4 quads" in r.stdout, r.stdout + r.stderr
    r = runner.invoke(app, ["info", str(bad / "unwelded.obj")])
    assert r.exit_code == 0 and "looks unwelded" in " ".join(r.stdout.split())
    out = tmp_path / "w.obj"
    r = runner.invoke(app, ["integrate", str(bad / "unwelded.obj"), "--weld", "1e-6", "-o", str(out)])
    assert r.exit_code == 0, r.stderr
    from shapemesh.mesh.obj import read_obj

    assert read_obj(out).V.shape == (25, 3)


def test_backslash_continues_a_line(tmp_path):
    from shapemesh.errors import ShapemeshError
    from shapemesh.mesh.obj import read_obj

    text = grid_text(2).replace("v 1 0 0.0", "v 1 \\\n  0 0.0", 1).replace("f 1 2 5 4", "f 1 2 \\\n5 4", 1)
    p = tmp_path / "cont.obj"
    p.write_text(text)
    m = read_obj(p)
    assert m.V.shape == (9, 3) and m.V[1].tolist() == [1, 0, 0] and m.faces[0].tolist() == [0, 1, 4, 3]
    p.write_text(text.replace("v 2 2 0.4", "v 2 \\\nx 0.4"))
    with pytest.raises(ShapemeshError, match=r"cont.obj:10: not a number"):  # numbered by its first line
        read_obj(p)


def test_big_obj_without_faces_fails_fast(tmp_path, record_property):
    """200 MB of vertices took 17 s and 1.5 GB before 'no faces'; one scan of the bytes finds none at once."""
    import time

    p = tmp_path / "points.obj"
    p.write_bytes(b"v 0.125 0.25 0.5\n" * 1_500_000)  # 25 MB
    t = time.perf_counter()
    r = runner.invoke(app, ["info", str(p)])
    seconds = time.perf_counter() - t
    text = _record(record_property, "info", "25 MB OBJ without faces", r, r.exit_code)
    assert r.exit_code == 2 and text == f"error: {p}: no faces (an OBJ mesh needs 'f' lines)"
    assert seconds < 2, seconds  # parsing it line by line takes over 5 s


def test_stored_features_checked_on_a_sample(bad, tiny_dataset, tmp_path):
    from shapemesh.data.featurize import check_stored_features
    from shapemesh.data.store import open_dataset
    from shapemesh.errors import ShapemeshError

    with open_dataset(tiny_dataset) as ds:
        check_stored_features(ds)
    with open_dataset(bad / "shuffled.h5") as ds, pytest.raises(ShapemeshError, match="not those of the vertices"):
        check_stored_features(ds)
    d = tmp_path / "d.h5"  # featurize, as the message says, repairs it (and checks what it wrote)
    shutil.copy(bad / "shuffled.h5", d)
    assert runner.invoke(app, ["featurize", str(d)]).exit_code == 0
    with open_dataset(d) as ds:
        check_stored_features(ds)


def test_featurize_of_an_obj_may_replace_its_own_output(bad, tmp_path):
    src = tmp_path / "grids.obj"
    shutil.copy(bad / "g4.obj", src)
    assert runner.invoke(app, ["featurize", str(src)]).exit_code == 0
    r = runner.invoke(app, ["featurize", str(src)])  # again: the earlier output is its own
    assert r.exit_code == 0, r.stderr
