"""constrain: exact constraints, rigid motions free, distortion measured, invariant to numbering and frame."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from shapemesh.app.constraint_flags import flags_to_constraints
from shapemesh.cli import app
from shapemesh.constrain import Constraints, constrain_mesh, distortion, fit_motion, linear_constraints, project
from shapemesh.constrain.document import Plane, Point, Selection
from shapemesh.constrain.distortion import bending_energy, mesh_edges
from shapemesh.constrain.rigid import rotation
from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.mesh.grid import flat_grid, grid_faces, line_triples, row_vertices
from shapemesh.mesh.obj import read_obj, write_obj
from shapemesh.mesh.quad import load_quad_mesh
from shapemesh.mesh.topology import recognise_grid
from shapemesh.nn.checkpoint import load_model
from tests.conftest import DATA, picture, random_rotation, smooth_grid

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def diagonal(V):
    return float(np.linalg.norm(V.max(0) - V.min(0)))


def edge_ratios(A, B, F):
    E = mesh_edges(F)
    return np.linalg.norm(B[E[:, 1]] - B[E[:, 0]], axis=1) / np.linalg.norm(A[E[:, 1]] - A[E[:, 0]], axis=1)


def user_copy(V, F, seed, scale=5.0):
    """The same mesh renumbered, rotated, scaled and moved: (U, FU, perm) with U[perm[v]] the image of V[v]."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    U = np.empty_like(V)
    U[perm] = scale * V @ random_rotation(rng).T + [30, -10, 4]
    return U, perm[F], perm


# -- the constraint set ------------------------------------------------------------


def test_contradictions_and_ranges():
    C = Constraints().add_point(3, [0, 0, 0], "a").add(np.array([3, 4]), [True, False, False], [1, 0, 0],
                                                         "plane", "b")
    with pytest.raises(ShapemeshError, match="contradictory constraints: vertex 3 x is fixed to 0 by 'a' and to 1"):
        C.check(25)
    C = Constraints().add_plane(2, [1, 1, 0], 0, "p").add_plane(2, [-2, -2, 0], 1, "q")
    with pytest.raises(ShapemeshError, match="vertex 2 is on two parallel planes 0.353553 apart, by 'p' and 'q'"):
        C.check(25)
    with pytest.raises(ShapemeshError, match="vertex 30 is out of range"):
        Constraints().add_point(30, [0, 0, 0], "a").check(25)
    # Consistent repeats are fine: the same point twice, a point on a plane through it.
    Constraints().add_point(1, [1, 2, 3], "a").add_point(1, [1, 2, 3], "b").add_plane(1, [0, 0, 2], 6, "c").check(4)


def test_linear_constraints_from_typed_points_and_planes():
    """Typed entries become rows on the mesh: a point at a target, one moved from where it is, a plane on a row."""
    V, F = smooth_grid(4, seed=0), grid_faces(4)
    g = recognise_grid(F, len(V))
    C = linear_constraints(V, g, [Point(Selection(vertices=(12,)), at=(1.0, 2.0, 3.0), label="at"),
                                  Point(Selection(vertices=(7, 8)), move=(0.0, 0.0, 0.5), label="moved"),
                                  Plane(Selection(row=0), (0.0, 0.0, 2.0), 1.0, None, label="plane")])
    assert [it["label"] for it in C.items] == ["at", "moved", "moved"] + ["plane"] * 5
    assert np.array_equal(C.points[1], [[1, 2, 3], V[7] + [0, 0, 0.5], V[8] + [0, 0, 0.5]])
    assert np.array_equal(C.index[3:], g.row(0)) and len(C.planes) == 1
    n, d = C.planes[0]
    assert np.array_equal(n, [0, 0, 1]) and d == 0.5          # the normal made a unit, the offset with it
    held = linear_constraints(V, g, [Point(Selection(column=4), label="held")])
    assert np.array_equal(held.points[0], g.column(4)) and np.array_equal(held.points[1], V[g.column(4)])
    # errors name the selection's field (the CLI says the flag) or the entry
    with pytest.raises(ParameterError, match=r"^row 5 is out of range: the mesh has rows 0..4$") as e:
        linear_constraints(V, g, [Plane(Selection(row=5), (1.0, 0.0, 0.0), 0.0, "x", label="p")])
    assert e.value.param == "row"
    with pytest.raises(ParameterError, match="^column 9 is out of range"):
        linear_constraints(V, g, [Point(Selection(column=9), at=(0.0, 0.0, 0.0), label="q")])
    with pytest.raises(ShapemeshError, match=r"^m: vertex 25 is out of range \(the mesh has 25\)$"):
        linear_constraints(V, g, [Point(Selection(vertices=(25,)), move=(0.0, 0.0, 1.0), label="m")])
    with pytest.raises(ShapemeshError, match=r"^vertex 25 is out of range: the mesh has 25 vertices \(0..24\)$"):
        linear_constraints(V, g, [Point(Selection(vertices=(25,)), at=(0.0, 0.0, 1.0), label="a")])
    with pytest.raises(ParameterError, match="^items must select vertices, a row or a column"):
        linear_constraints(V, g, [Point(Selection(rows=(0, 1)), at=(0.0, 0.0, 1.0), label="r")])


def test_meet_and_free_directions():
    """meet() puts each vertex on its constraints; the free directions are orthonormal and in the planes."""
    rng = np.random.default_rng(0)
    V = rng.normal(size=(6, 3))
    C = (Constraints().add_plane([0, 1], [1, 2, -1], 0.5, "general").add_plane(1, [0, 1, 0], 0.3, "axis")
         .add_point(2, [1, 2, 3], "point").add_plane(3, [0, 0, 1], -1, "z"))
    W = C.meet(V)
    assert C.residual(W).max() < 1e-15
    assert W[3, 2] == -1.0 and np.array_equal(W[2], [1, 2, 3])     # axis rows: exact
    assert np.array_equal(W[4:], V[4:])
    rows, cols, vals = C.free_basis(len(V))
    T = np.zeros((18, cols.max() + 1))
    T[rows, cols] = vals
    assert np.allclose(T.T @ T, np.eye(T.shape[1]))
    assert T.shape[1] == 18 - 1 - 2 - 3 - 1                          # a plane fixes 1 direction, two 2, a point 3
    # Moving along a free direction keeps every row.
    for j in range(T.shape[1]):
        assert C.residual(W + 0.1 * T[:, j].reshape(6, 3)).max() < 1e-12


