"""The CLI's thread choice: the cores the load leaves free, the user's environment first, nothing at import;
numpy's BLAS on one thread at the CLI's entry, never at import."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from shapemesh.cli import common
from tests.conftest import cli_process


@pytest.fixture
def fresh(monkeypatch):
    """No thread variables, torch's count restored after, and a machine of 4 cores."""
    for v in common.THREAD_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setattr(common, "_chose_threads", [])
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    before = torch.get_num_threads()
    yield monkeypatch
    torch.set_num_threads(before)
    os.environ.pop("OMP_NUM_THREADS", None)


@pytest.mark.parametrize("load, threads", [(0.0, 4), (0.4, 4), (1.6, 2), (3.0, 1), (9.0, 1)])
def test_the_cores_the_load_leaves_free_at_least_one(fresh, load, threads):
    fresh.setattr(os, "getloadavg", lambda: (load, load, load))
    assert common.choose_threads() == threads
    assert torch.get_num_threads() == threads and os.environ["OMP_NUM_THREADS"] == str(threads)
    # a second command in the same process chooses again (its own setting is not the user's)
    fresh.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert common.choose_threads() == 4


@pytest.mark.parametrize("variable", common.THREAD_VARIABLES)
def test_the_users_variable_wins(fresh, variable):
    fresh.setenv(variable, "3")
    fresh.setattr(os, "getloadavg", lambda: (9.0, 9.0, 9.0))
    torch.set_num_threads(2)
    assert common.choose_threads() is None and torch.get_num_threads() == 2


def test_importing_the_cli_sets_no_threads():
    env = {k: v for k, v in os.environ.items() if k not in common.THREAD_VARIABLES}
    code = "import os, shapemesh.cli; print(os.environ.get('OMP_NUM_THREADS'))"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "None", r.stderr


def _openblas_threads_after(code: str, env: dict) -> list:
    """A fresh process runs ``code`` (which prints a JSON list) with numpy's OpenBLAS thread count at hand."""
    prelude = ("import ctypes, glob, json, os, sys, numpy\n"
               "libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), '..', 'numpy.libs', '*openblas*'))\n"
               "get = getattr(ctypes.CDLL(libs[0]), 'scipy_openblas_get_num_threads64_', None) if libs else None\n"
               "if get is None: print('null'); sys.exit()\n")
    r = subprocess.run([sys.executable, "-c", prelude + code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = __import__("json").loads(r.stdout)
    if out is None:
        pytest.skip("numpy here does not bundle scipy-openblas")
    return out


def test_importing_shapemesh_changes_nothing_in_the_process():
    """A library user's process is theirs: no variable set, numpy's BLAS threads as they were."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", *common.THREAD_VARIABLES)}
    env["OPENBLAS_NUM_THREADS"] = "2"  # a known count before, whatever the cores (1 would prove nothing)
    code = ("del os.environ['OPENBLAS_NUM_THREADS']; before = get()\n"
            "import shapemesh, shapemesh.cli, shapemesh.integrate.api, shapemesh.user_mesh\n"
            "print(json.dumps([before, get(), 'OPENBLAS_NUM_THREADS' in os.environ, 'OMP_NUM_THREADS' in os.environ]))")
    assert _openblas_threads_after(code, env) == [2, 2, False, False]


@pytest.mark.parametrize("entry, before", [("main", ""), ("main", "import numpy"), ("module", ""), ("cli", ""),
                                           ("cli", "import numpy")])
def test_the_command_runs_blas_on_one_thread(tmp_path, entry, before):
    """The console script and ``python -m shapemesh`` set one BLAS thread before the command's work (the
    variable, before numpy loads), also when numpy came first (the variable alone would not count then: the
    CLI asks OpenBLAS itself), and pass the variable to workers."""
    r, state = cli_process(["info", "tests/data/hypar.obj"], tmp_path, entry=entry, before=before)
    assert r.returncode == 0 and "8x8 quads" in r.stdout, r.stderr
    if state["openblas_threads"] is None:
        pytest.skip("numpy here does not bundle scipy-openblas")
    assert state["openblas_threads"] == 1 and state["environ"]["OPENBLAS_NUM_THREADS"] == "1"


@pytest.mark.parametrize("variable, value", [("OPENBLAS_NUM_THREADS", "2"), ("OMP_NUM_THREADS", "2")])
def test_the_users_blas_threads_win(tmp_path, variable, value):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", *common.THREAD_VARIABLES)}
    env[variable] = value
    r, state = cli_process(["info", "tests/data/hypar.obj"], tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    if state["openblas_threads"] is None:
        pytest.skip("numpy here does not bundle scipy-openblas")
    assert state["openblas_threads"] == 2
