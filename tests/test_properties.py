"""Property-based tests (hypothesis): the OBJ reader, grid recognition, featurize -> integrate.

Generated OBJ files vary what real exports vary: the grid size, the vertex
numbering, each face's starting corner and winding, the order of the faces,
1-based or negative indices, ``f v/vt/vn`` forms, comments, blank lines,
skipped statements, whitespace and line endings. Mutated ones break a single
thing, and must then be refused, never mis-read.

Examples are few (the suite runs on two shared cores) and drawn from a fixed
seed, so a run repeats; ``SHAPEMESH_THOROUGH=1`` draws fresh ones, ten times
as many.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shapemesh.errors import ShapemeshError
from shapemesh.geometry.align import kabsch
from shapemesh.geometry.features import compute_features, feature_layout
from shapemesh.integrate.api import integrate
from shapemesh.mesh.grid import grid_faces
from shapemesh.mesh.obj import parse_obj
from shapemesh.mesh.topology import recognise_grid
from tests.conftest import random_rotation, smooth_grid

THOROUGH = bool(os.environ.get("SHAPEMESH_THOROUGH"))


def examples(n: int):
    return settings(max_examples=10 * n if THOROUGH else n, deadline=None, database=None, derandomize=not THOROUGH,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


SKIPPED = ["vt 0.5 0.5", "vn 0 0 1", "g shell", "o Mesh.001", "s off", "usemtl steel", "mtllib a.mtl", "l 1 2",
           "# exported by a modeller", "#", "", "   ", "\t"]


@st.composite
def grid_obj(draw, max_n: int = 6):
    """A grid OBJ as a modeller might write it; returns (text, n, V in file order, faces as 0-based lists)."""
    n = draw(st.integers(1, max_n))
    nv = (n + 1) ** 2
    # file_of[c]: the file's (0-based) index of canonical vertex c
    file_of = np.array(draw(st.permutations(range(nv))))
    z = draw(st.lists(st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=True), min_size=nv, max_size=nv))
    i, j = np.divmod(np.arange(nv), n + 1)
    G = np.stack([j.astype(float), i.astype(float), np.array(z)], axis=1)  # canonical coordinates
    V = np.empty_like(G)
    V[file_of] = G
    faces = []
    for f in file_of[grid_faces(n)].tolist():
        r = draw(st.integers(0, 3))
        f = f[r:] + f[:r]
        faces.append(f[::-1] if draw(st.booleans()) else f)
    faces = draw(st.permutations(faces))
    sep = draw(st.sampled_from([" ", "  ", "\t", " \t "]))

    def corner(k: int) -> str:
        ref = draw(st.sampled_from(["pos", "neg"]))
        s = str(k + 1) if ref == "pos" else str(k - nv)  # all vertices come first: -1 is the last one
        return s + draw(st.sampled_from(["", "/1", "//1", "/1/1", "/"]))

    lines = [sep.join(["v", repr(x), repr(y), repr(zz)]) for x, y, zz in V.tolist()]
    lines += [sep.join(["f", *map(corner, f)]) + draw(st.sampled_from(["", " # a face"])) for f in faces]
    for _ in range(draw(st.integers(0, 6))):  # skipped statements anywhere
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(SKIPPED)))
    text = draw(st.sampled_from(["\n", "\r\n"])).join(lines) + "\n"
    return text, n, V, faces, G


def symmetries(A: np.ndarray):
    """The 8 images of an (m, m, ...) array under the symmetries of the square."""
    for B in (A, np.swapaxes(A, 0, 1)):
        for k in range(4):
            yield np.rot90(B, k, axes=(0, 1))


def edges(f) -> frozenset:
    return frozenset(frozenset((int(f[k]), int(f[(k + 1) % len(f)]))) for k in range(len(f)))


def check_grid_map(g, F: np.ndarray, nv: int) -> None:
    """A recognised grid must be one: every input face is a canonical grid face, sides included."""
    assert sorted(g.perm.tolist()) == list(range(nv))
    canon = {edges(f) for f in grid_faces(g.size).tolist()}
    inv = g.inverse
    for f in F:
        assert edges(inv[f]) in canon, f"face {f.tolist()} is not a grid face under the map"


@pytest.mark.slow
@examples(40)
@given(grid_obj())
def test_reader_reads_what_was_written(case):
    text, n, V, faces, _ = case
    m = parse_obj(text.encode())
    assert np.array_equal(m.V, V)  # repr() round-trips exactly
    assert [f.tolist() for f in m.faces] == faces


@examples(40)
@given(grid_obj())
def test_any_numbering_and_winding_is_recognised(case):
    text, n, V, faces, G = case
    m = parse_obj(text)
    F = m.quads()
    g = recognise_grid(F, len(V))
    assert g.n == n
    check_grid_map(g, F, len(V))
    # The map is the grid's own, up to a symmetry of the square: positions say so.
    A = g.to_canonical(V).reshape(n + 1, n + 1, 3)
    assert any(np.array_equal(A, S) for S in symmetries(G.reshape(n + 1, n + 1, 3)))
    # The documented rule: (0, 0) is the lowest-indexed corner, row 0 runs toward its lower neighbour.
    corners = [c for c in range(len(V)) if (F == c).sum() == 1]
    assert g.perm[0] == min(corners)
    assert g.perm[1] == min(g.row(0)[1], g.column(0)[1])


@examples(15)
@given(st.integers(1, 6), st.data())
def test_canonical_numbering_maps_to_itself(n, data):
    F = grid_faces(n).astype(np.int64)
    for k in range(len(F)):  # any winding and starting corner
        F[k] = np.roll(F[k], data.draw(st.integers(0, 3)))
        if data.draw(st.booleans()):
            F[k] = F[k][::-1]
    assert np.array_equal(recognise_grid(F, (n + 1) ** 2).perm, np.arange((n + 1) ** 2))


MUTATIONS = ["bowtie", "drop", "duplicate", "retarget", "rectangle", "swap_vertices_of_two_faces", "extra_face"]


@examples(60)
@given(grid_obj(max_n=5), st.sampled_from(MUTATIONS), st.data())
def test_a_broken_grid_is_refused_never_misread(case, mutation, data):
    """One thing broken: recognition refuses it, or (where the mesh is still a grid) maps it correctly."""
    text, n, V, faces, _ = case
    F = np.array(faces, dtype=np.int64)
    nv = len(V)
    k = data.draw(st.integers(0, len(F) - 1))
    if mutation == "bowtie":          # two corners of a face swapped: same vertices, other sides
        F[k, [1, 2]] = F[k, [2, 1]]
    elif mutation == "drop":
        F = np.delete(F, k, axis=0)
    elif mutation == "duplicate":
        F = np.vstack([F, F[k][::-1]])
    elif mutation == "retarget":      # one corner points at another vertex
        F[k, data.draw(st.integers(0, 3))] = data.draw(st.integers(0, nv - 1))
    elif mutation == "rectangle":     # an n x (n+1) grid: a grid, recognised as one
        m = n + 1
        idx = np.arange((n + 1) * (m + 1)).reshape(n + 1, m + 1)
        F = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4)
        nv = (n + 1) * (m + 1)
    elif mutation == "swap_vertices_of_two_faces" and len(F) > 1:
        k2 = (k + 1) % len(F)
        F[k, 0], F[k2, 0] = F[k2, 0], F[k, 0]
    elif mutation == "extra_face":
        F = np.vstack([F, F[k][[0, 2, 1, 3]]])
    try:
        g = recognise_grid(F, nv)
    except ShapemeshError:
        return
    check_grid_map(g, F, nv)
    assert len(F) == g.shape[0] * g.shape[1]


@examples(12)
@given(st.integers(2, 7), st.integers(0, 10_000), st.floats(0.05, 0.6), st.floats(0.01, 100), st.booleans())
def test_featurize_then_gn_gives_the_mesh_back(n, seed, amp, scale, renumber):
    """Consistent (float64) features integrate back to the mesh, up to a rigid motion, to ~1e-9 of its size."""
    rng = np.random.default_rng(seed)
    V = smooth_grid(n, seed=seed, amp=amp) * scale @ random_rotation(rng).T + rng.normal(size=3) * 10 * scale
    F = grid_faces(n)
    size = n
    if renumber:  # a file's own numbering: a non-canonical layout, integrated as any mesh is
        perm = rng.permutation(len(V))
        U = np.empty_like(V)
        U[perm] = V
        V, F, size = U, perm[F], 0
    layout = feature_layout(F)
    X = compute_features(V, layout)
    r = integrate(X, layout, len(V), method="gn", size=size, align="grid" if size else "pca")
    W = kabsch(r.V[0], V)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    assert np.abs(W - V).max() < 1e-9 * diag
    assert np.allclose(compute_features(r.V[0], layout), X, rtol=0, atol=1e-9 * diag)


@pytest.mark.parametrize("text, line", [
    ("v 0 0 0\n\n\n# c\nv 1 x 0\n", 5),
    ("v 0 0 0\r\nv 1 0 0\r\nv 1 x 0\r\n", 3),
    ("\ufeffv 0 0 0\nv 1 x 0\n", 2),
    ("v 0 0 0\nv 1 0 0\x0cv 2 0 0\nv 1 x 0\n", 3),  # a form feed is not a line break in OBJ
])
def test_line_numbers_are_an_editors(text, line):
    with pytest.raises(ShapemeshError, match=f"^<obj>:{line}: "):
        parse_obj(text)
