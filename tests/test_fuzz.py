"""Fuzzing the OBJ reader and grid recognition: a damaged file is refused, it never crashes.

Thousands of OBJ texts, each a valid grid export (generated, or one of the Rhino
exports in tests/data) with one to three random mutations: flipped bits,
truncation, lines duplicated, deleted or swapped, random tokens inserted or
substituted (huge numbers, nan, inf, unicode digits and separators, a byte-order
mark, NUL, index forms), indices dropped. Each goes through what ``featurize``
and ``info`` do with an OBJ: read it, take its quads, check the mesh, recognise
the grid, compute features. Every step must succeed or raise ShapemeshError;
anything else is a crash. Seeded: a run repeats.

``benchmarks/bench_fuzz.py`` runs the same at larger counts.
"""

from __future__ import annotations

import random
import traceback
from collections import Counter

import numpy as np
import pytest

from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import parse_obj
from tests.conftest import DATA

TOKENS = ["0", "-0", "1", "-1", "2", "-2", "25", "-25", "1e400", "-1e400", "1e308", "4.9e-324", "nan", "NaN", "inf",
          "-inf", "9" * 30, "-" + "9" * 30, str(2 ** 63), str(-2 ** 63), "1/", "//", "/1", "1//1", "1/2/3/4", "/",
          "f", "v", "vt", "vn", "#", "é", "\u2028", "\u00a0", "\ufeff", "１", "٣", "\x00", "\x0c", "\x1c", "𝟘", "0x10",
          "1_0", "+1", "--1", "1.5.2", "1e", ".", "", " ", "\t", "\r", "\\", "v 0 0 0", "f 1 2 3 4", "f 1 1 1 1"]


def grid_text(rng: random.Random, n: int) -> str:
    """A valid n x n grid export: shuffled numbering, faces rotated and reversed, mixed index forms."""
    nv = (n + 1) ** 2
    file_of = list(range(nv))
    rng.shuffle(file_of)
    V = [None] * nv
    for c, k in enumerate(file_of):
        i, j = divmod(c, n + 1)
        V[k] = (j / n, i / n, 0.3 * rng.random())
    lines = ["# generated grid"] + [f"v {x!r} {y!r} {z!r}" for x, y, z in V]
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            f = [file_of[c] for c in (a, a + 1, a + n + 2, a + n + 1)]
            r = rng.randrange(4)
            f = f[r:] + f[:r]
            if rng.random() < 0.5:
                f = f[::-1]
            forms = ["{}", "{}/1", "{}//1", "{}/1/1"]
            lines.append("f " + " ".join(rng.choice(forms).format(k + 1 if rng.random() < 0.7 else k - nv)
                                         for k in f))
    return "\n".join(lines) + "\n"


def mutate(rng: random.Random, data: bytes) -> bytes:
    """One to three random mutations of an OBJ file's bytes."""
    for _ in range(rng.randint(1, 3)):
        lines = data.split(b"\n")
        op = rng.randrange(10)
        if op == 0 and data:                          # flip one bit
            i = rng.randrange(len(data))
            data = data[:i] + bytes([data[i] ^ (1 << rng.randrange(8))]) + data[i + 1:]
        elif op == 1:                                 # truncate
            data = data[:rng.randrange(len(data) + 1)]
        elif op == 2:                                 # duplicate a line
            i = rng.randrange(len(lines))
            lines.insert(i, lines[i])
            data = b"\n".join(lines)
        elif op == 3 and len(lines) > 1:              # delete a line
            del lines[rng.randrange(len(lines))]
            data = b"\n".join(lines)
        elif op == 4:                                 # swap two lines
            i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
        elif op in (5, 6):                            # insert or substitute a random token
            i = rng.randrange(len(lines))
            toks = lines[i].split(b" ")
            t = rng.choice(TOKENS).encode()
            j = rng.randrange(len(toks))
            if op == 5:
                toks.insert(j + 1, t)
            else:
                toks[j] = t
            lines[i] = b" ".join(toks)
            data = b"\n".join(lines)
        elif op == 7:                                 # drop an index (or a coordinate)
            i = rng.randrange(len(lines))
            toks = lines[i].split(b" ")
            if len(toks) > 1:
                del toks[rng.randrange(1, len(toks))]
            lines[i] = b" ".join(toks)
            data = b"\n".join(lines)
        elif op == 8:                                 # a number made huge, tiny, or not a number
            i = rng.randrange(len(lines))
            toks = lines[i].split(b" ")
            if len(toks) > 1:
                toks[rng.randrange(1, len(toks))] = rng.choice([b"1e400", b"-1e309", b"nan", b"1e-400", b"9" * 400,
                                                                 str(rng.randint(-10 ** 6, 10 ** 6)).encode()])
            lines[i] = b" ".join(toks)
            data = b"\n".join(lines)
        else:                                         # random bytes somewhere (UTF-8 or not)
            i = rng.randrange(len(data) + 1)
            junk = rng.choice([bytes(rng.randrange(256) for _ in range(rng.randint(1, 4))),
                               rng.choice(TOKENS).encode(), b"\xef\xbb\xbf", b"\r", b"\x00"])
            data = data[:i] + junk + data[i:]
    return data


