"""The square grid's 16 symmetries as maps of features (shapemesh/nn/augment.py).

Each map renumbers the grid by a symmetry of the square, undoes the in-plane
move and optionally mirrors in z; on features it is a permutation and, for the
mirror images, a sign flip of the angles. Facts checked: each map takes the
features of a mesh to exactly the features of the moved mesh, the maps form a
group, and the augmented batches have the unaugmented shapes.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from shapemesh.data.store import open_dataset
from shapemesh.geometry.align import canonical_frame
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.nn.augment import SymmetryAugment, grid_symmetries
from tests.conftest import smooth_grid


@pytest.fixture(scope="module")
def sym4():
    layout = feature_layout(grid_faces(4))
    return grid_symmetries(4, layout), layout


@pytest.mark.parametrize("n", [2, 3, 4])
def test_each_map_gives_exactly_the_features_of_the_moved_mesh(n):
    layout = feature_layout(grid_faces(n))
    sym = grid_symmetries(n, layout)
    V = np.stack([smooth_grid(n, seed=s) for s in range(3)])
    X = compute_features(V, layout)
    assert len(sym) == 16 and sym.perms.shape == (16, (n + 1) ** 2) and sym.feature_index.shape == (16, layout.dim)
    for p, M, index, sign in zip(sym.perms, sym.M, sym.feature_index, sym.feature_sign):
        moved = V[:, p] @ M  # renumbered, moved back in the plane, mirrored for half of them
        assert np.abs(compute_features(moved, layout) - X[:, index] * sign).max() < 1e-12


def test_maps_are_isometries_and_half_are_mirror_images(sym4):
    sym, layout = sym4
    for M in sym.M:
        assert np.allclose(M.T @ M, np.eye(3), atol=1e-12)
    assert sorted(np.linalg.det(sym.M).round(12).tolist()) == [-1.0] * 8 + [1.0] * 8
    # The mirror in z flips every angle's sign and no length's. A reflection in the plane flips none: it
    # reverses the faces' orientation as it renumbers them, and a dihedral angle's sign is taken along it.
    mirrored_in_z = sym.M[:, 2, 2] == -1
    assert mirrored_in_z.sum() == 8 and np.allclose(sym.M[:, 2, :2], 0) and np.allclose(sym.M[:, :2, 2], 0)
    assert np.all(sym.feature_sign[:, :layout.n_lengths] == 1)
    assert np.all(sym.feature_sign[mirrored_in_z, layout.n_lengths:] == -1)
    assert np.all(sym.feature_sign[~mirrored_in_z, layout.n_lengths:] == 1)
    # each index row is a permutation that keeps lengths among lengths
    for index in sym.feature_index:
        assert sorted(index.tolist()) == list(range(layout.dim))
        assert index[:layout.n_lengths].max() < layout.n_lengths


def test_the_maps_form_a_group(sym4):
    """The identity comes first, and composing two maps (or inverting one) gives one of the 16."""
    sym, layout = sym4
    nv = sym.perms.shape[1]
    assert np.array_equal(sym.perms[0], np.arange(nv)) and np.allclose(sym.M[0], np.eye(3))
    assert np.array_equal(sym.feature_index[0], np.arange(layout.dim)) and np.all(sym.feature_sign[0] == 1)
    maps = {(i.tobytes(), s.tobytes()) for i, s in zip(sym.feature_index, sym.feature_sign)}
    vertex_maps = {p.tobytes() for p in sym.perms}
    assert len(maps) == 16 and len(vertex_maps) == 8  # the mirror in z keeps the numbering
    for i1, s1, p1 in zip(sym.feature_index, sym.feature_sign, sym.perms):
        inverse = False
        for i2, s2, p2 in zip(sym.feature_index, sym.feature_sign, sym.perms):
            # X -> X[:, i1] * s1 -> (X[:, i1] * s1)[:, i2] * s2 = X[:, i1[i2]] * (s1[i2] * s2)
            composed = (i1[i2], s1[i2] * s2)
            assert (composed[0].tobytes(), composed[1].tobytes()) in maps
            assert p1[p2].tobytes() in vertex_maps
            inverse |= np.array_equal(composed[0], np.arange(layout.dim)) and np.all(composed[1] == 1)
        assert inverse


def test_images_of_a_dataset_are_canonical_exact_pairs(tiny_dataset):
    """The images of stored meshes are in the dataset's canonical frame, and their features are the
    stored features mapped (exact pairs of the map the integration network learns)."""
    with open_dataset(tiny_dataset) as ds:
        layout, X, V, align = ds.layout(), ds.features(np.arange(20)), ds.vertices(np.arange(20)), ds.settings["align"]
    sym = grid_symmetries(4, layout)
    Y = sym.vertices(V, align)
    assert Y.shape == (20, 16, 25, 3)
    assert np.allclose(Y[:, 0], V, atol=1e-9)  # the identity comes first
    for t in range(16):
        assert np.allclose(compute_features(Y[:, t], layout), X[:, sym.feature_index[t]] * sym.feature_sign[t],
                           atol=1e-5)
        assert np.allclose(canonical_frame(Y[:, t], align, reference=flat_grid(4)), Y[:, t], atol=1e-9)
    assert len({Y[0, t].round(6).tobytes() for t in range(16)}) == 16  # 16 different meshes


def test_augmented_batches_have_the_unaugmented_shapes_and_hold_images(sym4):
    sym, layout = sym4
    V = np.stack([smooth_grid(4, seed=s) for s in range(6)])
    X = torch.as_tensor(compute_features(V, layout), dtype=torch.float64)
    Y = torch.as_tensor(sym.vertices(V, "grid"))
    idx = torch.tensor([4, 0, 4, 2])
    torch.manual_seed(1)
    x, y = SymmetryAugment(sym, X, Y)(idx)
    assert x.shape == (4, layout.dim) and y.shape == (4, 25, 3) and x.dtype == X.dtype
    for row, k in enumerate(idx.tolist()):
        images = X[k, sym.feature_index] * torch.as_tensor(sym.feature_sign)  # (16, D): every image of mesh k
        t = int(torch.nonzero((images == x[row]).all(1))[0])
        assert torch.equal(y[row], Y[k, t])  # the target is the same image's vertices
    (x_only,) = SymmetryAugment(sym, X)(idx)  # the autoencoder: its input is its target
    assert x_only.shape == (4, layout.dim)
    torch.manual_seed(1)
    again, _ = SymmetryAugment(sym, X, Y)(idx)  # draws from torch's generator: a seed repeats the batch
    assert torch.equal(again, x)


def test_a_layout_not_of_the_grid_is_refused():
    perm = np.random.default_rng(0).permutation(16)
    with pytest.raises(ValueError, match="not that of a 3x3 grid in the canonical numbering"):
        grid_symmetries(3, feature_layout(perm[grid_faces(3)]))  # the same grid, its vertices renumbered