# -- the rigid motion and the projection ---------------------------------------------------------


def test_rigidly_reachable_constraints_give_a_rigid_motion():
    """Targets taken from a rigid motion of the mesh: the result is that motion, lengths kept to 1e-12."""
    n = 6
    V, F = smooth_grid(n, seed=1, amp=0.4), grid_faces(n)
    rng = np.random.default_rng(5)
    R, t = random_rotation(rng), np.array([3.0, -1.0, 2.0])
    moved = V @ R.T + t
    C = Constraints()
    for i in (0, n, (n + 1) ** 2 - 1):
        C.add_point(i, moved[i], f"p{i}")
    m = fit_motion(V, C)
    assert np.abs(m(V) - moved).max() < 1e-9
    r = constrain_mesh(V, F, None, C, motion="rigid")  # any rotation: not the upright default
    assert r.status == "met"
    assert np.abs(edge_ratios(V, r.V, F) - 1).max() < 1e-12
    assert np.abs(r.V - moved).max() < 1e-9
    assert abs(r.report["rigid_motion"]["rotation_degrees"]
               - np.degrees(np.arccos((np.trace(R) - 1) / 2))) < 1e-6


def test_projection_is_exact_and_a_no_op_when_already_met():
    n = 6
    V = smooth_grid(n, seed=2, amp=0.4)
    F = grid_faces(n)
    r0 = row_vertices(n, 0)
    C = Constraints().add_plane(r0, [0, 1, 0], V[r0, 1].mean() - 0.05, "y")
    C.add_point(n * (n + 1) + n, V[-1] + [0.05, 0.02, 0.1], "p")
    for kw in (dict(edges=0, folds=0), {}):  # the features alone; with the edge and fold terms (the default)
        P = project(V, F, C.check(len(V)), smooth=1.0, lines=line_triples(n), **kw)
        assert C.residual(P.V).max() == 0.0  # axis constraints: exact, not approximately
        assert P.feature_rms < (1e-2 if kw else 4e-2)
    Q = project(V, F, Constraints().add_point(5, V[5], "q"))
    assert np.abs(Q.V - V).max() < 1e-12


def test_smooth_projection_spreads_a_squeeze():
    """Corners squeezed together: without the smoothness term the corner quads take the change."""
    from shapemesh.constrain import roughness

    n = 4
    V = smooth_grid(n, seed=3, amp=0.3)
    last = (n + 1) ** 2 - 1
    C = Constraints().add_point(0, V[0] + [0.3, 0.3, 0], "a").add_point(last, V[last] - [0.3, 0.3, 0], "b")
    P = {s: project(V, grid_faces(n), C, smooth=s, lines=line_triples(n), edges=0, folds=0) for s in (0.0, 1.0)}
    assert all(C.residual(p.V).max() == 0 for p in P.values())
    assert roughness(P[1.0].V, n) < 0.8 * roughness(P[0.0].V, n)
    assert P[1.0].feature_rms > P[0.0].feature_rms       # the price: lengths and angles kept less closely


def test_edge_cases_every_vertex_fixed_no_freedom_in_z_and_no_constraints():
    n = 4
    V, F = smooth_grid(n, seed=4), grid_faces(n)
    target = V + 0.01 * np.random.default_rng(1).normal(size=V.shape)
    C = Constraints()
    for i, p in enumerate(target):
        C.add_point(i, p, f"p{i}")
    r = constrain_mesh(V, F, None, C)
    assert np.array_equal(r.V, target) and r.report["projection"]["iterations"] == 0
    assert r.report["distortion"]["edge_ratio_max"] > 1            # reported, against the input
    # Every vertex on z = 0: nothing free in z, the rest still fitted.
    r = constrain_mesh(V, F, None, Constraints().add_plane(np.arange(len(V)), [0, 0, 1], 0.0, "flat"))
    assert np.array_equal(r.V[:, 2], np.zeros(len(V))) and np.isfinite(r.V).all()
    # No constraints: the input back.
    r = constrain_mesh(V, F, None, Constraints())
    assert np.abs(r.V - V).max() < 1e-12 and r.status == "met"


# -- distortion ------------------------------------------------------------------------------


def test_distortion_is_blind_to_rigid_motions_and_sees_scale():
    n = 5
    V, F = smooth_grid(n, seed=6, amp=0.5), grid_faces(n)
    R = random_rotation(np.random.default_rng(2))
    d = distortion(V, V @ R.T + 7, F)
    assert abs(d["edge_ratio_min"] - 1) < 1e-12 and abs(d["edge_ratio_max"] - 1) < 1e-12
    assert d["dihedral_change_max_degrees"] < 1e-9 and d["feature_rms"] < 1e-12
    assert abs(d["bending_energy_after"] - d["bending_energy_before"]) < 1e-9 * d["bending_energy_before"]
    d = distortion(V, 2.0 * V, F)
    assert np.isclose(d["edge_ratio_min"], 2) and np.isclose(d["stretch"], 2)
    assert np.isclose(distortion(V, 2.0 * V, F, scale=2.0)["stretch"], 1)
    assert bending_energy(flat_grid(n), F) == 0.0
    assert np.isclose(bending_energy(3 * V, F), bending_energy(V, F))   # dimensionless


# -- the user's mesh: frame, numbering, the hypar cases of the issue ---------------------------


def _hypar():
    mesh, F = load_quad_mesh(DATA / "hypar.obj")
    return mesh.V, F, recognise_grid(F, len(mesh.V))


