"""The CLI's thread choice: the cores the load leaves free, the user's environment first, nothing at import."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from shapemesh.cli import common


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
