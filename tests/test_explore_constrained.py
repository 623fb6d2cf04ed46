"""explore -k: feasible alternatives around a constrained design (tangent and learned bases).

The math: tangent directions keep the linearised constraints to round-off, are orthonormal and hold no free
motion; every output meets every hard kind to constrain's tolerance; the result does not depend on the file's
numbering nor on a move that keeps the vertical; the CLI writes what it says and refuses bad input in one line.
"""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.app.shape import solve
from shapemesh.cli import app
from shapemesh.constrain.distortion import mesh_edges
from shapemesh.constrain.explore import (explore_design, face_planes, fixed_rows, free_map, motion_fields, reduced_rows,
                                         tangent_space)
from shapemesh.constrain.pipeline import residuals_by_kind
from shapemesh.mesh.grid import flat_grid, grid_faces
from shapemesh.mesh.obj import write_obj
from shapemesh.mesh.topology import recognise_grid
from tests.conftest import smooth_grid

runner = CliRunner()
N = 5  # 5 x 5 quads: small enough for many projections on two shared cores


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def design(seed=0):
    V = 2.0 * smooth_grid(N, seed=seed, amp=0.25)
    V[:, 2] += 0.6 * (1 - V[:, 0] ** 2) * (1 - V[:, 1] ** 2) / 2  # a crown
    F = grid_faces(N).astype(np.int64)
    return V, F, recognise_grid(F, len(V), V)


def corners(g):
    m = N
    return [int(g.perm[c]) for c in (0, m, m * (m + 1), m * (m + 1) + m)]


def documents(V, g):
    c = corners(g)
    row0 = [int(i) for i in g.row(0)]
    return {
        "points": [{"kind": "point", "vertices": c}],
        "plane": [{"kind": "point", "vertices": c[2:]}, {"kind": "plane", "vertices": row0, "axis": "z",
                                                         "offset": float(V[row0, 2].mean())}],
        "planar": [{"kind": "point", "vertices": c}, {"kind": "planar", "faces": "all"}],
        "edge-length": [{"kind": "point", "vertices": c}, {"kind": "edge-length", "min": 0.97, "max": 1.03,
                                                          "relative": True}],
        "on-curve": [{"kind": "on-curve", "row": 0}, {"kind": "point", "vertices": c[2:]}],
        "boundary": [{"kind": "boundary"}],
        "mirror": [{"kind": "mirror", "axis": "x", "offset": 0.0}, {"kind": "point", "vertices": c[:1]}],
    }


def start(kind, seed=0):
    """A design the kind's constraints change only a little."""
    V, F, g = design(seed)
    if kind == "planar":  # near a translational surface (planar quads), so the design needs no large change
        V[:, 2] = 0.3 * V[:, 0] ** 2 + 0.2 * V[:, 1] ** 2 + 0.1 * (V[:, 2] - V[:, 2].mean())
    if kind == "plane":  # row 0 level already, up to a little noise
        r0 = g.row(0)
        V[r0, 2] = V[r0, 2].mean() + 0.01 * np.sin(np.arange(len(r0)))
    if kind == "mirror":  # a mirror-symmetric start, so the design needs no large change
        V = 0.5 * (V + V[mirror_partner()] * [-1, 1, 1])
    return V, F, g


def centred(kind, seed=0):
    V, F, g = start(kind, seed)
    doc = {"version": 1, "constraints": documents(V, g)[kind]}
    c = solve(V, F, doc, method="project", grid=g)
    # Every hard kind met, the shape not crushed (a fold may turn beyond the verdict's 20 degrees).
    assert c.status in ("met", "distorted") and c.report["distortion"]["stretch"] < 1.5, kind
    return V, F, g, c


def mirror_partner():
    """Each vertex's mirror image in x = 0 on the flat grid the designs are bent from."""
    P = flat_grid(N)
    return np.argmin(np.linalg.norm(P[:, None] * [-1, 1, 1] - P[None], axis=2), axis=1)


KINDS = ["points", "plane", "planar", "edge-length", "on-curve", "boundary", "mirror"]


