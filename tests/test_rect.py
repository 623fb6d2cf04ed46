"""Rectangular M x N grids end to end: numbering, counts, recognition, gn, training, every command.

The facts checked: the feature and hinge counts against a brute-force count of
the virtual quads; recognition of a renumbered, rewound, moved rectangle (and
its transpose); gn exact on rectangles, strips and a 64 x 8 grid; the
rectangle's symmetry group as exact feature maps; and that the same mesh
written transposed (rows as columns) gives the same result in every command.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.constrain import Constraints, constrain_mesh
from shapemesh.data.store import open_dataset
from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.gn import integrate_gn
from shapemesh.mesh.grid import GridSize, flat_grid, grid_faces, line_triples, symmetry_perms, transpose_perm
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.topology import recognise_grid
from shapemesh.nn.augment import grid_symmetries
from tests.conftest import DATA, random_rotation
from tests.conftest import smooth_grid as bent  # any grid size: n or (M, N)

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def transposed_file(V, size):
    """The same mesh numbered with rows and columns exchanged: (V', F') of size (N, M)."""
    t = transpose_perm(size)  # vertex v of the (N, M) grid is vertex t[v] of the (M, N) one
    m, n = GridSize.of(size)
    return V[t], grid_faces((n, m))


def scrambled(V, F, seed):
    """The mesh renumbered, every other face rewound, rotated, scaled and moved: (U, FU, perm), U[perm] = image of V."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = 3.7 * V @ random_rotation(rng).T + [12.0, -3.0, 5.0]
    FU = perm[F]
    FU[::2] = FU[::2, ::-1]
    return U, FU, perm


def diagonal(V):
    return float(np.linalg.norm(V.max(0) - V.min(0)))


# -- numbering and counts -------------------------------------------------------------------------


def test_sizes_parse_label_and_store():
    assert GridSize.parse("8") == (8, 8) == GridSize.parse("8x8") and GridSize.parse("12x7") == (12, 7)
    assert GridSize.parse(" 7 X 12 ") == (7, 12)
    for bad in ("", "x7", "12x", "12x7x2", "-3", "1.5", "eight"):
        with pytest.raises(ValueError, match="MxN"):
            GridSize.parse(bad)
    assert GridSize(5, 5).to_file() == 5 and GridSize(3, 5).to_file() == [3, 5] and GridSize.of(4).label == "4x4"
    assert GridSize.from_file(0) is None and GridSize.from_file(np.array([7, 12])) == (7, 12)
    assert GridSize.from_file([6, 6]).to_file() == 6
    for bad in (-1, 2.0, [1, 2, 3], [0, 4]):
        with pytest.raises(ValueError):
            GridSize.from_file(bad)


@pytest.mark.parametrize("size", [(1, 5), (3, 5), (7, 12), (12, 7)])
def test_grid_numbering_and_start_grid(size):
    m, n = GridSize.of(size)
    V, F = flat_grid(size), grid_faces(size)
    assert V.shape == ((m + 1) * (n + 1), 3) and F.shape == (m * n, 4)
    # vertex (i, j) is i (N+1) + j, columns along x, rows along y
    assert np.allclose(V[1] - V[0], [V[1, 0] - V[0, 0], 0, 0]) and V[1, 0] > V[0, 0]
    assert V[n + 1, 1] > V[0, 1] and np.isclose(V[n + 1, 0], V[0, 0])
    # square quads, the longer side 2, centred
    sides = np.linalg.norm(V[F[:, 1]] - V[F[:, 0]], axis=1), np.linalg.norm(V[F[:, 3]] - V[F[:, 0]], axis=1)
    assert np.allclose(sides[0], 2 / max(m, n)) and np.allclose(sides[1], 2 / max(m, n))
    assert np.isclose(np.ptp(V[:, :2], axis=0).max(), 2.0) and np.allclose(V.mean(0), 0, atol=1e-15)
    # faces counter-clockwise seen from +z
    a, b, d = V[F[:, 0]], V[F[:, 1]], V[F[:, 3]]
    assert (np.cross(b - a, d - a)[:, 2] > 0).all()
    assert len(line_triples(size)) == (m + 1) * (n - 1) + (n + 1) * (m - 1)


