"""The heavy dependencies behind their seams: the commands over one mesh without a model import no torch, no
h5py and no matplotlib, as the real entry point runs them (a fresh process, its modules read at exit).

torch costs a second or more of CPU to import, h5py a quarter of one; ``info`` and ``integrate --method gn`` of
an OBJ need neither (issue 29), nor do ``constrain`` and ``explore`` without a model: the learned space (torch)
and the HDF5 store (h5py) are imported where a model or a dataset is used (before, ``constrain --method
project`` imported both: 4.4 s of CPU and 270 MB for 0.1 s of work on the hypar). ``integrate`` to an .h5 does
import h5py, and ``--method latent`` with a model torch: the checks see them.
"""

from __future__ import annotations

import pytest

from tests.conftest import DATA, cli_process

HEAVY = {"torch", "h5py", "matplotlib"}


@pytest.mark.parametrize("args, says", [
    (["info", str(DATA / "hypar.obj")], "8x8 quads"),
    (["integrate", str(DATA / "hypar.obj"), "-o", "{tmp}/x.obj", "--method", "gn"], "by gn"),
], ids=["info", "integrate gn"])
def test_one_mesh_commands_import_no_heavy_dependency(tmp_path, args, says):
    r, state = cli_process([a.format(tmp=tmp_path) for a in args], tmp_path)
    assert r.returncode == 0 and says in r.stdout, r.stderr
    assert not HEAVY & set(state["modules"]), sorted(HEAVY & set(state["modules"]))
    if args[0] == "integrate":
        assert (tmp_path / "x.obj").read_text().count("\nf ") == 64


def test_an_h5_output_does_import_h5py(tmp_path):
    """The report sees a heavy import where there is one (so the test above can fail)."""
    r, state = cli_process(["integrate", str(DATA / "hypar.obj"), "-o", str(tmp_path / "x.h5")], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "h5py" in state["modules"] and "torch" not in state["modules"]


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
    r, state = cli_process([str(a).format(tmp=tmp_path) for a in args], tmp_path)
    assert r.returncode in (0, 3) and says in r.stdout, r.stdout + r.stderr
    assert not {"torch", "h5py"} & set(state["modules"]), sorted({"torch", "h5py"} & set(state["modules"]))


def test_a_model_does_import_torch(tmp_path):
    """--method latent loads a model: torch is imported (there: the check above sees it where it is)."""
    r, state = cli_process(["constrain", str(DATA / "hypar.obj"), "--fix-point", "0=0,0,0", "--method", "latent",
                            "--model", str(tmp_path / "missing.pt"), "-o", str(tmp_path / "c.obj")], tmp_path)
    assert r.returncode == 2 and "missing.pt" in r.stderr, r.stderr
    assert "torch" in state["modules"]
