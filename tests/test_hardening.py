"""Faults that cut across commands: files the user may not read, values typer parses, a missing CUDA,
full disks, folders that cannot be written, checkpoints, unwelded exports, big files.

The catalogue of bad input to each command is in tests/test_bad_input_*.py.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from shapemesh.cli import app
from tests.conftest import grid_text, runner, unframe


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
    assert r.exit_code == 0 and "wrote" in r.stdout and "23 mesh(es)" in r.stdout, r.output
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


@pytest.mark.slow  # a subprocess generating meshes until the file-size limit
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


@pytest.mark.slow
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


def _info_with_peak_memory(path):
    """``shapemesh info PATH`` in this process, and the most memory Python held meanwhile (bytes)."""
    import tracemalloc

    tracemalloc.start()
    try:
        r = runner.invoke(app, ["info", str(path)])
        return r, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow  # writes 25 MB
def test_big_obj_without_faces_fails_fast(tmp_path, record_property):
    """200 MB of vertices took 17 s and 1.5 GB before 'no faces'; one scan of the bytes finds none at once.

    Measured by the memory it takes, not the time (which is the machine's load): parsing the lines would
    hold 1.5 million lists of floats, several times the file's 25 MB.
    """
    p = tmp_path / "points.obj"
    p.write_bytes(b"v 0.125 0.25 0.5\n" * 1_500_000)  # 25 MB
    r, peak = _info_with_peak_memory(p)
    text = _record(record_property, "info", "25 MB OBJ without faces", r, r.exit_code)
    assert r.exit_code == 2 and text == f"error: {p}: no faces (an OBJ mesh needs 'f' lines)"
    assert peak < 3 * p.stat().st_size, peak  # the bytes and their text, no parsed lines


def test_obj_with_a_huge_line_is_refused_in_bounded_memory(tmp_path):
    """A 256 MB line cost 1.1 GB (read whole, decoded, split); it is refused reading 1 MB pieces."""
    p = tmp_path / "long.obj"
    with open(p, "wb") as f:
        f.write(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n# ")
        for _ in range(8):
            f.write(b"x" * (1 << 20))
        f.write(b"\nf 1 2 3 4\n")
    r, peak = _info_with_peak_memory(p)
    assert r.exit_code == 2
    assert r.output.strip() == (f"error: {p}:5: a line longer than 1 MB: not an OBJ mesh's (a vertex or face line "
                                "is a few dozen bytes)")
    assert peak < 4 << 20, peak  # a piece or two of 1 MB, never the 8 MB line


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_only_regular_files_are_read(tmp_path, kind):
    """A FIFO blocked info forever; /dev/zero filled the memory (22 GB): both are refused before reading."""
    if kind == "fifo":
        p = tmp_path / "pipe.obj"
        os.mkfifo(p)
        what = "a FIFO"
    else:
        p = Path("/dev/zero")
        what = "a character device"
    for args in (["info", str(p)], ["render", str(p), "-o", str(tmp_path / "x.png")]):
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert r.output.strip().endswith(f"is not a regular file ({what}): {p}"), r.output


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