def test_square_grid_is_unchanged():
    """Square grids keep the first round's numbering and start grid, bit for bit."""
    t = np.linspace(-1, 1, 9)
    y, x = np.meshgrid(t, t, indexing="ij")
    assert np.array_equal(flat_grid(8), np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1))
    assert np.array_equal(flat_grid(8), flat_grid((8, 8))) and len(symmetry_perms(8)) == 8


def feature_counts(m, n):
    """docs/formats.md's formulas for an M x N grid: (lengths, angles, hinges of faces, of face pairs)."""
    pairs = m * (n - 1) + (m - 1) * n  # interior edges: face pairs
    lengths = (2 * m * n + m + n) + 2 * m * n + ((m + 1) * (n - 1) + (n + 1) * (m - 1)) + 2 * pairs
    return lengths, 2 * m * n + 2 * pairs


def brute_force_counts(F):
    """Unique vertex pairs of the virtual quads' sides and diagonals, and their diagonals (hinges), by brute force.

    The virtual quads: every face, and every two faces sharing an edge (their block's four outer corners).
    """
    F = [set(f) for f in F.tolist()]
    quads = list(F) + [f ^ g for k, f in enumerate(F) for g in F[k + 1:] if len(f & g) == 2]
    pairs = {frozenset((u, w)) for q in quads for u in q for w in q if u < w}
    return len(pairs), 2 * len(quads)  # two diagonals, two hinges, per virtual quad


@pytest.mark.parametrize("size", [(1, 1), (1, 4), (2, 3), (3, 5), (4, 4), (5, 2)])
def test_feature_counts_match_the_formulas_and_a_brute_force_count(size):
    m, n = GridSize.of(size)
    L = feature_layout(grid_faces(size))
    assert (L.n_lengths, L.n_angles) == feature_counts(m, n) == brute_force_counts(grid_faces(size))
    if m == n:  # SPEC's n x n formulas
        assert L.n_lengths == 2 * n * (n + 1) + 2 * n * n + 2 * (n - 1) * (n + 1) + 4 * n * (n - 1)
        assert L.n_angles == 2 * n * n + 4 * n * (n - 1)


# -- recognition -------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [(1, 6), (3, 5), (7, 12), (12, 7)])
def test_recognition_in_any_numbering_winding_and_frame(size):
    V, F = bent(size, 1), grid_faces(size)
    U, FU, perm = scrambled(V, F, seed=2)
    g = recognise_grid(FU, len(U), U)
    assert sorted(g.shape) == sorted(size) and g.label in (GridSize.of(size).label, GridSize.of(size).transposed().label)
    o = g.oriented(size)
    assert o.shape == size and g.oriented((99, 2)) is None
    with pytest.raises(ShapemeshError, match=rf"^A is a {g.label} grid but the model was trained on 99x2 grids$"):
        g.oriented_for((99, 2), "A")
    # the recognised numbering is the original up to one of the rectangle's 4 symmetries
    mapped = perm[np.arange(len(V))]  # input index of original vertex v
    assert any(np.array_equal(o.perm, mapped[s]) for s in symmetry_perms(size))
    # canonical order, then back: the input exactly
    assert np.array_equal(g.to_input(g.to_canonical(U)), U)


def test_canonical_rectangle_maps_to_itself_and_rows_are_decided_by_the_file():
    V, F = bent((3, 5)), grid_faces((3, 5))
    g = recognise_grid(F, len(V))
    assert g.size == (3, 5) and np.array_equal(g.perm, np.arange(len(V)))
    Vt, Ft = transposed_file(V, (3, 5))
    gt = recognise_grid(Ft, len(Vt))
    assert gt.size == (5, 3) and np.array_equal(gt.perm, np.arange(len(Vt)))
    assert np.array_equal(gt.transposed().to_canonical(Vt), V)  # the transpose numbers it as the original


def test_non_grids_are_refused_with_the_counts():
    F = grid_faces((3, 5))
    with pytest.raises(ShapemeshError, match="not a quad grid"):
        recognise_grid(np.delete(F, 7, axis=0), 24)  # a hole: counts like a 2 x 7 grid's, a grid it is not
    with pytest.raises(ShapemeshError, match="not an M x N quad grid: 24 vertices and 13 faces"):
        recognise_grid(np.delete(F, [6, 7], axis=0), 24)
    ell = grid_faces(2)[:3]  # an L of three quads: counts like a 1 x 3 strip, but five corners
    with pytest.raises(ShapemeshError, match="5 corner vertices"):
        recognise_grid(ell, 8)


