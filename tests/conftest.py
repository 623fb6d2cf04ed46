"""Shared fixtures: small smooth meshes and tiny datasets, made on the fly; the bad-input catalogue's
folder of broken files and its check (tests/test_bad_input_*.py)."""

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
from shapemesh.cli.common import one_blas_thread
from shapemesh.geometry.align import random_rotation  # noqa: F401 (the tests import it from here)

DATA = Path(__file__).parent / "data"

# The suite runs the library as a command does: numpy's BLAS on one thread (import shapemesh no longer
# sets it, and on the 2 shared cores a threaded BLAS made the solvers several times slower).
one_blas_thread()


def smooth_grid(n, seed: int = 0, amp: float = 0.3) -> np.ndarray:
    """A flat grid of size ``n`` (n x n, or (M, N)) bent by a few low-frequency waves: ((M+1)(N+1), 3)."""
    from shapemesh.mesh.grid import flat_grid

    rng = np.random.default_rng(seed)
    V = flat_grid(n)
    x, y = V[:, 0], V[:, 1]
    for _ in range(3):
        a, b, p = rng.normal(size=3)
        V[:, 2] += amp * rng.normal() * np.sin(a * x + b * y + p)
        V[:, 0] += 0.1 * amp * rng.normal() * np.cos(b * x - a * y)
    return V


def grid_frame_meshes(n: int = 4, count: int = 3):
    """``count`` smooth n x n meshes in the grid frame, their float64 features and the layout: (V, X, layout)."""
    from shapemesh.geometry.align import canonical_frame
    from shapemesh.geometry.features import compute_features, feature_layout
    from shapemesh.mesh.grid import flat_grid, grid_faces

    layout = feature_layout(grid_faces(n))
    V = canonical_frame(np.stack([smooth_grid(n, seed=s) for s in range(count)]), "grid", reference=flat_grid(n))
    return V, compute_features(V, layout), layout


def picture(path) -> np.ndarray:
    """A written PNG decoded, (height, width, channels), after checking it is a picture: it decodes, it
    is at least 16 pixels each way, and it is not blank (it holds more than one colour)."""
    from matplotlib.image import imread

    img = imread(path)
    assert img.ndim == 3 and img.shape[0] >= 16 and img.shape[1] >= 16, (path, img.shape)
    colours = np.unique(img.reshape(-1, img.shape[2]), axis=0)
    assert len(colours) > 1, f"{path} is blank: one colour, {colours[0]}"
    return img


# A fresh Python runs the real entry point (the console script's shapemesh.__main__.main, `python -m
# shapemesh`'s module, or shapemesh.cli.main under it) and, at its exit, writes what the process held to a JSON file.
_CLI_REPORT = """
import atexit, ctypes, glob, json, os, sys

def _report():
    modules = sorted({m.split('.')[0] for m in list(sys.modules)})
    import numpy
    libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), '..', 'numpy.libs', '*openblas*'))
    get = getattr(ctypes.CDLL(libs[0]), 'scipy_openblas_get_num_threads64_', None) if libs else None
    with open(REPORT, 'w') as f:
        json.dump({'modules': modules, 'openblas_threads': None if get is None else get(),
                   'environ': {k: os.environ.get(k) for k in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS')}}, f)

atexit.register(_report)
exec(BEFORE)
sys.argv = ['shapemesh', *ARGS]
if ENTRY == 'module':
    import runpy
    runpy.run_module('shapemesh', run_name='__main__', alter_sys=True)
elif ENTRY == 'cli':
    from shapemesh.cli import main
    main()
else:
    from shapemesh.__main__ import main
    main()
"""


def cli_process(args: list[str], tmp_path: Path, *, entry: str = "main", before: str = "",
                env: dict[str, str] | None = None, timeout: float = 300):
    """Run ``shapemesh ARGS`` through its real entry point in a fresh process; what the process held at exit.

    Parameters
    ----------
    args : list of str
        The command line after ``shapemesh``.
    tmp_path : Path
        Where the report file goes.
    entry : {'main', 'module', 'cli'}
        The console script's ``shapemesh.__main__.main``, ``python -m shapemesh``'s module, or
        ``shapemesh.cli.main`` (which the first two call, after setting the BLAS threads' variable).
    before : str
        Python run first, in the same process (``"import numpy"``: numpy loaded before shapemesh).
    env : dict, optional
        The environment (default: this one, less the thread variables, as a user's shell has it).

    Returns
    -------
    (subprocess.CompletedProcess, dict)
        The process (text stdout, stderr, returncode) and its report at exit: ``modules`` (the top-level
        names in ``sys.modules``, e.g. no ``'torch'``), ``openblas_threads`` (numpy's OpenBLAS's thread
        count, None where numpy bundles no scipy-openblas) and ``environ`` (the thread variables).
    """
    import json
    import subprocess
    import sys

    report = tmp_path / "cli_report.json"
    if env is None:
        env = {k: v for k, v in os.environ.items()
               if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    code = f"REPORT, ARGS, ENTRY, BEFORE = {str(report)!r}, {list(args)!r}, {entry!r}, {before!r}\n" + _CLI_REPORT
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=timeout,
                       cwd=Path(__file__).resolve().parents[1])
    assert report.exists(), f"the process wrote no report (exit {r.returncode}): {r.stderr}"
    return r, json.loads(report.read_text())


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """A featurized 4x4 dataset of 60 meshes (10 val)."""
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    path = tmp_path_factory.mktemp("data") / "tiny4.h5"
    write_dataset(path, GenSettings(size=4, count=60, val=10, seed=3))
    featurize_dataset(path)
    return path


