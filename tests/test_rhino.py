"""Rhino .3dm meshes through rhino3dm (shapemesh/mesh/rhino.py) and every command that takes or writes a mesh.

Facts checked: a mesh written and read back keeps its vertex order and faces, and its coordinates to
single precision (rhino3dm keeps mesh vertices as floats); info, integrate and constrain read a .3dm as
they read the same OBJ; a .3dm with no mesh, with triangles, or not a .3dm at all is one clear error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rhino3dm")

from shapemesh.cli import app  # noqa: E402
from shapemesh.errors import ShapemeshError  # noqa: E402
from shapemesh.mesh.obj import read_obj, write_obj  # noqa: E402
from shapemesh.mesh.rhino import read_3dm, write_3dm  # noqa: E402
from shapemesh.mesh.topology import recognise_grid  # noqa: E402
from tests.conftest import DATA, runner  # noqa: E402


def test_round_trip_keeps_order_faces_and_single_precision(tmp_path):
    mesh = read_obj(DATA / "quadmesh.obj")  # scrambled order, as Rhino writes it
    F = mesh.quads()
    V = mesh.V + [1234.5, -678.25, 10.0]  # far from the origin, as real sites are
    write_3dm(tmp_path / "m.3dm", V, F, name="shell")
    V2, F2 = read_3dm(tmp_path / "m.3dm")
    assert np.array_equal(F2, F)
    assert np.abs(V2 - V).max() <= 2 ** -23 * np.abs(V).max()
    # write_obj and read_obj go through rhino3dm for a .3dm path
    write_obj(tmp_path / "n.3dm", V, F)
    again = read_obj(tmp_path / "n.3dm")
    assert np.array_equal(again.quads(), F) and np.allclose(again.V, V2, rtol=0, atol=0)


@pytest.mark.parametrize("make, message", [
    (lambda p: p.write_bytes(b"not a rhino file" * 10), "is not a Rhino .3dm file"),
    (lambda p: None, "Rhino file not found"),
])
def test_unreadable_files_are_one_clear_error(tmp_path, make, message):
    p = tmp_path / "bad.3dm"
    make(p)
    with pytest.raises(ShapemeshError, match=message):
        read_3dm(p)


def test_no_mesh_and_triangles_are_refused(tmp_path):
    import rhino3dm

    f = rhino3dm.File3dm()
    f.Objects.AddPoint(rhino3dm.Point3d(0, 0, 0))
    f.Write(str(tmp_path / "point.3dm"), 7)
    with pytest.raises(ShapemeshError, match="no mesh in the file"):
        read_3dm(tmp_path / "point.3dm")
    m = rhino3dm.Mesh()
    for p in [(0, 0, 0), (1, 0, 0), (1, 1, 0)]:
        m.Vertices.Add(*p)
    m.Faces.AddFace(0, 1, 2)
    f = rhino3dm.File3dm()
    f.Objects.AddMesh(m)
    f.Write(str(tmp_path / "tri.3dm"), 7)
    with pytest.raises(ShapemeshError, match="face 1 is a triangle"):
        read_3dm(tmp_path / "tri.3dm")


def test_commands_take_and_write_3dm(tmp_path):
    src = tmp_path / "hypar.3dm"
    mesh = read_obj(DATA / "hypar.obj")
    write_3dm(src, mesh.V, mesh.quads())
    r = runner.invoke(app, ["info", str(src)])
    assert r.exit_code == 0 and "8x8" in r.output
    out = tmp_path / "c.3dm"
    r = runner.invoke(app, ["constrain", str(src), "--fix-plane", "x=0.3:row=0", "--method", "project", "-o",
                            str(out)])
    assert r.exit_code == 0, r.output
    V, F = read_3dm(out)
    rows = recognise_grid(F, len(V), V)
    assert np.abs(V[rows.row(0), 0] - 0.3).max() < 1e-6          # met, to single precision once in Rhino
    out2 = tmp_path / "g.3dm"
    r = runner.invoke(app, ["integrate", str(src), "--method", "gn", "-o", str(out2)])
    assert r.exit_code == 0, r.output
    assert read_3dm(out2)[0].shape == mesh.V.shape