def test_info_prints_rows_by_columns(tmp_path):
    V, F = transposed_file(bent((7, 12)), (7, 12))
    write_obj(tmp_path / "a.obj", V, F)
    r = run("info", tmp_path / "a.obj")
    assert r.exit_code == 0 and "12x7 quads (rows x columns)" in r.output


# -- gn and features ---------------------------------------------------------------------------


@pytest.mark.parametrize("size", [(1, 10), (7, 12), (12, 7), (8, 64)])
def test_gn_is_exact_on_rectangles(size):
    V = bent(size, 3, amp=0.25)
    L = feature_layout(grid_faces(size))
    X = compute_features(V, L)[None]
    r = integrate_gn(X, L, len(V))
    err = np.abs(kabsch(r.V[0], V) - V).max()
    assert err < 1e-8 * diagonal(V), err


@pytest.mark.parametrize("size", [(2, 3), (3, 5)])
def test_rectangle_symmetries_are_exact_feature_maps_and_a_group(size):
    L = feature_layout(grid_faces(size))
    sym = grid_symmetries(size, L)
    assert len(sym) == 8  # the rectangle's 4, each with and without a mirror in z
    V = bent(size, 4)
    X = compute_features(V, L)
    for p, M, idx, sgn in zip(sym.perms, sym.M, sym.feature_index, sym.feature_sign):
        assert np.allclose(compute_features(V[p] @ M, L), X[idx] * sgn, atol=1e-12)
    P = {tuple(p) for p in symmetry_perms(size)}
    assert all(tuple(np.asarray(a)[np.asarray(b)]) in P for a in P for b in P)  # closed under composition


def test_transposition_is_no_symmetry_of_a_rectangle_but_is_of_a_square():
    assert len(symmetry_perms((3, 5))) == 4 and len(symmetry_perms(4)) == 8
    t = transpose_perm(4)
    assert any(np.array_equal(t, s) for s in symmetry_perms(4))


# -- commands on 12 x 7 and 7 x 12 -------------------------------------------------------------


def test_gen_12x7_is_7x12_with_the_longer_side_along_x(tmp_path):
    for name in ("12x7", "7x12"):
        r = run("gen", "--size", name, "-n", "6", "--val", "2", "--seed", "5", "-o", tmp_path / f"{name}.h5")
        assert r.exit_code == 0, r.output
        assert "6 meshes of 7x12 quads" in r.output
    with open_dataset(tmp_path / "12x7.h5") as a, open_dataset(tmp_path / "7x12.h5") as b:
        assert a.size == (7, 12) and a.n_vertices == 8 * 13 and len(a.faces) == 84
        assert np.array_equal(a.vertices(), b.vertices())
        assert list(a.h5.attrs["size"]) == [7, 12] and a.settings["size"] == [7, 12]
        V = a.vertices()
    assert (np.ptp(V[..., 0], axis=1) > np.ptp(V[..., 1], axis=1)).all()  # longer along x
    r = run("info", tmp_path / "12x7.h5")
    assert "7x12 quads (rows x columns)" in r.output
    r = run("gen", "--size", "1x1", "-n", "2", "-o", tmp_path / "x.h5")
    assert r.exit_code == 2 and "--size must be at least 2" in r.output


@pytest.fixture(scope="module")
def rect_models(tmp_path_factory):
    """A featurized 3x5 dataset and a tiny integrator and autoencoder (improved recipe: the 8 symmetries)."""
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.integrator import train_integrator

    d = tmp_path_factory.mktemp("rect")
    write_dataset(d / "r.h5", GenSettings(size=(5, 3), count=60, val=10, seed=2))
    featurize_dataset(d / "r.h5")
    train_integrator(d / "r.h5", d / "int.pt", epochs=3, batch_size=20, device="cpu", progress=False)
    train_autoencoder(d / "r.h5", d / "int.pt", d / "ae.pt", epochs=3, batch_size=20, latent=8, device="cpu",
                      progress=False)
    return d / "r.h5", d / "int.pt", d / "ae.pt"