@pytest.mark.parametrize("kind", KINDS)
def test_tangent_directions_keep_the_linearised_constraints_and_are_orthonormal(kind):
    V, F, g, c = centred(kind)
    x0, des = c.V, c.design
    ts = tangent_space(x0, F, des, g, 6, motion="rigid")
    D = ts.directions.reshape(len(ts.directions), -1)
    assert np.abs(D @ D.T - np.eye(len(D))).max() < 1e-12
    assert np.all(np.diff(ts.eigenvalues) >= -1e-12)
    E = mesh_edges(F)
    L = float(np.linalg.norm(x0[E[:, 0]] - x0[E[:, 1]], axis=1).mean())
    # Points and planes: each constrained vertex moves only along its planes.
    for it in des.linear.items:
        n = np.eye(3) if it["kind"] == "point" else np.atleast_2d(it["plane"][0])
        assert np.abs(ts.directions[:, it["vertex"]] @ n.T).max() < 1e-12
    # Every other row, with the planar faces' normals and offsets free: J_x d + J_a a = 0 for the best a.
    fixed = fixed_rows(des, x0, L)
    aux, origin = face_planes(fixed, x0)
    _, Jx, Ja = fixed.rows(x0, aux, L, origin=origin)
    Jx, Ja = Jx.toarray(), Ja.toarray()
    for d in D:
        r = Jx @ d
        if Ja.shape[1]:
            a = np.linalg.lstsq(Ja, -r, rcond=None)[0]
            r = r + Ja @ a
        assert np.abs(r).max(initial=0.0) <= 1e-12 * max(1.0, np.abs(Jx).max(initial=0.0)), kind
    # The reduced rows the null space came from see the same: G d = 0.
    G = reduced_rows(des, x0, L)
    assert np.abs(G @ D.T).max(initial=0.0) < 1e-12 * max(1.0, np.abs(G).max(initial=1.0))


def test_free_motions_are_taken_out_of_the_tangent_space():
    """Planar faces alone: every rigid motion keeps them, so 6 motions lie in the null space and are removed;
    the directions are orthogonal to them. Held corners: no motion is free, none removed."""
    V, F, g = design()
    c = solve(V, F, {"version": 1, "constraints": [{"kind": "planar", "faces": "all"}]}, method="project", grid=g)
    ts = tangent_space(c.V, F, c.design, g, 5, motion="rigid")
    assert ts.removed_motions == 6
    B = motion_fields(c.V, "rigid", np.array([0, 0, 1.0]))
    assert np.abs(ts.directions.reshape(5, -1) @ B).max() < 1e-9 * np.abs(B).max()
    assert tangent_space(c.V, F, c.design, g, 5, motion="translation").removed_motions == 3
    c2 = solve(V, F, {"version": 1, "constraints": [{"kind": "point", "vertices": corners(g)}]}, method="project",
               grid=g)
    assert tangent_space(c2.V, F, c2.design, g, 3, motion="rigid").removed_motions == 0


def test_the_free_basis_is_orthonormal():
    V, F, g, c = centred("plane")
    T = free_map(c.design, len(V)).toarray()
    assert np.abs(T.T @ T - np.eye(T.shape[1])).max() < 1e-14


@pytest.mark.parametrize("kind", KINDS)
def test_every_alternative_meets_every_kind(kind):
    V, F, g, c = centred(kind)
    a = explore_design(V, c.V, F, c.design, g, basis="tangent", k=4, seed=1, per_step=3, motion="rigid",
                       max_fold=None)
    assert len(a.V) == 4 and a.summary["feasible"] >= 4
    for W, rep in zip(a.V, a.reports):
        res, worst = residuals_by_kind(c.design, W, F)
        assert worst is None, (kind, worst)
        assert rep["met"] and set(res) == set(c.design.kinds)
        assert rep["change"]["stretch"] <= 1.25 + 1e-12 or a.summary["max_stretch"] is None
    # They are spread: no two the same, none the design.
    assert a.summary["diversity"] > 1e-3
    assert min(r["distance_from_design"] for r in a.reports) > 1e-4


def test_farthest_points_spread_more_than_one_line():
    """The choice's diversity beats taking K candidates in their seeded order."""
    from shapemesh.constrain.explore import Projector, pairwise_distance, tangent_candidates

    V, F, g, c = centred("points")
    ts = tangent_space(c.V, F, c.design, g, 8, motion="rigid")
    cand = tangent_candidates(c.V, F, ts, np.random.default_rng(0), per_step=6)
    W, _ = Projector(c.V, F, c.design, g).project(cand.Y)
    diag = float(np.linalg.norm(c.V.max(0) - c.V.min(0)))
    a = explore_design(V, c.V, F, c.design, g, basis="tangent", k=6, seed=0, per_step=6, motion="rigid")
    first = pairwise_distance(W[:6], diag)
    assert a.summary["diversity"] > first[np.triu_indices(6, 1)].mean()


