"""An OBJ read as a quad mesh (shapemesh/mesh/quad.py): the faces as the file has them, and the checks'
messages naming the file."""

from __future__ import annotations

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.quad import check_faces_not_collapsed, load_quad_mesh
from tests.conftest import DATA


def test_a_grid_reads_with_its_faces_as_the_file_has_them():
    mesh, F = load_quad_mesh(DATA / "hypar.obj")
    assert F.dtype == np.int64 and F.shape == (64, 4) and mesh.V.shape == (81, 3)
    assert np.array_equal(F, np.asarray(read_obj(DATA / "hypar.obj").quads()))


def test_coinciding_corners_name_the_file_and_the_vertices(tmp_path):
    mesh, F = load_quad_mesh(DATA / "hypar.obj")
    V = mesh.V.copy()
    V[F[5, 2]] = V[F[5, 0]]  # a diagonal of face 6 collapses
    write_obj(tmp_path / "flat.obj", V, F)
    with pytest.raises(ShapemeshError, match=rf"flat.obj: the mesh is degenerate: vertices {F[5, 0]} and "
                                             rf"{F[5, 2]} of face 6 coincide"):
        load_quad_mesh(tmp_path / "flat.obj")
    check_faces_not_collapsed(mesh.V, F, "hypar")  # the mesh itself passes


def test_a_connectivity_error_names_the_file(tmp_path):
    (tmp_path / "fan.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 2 0\n"
                                      "f 1 2 3 4\nf 1 2 3 5\nf 1 2 4 5\n")
    with pytest.raises(ShapemeshError, match=r"fan.obj: the mesh is not manifold"):
        load_quad_mesh(tmp_path / "fan.obj")