@pytest.mark.slow  # trains the module's tiny 3x5 models (about 10 s) and runs every command
def test_models_state_their_size_and_refuse_other_grids(rect_models, tmp_path):
    from shapemesh.nn.checkpoint import load_model

    data, integ, ae = rect_models
    assert load_model(integ).size == (3, 5) and load_model(ae).size == (3, 5)
    assert "3x5 quads" in run("info", ae).output
    write_obj(tmp_path / "sq.obj", bent(4), grid_faces(4))
    r = run("integrate", tmp_path / "sq.obj", "--method", "net", "--model", integ, "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "model was trained on 3x5 grids" in r.output and "4x4 grids" in r.output
    r = run("reconstruct", tmp_path / "sq.obj", "--model", ae, "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "the mesh is a 4x4 grid but the model was trained on 3x5 grids" in r.output


def _val_mesh(data, k=0):
    with open_dataset(data) as ds:
        return ds.vertices([ds.split("val")[k]])[0]


@pytest.mark.slow  # trains the module's tiny 3x5 models (about 10 s) and runs every command
def test_every_command_gives_the_same_result_on_the_transposed_file(rect_models, tmp_path):
    """A 3 x 5 mesh and the same mesh written as 5 x 3 (rows as columns): the same geometry out of each command."""
    data, integ, ae = rect_models
    V = _val_mesh(data)
    Vt, Ft = transposed_file(V, (3, 5))
    t = transpose_perm((3, 5))
    write_obj(tmp_path / "a.obj", V, grid_faces((3, 5)))
    write_obj(tmp_path / "at.obj", Vt, Ft)
    write_obj(tmp_path / "b.obj", _val_mesh(data, 1), grid_faces((3, 5)))

    def back(path):  # a result of the transposed file, in the original numbering
        W = read_obj(path).V
        out = np.empty_like(W)
        out[t] = W
        return out

    for method in ("gn", "net", "net+gn"):
        for name in ("a", "at"):
            r = run("integrate", tmp_path / f"{name}.obj", "--method", method, "--model", integ,
                    "-o", tmp_path / f"{name}_{method}.obj")
            assert r.exit_code == 0, r.output
        A, B = read_obj(tmp_path / f"a_{method}.obj").V, back(tmp_path / f"at_{method}.obj")
        assert np.abs(kabsch(B, A) - A).max() < 1e-5 * diagonal(A), method
    for name in ("a", "at"):
        r = run("reconstruct", tmp_path / f"{name}.obj", "--model", ae, "-o", tmp_path / f"{name}_rec.obj")
        assert r.exit_code == 0, r.output
    A, B = read_obj(tmp_path / "a_rec.obj").V, back(tmp_path / "at_rec.obj")
    assert np.abs(B - A).max() < 1e-4 * diagonal(A)
    # B transposed with A: the files share their numbering in both runs, and interp keeps it (issue 28)
    write_obj(tmp_path / "bt.obj", *transposed_file(_val_mesh(data, 1), (3, 5)))
    for name in ("a", "at"):
        r = run("interp", tmp_path / f"{name}.obj", tmp_path / ("bt.obj" if name == "at" else "b.obj"), "--model",
                ae, "--space", "latent", "--steps", "3", "-o", tmp_path / f"interp_{name}")
        assert r.exit_code == 0, r.output
    A, B = read_obj(tmp_path / "interp_a" / "step_001.obj").V, back(tmp_path / "interp_at" / "step_001.obj")
    assert np.abs(B - A).max() < 1e-4 * diagonal(A)
    for name, row in (("a", "--row"), ("at", "--column")):  # the file's row 0 is the transpose's column 0
        r = run("constrain", tmp_path / f"{name}.obj", "--model", ae, "--method", "latent", "--fix-plane",
                f"z={V[:, 2].max() + 0.1}", row, "0", "-o", tmp_path / f"{name}_c.obj",
                "--report", tmp_path / f"{name}_c.json")
        assert r.exit_code in (0, 3), r.output
    A, B = read_obj(tmp_path / "a_c.obj").V, back(tmp_path / "at_c.obj")
    assert np.abs(B - A).max() < 1e-4 * diagonal(A)
    assert json.loads((tmp_path / "at_c.json").read_text())["mesh"]["grid"] == "5x3"
    for name in ("a", "at"):
        r = run("explore", tmp_path / f"{name}.obj", "--model", ae, "--directions", "1", "--steps", "1",
                "-o", tmp_path / f"ex_{name}")
        assert r.exit_code == 0, r.output
    A, B = read_obj(tmp_path / "ex_a" / "d1_+1.obj").V, back(tmp_path / "ex_at" / "d1_+1.obj")
    assert np.abs(B - A).max() < 1e-4 * diagonal(A)


@pytest.mark.slow  # trains the module's tiny 3x5 models (about 10 s) and runs every command
def test_dataset_commands_on_rectangles(rect_models, tmp_path):
    data, integ, ae = rect_models
    r = run("eval", data, "--model", integ, "--methods", "net,net+gn,gn", "--limit", "4")
    assert r.exit_code == 0, r.output
    r = run("integrate", data, "--method", "gn", "--split", "val", "-o", tmp_path / "g.h5")
    assert r.exit_code == 0, r.output
    with open_dataset(tmp_path / "g.h5") as ds, open_dataset(data) as src:
        assert ds.size == (3, 5)
        T = src.vertices(src.split("val"))
        assert np.abs(kabsch(ds.vertices(), T) - T).max() < 1e-5
    r = run("reconstruct", data, "--model", ae, "--limit", "3", "-o", tmp_path / "rec.h5")
    assert r.exit_code == 0, r.output
    r = run("render", data, "--count", "2", "-o", tmp_path / "r.png")
    assert r.exit_code == 0 and (tmp_path / "r.png").is_file()


def test_projection_constrain_is_invariant_to_transposed_and_moved_files():
    V = bent((7, 12), 6)
    F = grid_faces((7, 12))
    g = recognise_grid(F, len(V))
    C = Constraints().add_plane(g.row(0), [0, 0, 1], float(V[:, 2].max()) + 0.2, "row 0")
    a = constrain_mesh(V, F, None, C, method="project")
    U, FU, perm = scrambled(*transposed_file(V, (7, 12)), seed=9)
    t = transpose_perm((7, 12))
    # the constraint on the same vertices: original v is transposed-file vertex inv_t[v], input index perm[...]
    inv_t = np.empty_like(t)
    inv_t[t] = np.arange(len(t))
    rng = np.random.default_rng(9)
    rng.permutation(len(V))
    R = random_rotation(rng)
    Cu = Constraints().add_plane(perm[inv_t[g.row(0)]], R @ [0, 0, 1],
                                 3.7 * (float(V[:, 2].max()) + 0.2) + (R @ [0, 0, 1]) @ [12.0, -3.0, 5.0], "row 0")
    b = constrain_mesh(U, FU, None, Cu, method="project", up=R @ [0, 0, 1])  # the file's vertical, turned with it
    back = (b.V[perm[inv_t]] - [12.0, -3.0, 5.0]) @ R / 3.7
    assert np.abs(back - a.V).max() < 1e-6 * diagonal(V)
    assert a.status == b.status and b.report["mesh"]["grid"] in ("12x7", "7x12")


def test_rhino_like_rectangular_examples():
    for name, shape in (("canopy_12x7.obj", (7, 12)), ("vault_20x6.obj", (6, 20))):
        m = read_obj(DATA / name)
        g = recognise_grid(m.quads(), len(m.V), m.V)
        assert sorted(g.shape) == sorted(shape)
        L = feature_layout(grid_faces(g.size))
        X = compute_features(g.to_canonical(m.V), L)[None]
        r = integrate_gn(X, L, len(m.V))
        W = g.to_canonical(m.V)
        assert np.abs(kabsch(r.V[0], W) - W).max() < 1e-7 * diagonal(W)

def test_constrain_the_usage_line_on_a_rectangle(tmp_path):
    """`constrain --fix-plane z=... --row 0 in.obj`, as the README writes it, on the Rhino-like canopy."""
    V = read_obj(DATA / "canopy_12x7.obj").V
    r = run("constrain", "--fix-plane", f"z={V[:, 2].min():.4f}", "--row", "0", DATA / "canopy_12x7.obj",
            "-o", tmp_path / "c.obj", "--report", tmp_path / "c.json")
    assert r.exit_code in (0, 3), r.output
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["mesh"]["grid"] in ("12x7", "7x12") and rep["residual_max_over_diagonal"] < 1e-9