@pytest.mark.parametrize("kw", [dict(fix_point=["0=-10,0,3"]), dict(fix_plane=["x=1000"], row=0),
                                dict(fix_plane=["x=-1"], row=0)])
def test_hypar_constraints_a_motion_meets_give_that_motion(kw):
    """The issue's cases: a translation meets them, so edge lengths are kept (they were 0.12 to 422x)."""
    V, F, g = _hypar()
    r = constrain_mesh(V, F, None, flags_to_constraints(V, g, **kw))
    assert r.status == "met" and r.report["residual_max_over_diagonal"] == 0
    assert np.abs(edge_ratios(V, r.V, F) - 1).max() < 1e-6
    assert r.report["rigid_motion"]["rotation_degrees"] < 1e-6


def test_hypar_invariant_to_numbering_and_frame():
    """The same design renumbered and moved, with the constraints mapped: the same result, mapped."""
    V, F, g = _hypar()
    n = g.n
    corners = g.perm[[(n + 1) ** 2 - 1, (n + 1) ** 2 - 1 - n]]  # the last row's ends; row 0 goes on a plane
    mid = g.perm[(n // 2) * (n + 2)]
    C = Constraints()
    for c in corners:
        C.add_point(c, V[c], "corner")
    C.add_point(mid, V[mid] + [0, 0, 0.4], "crown")
    C.add_plane(g.row(0), [1, 0, 0], -0.2, "row 0")
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(V))
    t = np.array([100.0, -40.0, 7.0])
    # The default keeps the vertical: invariant to renumbering and to moves that keep it (turns about z);
    # with --motion rigid, to any rotation.
    for motion, R in (("upright", rotation(np.array([0, 0, 2.2]))), ("rigid", random_rotation(rng))):
        a = constrain_mesh(V, F, None, C, motion=motion)
        U = np.empty_like(V)
        U[perm] = V @ R.T + t
        b = constrain_mesh(U, perm[F], None, C.renumbered(perm).moved(1.0, R, t), motion=motion)
        assert np.abs(b.V[perm] - (a.V @ R.T + t)).max() < 1e-6 * diagonal(V)
        assert a.status == b.status
        assert np.isclose(a.report["distortion"]["stretch"], b.report["distortion"]["stretch"])
        assert np.isclose(a.report["distortion"]["fold_max_degrees"], b.report["distortion"]["fold_max_degrees"])


def test_latent_method_invariant_to_numbering_and_frame(tiny_models, tiny_dataset):
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[0]])[0]
    F = grid_faces(4)
    C = Constraints().add_point(24, V[24] + [0.1, -0.1, 0.2], "corner").add_plane(row_vertices(4, 0), [0, 1, 0],
                                                                                  V[0, 1] - 0.1, "row")
    a = constrain_mesh(V, F, ae, C, method="latent", motion="rigid")
    U, FU, perm = user_copy(V, F, seed=7, scale=1.0)
    rng = np.random.default_rng(7)
    rng.permutation(len(V))
    R = random_rotation(rng)
    b = constrain_mesh(U, FU, ae, C.renumbered(perm).moved(1.0, R, np.array([30, -10, 4])), method="latent",
                       motion="rigid")
    # float32 networks and L-BFGS stopping points: invariant to 1e-4 (the projection alone: 1e-6, above)
    assert np.abs(b.V[perm] - (a.V @ R.T + [30, -10, 4])).max() < 1e-4 * diagonal(V)


def test_keep_detail_starts_from_the_input_itself(tiny_models, tiny_dataset):
    """decode(l) + V_in - decode(l0) is V_in at l0: a constraint that already holds changes nothing, exactly.

    The thesis's search (keep_detail=False) returns the autoencoder's
    reconstruction instead, which differs from the input by its error.
    """
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[0]])[0]
    U, FU, perm = user_copy(V, grid_faces(4), seed=2, scale=3.0)
    C = Constraints().add_point(int(perm[0]), U[perm[0]], "already there")
    diag = diagonal(U)
    ours = constrain_mesh(U, FU, ae, C, method="latent")
    assert np.abs(ours.V_latent - U).max() < 1e-12 * diag
    assert np.abs(ours.V - U).max() < 1e-12 * diag
    thesis = constrain_mesh(U, FU, ae, C, method="latent", keep_detail=False, project_exactly=False, motion="none")
    assert np.abs(thesis.V_latent - U).max() > 1e-3 * diag
    assert thesis.status in ("approximate", "distorted")


def test_no_project_is_the_thesis_method(tiny_models, tiny_dataset):
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([0])[0]
    C = Constraints().add_point(0, V[0] + [0.3, 0, 0], "p")
    r = constrain_mesh(V, grid_faces(4), ae, C, method="latent", project_exactly=False, keep_detail=False,
                       weight=100, motion="none")
    assert "projection" not in r.report and np.array_equal(r.V, r.V_latent)
    assert r.report["latent"]["residual_max"] > 0


