"""GridSize (shapemesh/mesh/grid.py): the size's label, command-line and file forms, and their round trips.

The file forms are checked against the bytes of today's files: an HDF5 ``size`` attribute, a model
file's ``size``, the store's info.json and the JSON reports all hold ``n`` for a square grid and
``[M, N]`` for a rectangle (0 for meshes that are no grid), so old files read and new ones are identical.
"""

import json

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.data.generate import GenSettings
from shapemesh.data.store import open_dataset, write_meshes
from shapemesh.errors import ParameterError
from shapemesh.mesh.grid import GridSize, grid_faces, grid_vertex_count, symmetry_perms
from shapemesh.store import build_command, entry_name, store_size

SIZES = [GridSize(1, 1), GridSize(4, 4), GridSize(3, 5), GridSize(12, 7), GridSize(1, 64)]


def test_a_gridsize_is_a_pair_of_rows_and_columns():
    s = GridSize(3, 5)
    m, n = s
    assert (m, n) == (s.rows, s.cols) == (3, 5) and s == (3, 5) and s != (5, 3)
    assert s.transposed() == (5, 3) and s.transposed().transposed() == s
    assert GridSize(12, 7).landscape() == (7, 12) == GridSize(7, 12).landscape()
    assert s.fits(GridSize(5, 3)) and s.fits(s) and not s.fits(GridSize(3, 6)) and not s.fits(None)
    assert s.n_vertices == 4 * 6 == grid_vertex_count(s) and s.n_faces == 15 == len(grid_faces(s))
    assert GridSize(4, 4).square and not s.square
    # an int is no size: it is read with of(), never compared
    assert GridSize(4, 4) != 4 and GridSize.of(4) == (4, 4)


@pytest.mark.parametrize("given, want", [
    (8, (8, 8)), (np.int64(3), (3, 3)), ((12, 7), (12, 7)), ([2, 9], (2, 9)), (np.array([7, 12]), (7, 12)),
    ("8", (8, 8)), ("12x7", (12, 7)), (GridSize(3, 5), (3, 5))])
def test_of_reads_ints_pairs_strings_and_sizes(given, want):
    s = GridSize.of(given)
    assert type(s) is GridSize and s == want and type(s.rows) is int and type(s.cols) is int


@pytest.mark.parametrize("bad", [2.0, (1, 2, 3), [1.5, 2], True, None, np.zeros((2, 2), int)])
def test_of_refuses_what_is_no_size(bad):
    with pytest.raises(ValueError, match=r"^a grid size is n or \(rows, cols\), not "):
        GridSize.of(bad)


def test_optional_reads_no_grid_as_none():
    assert GridSize.optional(None) is None and GridSize.optional(0) is None and GridSize.optional(np.int64(0)) is None
    assert GridSize.optional(4) == (4, 4) and GridSize.optional((3, 5)) == (3, 5)


def test_labels_and_the_command_line_form():
    assert GridSize(8, 8).label == "8x8" and GridSize(7, 12).label == "7x12" and GridSize(12, 7).label == "12x7"
    assert GridSize(8, 8).short == "8" and GridSize(7, 12).short == "7x12"
    assert GridSize.label_of(None) == "0x0" and GridSize.label_of(GridSize(2, 3)) == "2x3"
    assert GridSize.parse("8") == (8, 8) and GridSize.parse("8x8") == (8, 8) and GridSize.parse("12x7") == (12, 7)
    assert GridSize.parse(" 7 X 12 ") == (7, 12)  # the counts in the order written
    for s in SIZES:
        assert GridSize.parse(s.label) == s and GridSize.parse(s.short) == s


@pytest.mark.parametrize("bad", ["", "x7", "12x", "12x7x2", "-3", "1.5", "eight"])
def test_parse_refuses_with_what_to_write(bad):
    with pytest.raises(ValueError, match=rf"^a grid size is N \(square\) or MxN, e.g. 8 or 12x7, not {bad!r}$"):
        GridSize.parse(bad)


def test_file_forms_round_trip_and_keep_todays_values():
    assert GridSize(4, 4).to_file() == 4 and GridSize(7, 12).to_file() == [7, 12]
    assert type(GridSize(4, 4).to_file()) is int and GridSize.file_form(None) == 0
    for s in SIZES:
        assert GridSize.from_file(s.to_file()) == s
        assert GridSize.from_file(np.asarray(s.to_file())) == s  # as h5py hands an attribute back
        assert json.dumps(s.to_file()) == (str(s.rows) if s.square else f"[{s.rows}, {s.cols}]")
    assert GridSize.from_file(0) is None and GridSize.from_file([6, 6]) == (6, 6)


