"""OBJ reading and writing: quads kept, index forms, exact round trips, errors with line numbers."""

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.mesh.obj import read_obj, write_obj
from tests.conftest import DATA, smooth_grid


def write(tmp_path, text, name="m.obj"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_round_trip_is_exact(tmp_path):
    V = smooth_grid(5, seed=1) * np.pi * 1e3 + 1e-7
    F = grid_faces(5)
    write_obj(tmp_path / "a.obj", V, F)
    m = read_obj(tmp_path / "a.obj")
    assert np.array_equal(m.V, V)  # 17 significant digits: bit-exact
    assert np.array_equal(m.quads(), F)


def test_index_forms_negative_indices_and_skipped_statements(tmp_path):
    text = """# a comment
mtllib x.mtl
o thing
g group
v 0 0 0
v 1 0 0 1.0
vt 0 0
vn 0 0 1
v 1 1 0
v 0 1 0  # trailing comment
usemtl m
s off
f 1/1/1 2/1/1 3//1 4/1
f -4 -3 -2 -1
"""
    m = read_obj(write(tmp_path, text))
    assert m.V.shape == (4, 3)
    assert np.array_equal(m.quads(), [[0, 1, 2, 3], [0, 1, 2, 3]])


@pytest.mark.parametrize("text, message", [
    ("v 0 0\nf 1 2 3\n", ":1: a vertex needs three coordinates"),
    ("v 0 0 0\nv 1 0 x\n", ":2: not a number"),
    ("v 0 0 nan\n", ":1: vertex coordinate is NaN or infinite"),
    ("v 0 0 inf\n", ":1: vertex coordinate is NaN or infinite"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 0\n", ":4: vertex index 0"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n", ":4: vertex index 9 but the file has 3 vertices"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf -5 1 2\n", ":4: relative index -5"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 a\n", ":4: bad vertex index"),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 2\n", ":4: face uses a vertex twice"),
    ("v 0 0 0\nv 1 0 0\n", "no faces"),
    ("", "no faces"),
])
def test_malformed_files_name_the_line(tmp_path, text, message):
    with pytest.raises(ShapemeshError, match=message.replace("(", r"\(")):
        read_obj(write(tmp_path, text))


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(ShapemeshError, match="not found"):
        read_obj(tmp_path / "nope.obj")
    p = tmp_path / "b.obj"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    with pytest.raises(ShapemeshError, match="not a text OBJ"):
        read_obj(p)


def test_triangles_are_refused_where_quads_are_needed(tmp_path):
    m = read_obj(write(tmp_path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n"))
    with pytest.raises(ShapemeshError, match="face 1 is a triangle"):
        m.quads()


def test_rhino_exports_read():
    for name, nv, nf in [("hypar.obj", 81, 64), ("quadmesh.obj", 100, 81)]:
        m = read_obj(DATA / name)
        assert m.V.shape == (nv, 3) and m.quads().shape == (nf, 4)


def test_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "keep.obj"
    write_obj(target, flat_grid(2), grid_faces(2))
    before = target.read_text()
    with pytest.raises(ValueError):
        write_obj(target, np.zeros((3, 2)), grid_faces(2))
    assert target.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.obj"]