@pytest.mark.slow
def test_latent_search_does_not_import_dynamo(tiny_models, tiny_dataset):
    """torch.optim.LBFGS imports torch._dynamo on first use (seconds per CLI call); we use scipy's."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from shapemesh.constrain import Constraints, constrain_mesh\n"
            "from shapemesh.mesh.grid import grid_faces\n"
            "from shapemesh.nn.checkpoint import load_model\n"
            "from shapemesh.data.store import open_dataset\n"
            f"ae = load_model({str(tiny_models[1])!r})\n"
            f"ds = open_dataset({str(tiny_dataset)!r}); V = ds.vertices([0])[0]\n"
            "C = Constraints().add_point(0, V[0] + [0.1, 0, 0], 'p').add_point(24, V[24], 'q')\n"
            "constrain_mesh(V, grid_faces(4), ae, C, method='latent')\n"
            "print('torch._dynamo' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


# -- the command line -----------------------------------------------------------------------


def test_the_usage_line_works_as_written(tmp_path):
    """`shapemesh constrain --fix-plane x=0.3 --row 0 in.obj`: no model needed, output beside the input."""
    src = tmp_path / "hypar.obj"
    src.write_bytes((DATA / "hypar.obj").read_bytes())
    r = run("constrain", "--fix-plane", "x=0.3", "--row", 0, src)
    assert r.exit_code == 0, r.output
    assert "met (project); residual 0.0e+00" in r.output and "edge ratios 1.000..1.000" in r.output
    W = read_obj(tmp_path / "hypar.constrained.obj").V
    V, F, g = _hypar()
    assert np.array_equal(W[g.row(0), 0], np.full(g.n + 1, 0.3))


def test_two_planes_and_a_general_plane_in_one_call(tmp_path):
    V, F, g = _hypar()
    out, rep = tmp_path / "o.obj", tmp_path / "r.json"
    r = run("constrain", DATA / "hypar.obj", "--fix-plane", "x=-0.5:row=0", "--fix-plane", f"y=5.4:column={g.n}",
            "--fix-plane", "0,1,1=9", "--vertices", str(g.perm[-1]), "-o", out, "--report", rep)
    assert r.exit_code in (0, 3), r.output
    W = read_obj(out).V
    assert np.abs(W[g.row(0), 0] + 0.5).max() == 0 and np.abs(W[g.column(g.n), 1] - 5.4).max() == 0
    assert abs(W[g.perm[-1], 1] + W[g.perm[-1], 2] - 9) < 1e-12
    report = json.loads(rep.read_text())
    labels = {c["constraint"] for c in report["projection"]["constraints"]}
    assert labels == {"--fix-plane x=-0.5:row=0", f"--fix-plane y=5.4:column={g.n}",
                      f"--fix-plane 0,1,1=9 --vertices {g.perm[-1]}"}
    assert {"edge_ratio_min", "edge_ratio_max", "dihedral_change_max_degrees", "bending_energy_before",
            "bending_energy_after", "feature_rms"} <= set(report["distortion"])
    assert {"rotation_degrees", "translation"} <= set(report["rigid_motion"])


def test_distorting_result_is_written_and_exits_3(tmp_path):
    """Corners held and the crown pulled far up: met exactly, but only by stretching, so exit 3."""
    V, F, g = _hypar()
    n = g.n
    corners = g.perm[[0, n, (n + 1) ** 2 - 1, (n + 1) ** 2 - 1 - n]]
    mid = g.perm[(n // 2) * (n + 2)]
    pts = [f"--fix-point={c}={V[c][0]},{V[c][1]},{V[c][2]}" for c in corners]
    out, rep = tmp_path / "o.obj", tmp_path / "r.json"
    r = run("constrain", DATA / "hypar.obj", *pts, "--move-point", f"{mid}=0,0,3", "-o", out, "--report", rep)
    assert r.exit_code == 3, r.output
    report = json.loads(rep.read_text())
    assert "constraints met only by distorting the mesh: edge" in r.output and "(limit 1.25)" in r.output
    assert report["status"] == "distorted" and report["distortion"]["stretch"] > 1.25
    assert report["residual_max_over_diagonal"] == 0 and out.exists()
    i, j = report["distortion"]["worst_edge"]
    assert f"edge {i}-{j}" in r.output
    # Looser tolerances accept it (the fold limit too: the crown creases by 38 degrees).
    r = run("constrain", DATA / "hypar.obj", *pts, "--move-point", f"{mid}=0,0,3", "-o", out, "--max-stretch", 3,
            "--report", rep)
    assert r.exit_code == 3 and "changed by " in r.output and "(limit 20)" in r.output, r.output
    fold = json.loads(rep.read_text())["distortion"]["fold_max_degrees"]
    assert 20 < fold < 180
    r = run("constrain", DATA / "hypar.obj", *pts, "--move-point", f"{mid}=0,0,3", "-o", out, "--max-stretch", 3,
            "--max-fold", int(fold) + 1)
    assert r.exit_code == 0, r.output


def test_points_pulled_apart_beyond_reach_are_not_success(tmp_path):
    V, F, g = _hypar()
    a, b = g.perm[0], g.perm[-1]
    r = run("constrain", DATA / "hypar.obj", "--fix-point", f"{a}=-20,-20,0", "--fix-point", f"{b}=20,20,0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 3 and "met only by distorting" in r.output
    assert "the learned space was not tried: no 8x8 model (shapemesh models build --size 8" in r.output
    assert "; the output is written; --report FILE writes every measure; or relax the constraints;" in r.output
    assert r.output.rstrip().endswith(", or --model AE.pt)")
    # the library's result names the parameters; its error, as the CLI says it, the flags
    res = constrain_mesh(V, F, None, flags_to_constraints(V, g, fix_point=[f"{a}=-20,-20,0", f"{b}=20,20,0"]))
    line = res.verdict()
    # (the projection alone: the hint on the learned space is the app's 'auto', which tried it)
    assert line.endswith("; the output is written; report FILE writes every measure; or relax the constraints")
    e = res.failure()
    assert type(e).__name__ == "Distorted" and e.exit_code == 3 and str(e) == line
    assert e.as_flag() == line.replace("; report FILE", "; --report FILE")
    assert constrain_mesh(V, F, None, Constraints()).failure() is None


def test_auto_tries_the_learned_space_only_when_the_projection_distorts(tiny_models, tiny_dataset, monkeypatch):
    """'auto' is the app's (shapemesh.app.shape.solve): the store's model is loaded only where the projection
    distorts, and the less stretched of the two pipelines' results is kept."""
    from shapemesh.app.shape import StoreModel, solve
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    calls = []

    def load(self):
        calls.append(1)
        return ae

    monkeypatch.setattr(StoreModel, "load", load)
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[0]])[0]
    F = grid_faces(4)
    none = {"version": 1, "constraints": []}
    easy = solve(V, F, none, model=StoreModel(4), linear=Constraints().add_point(0, V[0] + [1, 2, 3], "moved"))
    assert easy.report["method"] == "project" and easy.status == "met" and not calls
    assert easy.report["stretch_tried"].keys() == {"project"}
    hard = Constraints().add_point(0, V[0] + [0.6, 0.6, 0], "a").add_point(24, V[24] - [0.6, 0.6, 0], "b")
    r = solve(V, F, none, model=StoreModel(4), linear=hard, max_stretch=1.01)
    assert calls and set(r.report["stretch_tried"]) == {"project", "latent"}
    assert r.report["distortion"]["stretch"] == min(r.report["stretch_tried"].values())