def test_same_seed_same_alternatives_other_seed_others():
    V, F, g, c = centred("points")
    kw = dict(basis="tangent", k=3, per_step=3, motion="rigid")
    a = explore_design(V, c.V, F, c.design, g, seed=4, **kw)
    b = explore_design(V, c.V, F, c.design, g, seed=4, **kw)
    d = explore_design(V, c.V, F, c.design, g, seed=5, **kw)
    assert np.array_equal(a.V, b.V) and not np.allclose(a.V, d.V)


@pytest.mark.parametrize("kind", ["plane", "planar"])
def test_invariant_to_numbering_and_a_move_that_keeps_the_vertical(kind):
    """The design renumbered, turned about z and moved, its constraints mapped: the same alternatives, mapped."""
    V, F, g = start(kind, seed=2)
    doc = documents(V, g)[kind]
    a_c = solve(V, F, {"version": 1, "constraints": doc}, method="project", grid=g)
    a = explore_design(V, a_c.V, F, a_c.design, g, basis="tangent", k=4, seed=0, per_step=3, motion="rigid")
    rng = np.random.default_rng(7)
    perm = rng.permutation(len(V))
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    t = np.array([12.0, -3.0, 2.5])
    U = np.empty_like(V)
    U[perm] = V @ R.T + t
    FU = perm[F]
    mapped = []
    for e in doc:
        e = dict(e)
        if "vertices" in e:
            e["vertices"] = [int(perm[i]) for i in e["vertices"]]
        if e.get("axis") == "z":
            e["offset"] = e["offset"] + t[2]
        mapped.append(e)
    gu = recognise_grid(FU, len(U), U)
    b_c = solve(U, FU, {"version": 1, "constraints": mapped}, method="project", grid=gu)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    # constrain's own projection stops at its tolerance (1e-7 of the cost): its centres agree to that.
    assert np.abs(b_c.V[perm] - (a_c.V @ R.T + t)).max() < 1e-4 * diag
    # Around the same centre, mapped, exploration gives the same alternatives to round-off.
    x0 = np.empty_like(a_c.V)
    x0[perm] = a_c.V @ R.T + t
    b = explore_design(U, x0, FU, b_c.design, gu, basis="tangent", k=4, seed=0, per_step=3, motion="rigid")
    assert np.abs(b.V[:, perm] - (a.V @ R.T + t)).max() < 1e-6 * diag
    assert np.isclose(a.summary["diversity"], b.summary["diversity"], rtol=1e-6)


def test_learned_bases_give_exact_alternatives(tiny_models, tiny_dataset):
    """A 4x4 model's decoded steps, projected: every alternative meets the corners and the planar faces."""
    from shapemesh.nn.checkpoint import load_model

    ae = load_model(tiny_models[1])
    V = 2.0 * smooth_grid(4, seed=1, amp=0.2)
    F = grid_faces(4).astype(np.int64)
    g = recognise_grid(F, len(V), V)
    cs = [int(g.perm[i]) for i in (0, 4, 20, 24)]
    c = solve(V, F, {"version": 1, "constraints": [{"kind": "point", "vertices": cs},
                                                   {"kind": "planar", "faces": "all"}]}, method="project", grid=g)
    for basis in ("data", "jacobian"):
        a = explore_design(V, c.V, F, c.design, g, basis=basis, k=3, seed=0, directions=3, per_step=3, model=ae,
                           motion="rigid", max_stretch=None)
        assert len(a.V) == 3
        for W in a.V:
            assert residuals_by_kind(c.design, W, F)[1] is None
            assert np.abs(W[cs] - c.V[cs]).max() == 0.0  # held points are held to the last bit


# -- the command ------------------------------------------------------------------------------------------