def pipeline(data: bytes) -> str:
    """What featurize and info do with an OBJ; returns how far it got (or raises what is not ours)."""
    from shapemesh.geometry.features import feature_layout, mesh_features
    from shapemesh.mesh.quad import check_faces_not_collapsed
    from shapemesh.mesh.topology import check_quad_mesh, recognise_grid

    try:
        mesh = parse_obj(data, "fuzz.obj")
    except ShapemeshError:
        return "refused by the reader"
    try:
        F = check_quad_mesh(mesh.quads(), len(mesh.V))
        check_faces_not_collapsed(mesh.V, F, "fuzz.obj")
        mesh_features(mesh.V, feature_layout(F), "fuzz.obj")
    except ShapemeshError:
        return "read, refused as a quad mesh"
    try:
        recognise_grid(F, len(mesh.V))
    except ShapemeshError:
        return "quad mesh, not a grid"
    return "grid"


def fuzz(count: int, seed: int = 0, real_share: float = 0.1):
    """Run ``count`` mutated files; returns (Counter of outcomes, list of (exception, traceback, data))."""
    rng = random.Random(seed)
    real = [(DATA / name).read_bytes() for name in ("hypar.obj", "quadmesh.obj")]
    outcomes, crashes = Counter(), []
    for _ in range(count):
        base = rng.choice(real) if rng.random() < real_share else grid_text(rng, rng.randint(1, 5)).encode()
        data = mutate(rng, base)
        try:
            # A numpy warning would print a message that is not ours (underflow is harmless and silent).
            with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):
                outcomes[pipeline(data)] += 1
        except Exception as e:  # noqa: BLE001: anything but ShapemeshError is what we are looking for
            outcomes["crash"] += 1
            crashes.append((f"{type(e).__name__}: {e}", traceback.format_exc(), data))
    return outcomes, crashes


@pytest.mark.slow
def test_fuzzed_obj_files_are_read_or_refused():
    outcomes, crashes = fuzz(3000, seed=1)
    assert not crashes, "\n\n".join(f"{e}\n{tb}\ninput: {data[:400]!r}" for e, tb, data in crashes[:3])
    assert sum(outcomes.values()) == 3000
    # The mutations must reach every stage, or the test proves little.
    assert all(outcomes[k] > 30 for k in ("refused by the reader", "read, refused as a quad mesh",
                                          "quad mesh, not a grid", "grid")), outcomes


def test_read_obj_agrees_with_parse_obj(tmp_path):
    """The fuzzing above parses bytes (no file per case, for speed); read_obj on a file does the same."""
    from shapemesh.mesh.obj import read_obj

    rng = random.Random(2)
    p = tmp_path / "fuzz.obj"
    for _ in range(200):
        data = mutate(rng, grid_text(rng, rng.randint(1, 4)).encode())
        p.write_bytes(data)
        results = []
        for read in (lambda: read_obj(p), lambda: parse_obj(data, str(p))):
            try:
                m = read()
                results.append((m.V.tobytes(), [f.tolist() for f in m.faces]))
            except ShapemeshError as e:
                results.append(str(e))
        assert results[0] == results[1]