@pytest.mark.slow
def test_constrain_in_a_user_frame_with_a_model(tiny_dataset, tiny_models, tmp_path):
    from shapemesh.data.store import open_dataset

    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([ds.split("val")[0]])[0]
    U, FU, perm = user_copy(V, grid_faces(4), seed=1)
    write_obj(tmp_path / "in.obj", U, FU)
    g = recognise_grid(FU, len(U))
    row0 = g.row(0)
    c = float(U[row0, 0].mean() + 0.3)
    out, rep = tmp_path / "out.obj", tmp_path / "r.json"
    r = run("constrain", tmp_path / "in.obj", "--method", "latent", "--model", tiny_models[1], "--fix-plane", f"x={c}",
            "--row", 0, "--fix-point", f"{row0[0]}={c},{U[row0[0], 1]},{U[row0[0], 2] + 0.2}",
            "-o", out, "--report", rep, "--png")
    assert r.exit_code in (0, 3), r.output
    W = read_obj(out).V
    assert np.abs(W[row0, 0] - c).max() == 0                     # the plane, in the user's frame
    assert np.abs(W[row0[0]] - [c, U[row0[0], 1], U[row0[0], 2] + 0.2]).max() < 1e-12 * diagonal(U)
    assert [list(f) for f in read_obj(out).faces] == FU.tolist()  # numbering and faces kept
    report = json.loads(rep.read_text())
    assert report["method"] == "latent" and report["projection"]["residual_max_over_diagonal"] < 1e-12
    assert len(report["projection"]["constraints"]) == len(row0) + 1
    from PIL import Image

    png = out.with_suffix(".png")  # --png draws beside the output
    assert Image.open(png).size[0] > 2 * Image.open(png).size[1]  # three panels side by side
    picture(png)


@pytest.mark.parametrize("extra, message", [
    (["--fix-plane", "x=0", "--row", 9], "--row 9 is out of range"),
    (["--fix-plane", "q=0", "--row", 0], "unknown axis 'q'"),
    (["--fix-plane", "x=0"], "exactly one of --row"),
    (["--fix-plane", "x=0", "--row", 0, "--column", 1], "exactly one of --row"),
    (["--fix-plane", "x=0", "--column", 5], "--column 5 is out of range"),
    (["--fix-plane", "x=0", "--fix-plane", "y=0", "--row", 0], "2 --fix-plane options have no selection"),
    (["--fix-plane", "x=0:row=0", "--row", 0], "go with a --fix-plane AXIS=VALUE that has no selection"),
    (["--fix-plane", "x=0:row=0", "--fix-plane", "x=1:column=0"], "vertex 0 x is fixed to 0 by"),
    (["--fix-plane", "1,1,0=0:row=0", "--fix-plane", "2,2,0=1:column=0"], "on two parallel planes"),
    (["--row", 0], "go with a --fix-plane"),
    (["--column", 0], "go with a --fix-plane"),
    (["--move-point", "25=0,0,0"], "vertex 25 is out of range"),
    (["--move-point", "1=0,0"], "--move-point '1=0,0': expected I=x,y,z"),
    (["--move-point", "1=0.1,0,0", "--fix-point", "1=0,0,0"], "contradictory constraints"),
    (["--fix-point", "99=0,0,0"], "vertex 99 is out of range"),
    (["--fix-point", "1=0,0,0", "--fix-point", "1=1,0,0"], "contradictory constraints"),
    (["--fix-point", "1=0,0,0", "--weight", "-1"], "--weight must be a positive number"),
    (["--fix-point", "1=0,0,0", "--smooth", "-1"], "--smooth must be a number >= 0"),
    (["--fix-point", "1=0,0,0", "--max-stretch", "0.5"], "--max-stretch must be a number >= 1"),
    (["--fix-point", "1=0,0,0", "--motion", "twist"], "--motion must be one of upright, rigid, translation, none"),
    (["--fix-point", "1=0,0,0", "--method", "magic"], "--method must be one of auto, project, latent"),
    (["--fix-point", "1=0,0,0", "--no-project"], "go with --method latent"),
])
def test_bad_constraints(tmp_path, extra, message):
    write_obj(tmp_path / "in.obj", smooth_grid(4), grid_faces(4))
    r = run("constrain", tmp_path / "in.obj", "-o", tmp_path / "o.obj", *extra)
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert not (tmp_path / "o.obj").exists()