@pytest.mark.parametrize("bad", [-1, 2.0, [1, 2, 3], [0, 4], "4", True])
def test_from_file_refuses_what_files_never_hold(bad):
    with pytest.raises(ValueError, match="^not a grid size: "):
        GridSize.from_file(bad)


@pytest.mark.parametrize("size, stored", [(GridSize(3, 3), 3), (GridSize(2, 5), [2, 5]), (None, 0), (4, 4),
                                          ((2, 5), [2, 5]), (0, 0)])
def test_the_hdf5_attribute_is_todays(tmp_path, size, stored):
    s = GridSize.optional(size)
    F = grid_faces(s) if s else np.array([[0, 1, 2, 3]])
    V = np.random.default_rng(0).normal(size=(1, int(F.max()) + 1, 3))
    write_meshes(tmp_path / "m.h5", V, F, size=size)
    with h5py.File(tmp_path / "m.h5") as h5:
        raw = h5.attrs["size"]
        assert np.asarray(raw).tolist() == stored and np.asarray(raw).dtype.kind == "i"
    with open_dataset(tmp_path / "m.h5") as ds:
        assert ds.size == s


def test_a_file_of_the_first_round_reads(tmp_path):
    """An int attribute written without GridSize (as h5py stores a plain int) reads as the square size."""
    path = tmp_path / "old.h5"
    write_meshes(path, np.zeros((1, 16, 3)), grid_faces(3), size=3)
    with h5py.File(path, "r+") as h5:
        h5.attrs["size"] = np.int32(3)
    with open_dataset(path) as ds:
        assert ds.size == GridSize(3, 3)


def test_the_store_names_and_commands():
    assert store_size(12) == (12, 12) and store_size((12, 7)) == store_size(GridSize(7, 12)) == (7, 12)
    assert entry_name(GridSize(12, 7)) == "7x12-mix" and entry_name(8) == "8x8-mix"
    assert build_command(GridSize(8, 8)) == "shapemesh models build --size 8"
    assert build_command((12, 7)) == "shapemesh models build --size 7x12"


def test_numbering_functions_take_a_gridsize_an_int_or_a_pair():
    for given in (GridSize(3, 3), 3, (3, 3)):
        assert np.array_equal(symmetry_perms(given), symmetry_perms(GridSize(3, 3)))
        assert len(symmetry_perms(given)) == 8


@pytest.mark.parametrize("size, message", [
    ([1, 2, 3], "size must be N or MxN (got [1, 2, 3])"), (2.5, "size must be N or MxN (got 2.5)"),
    ("x", "size must be N or MxN (got 'x')"), (1, "size must be at least 2 (or MxN with sides at least 1 and 2; got 1x1)")])
def test_generator_settings_name_the_parameter(size, message):
    with pytest.raises(ParameterError) as e:
        GenSettings(size=size, count=3).check()
    assert str(e.value) == message and e.value.param == "size"


def test_generator_settings_hold_a_gridsize_with_the_longer_side_along_x():
    for given in ((12, 7), "12x7", GridSize(7, 12)):
        assert GenSettings(size=given, count=3).check().size == GridSize(7, 12)


@pytest.mark.parametrize("args, message", [
    (["gen", "--size", "abc", "-n", "2", "-o", "x.h5"],
     "Invalid value for '--size': a grid size is N (square) or MxN, e.g. 8 or 12x7, not 'abc'"),
    (["models", "path", "--size", "3x"], "error: --size '3x': expected N or MxN, e.g. --size 8 or --size 12x7")])
def test_the_command_line_refuses_a_bad_size_as_today(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(app, args, env={"COLUMNS": "200"})
    assert r.exit_code == 2 and message in r.output and "Traceback" not in r.output


def test_the_run_record_form_is_todays():
    """A training checkpoint's run record compares ``size`` on resume: an int or a plain tuple, as before GridSize."""
    assert GridSize.plain(GridSize(4, 4)) == 4 and type(GridSize.plain(GridSize(4, 4))) is int
    rect = GridSize.plain(GridSize(2, 4))
    assert rect == (2, 4) and type(rect) is tuple and GridSize.plain(None) == 0
    for s in SIZES:
        assert GridSize.from_file(GridSize.plain(s)) == s


@pytest.mark.parametrize("size, got", [(1, "1x1"), ((1, 65), "1x65"), ((70, 3), "3x70")])
def test_the_store_refuses_a_size_outside_its_recipe_naming_the_parameter(tmp_path, size, got):
    from shapemesh.store import build

    with pytest.raises(ParameterError) as e:
        build(size, root=tmp_path)
    assert str(e.value) == f"size must be between 2 and 64 for the store's recipe (got {got})"
    assert not (tmp_path / "models").exists()  # refused before any work