@pytest.mark.slow  # draws the picture (matplotlib), about 15 s on two shared cores
def test_cli_writes_k_alternatives_their_reports_and_a_picture(tmp_path):
    from tests.conftest import picture

    V, F, g = start("planar")
    write_obj(tmp_path / "d.obj", V, F)
    r = run("explore", tmp_path / "d.obj", "--hold", "corners", "--planar", "-k", 3, "--candidates", 8, "--seed",
            2, "-o", tmp_path / "ex")
    assert r.exit_code == 0, r.output
    assert "wrote 3 alternatives (tangent)" in r.output
    names = sorted(p.name for p in (tmp_path / "ex").iterdir())
    assert names == ["alt_01.obj", "alt_02.obj", "alt_03.obj", "design.obj", "explore.json", "explore.png"]
    info = json.loads((tmp_path / "ex" / "explore.json").read_text())
    assert info["basis"] == "tangent" and info["files"] == names[:3] and len(info["alternatives"]) == 3
    for rep in info["alternatives"]:
        assert rep["met"] and rep["residuals"]["planar"]["max_over_mean_edge"] < 1e-9
        assert {"distortion", "change", "roughness", "distance_from_design"} <= set(rep)
    assert info["constraints_document"]["constraints"][1]["kind"] == "planar"
    picture(tmp_path / "ex" / "explore.png")
    # Again into the same folder: its own files are overwritten, the same seed the same meshes.
    before = (tmp_path / "ex" / "alt_02.obj").read_bytes()
    r = run("explore", tmp_path / "d.obj", "--hold", "corners", "--planar", "-k", 3, "--candidates", 8, "--seed",
            2, "-o", tmp_path / "ex")
    assert r.exit_code == 0 and (tmp_path / "ex" / "alt_02.obj").read_bytes() == before


def test_cli_constraints_file_and_basis_tangent_alone(tmp_path):
    V, F, g = design()
    write_obj(tmp_path / "d.obj", V, F)
    (tmp_path / "c.json").write_text(json.dumps({"version": 1, "constraints": [
        {"kind": "point", "corners": True}, {"kind": "on-curve", "row": 0}]}))
    r = run("explore", tmp_path / "d.obj", "--constraints", tmp_path / "c.json", "-k", 2, "--candidates", 4,
            "-o", tmp_path / "a")
    assert r.exit_code == 0, r.output
    info = json.loads((tmp_path / "a" / "explore.json").read_text())
    assert all(rep["residuals"]["on-curve"]["met"] for rep in info["alternatives"])
    r = run("explore", tmp_path / "d.obj", "--basis", "tangent", "-k", 2, "--candidates", 4, "-o", tmp_path / "b")
    assert r.exit_code == 0, r.output  # no constraints: free motions aside, anything goes


@pytest.mark.parametrize("args,message,code", [
    (["-k", "0"], "k must be at least 1", 2),
    (["-k", "4", "--candidates", "2"], "candidates must be at least k = 4", 2),
    (["--hold", "corners", "--basis", "sideways"], "basis must be one of data, jacobian, tangent", 2),
    (["--hold", "corners", "--max-stretch", "0.5"], "max-stretch must be a number >= 1", 2),
    (["--basis", "tangent", "--model", "m.pt"], "--basis tangent uses no model", 2),
    (["--hold", "99"], "out of range", 2),
    (["--fix-point", "0=0,0,0", "--fix-point", "0=0,0,1"], "contradictory", 2),
    (["--edge-length", "0.01..0.02", "--hold", "corners"], "infeasible", 3),
])
def test_cli_bad_input_is_one_line(tmp_path, args, message, code):
    V, F, g = design()
    write_obj(tmp_path / "d.obj", V, F)
    (tmp_path / "m.pt").write_bytes(b"x")
    r = run("explore", tmp_path / "d.obj", *[a.replace("m.pt", str(tmp_path / "m.pt")) for a in args], "-o",
            tmp_path / "ex")
    assert r.exit_code == code, r.output
    assert message in r.output and "Traceback" not in r.output


def test_a_tangent_step_stretches_exactly_by_its_size():
    """The straight step x0 + t d reaches the stretch s on some edge and no edge beyond it (closed form)."""
    from shapemesh.constrain.explore import step_to_stretch

    V, F, g = design()
    rng = np.random.default_rng(0)
    D = rng.standard_normal((5, len(V), 3))
    s = np.array([1.02, 1.05, 1.1, 1.2, 1.5])
    t = step_to_stretch(V, F, D, s)
    E = mesh_edges(F)
    for Dn, tn, sn in zip(D, t, s):
        for tt, top in ((tn, sn), (0.999 * tn, None)):
            W = V + tt * Dn
            r = np.linalg.norm(W[E[:, 1]] - W[E[:, 0]], axis=1) / np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
            worst = np.maximum(r, 1 / r).max()
            assert np.isclose(worst, top, rtol=1e-12) if top is not None else worst < sn