def test_wrong_mesh_or_model(tmp_path, tiny_models):
    r = run("constrain", DATA / "hypar.obj", "--model", tiny_models[1], "--fix-point", "0=0,0,0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "8x8 grid but the model was trained on 4x4" in r.output
    ell = grid_faces(2)[:3]  # an L of three quads: counts like a 1 x 3 strip, but no grid
    write_obj(tmp_path / "ell.obj", smooth_grid(2)[:8], ell)
    r = run("constrain", tmp_path / "ell.obj", "--fix-point", "0=0,0,0", "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "not a quad grid: 5 corner vertices" in r.output
    write_obj(tmp_path / "in.obj", smooth_grid(4), grid_faces(4))
    r = run("constrain", tmp_path / "in.obj", "--model", tiny_models[0], "--fix-point", "0=0,0,0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 2 and "an integrator model; --method auto needs an autoencoder" in r.output


def test_latent_without_a_model_names_the_build_command(tmp_path, monkeypatch):
    monkeypatch.setenv("SHAPEMESH_HOME", str(tmp_path / "home"))
    r = run("constrain", DATA / "hypar.obj", "--method", "latent", "--fix-point", "0=0,0,3.2", "-o", tmp_path / "o.obj")
    assert r.exit_code == 2
    assert "no 8x8 model in the model store" in r.output and "'shapemesh models build --size 8'" in r.output


def test_move_point_and_column_in_the_users_numbering(tmp_path):
    """--move-point is relative to where the vertex is; --column C is the grid line 'info' calls column C."""
    V = smooth_grid(4, seed=8)
    U, FU, perm = user_copy(V, grid_faces(4), seed=4, scale=0.5)
    write_obj(tmp_path / "in.obj", U, FU)
    grid = recognise_grid(FU, len(U))
    col, corner = grid.column(2), int(grid.row(4)[4])
    c = float(U[col, 1].mean() - 0.05)
    out, png = tmp_path / "out.obj", tmp_path / "out.png"
    r = run("constrain", tmp_path / "in.obj", "--move-point", f"{corner}=0.02,-0.01,0.03",
            "--fix-plane", f"y={c}", "--column", 2, "-o", out, "--png")
    assert r.exit_code in (0, 3), r.output
    W = read_obj(out).V
    assert np.abs(W[col, 1] - c).max() == 0
    assert np.abs(W[corner] - (U[corner] + [0.02, -0.01, 0.03])).max() < 1e-12 * diagonal(U)


def test_shell_edge_to_the_ground_tips_or_bends_but_never_crumples():
    """quadmesh.obj (a 5 m shell): its arched row 0 onto z = 0 crumpled it into a spike (edge ratios 0.12..1.28).

    Alone, the constraint is met upright by bending (the default; issue 24: it was met by tipping the shell
    63 degrees onto its side), or with --motion rigid by tipping it (nothing bent); with the opposite side's
    corners held it must bend, and does so within the stretch tolerance.
    """
    mesh, F = load_quad_mesh(DATA / "quadmesh.obj")
    V, g = mesh.V, recognise_grid(F, len(mesh.V))
    C = flags_to_constraints(V, g, fix_plane=["z=0"], row=0)
    upright = constrain_mesh(V, F, None, C)
    assert upright.report["rigid_motion"]["tilt_degrees"] < 1 and upright.status == "met"
    assert upright.report["distortion"]["stretch"] < 1.25 and np.abs(upright.V[g.row(0), 2]).max() == 0
    alone = constrain_mesh(V, F, None, C, motion="rigid")
    assert alone.status == "met" and np.abs(edge_ratios(V, alone.V, F) - 1).max() < 1e-6
    assert alone.report["rigid_motion"]["rotation_degrees"] > 30
    far = g.row(g.n)
    held = flags_to_constraints(V, g, fix_plane=["z=0:row=0"],
                                fix_point=[f"{i}={V[i][0]},{V[i][1]},{V[i][2]}" for i in (far[0], far[-1])])
    r = constrain_mesh(V, F, None, held)
    d = r.report["distortion"]
    assert r.status == "met" and np.abs(r.V[g.row(0), 2]).max() == 0
    assert 0.8 < d["edge_ratio_min"] and d["edge_ratio_max"] < 1.25


def test_tolerances_do_not_depend_on_where_the_mesh_sits(tmp_path):
    """Two targets 4 mm apart on a 4 m mesh are a contradiction at the origin and at 4.5e6 m alike."""
    V, F = smooth_grid(4, seed=1), grid_faces(4)
    for shift in (0.0, 4.5e6):
        U = V + [shift, shift, 100.0]
        write_obj(tmp_path / "far.obj", U, F)
        y, z = float(U[0, 1]), float(U[0, 2])
        r = run("constrain", tmp_path / "far.obj", "--fix-point", f"0={shift!r},{y!r},{z!r}",
                "--fix-point", f"0={shift + 0.004!r},{y!r},{z!r}", "-o", tmp_path / "o.obj")
        assert r.exit_code == 2 and "contradictory constraints: vertex 0 x is fixed to" in r.output, (shift, r.output)
    # A general plane on a mesh far off the origin is met (round-off there is not "approximate").
    U = V * 1e-3 + 3e7
    C = Constraints().add_plane(row_vertices(4, 0), [1, 2, 3], float(np.array([1, 2, 3]) @ U[0]), "plane")
    r = constrain_mesh(U, F, None, C)
    normal = np.array([1, 2, 3]) / np.linalg.norm([1, 2, 3])
    on_plane = (r.V[row_vertices(4, 0)] - U[0]) @ normal          # signed distances to the plane
    assert r.status == "met" and r.report["residual_max_over_diagonal"] < 1e-12
    # on the plane to the round-off of coordinates of 3e7 (a few of their last bits), and not bent for it
    assert np.abs(on_plane).max() < 16 * np.spacing(np.abs(U).max()) and r.report["distortion"]["stretch"] < 1.01


def test_planes_beyond_any_coordinate_and_tiny_normals():
    with pytest.raises(ShapemeshError, match="beyond the coordinates an OBJ may hold"):
        Constraints().add_plane(0, [1e-160, 0, 0], 1.0, "far")
    C = Constraints().add_plane(0, [1e-200, 1e-200, 0], 1e-200, "tiny")   # x + y = 1, written small
    assert np.allclose(C.normal[0], [2 ** -0.5, 2 ** -0.5, 0]) and np.isclose(C.offset[0], 2 ** -0.5)


def test_verdict_of_an_approximate_result_is_one_line(tiny_models, tiny_dataset):
    from shapemesh.data.store import open_dataset

    ae = load_model(tiny_models[1])
    with open_dataset(tiny_dataset) as ds:
        V = ds.vertices([0])[0]
    C = Constraints().add_point(0, V[0] + [0.3, 0, 0], "p").add_point(24, V[24], "q")
    r = constrain_mesh(V, grid_faces(4), ae, C, method="latent", project_exactly=False, motion="none",
                       max_stretch=100)
    assert r.status == "approximate" and r.verdict().startswith("constraints met only approximately: residual up to")


def test_project_needs_no_model_store(tmp_path):
    """--method project uses no model: it runs with an empty model store (every test's store is empty)."""
    r = run("constrain", DATA / "hypar.obj", "--method", "project", "--fix-plane", "x=0.3", "--row", "0",
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 0, r.output
    assert "met (project)" in r.output


# -- issue 24: up stays up; every fold measured --------------------------------------------------------------------

TIPPING = [(DATA / "quadmesh.obj", ["z=0:row=0"]), (DATA / "canopy_12x7.obj", ["z=2.705:column=0"]),
           (DATA / "vault_20x6.obj", ["z=1.089577:column=0"]), (DATA / "hypar.obj", ["z=0:row=0"]),
           (DATA / "canopy_12x7.obj", ["x=116:row=0", "x=124:row=12"])]


@pytest.mark.parametrize("path,planes", TIPPING, ids=["shell", "canopy", "vault", "hypar", "canopy squeezed"])
def test_upright_default_never_tips_the_mesh(path, planes):
    """Issue 24's tipping cases (63, 90, 90, 31 degrees before): upright, and either met within the limits or
    'distorted' with the worst edge or fold named; --motion rigid still tips where that keeps the shape."""
    mesh, F = load_quad_mesh(path)
    V, g = mesh.V, recognise_grid(F, len(mesh.V))
    C = flags_to_constraints(V, g, fix_plane=planes)
    r = constrain_mesh(V, F, None, C, method="project")
    d = r.report["distortion"]
    assert r.report["rigid_motion"]["tilt_degrees"] < 1 and r.report["motion"] == "upright"
    assert C.residual(r.V).max() == 0
    if r.status == "met":
        assert d["stretch"] <= 1.25 and d["fold_max_degrees"] <= 20
    else:
        assert r.status == "distorted" and ("edge" in r.verdict() or "fold" in r.verdict())
    tipped = constrain_mesh(V, F, None, C, method="project", motion="rigid")
    assert tipped.report["rigid_motion"]["tilt_degrees"] > 20 and tipped.report["distortion"]["stretch"] < 1.02


def test_motion_none_moves_nothing_rigidly():
    """--motion none on the hypar (row 0 to the ground): it turned 36 degrees; now neither the free motion nor
    the projection's refit moves it, and the result has no turn of its own."""
    V, F, g = _hypar()
    C = flags_to_constraints(V, g, fix_plane=["z=0.0:row=0"])
    assert np.allclose(fit_motion(V, C, kind="none").R, np.eye(3))
    P = project(V, F, C, motion="none", anchor=1e-2, smooth=1.0, lines=g.perm[line_triples(g.size)])
    assert np.array_equal(P.motion.R, np.eye(3)) and np.array_equal(P.motion.t, np.zeros(3))
    r = constrain_mesh(V, F, None, C, method="project", motion="none")
    assert r.report["rigid_motion"]["rotation_degrees"] < 0.01
    # The vault's sagging footing levelled (5 cm): held where it is, the rest of the vault does not move.
    mesh, F = load_quad_mesh(DATA / "vault_20x6.obj")
    g = recognise_grid(F, len(mesh.V))
    C = flags_to_constraints(mesh.V, g, fix_plane=["z=1.089577:column=0"])
    r = constrain_mesh(mesh.V, F, None, C, method="project", motion="none")
    asked = np.abs(r.V[g.column(0)] - mesh.V[g.column(0)]).max()
    assert r.report["rigid_motion"]["rotation_degrees"] < 0.01 and r.status == "met"
    # no motion taken: the place is held by the pull towards the input, so the best-fit translation of the
    # result stays below what the constraint itself moved (0.029 of 0.05 m)
    assert np.linalg.norm(r.report["rigid_motion"]["translation"]) < 0.7 * asked


def test_upright_procrustes_is_the_best_turn_about_up():
    """The closed form against a fine search over the angle, for each up axis; it never tilts."""
    from shapemesh.constrain.rigid import procrustes, tilt_degrees

    rng = np.random.default_rng(4)
    Y = rng.normal(size=(30, 3))
    X = Y @ rotation(np.array([0.4, -0.3, 1.1])).T + [1.0, 2.0, -3.0] + 0.05 * rng.normal(size=(30, 3))
    for k, up in enumerate("xyz"):
        m = procrustes(X, Y, kind="upright", up=up)
        assert tilt_degrees(m.R, up) < 1e-9
        cost = lambda R: (((X - X.mean(0)) - (Y - Y.mean(0)) @ R.T) ** 2).sum()  # noqa: E731
        best = min(cost(rotation(np.eye(3)[k] * a)) for a in np.linspace(-np.pi, np.pi, 20001))
        assert cost(m.R) <= best + 1e-9 and np.allclose(m(Y).mean(0), X.mean(0))


def test_upright_is_invariant_to_turns_about_up_and_to_numbering():
    """A crown raised on the hypar turned about z, moved and renumbered: the same result, turned."""
    V, F, g = _hypar()
    n = g.n
    corners = g.perm[[0, n, (n + 1) ** 2 - 1, (n + 1) ** 2 - 1 - n]]
    C = Constraints()
    for c in corners:
        C.add_point(c, V[c], "corner")
    C.add_point(g.perm[(n // 2) * (n + 2)], V[g.perm[(n // 2) * (n + 2)]] + [0, 0, 0.7], "crown")
    a = constrain_mesh(V, F, None, C)
    perm = np.random.default_rng(8).permutation(len(V))
    R, t = rotation(np.array([0, 0, -0.9])), np.array([40.0, 3.0, -2.0])
    U = np.empty_like(V)
    U[perm] = V @ R.T + t
    b = constrain_mesh(U, perm[F], None, C.renumbered(perm).moved(1.0, R, t))
    assert np.abs(b.V[perm] - (a.V @ R.T + t)).max() < 1e-6 * diagonal(V)
    assert np.isclose(a.report["distortion"]["fold_max_degrees"], b.report["distortion"]["fold_max_degrees"])
    assert a.report["rigid_motion"]["tilt_degrees"] < 1e-6 and b.report["rigid_motion"]["tilt_degrees"] < 1e-6


def test_fold_measure_sees_a_crease_along_a_grid_line():
    """A flat grid creased by 30 degrees along grid line x = 0: the old measure (diagonals and two-face blocks)
    read 0; every fold measured reads 30, at an edge between two quads, named by its vertices."""
    from shapemesh.constrain.distortion import fold_change

    n = 4
    V = flat_grid(n)
    F = grid_faces(n)
    W = V.copy()
    right = V[:, 0] > 1e-9
    a = np.radians(30)
    W[right, 0], W[right, 2] = V[right, 0] * np.cos(a), V[right, 0] * np.sin(a)
    d = distortion(V, W, F)
    assert d["dihedral_change_max_degrees"] < 1e-9                      # what the report used to say
    assert np.isclose(d["fold_max_degrees"], 30) and d["worst_fold_at"] == "edge"
    p, q = d["worst_fold"][:2]
    assert abs(V[p, 0]) < 1e-12 and abs(V[q, 0]) < 1e-12                   # the hinge lies on the crease
    assert d["stretch"] < 1 + 1e-12
    # blind to rigid motions and numbering
    R, perm = random_rotation(np.random.default_rng(2)), np.random.default_rng(3).permutation(len(V))
    Vp, Wp = np.empty_like(V), np.empty_like(W)
    Vp[perm], Wp[perm] = V, W @ R.T + 5.0
    assert np.isclose(fold_change(Vp, Wp, perm[F])[0], 30)
    # a quad folding across its diagonal is seen by the diagonal hinges
    Wq = V.copy()
    Wq[0, 2] = 0.3
    assert distortion(V, Wq, F)["fold_max_degrees"] > 10


def test_crown_case_reports_its_true_fold_and_creases_are_flagged(tmp_path):
    """Issue 24: the hypar's crown raised 0.77 m read 'dihedral change up to 2.0 deg' where folds changed by
    7-14; with the old energy and --smooth 0 it creased by 28-35 degrees, reported as 1.0 and 'met'. Now the fold
    over both splits and every edge is reported and weighed, and the default keeps it under 10 degrees."""
    pts = ["0=0,0,3", "8=0,5,0", "72=5,0,0", "80=5,5,3"]
    args = [a for p in pts for a in ("--fix-point", p)] + ["--move-point", "40=0,0,0.7681", "--method", "project"]
    rep = tmp_path / "r.json"
    r = run("constrain", DATA / "hypar.obj", *args, "-o", tmp_path / "o.obj", "--report", rep)
    d = json.loads(rep.read_text())["distortion"]
    assert r.exit_code == 0 and f"fold change up to {d['fold_max_degrees']:.1f} deg" in r.output, r.output
    assert 5 < d["fold_max_degrees"] < 10 and d["stretch"] < 1.05
    # the old energy (features and smoothing only, no held turn): the figures, the folds the old measure
    # missed: 14.6 where it read 2.0 (smooth 1), 35.5 where it read 1.0 (smooth 0)
    V, F, g = _hypar()
    C = flags_to_constraints(V, g, fix_point=pts, move_point=["40=0,0,0.7681"])
    for smooth, lo, hi in ((1.0, 7, 16), (0.0, 28, 40)):
        old = project(V, F, C, smooth=smooth, edges=0, folds=0, motion="rigid", hold=0,
                      lines=g.perm[line_triples(g.size)])
        d = distortion(V, old.V, F)
        assert lo < d["fold_max_degrees"] < hi and d["dihedral_change_max_degrees"] < 0.2 * d["fold_max_degrees"]
    # and the verdict weighs folds: the crown pulled up 3 m creases by ~76 degrees, flagged with its hinge
    r = run("constrain", DATA / "hypar.obj", *[a for p in pts for a in ("--fix-point", p)],
            "--move-point", "40=0,0,3", "--max-stretch", 3, "-o", tmp_path / "o.obj", "--report", rep)
    report = json.loads(rep.read_text())
    assert r.exit_code == 3 and report["status"] == "distorted" and report["distortion"]["fold_max_degrees"] > 20
    p, q, _, _ = report["distortion"]["worst_fold"]
    assert f"the fold at {p}-{q}" in r.output and "(limit 20)" in r.output, r.output


def test_flat_grid_row_onto_a_plane_across_it_is_met_upright_and_max_stretch_1_accepts_a_move(tmp_path):
    """Issue 28: the flat grid with its row 0 onto x = 0.3 ended in 'SVD did not converge'; upright, the grid turns
    about z to meet it. --max-stretch 1 flagged a pure translation (ratios 1 +- 1e-16): met now, exit 0."""
    from shapemesh.mesh.grid import flat_grid

    src = tmp_path / "flat.obj"
    write_obj(src, flat_grid(4), grid_faces(4))
    rep = tmp_path / "r.json"
    r = run("constrain", src, "--method", "project", "--fix-plane", "x=0.3:row=0", "-o", tmp_path / "o.obj",
            "--report", rep)
    report = json.loads(rep.read_text())
    assert r.exit_code == 0 and report["status"] == "met" and report["distortion"]["stretch"] < 1 + 1e-9, r.output
    assert report["rigid_motion"]["tilt_degrees"] < 1e-6
    r = run("constrain", DATA / "hypar.obj", "--method", "project", "--fix-point", "0=10,0,3", "--max-stretch", 1,
            "-o", tmp_path / "o.obj")
    assert r.exit_code == 0 and ": met (project)" in r.output, r.output
