"""The heavy dependencies behind their seams: the commands over one mesh without a model import no torch, no
h5py and no matplotlib, as the real entry point runs them (a fresh process, its modules read at exit).

torch costs a second or more of CPU to import, h5py a quarter of one; ``info`` and ``integrate --method gn`` of
an OBJ need neither (issue 29). ``integrate`` to an .h5 does import h5py: the check sees it.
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
