"""Dataset generation and the HDF5 store: determinism, smoothness, schema, bad files."""

import re

import h5py
import numpy as np
import pytest

from shapemesh.data.featurize import featurize_dataset
from shapemesh.data.generate import GenSettings, Generator, generate, write_dataset
from shapemesh.data.store import SCHEMA_VERSION, open_dataset
from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import canonical_frame
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.mesh.grid import flat_grid, grid_faces


def test_same_seed_same_data_and_blocking_does_not_matter(tmp_path):
    s = GenSettings(size=4, count=50, val=10, seed=7)
    write_dataset(tmp_path / "a.h5", s, block=7)
    write_dataset(tmp_path / "b.h5", s, block=50)
    with open_dataset(tmp_path / "a.h5") as a, open_dataset(tmp_path / "b.h5") as b:
        assert np.array_equal(a.vertices(), b.vertices())
        assert np.array_equal(a.split("val"), b.split("val"))
    V, _ = generate(s)
    with open_dataset(tmp_path / "a.h5") as a:
        assert np.array_equal(a.vertices(), V)
    V2, _ = generate(GenSettings(size=4, count=50, val=10, seed=8))
    assert np.abs(V2 - V).max() > 0.01


def test_samples_are_in_the_canonical_frame_and_split_is_a_partition(tmp_path):
    s = GenSettings(size=6, count=40, val=8, seed=1)
    V, F = generate(s)
    assert np.abs(V.mean(1)).max() < 1e-12
    # Already canonical: aligning again changes nothing.
    assert np.abs(canonical_frame(V, "grid", flat_grid(6)) - V).max() < 1e-12
    train, val = Generator(s).split()
    assert len(val) == 8 and np.array_equal(np.sort(np.r_[train, val]), np.arange(40))


def test_deformations_are_smooth_and_non_trivial():
    n = 16
    V, F = generate(GenSettings(size=n, count=200, seed=0))
    L = feature_layout(F)
    _, angles = L.split(compute_features(V, L))
    # Visibly curved: typical z extent a sizeable share of the side (2) ...
    assert np.median(np.ptp(V[..., 2], axis=1)) > 0.2
    # ... and smooth: hinge angles between neighbouring triangles stay small.
    assert np.percentile(np.abs(angles).max(1), 90) < 0.6


def test_the_modes_are_the_laplacians():
    g = Generator(GenSettings(size=4, count=1))
    assert g.modes.shape == (25, 24)  # a 4x4 grid allows 24 non-constant modes
    assert (np.diff(g.eigenvalues) >= -1e-12).all() and g.eigenvalues[0] > 0
    assert (np.diff(g.sigma) <= 1e-15).all()  # damped toward the smooth end


@pytest.mark.parametrize("kw, message", [
    (dict(size=1), "--size must be at least 2"),
    (dict(count=0), "-n must be at least 1"),
    (dict(val=11), "--val must lie in 0..10"),
    (dict(align="best"), "--align must be one of"),
    (dict(amplitude=-1), "must be >= 0"),
])
def test_bad_settings(kw, message):
    """The parameter's name in Python; gen's flag (as the CLI says it) on the command line."""
    base = dict(size=4, count=10, val=2)
    with pytest.raises(ShapemeshError) as e:
        GenSettings(**(base | kw)).check()
    assert re.search(message, e.value.as_flag({"count": "-n"})), e.value
    assert str(e.value).startswith(next(iter(kw)))


def test_featurize_in_place_matches_direct_computation(tmp_path):
    p = tmp_path / "d.h5"
    write_dataset(p, GenSettings(size=3, count=20, val=4))
    layout = featurize_dataset(p)
    with open_dataset(p) as ds:
        X = ds.features()
        assert X.dtype == np.float32
        assert ds.layout().equals(layout) and layout.equals(feature_layout(grid_faces(3)))
        assert np.abs(X - compute_features(ds.vertices(), layout)).max() < 1e-6
        assert ds.h5.attrs["schema_version"] == SCHEMA_VERSION and ds.size == (3, 3)


