"""Killed mid-job: the previous output survives, nothing half-written is left, training resumes.

Each test starts the real ``shapemesh`` command as a subprocess on a job big
enough to be caught in the middle, waits until it is writing (its temporary
file has appeared, or its workers have started), sends a signal and checks the
folder afterwards.

* SIGINT (Ctrl-C) and SIGTERM (``kill``) are turned into an exception
  (:func:`shapemesh.cli.common._signals_as_exceptions`), so the temporary file
  is removed and worker processes are stopped; exit codes 130 and 143.
* SIGKILL cannot be caught: the previous output is still intact (the rename
  never happened), but the temporary file stays behind, as a hidden file named
  ``.NAME.XXXXXXXX.tmp`` beside the target (see :func:`shapemesh.fileio.atomic_path`).
  It is never read, and the next run of the command works as usual.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SM = str(Path(sys.executable).with_name("shapemesh"))
PREVIOUS = b"the previous output, which a failed run must leave as it is\n"


# One BLAS/OpenMP thread: on two shared cores torch's spinning threads make epoch times erratic.
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def start(*args, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([SM, *map(str, args)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV)


def wait_until(proc: subprocess.Popen, ready, timeout: float = 60.0) -> None:
    """Poll ``ready()`` while ``proc`` runs; fail if it ends first (the job was too small)."""
    t0 = time.monotonic()
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"finished before the signal (rc {proc.returncode}): {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail("never became ready")
        time.sleep(0.01)


def finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("did not stop after the signal")
    return proc.returncode, err


def tmp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp"))


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(x) for x in f.read().split()]


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "\nState:\tZ" not in f.read()  # a zombie has stopped; only its exit status is left
    except FileNotFoundError:
        return False


EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143, signal.SIGKILL: -signal.SIGKILL}
MESSAGE = {signal.SIGINT: "interrupted; no output file was written or changed",
           signal.SIGTERM: "terminated; no output file was written or changed"}


def check_after(folder: Path, target: Path, before: str, sig, rc: int, err: str) -> None:
    assert rc == EXIT[sig], err
    assert digest(target) == before  # the previous output, untouched
    if sig == signal.SIGKILL:
        left = tmp_files(folder)  # cannot be cleaned up: one hidden temporary beside the target
        assert len(left) <= 1 and all(n.startswith(f".{target.name}.") for n in left), left
        for n in left:
            (folder / n).unlink()
    else:
        assert err.strip().splitlines()[-1] == "error: " + MESSAGE[sig], err
        assert "Traceback" not in err
        assert tmp_files(folder) == []


@pytest.fixture(scope="module")
def big16(tmp_path_factory) -> Path:
    """6000 raw 16x16 meshes (40 MB): featurize takes seconds, long enough to be caught."""
    from shapemesh.data.generate import GenSettings, write_dataset

    path = tmp_path_factory.mktemp("big") / "big16.h5"
    write_dataset(path, GenSettings(size=16, count=6000, val=200, seed=1))
    return path


@pytest.fixture(scope="module")
def feat8(tmp_path_factory) -> Path:
    """2000 featurized 8x8 meshes: seconds of gn on two workers, and quick epochs."""
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    path = tmp_path_factory.mktemp("feat") / "feat8.h5"
    write_dataset(path, GenSettings(size=8, count=2000, val=200, seed=2))
    featurize_dataset(path)
    return path


def _previous(out: Path, kind: str) -> None:
    """An earlier output of the kind the command writes (commands refuse to replace files of another kind)."""
    import torch

    from shapemesh.data.store import write_meshes
    from shapemesh.mesh.grid import flat_grid, grid_faces

    if kind == "model":
        torch.save({"format": "shapemesh-model", "kind": "integrator", "note": PREVIOUS.decode()}, out)
    else:
        settings = {"integrated_from": "earlier.h5"} if kind == "integrated" else {"note": PREVIOUS.decode()}
        write_meshes(out, flat_grid(2)[None], grid_faces(2), size=2, settings=settings)


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow),
                                 pytest.param(signal.SIGKILL, marks=pytest.mark.slow)], ids=["INT", "TERM", "KILL"])
def test_gen_killed_keeps_the_previous_dataset(tmp_path, sig):
    out = tmp_path / "d.h5"
    _previous(out, "dataset")
    before = digest(out)
    p = start("gen", "--size", 4, "-n", 50_000_000, "-o", out, cwd=tmp_path)
    wait_until(p, lambda: tmp_files(tmp_path))
    time.sleep(0.2)  # inside the block loop, writing
    p.send_signal(sig)
    rc, err = finish(p)
    check_after(tmp_path, out, before, sig, rc, err)
    if sig == signal.SIGKILL:  # and the next run is not in the way of anything
        rc = subprocess.run([SM, "gen", "--size", "2", "-n", "3", "-o", str(out)], cwd=tmp_path,
                            capture_output=True, env=ENV).returncode
        assert rc == 0 and digest(out) != before and tmp_files(tmp_path) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["INT", "KILL"])
def test_featurize_in_place_killed_keeps_the_dataset(tmp_path, big16, sig):
    data = tmp_path / "d.h5"
    os.link(big16, data)  # a second name for the same bytes: an in-place write would show in both
    before = digest(data)
    p = start("featurize", data, cwd=tmp_path)
    wait_until(p, lambda: tmp_files(tmp_path))
    time.sleep(0.5)  # past the copy, in the feature blocks
    p.send_signal(sig)
    rc, err = finish(p)
    check_after(tmp_path, data, before, sig, rc, err)
    from shapemesh.data.store import open_dataset

    with open_dataset(data) as ds:
        assert not ds.has_features


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["INT", "TERM"])
def test_train_interrupted_then_resumed(tmp_path, feat8, sig):
    """Ctrl-C exits 130, SIGTERM 143 as documented (it exited 130); both keep the checkpoint to resume."""
    out = tmp_path / "m.pt"
    _previous(out, "model")
    before = digest(out)
    args = ("train", "integrator", feat8, "-o", out, "--epochs", 12, "--batch-size", 100, "--device", "cpu")
    ckpt, csv = out.with_suffix(".ckpt"), out.with_suffix(".losses.csv")
    p = start(*args, cwd=tmp_path)
    wait_until(p, lambda: csv.exists() and len(csv.read_text().splitlines()) >= 3)  # two epochs done
    p.send_signal(sig)
    rc, err = finish(p)
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    assert rc == EXIT[sig] and f"error: {word}; " in err and "--resume to continue" in err, err
    assert "Traceback" not in err, err
    assert digest(out) == before and ckpt.exists() and tmp_files(tmp_path) == []
    done = csv.read_text().splitlines()
    assert 3 <= len(done) < 13
    if sig == signal.SIGTERM:
        return  # resuming is the same after either

    r = subprocess.run([SM, *map(str, args), "--resume"], cwd=tmp_path, capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stderr
    final = csv.read_text().splitlines()
    assert [int(line.split(",")[0]) for line in final[1:]] == list(range(1, 13))
    assert final[:len(done)] == done  # the finished epochs were kept, not trained again
    from shapemesh.nn.checkpoint import load_model

    assert load_model(out).training["fit"]["epochs"] == 12


# SIGINT and SIGKILL: SIGTERM takes SIGINT's path (test_gen_killed_keeps_the_previous_dataset[TERM]), and each
# run here spends seconds starting workers. After SIGKILL nothing of the command runs: the workers end by
# themselves (PR_SET_PDEATHSIG, and a watchdog of the parent's pid); they lived on for minutes under pid 1.
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["INT", "KILL"])
def test_batch_integrate_killed_stops_its_workers(tmp_path, feat8, sig):
    out = tmp_path / "o.h5"
    _previous(out, "integrated")
    before = digest(out)
    p = start("integrate", feat8, "--method", "gn", "--workers", 2, "-o", out, cwd=tmp_path)
    wait_until(p, lambda: len(children(p.pid)) >= 2)
    time.sleep(0.3)  # the workers have started their chunks
    workers = children(p.pid)
    p.send_signal(sig)
    rc, err = finish(p)
    check_after(tmp_path, out, before, sig, rc, err)
    t0 = time.monotonic()
    while any(alive(w) for w in workers) and time.monotonic() - t0 < 10:
        time.sleep(0.05)
    assert not any(alive(w) for w in workers), "worker processes outlived the command"
