"""constrain and explore without a model import no torch and no h5py, as the real entry point runs them.

``constrain --method project`` of an OBJ needs neither the learned space (torch) nor the HDF5 store (h5py):
both are imported where a model or a dataset is used (issue 29; before, the command imported both, 4.4 s of
CPU and 270 MB for 0.1 s of work on the hypar). A fresh process runs ``shapemesh.cli.main`` and reports its
modules at exit; ``--method latent`` with a model does import torch, so the check can fail.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import DATA

ROOT = Path(__file__).resolve().parents[1]
HEAVY = {"torch", "h5py"}

# Runs the console script's entry point and writes the top-level modules it holds at exit (atexit: after
# the command, whether it succeeded or failed with its one line).
_REPORT = """
import atexit, json, sys
def report():
    with open(REPORT, "w") as f:
        json.dump(sorted({m.split(".")[0] for m in sys.modules}), f)
atexit.register(report)
sys.argv = ["shapemesh", *ARGS]
from shapemesh.cli import main
main()
"""


def modules_after(args: list[str], tmp_path: Path) -> tuple[subprocess.CompletedProcess, set[str]]:
    """``shapemesh ARGS`` in a fresh process (run from the repository, so this checkout is imported): the
    process and the top-level modules it had imported when it ended."""
    report = tmp_path / "modules.json"
    code = f"REPORT, ARGS = {str(report)!r}, {list(map(str, args))!r}\n" + _REPORT
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert report.exists(), f"no report (exit {r.returncode}): {r.stderr}"
    return r, set(json.loads(report.read_text()))


@pytest.mark.parametrize("args, says", [
    (["constrain", DATA / "hypar.obj", "--fix-plane", "x=0.3", "--row", "0", "--method", "project", "-o",
      "{tmp}/c.obj"], "met (project)"),
    (["constrain", DATA / "hypar.obj", "--planar", "rows=0", "--hold", "corners", "-o", "{tmp}/c.obj"],
     "(project)"),  # 'auto' without a model: the store is looked up, nothing loaded while the projection holds
    (["explore", DATA / "hypar.obj", "-k", "2", "--candidates", "4", "--hold", "corners", "-o", "{tmp}/ex"],
     "alternatives (tangent)"),
], ids=["constrain project", "constrain auto", "explore tangent"])
def test_constrain_without_a_model_imports_no_torch_nor_h5py(tmp_path, args, says):
    # conftest gives the process an empty model store (SHAPEMESH_HOME): no model at hand
    r, modules = modules_after([str(a).format(tmp=tmp_path) for a in args], tmp_path)
    assert r.returncode in (0, 3) and says in r.stdout, r.stdout + r.stderr
    assert not HEAVY & modules, sorted(HEAVY & modules)


def test_a_model_does_import_torch(tmp_path):
    """--method latent loads a model: torch is imported (there: the check above sees it where it is)."""
    r, modules = modules_after(["constrain", DATA / "hypar.obj", "--fix-point", "0=0,0,0", "--method", "latent",
                                "--model", tmp_path / "missing.pt", "-o", tmp_path / "c.obj"], tmp_path)
    assert r.returncode == 2 and "missing.pt" in r.stderr, r.stderr
    assert "torch" in modules