def test_bad_dataset_files(tmp_path):
    with pytest.raises(ShapemeshError, match="not found"):
        open_dataset(tmp_path / "missing.h5")
    (tmp_path / "text.h5").write_text("hello")
    with pytest.raises(ShapemeshError, match="not an HDF5 file"):
        open_dataset(tmp_path / "text.h5")
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(ShapemeshError, match="not a shapemesh dataset"):
        open_dataset(tmp_path / "foreign.h5")
    good = tmp_path / "good.h5"
    write_dataset(good, GenSettings(size=3, count=10, val=2))
    with h5py.File(good, "r+") as f:
        f.attrs["schema_version"] = 0
    with pytest.raises(ShapemeshError, match="schema version 0"):
        open_dataset(good)
    write_dataset(good, GenSettings(size=3, count=3000, val=2))
    data = good.read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(ShapemeshError, match="truncated|damaged|not an HDF5"):
        open_dataset(tmp_path / "cut.h5")
    with open_dataset(good) as ds, pytest.raises(ShapemeshError, match="no features yet"):
        ds.features()


def test_interrupted_write_keeps_the_previous_file(tmp_path):
    p = tmp_path / "d.h5"
    write_dataset(p, GenSettings(size=3, count=10, val=2, seed=1))
    before = p.read_bytes()

    def boom(k):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_dataset(p, GenSettings(size=3, count=10, val=2, seed=2), block=5, progress=boom)
    assert p.read_bytes() == before
    assert [q.name for q in tmp_path.iterdir()] == ["d.h5"]


def test_big_grids_stream_in_smaller_blocks():
    """Blocks and HDF5 chunks hold at most ~64 MB: 1024 small meshes, far fewer big ones."""
    from shapemesh.data.store import BLOCK_BYTES, CHUNK_MESHES, block_meshes

    assert block_meshes(3998 * 4) == CHUNK_MESHES            # 16x16 features: unchanged
    dim128 = 2 * 128 * 129 * 2 + 0                           # order of a 128x128 grid's features
    assert block_meshes(dim128 * 8) * dim128 * 8 <= BLOCK_BYTES
    assert block_meshes(10 * BLOCK_BYTES) == 1               # never fewer than one mesh


def test_featurize_float64_stores_exact_features_that_gn_integrates_exactly(tmp_path):
    from typer.testing import CliRunner

    from shapemesh.cli import app
    from shapemesh.data.generate import GenSettings, write_dataset
    from shapemesh.data.store import open_dataset
    from shapemesh.geometry.features import compute_features
    from shapemesh.integrate.api import integrate

    write_dataset(tmp_path / "g.h5", GenSettings(size=4, count=6, val=2, seed=1))
    r = CliRunner().invoke(app, ["featurize", str(tmp_path / "g.h5"), "--float64", "-o", str(tmp_path / "f.h5")])
    assert r.exit_code == 0 and "float64 features" in r.output, r.output
    with open_dataset(tmp_path / "f.h5") as ds:
        X, V, layout = ds.features(), ds.vertices(), ds.layout()
    assert X.dtype == np.float64
    assert np.array_equal(X, compute_features(V, layout))          # no rounding on the way
    out = integrate(X, layout, V.shape[1], method="gn", size=4)
    from shapemesh.geometry.align import kabsch

    assert np.abs(kabsch(out.V, V) - V).max() < 1e-9               # exact, as on consistent float64 features


def test_gen_stores_what_each_mesh_is_and_the_draws_stay_the_same(tmp_path):
    """The dataset says each mesh's kind (render titles with it); recording it draws nothing more."""
    from shapemesh.data.generate import SHELLS, GenSettings, generate, write_dataset
    from shapemesh.data.store import open_dataset

    s = GenSettings(size=4, count=40, val=8, seed=5, family="mix")
    write_dataset(tmp_path / "m.h5", s)
    with open_dataset(tmp_path / "m.h5", check_features=False) as ds:
        kinds, V = ds.kinds(range(40)), ds.vertices(list(range(40)))
    assert set(kinds) <= {"eigen", *SHELLS} and "eigen" in kinds and len(set(kinds)) > 2
    assert np.array_equal(V, generate(s)[0])  # the same meshes as before kinds were kept
    write_dataset(tmp_path / "e.h5", GenSettings(size=4, count=10, val=2, seed=5))
    with open_dataset(tmp_path / "e.h5", check_features=False) as ds:
        assert ds.kinds([0, 9]) == ["eigen", "eigen"]
