"""Edge lengths and dihedral angles: counts, invariances, signs, numpy = torch, a plain second implementation."""

import numpy as np
import pytest
import torch

from shapemesh.geometry.features import compute_features, feature_layout, virtual_quads, wrap_angle
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.mesh.obj import read_obj
from tests.conftest import DATA, random_rotation, smooth_grid


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 16])
def test_grid_counts_match_the_closed_forms(n):
    L = feature_layout(grid_faces(n))
    assert L.n_lengths == 2 * n * (n + 1) + 2 * n * n + 2 * (n - 1) * (n + 1) + 4 * n * (n - 1)
    assert L.n_angles == 2 * n * n + 4 * n * (n - 1)
    assert len(np.unique(L.pairs, axis=0)) == L.n_lengths
    assert (L.pairs[:, 0] < L.pairs[:, 1]).all()
    assert (np.diff(L.pairs[:, 0] * 10**6 + L.pairs[:, 1]) > 0).all()  # sorted


def test_4x4_has_150_lengths_and_80_angles():
    L = feature_layout(grid_faces(4))
    assert (L.n_lengths, L.n_angles, L.dim) == (150, 80, 230)


def test_flat_mesh_has_zero_angles_and_known_lengths():
    n = 4
    X = compute_features(flat_grid(n), feature_layout(grid_faces(n)))
    L = feature_layout(grid_faces(n))
    lengths, angles = L.split(X)
    assert np.abs(angles).max() < 1e-12
    h = 2 / n
    # Every length on a flat regular grid is h times sqrt(a^2 + b^2) for small a, b.
    allowed = h * np.sqrt([1, 2, 4, 5])
    assert np.abs(lengths[:, None] - allowed[None]).min(1).max() < 1e-12


def plain_features(V, F):
    """A second implementation from the definitions, loops and all."""
    F = [list(f) for f in F]
    quads = [tuple(f) for f in F]
    for a_i, f in enumerate(F):
        for b_i, g in enumerate(F):
            if b_i <= a_i:
                continue
            for k in range(4):
                c, d = f[k], f[(k + 1) % 4]
                for m in range(4):
                    if g[m] == d and g[(m + 1) % 4] == c:
                        a, b = f[(k + 2) % 4], f[(k + 3) % 4]
                        ff, e = g[(m + 2) % 4], g[(m + 3) % 4]
                        quads.append((a, b, ff, e))
    pairs = set()
    for q in quads:
        for s, t in [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)]:
            pairs.add(tuple(sorted((q[s], q[t]))))
    lengths = {p: float(np.linalg.norm(V[p[0]] - V[p[1]])) for p in pairs}
    angles = []
    for q in quads:
        for i, j, k, l in [(q[0], q[2], q[1], q[3]), (q[1], q[3], q[2], q[0])]:
            n1 = np.cross(V[k] - V[i], V[j] - V[i])
            n2 = np.cross(V[j] - V[i], V[l] - V[i])
            e = (V[j] - V[i]) / np.linalg.norm(V[j] - V[i])
            angles.append(((i, j), np.arctan2(e @ np.cross(n1, n2), n1 @ n2)))
    return lengths, angles


def test_agrees_with_a_plain_implementation():
    n = 3
    V = smooth_grid(n, seed=4, amp=0.5)
    F = grid_faces(n)
    L = feature_layout(F)
    X = compute_features(V, L)
    lengths, angles = plain_features(V, F)
    got_len = dict(zip(map(tuple, L.pairs.tolist()), X[:L.n_lengths]))
    assert set(got_len) == set(lengths)
    assert max(abs(got_len[p] - lengths[p]) for p in lengths) < 1e-12
    # Angles as a multiset keyed by their diagonal (each diagonal hinge is unique).
    # (The angle does not depend on which way the diagonal is read.)
    got = sorted(zip((tuple(sorted(h)) for h in L.hinges[:, :2].tolist()), X[L.n_lengths:]))
    want = sorted((tuple(sorted(map(int, d))), a) for d, a in angles)
    assert [g[0] for g in got] == [w[0] for w in want]
    assert np.allclose([g[1] for g in got], [w[1] for w in want], atol=1e-12)


def test_rigid_motion_invariance_and_reflection_sign():
    rng = np.random.default_rng(0)
    V = smooth_grid(5, seed=2, amp=0.5)
    L = feature_layout(grid_faces(5))
    X = compute_features(V, L)
    R = random_rotation(rng)
    Xr = compute_features(V @ R.T + rng.normal(size=3) * 10, L)
    assert np.abs(Xr - X).max() < 1e-9
    Xm = compute_features(V * [1, 1, -1], L)
    lengths, angles = L.split(X)
    lm, am = L.split(Xm)
    assert np.abs(lm - lengths).max() < 1e-12
    assert np.abs(am + angles).max() < 1e-12
    assert np.abs(angles).max() > 0.05  # the test is not vacuous