@pytest.fixture(scope="session")
def tiny_models(tiny_dataset, tmp_path_factory):
    """A tiny integrator and autoencoder for tiny_dataset (a few epochs: wiring, not quality)."""
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.integrator import train_integrator

    d = tmp_path_factory.mktemp("models")
    train_integrator(tiny_dataset, d / "int.pt", epochs=3, batch_size=20, recipe="thesis", device="cpu",
                     progress=False)
    train_autoencoder(tiny_dataset, d / "int.pt", d / "ae.pt", epochs=3, batch_size=20, latent=8, hidden=32,
                      layers=2, device="cpu", progress=False)
    return d / "int.pt", d / "ae.pt"


@pytest.fixture(autouse=True)
def _empty_model_store(tmp_path_factory, monkeypatch):
    """Every test sees its own empty model store, never the user's."""
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path_factory.mktemp("store")))


# ---------------------------------------------------------------------------
# The bad-input catalogue: a folder of deliberately broken files, and the one
# check every case of tests/test_bad_input_*.py makes.

runner = CliRunner()
PREVIOUS = b"a previous output: a failed command must not touch it\n"
OUTPUT_FLAGS = ("-o", "--out", "--json", "--report")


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


@pytest.fixture(scope="session")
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
        # constraints files (constrain --constraints)
        "c_notjson.json": "{not json", "c_v2.json": '{"version": 2, "constraints": []}',
        "c_kind.json": '{"version": 1, "constraints": [{"kind": "planer"}]}',
        "c_key.json": '{"version": 1, "constraints": [{"kind": "planar", "face": "all"}]}',
        "c_range.json": '{"version": 1, "constraints": [{"kind": "edge-length", "min": 2, "max": 1}]}',
        "c_select.json": '{"version": 1, "constraints": [{"kind": "point", "row": 0, "column": 1}]}',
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
    _third_round(b, h5, replace, g4)
    return b


def _third_round(b: Path, h5, replace, g4: str) -> None:
    """The broken files of issue 28's cases."""
    os.mkfifo(b / "pipe.obj")  # blocked info forever
    (b / "long_line.obj").write_text("# " + "x" * (1 << 20) + "\n" + g4)  # one line over 1 MB
    # HDF5 declarations the file cannot back: 3e8 rows (2.4 GB) in a small file; a 512 MB chunk; deep groups
    h5("big_split.h5", lambda f: [f.__delitem__("split/train"), f.create_dataset(
        "split/train", shape=(300_000_000,), dtype="i8", chunks=(1 << 20,), compression="gzip")])
    h5("big_chunks.h5", lambda f: f.create_dataset("extra", shape=(1,), maxshape=(None,), dtype="f8",
                                                   chunks=(1 << 26,)))
    h5("deep.h5", lambda f: f.create_group("/".join(f"g{k}" for k in range(20))))
    # files the user made, where a command's default or side name falls
    (b / "hand.obj").write_text(g4)
    (b / "hand.constrained.obj").write_text("# edited by hand\n" + g4)
    (b / "user_out").mkdir()
    (b / "user_out" / "interp.json").write_text('{"mine": true}\n')
    (b / "side").mkdir()
    (b / "side" / "m.losses.csv").write_text("my,own,table\n")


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


def unframe(text: str) -> str:
    """typer's framed usage error as one line of text."""
    return " ".join(text.replace("│", " ").replace("╭", " ").replace("╰", " ").replace("─", " ").split())


def snapshot(own: Path, *shared: Path) -> dict[str, bytes | tuple | None]:
    """Every file under the test's ``own`` folder and its bytes, and every file under the ``shared`` folders
    with its inode, size and modification and change times (None for a folder).

    The shared folders' files were written when the session began; any later write, replacement or
    truncation sets a later change time (st_ctime, which no program can set back), so comparing the stat
    finds what comparing the 28 MB of their bytes would, in a hundredth of the time.
    """
    out = {}
    for p in sorted(own.rglob("*")):
        out[str(p)] = None if p.is_dir() else p.read_bytes()
    for folder in shared:
        for p in sorted(folder.rglob("*")):
            s = p.stat()
            out[str(p)] = None if p.is_dir() else (s.st_ino, s.st_size, s.st_mtime_ns, s.st_ctime_ns)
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


def check_bad_input(bad, tiny_dataset, tiny_models, tmp_path, record_property, args, message, code):
    """One case of the bad-input catalogue (tests/test_bad_input_*.py).

    The exit code is the one expected (2 for bad input; 1 for out of memory);
    stdout is empty and stderr is exactly one line, ``error: ...``, holding the
    expected text, with no traceback; no file was created anywhere, and an
    output that already existed (every ``-o``, ``--json`` and ``--report``
    target is created beforehand) and every input still hold their
    bytes. docs/bad-input.md lists every case with the message it gives.
    """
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