def test_renumbering_permutes_features_as_sets():
    rng = np.random.default_rng(1)
    n = 4
    V = smooth_grid(n, seed=5, amp=0.5)
    F = grid_faces(n)
    perm = rng.permutation(len(V))  # new index of each old vertex
    V2 = np.empty_like(V)
    V2[perm] = V
    F2 = perm[F][rng.permutation(len(F))]
    L, L2 = feature_layout(F), feature_layout(F2)
    X, X2 = compute_features(V, L), compute_features(V2, L2)
    # Lengths keyed by the (original) vertex pair agree one to one.
    inv = np.argsort(perm)
    k1 = {tuple(sorted(p)): x for p, x in zip(L.pairs.tolist(), X[:L.n_lengths])}
    k2 = {tuple(sorted(inv[p])): x for p, x in zip(L2.pairs, X2[:L2.n_lengths])}
    assert k1.keys() == k2.keys()
    assert max(abs(k1[p] - k2[p]) for p in k1) < 1e-12
    h1 = {tuple(sorted(h[:2])): x for h, x in zip(L.hinges.tolist(), X[L.n_lengths:])}
    h2 = {tuple(sorted(inv[h[:2]])): x for h, x in zip(L2.hinges, X2[L2.n_lengths:])}
    assert h1.keys() == h2.keys()
    assert max(abs(h1[p] - h2[p]) for p in h1) < 1e-12


def test_reversed_winding_flips_angle_signs_only():
    V = smooth_grid(3, seed=7, amp=0.5)
    F = grid_faces(3)
    L, Lr = feature_layout(F), feature_layout(F[:, ::-1])
    X, Xr = compute_features(V, L), compute_features(V, Lr)
    assert np.allclose(np.sort(X[:L.n_lengths]), np.sort(Xr[:Lr.n_lengths]))
    assert np.allclose(np.sort(X[L.n_lengths:]), np.sort(-Xr[Lr.n_lengths:]))


def test_numpy_and_torch_agree_and_torch_is_differentiable():
    V = np.stack([smooth_grid(4, seed=s, amp=0.5) for s in range(3)])
    L = feature_layout(grid_faces(4))
    Xn = compute_features(V, L)
    Vt = torch.tensor(V, requires_grad=True)
    Xt = compute_features(Vt, L)
    assert Xt.shape == (3, L.dim)
    assert np.abs(Xt.detach().numpy() - Xn).max() < 1e-12
    Xt.sum().backward()
    assert torch.isfinite(Vt.grad).all() and Vt.grad.abs().sum() > 0
    # Gradient check of the angle at one hinge against central differences.
    f = lambda W: compute_features(W, L)[..., L.n_lengths + 7]
    g = torch.autograd.grad(f(Vt[0]), Vt)[0][0].numpy()
    eps = 1e-6
    num = np.zeros_like(V[0])
    for idx in np.unique(L.hinges[7]):
        for c in range(3):
            P, M = V[0].copy(), V[0].copy()
            P[idx, c] += eps
            M[idx, c] -= eps
            num[idx, c] = (f(P) - f(M)) / (2 * eps)
    assert np.abs(num - g).max() < 1e-6


def test_batched_equals_one_by_one():
    V = np.stack([smooth_grid(3, seed=s) for s in range(5)])
    L = feature_layout(grid_faces(3))
    assert np.allclose(compute_features(V, L), np.stack([compute_features(v, L) for v in V]), atol=0, rtol=0)


def test_virtual_quads_of_a_grid():
    Q = virtual_quads(grid_faces(2))
    assert len(Q) == 4 + 4  # 4 faces, 4 interior edges
    # Each neighbour virtual quad of a grid spans a 1x2 or 2x1 block.
    assert set(map(len, map(set, Q.tolist()))) == {4}


def test_wrap_angle():
    a = np.array([0.0, np.pi - 1e-9, 3 * np.pi / 2, -3 * np.pi / 2, 7.0])
    w = wrap_angle(a)
    assert (w > -np.pi).all() and (w <= np.pi).all()
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


def test_rhino_mesh_features_are_finite_and_general_meshes_work():
    m = read_obj(DATA / "quadmesh.obj")
    L = feature_layout(m.quads())
    X = compute_features(m.V, L)
    assert np.isfinite(X).all() and len(X) == 790 + 450
    # An L-shaped patch (not a grid) has features too.
    F = grid_faces(3)
    keep = [0, 1, 2, 3, 4, 5, 6]  # drop two faces of the top row
    used = np.unique(F[keep])
    remap = -np.ones(16, int)
    remap[used] = np.arange(len(used))
    FL = remap[F[keep]]
    VL = smooth_grid(3, seed=1)[used]
    XL = compute_features(VL, feature_layout(FL))
    assert np.isfinite(XL).all()
