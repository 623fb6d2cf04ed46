"""shapemesh's ``constrain`` against its peers: libigl's ARAP and ShapeOp (compas_shapeop), one measure for all.

Meshes: the Rhino hypar, the canopy and the vault of tests/data, the two COMPAS shells of
../shared/examples (quadmesh.obj, quadmesh_planar.obj). Scenarios (:data:`SCENARIOS`, plain dicts:
``{"name": ..., "make": BUILDER, **parameters}``, each builder a function of ``(V, grid, up, diag,
**parameters)`` returning :class:`~shapemesh.constrain.Constraints`; add a builder to :data:`BUILDERS`
and a dict to the list for a new case):

- crown h: the four corners held, the middle vertex raised by h of the bounding-box diagonal (5, 10, 20%);
- footing: row 0 onto the ground (the plane under the mesh's lowest point);
- squeeze s: rows 0 and M (two opposite sides) moved towards each other by s of their distance (10, 30%),
  each side moved as a whole;
- corner: corner (0, 0) moved out by 10% of the diagonal, horizontally, the other three held;
- leaned plane: row 0 onto the plane through it leaned 20 degrees out from the vertical;
- side lifted: row M raised by 10% of the diagonal, row 0 held.

Methods: ``shapemesh`` (``constrain --method project``, the defaults: upright, smooth 1), ``arap``
(libigl's ARAP on the quads split along their 0-2 diagonals; the constrained vertices as handles),
``shapeop`` (ShapeOp's closeness constraints at the handles, weight 1e5, edge-strain constraints on
every edge, weight 10, range 1..1, bending constraints on every pair of triangles of that split, weight
1, and, for a mesh whose quads are planar, plane constraints on every quad, weight 10; 300
iterations). ARAP and ShapeOp cannot slide a vertex on a plane: for a plane constraint they get each
vertex's projection onto the plane (its nearest point on it) as a handle.

One :func:`measure` for every result: violation (largest constraint residual over the diagonal),
stretch (largest edge-length ratio or its inverse), fold (largest fold change over both diagonal splits
of every quad and every edge between two quads, degrees), bending (discrete-shells energy after over
before), planarity (largest distance between a quad's diagonals over their mean length, after),
displacement (largest vertex move over the diagonal), tilt (degrees, of the best-fit rotation), time.

    OMP_NUM_THREADS=1 python benchmarks/bench_peers.py [--json OUT.json] [--markdown OUT.md]
    OMP_NUM_THREADS=1 python benchmarks/bench_peers.py --kinds      # planarity and edge bounds (KIND_CASES)

Needs the optional benchmark dependencies: ``pip install -c constraints.txt '.[peers]'``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapemesh.cli.common import one_blas_thread
from shapemesh.constrain import Constraints, constrain_mesh, fold_change, mesh_edges
from shapemesh.constrain.distortion import bending_energy
from shapemesh.constrain.pipeline import rigid_part
from shapemesh.constrain.rigid import tilt_degrees
from shapemesh.mesh.quad import load_quad_mesh
from shapemesh.mesh.topology import recognise_grid

one_blas_thread()  # numpy's BLAS on one thread, as the shapemesh command runs it (import shapemesh does not)

ROOT = Path(__file__).resolve().parent.parent
# ../shared/examples beside the checkout (the COMPAS shells); a worktree sits one level deeper
SHARED = next((p for p in (ROOT.parent / "shared/examples", ROOT.parent.parent / "shared/examples") if p.is_dir()),
              ROOT.parent / "shared/examples")
MESHES = [ROOT / "tests/data/hypar.obj", ROOT / "tests/data/canopy_12x7.obj", ROOT / "tests/data/vault_20x6.obj",
          SHARED / "quadmesh.obj", SHARED / "quadmesh_planar.obj"]


# -- scenarios -----------------------------------------------------------------------------------------------------

def _corners(grid):
    M, N = grid.shape
    return [int(grid.row(0)[0]), int(grid.row(0)[-1]), int(grid.row(M)[0]), int(grid.row(M)[-1])]


def _horizontal(v, up):
    v = v - (v @ up) * up
    return v / np.linalg.norm(v)


def crown(V, grid, up, diag, h):
    M, N = grid.shape
    C = Constraints()
    for c in _corners(grid):
        C.add_point(c, V[c], "corner held")
    mid = int(grid.row(M // 2)[N // 2])
    return C.add_point(mid, V[mid] + h * diag * up, f"crown +{h:.0%}")


def footing(V, grid, up, diag):
    return Constraints().add_plane(grid.row(0), up, float((V @ up).min()), "ground")


def squeeze(V, grid, up, diag, s):
    a, b = grid.row(0), grid.row(grid.shape[0])
    d = V[b].mean(0) - V[a].mean(0)
    C = Constraints()
    for i in a:
        C.add_point(int(i), V[i] + s / 2 * d, "side 0")
    for i in b:
        C.add_point(int(i), V[i] - s / 2 * d, "side M")
    return C


def corner(V, grid, up, diag, s):
    c = _corners(grid)
    C = Constraints().add_point(c[0], V[c[0]] + s * diag * _horizontal(V[c[0]] - V.mean(0), up), "corner moved")
    for k in c[1:]:
        C.add_point(k, V[k], "corner held")
    return C


def leaned_plane(V, grid, up, diag, degrees):
    row = grid.row(0)
    out = _horizontal(V[row].mean(0) - V.mean(0), up)
    a = np.radians(degrees)
    n = np.cos(a) * out - np.sin(a) * up         # the plane's top leans out
    return Constraints().add_plane(row, n, float(n @ V[row].mean(0)), f"row 0 leaned {degrees:g} deg")


def side_lifted(V, grid, up, diag, h):
    C = Constraints()
    for i in grid.row(0):
        C.add_point(int(i), V[i], "side held")
    for i in grid.row(grid.shape[0]):
        C.add_point(int(i), V[i] + h * diag * up, "side lifted")
    return C


BUILDERS = {"crown": crown, "footing": footing, "squeeze": squeeze, "corner": corner, "leaned plane": leaned_plane,
            "side lifted": side_lifted}
SCENARIOS = [
    {"name": "crown +5%", "make": "crown", "h": 0.05},
    {"name": "crown +10%", "make": "crown", "h": 0.10},
    {"name": "crown +20%", "make": "crown", "h": 0.20},
    {"name": "footing on ground", "make": "footing"},
    {"name": "squeeze 10%", "make": "squeeze", "s": 0.10},
    {"name": "squeeze 30%", "make": "squeeze", "s": 0.30},
    {"name": "corner moved 10%", "make": "corner", "s": 0.10},
    {"name": "row 0 leaned 20 deg", "make": "leaned plane", "degrees": 20.0},
    {"name": "side lifted 10%", "make": "side lifted", "h": 0.10},
]


def build(scenario: dict, V, grid, up=np.array([0.0, 0.0, 1.0])) -> Constraints:
    """The constraints of ``scenario`` on mesh ``V``."""
    params = {k: v for k, v in scenario.items() if k not in ("name", "make")}
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    return BUILDERS[scenario["make"]](V, grid, up, diag, **params)


def handles(C: Constraints, V) -> tuple[np.ndarray, np.ndarray]:
    """The peers' handles: each constrained vertex and its nearest point on its constraints (plane: projection)."""
    idx = np.unique(C.vertex)
    return idx, C.meet(V)[idx]


# -- methods -------------------------------------------------------------------------------------------------------

def triangles(F):
    """The quads split along their 0-2 diagonals: (2m, 3)."""
    return np.concatenate([F[:, [0, 1, 2]], F[:, [0, 2, 3]]]).astype(np.int64)


def run_shapemesh(V, F, C, grid):
    return constrain_mesh(V, F, None, C, method="project", grid=grid).V


def run_arap(V, F, C, grid, iterations=100):
    import igl

    b, bc = handles(C, V)
    data = igl.ARAPData()
    data.max_iter = iterations
    igl.arap_precomputation(V, triangles(F), 3, b.astype(np.int32), data)
    return igl.arap_solve(bc, data, V.copy())


def run_shapeop(V, F, C, grid, iterations=300, edge=10.0, bend=1.0, plane=10.0):
    from compas_shapeop.shapeop import Solver

    from shapemesh.mesh.topology import interior_edge_faces

    b, bc = handles(C, V)
    s = Solver()
    s.points = V
    for i, p in zip(b, bc):
        s.add_closeness_constraint_with_position(int(i), 1e5, *map(float, p))
    for u, v in mesh_edges(F):
        s.add_edge_strain_constraint(int(u), int(v), edge, 1.0, 1.0)
    T = triangles(F)
    f1, k1, f2, k2 = interior_edge_faces(T)
    for a, ka, c, kc in zip(f1, k1, f2, k2):
        u, v = T[a, ka], T[a, (ka + 1) % 3]
        s.add_bending_constraint([int(u), int(v), int(T[a, (ka + 2) % 3]), int(T[c, (kc + 2) % 3])], bend, 1.0, 1.0)
    if planarity(V, F) < 1e-3:
        for q in F:
            s.add_plane_constraint([int(k) for k in q], plane)
    s.init()
    s.solve(iterations)
    return np.array(s.points, dtype=float)


METHODS = {"shapemesh": run_shapemesh, "arap": run_arap, "shapeop": run_shapeop}


# -- the one measure -----------------------------------------------------------------------------------------------

def planarity(V, F) -> float:
    """Largest distance between the two diagonals of a quad, over their mean length."""
    a, b, c, d = (V[F[:, k]] for k in range(4))
    u, v, w = c - a, d - b, b - a
    n = np.cross(u, v)
    dist = np.abs(np.einsum("fc,fc->f", w, n)) / np.maximum(np.linalg.norm(n, axis=1), 1e-300)
    return float((dist / (0.5 * (np.linalg.norm(u, axis=1) + np.linalg.norm(v, axis=1)))).max())


def measure(V_in, V_out, F, C, seconds, up=np.array([0.0, 0.0, 1.0])) -> dict:
    """Every method's result, measured the same way (see the module notes)."""
    diag = float(np.linalg.norm(V_in.max(0) - V_in.min(0)))
    E = mesh_edges(F)
    ratio = (np.linalg.norm(V_out[E[:, 1]] - V_out[E[:, 0]], axis=1)
             / np.linalg.norm(V_in[E[:, 1]] - V_in[E[:, 0]], axis=1))
    finite = bool(np.isfinite(V_out).all())
    return {"violation": float(C.residual(V_out).max()) / diag if finite else float("inf"),
            "stretch": float(np.maximum(ratio, 1 / ratio).max()) if finite else float("inf"),
            "fold": fold_change(V_in, V_out, F)[0] if finite else float("inf"),
            "bending": bending_energy(V_out, F) / max(bending_energy(V_in, F), 1e-12) if finite else float("inf"),
            "planarity": planarity(V_out, F) if finite else float("inf"),
            "displacement": float(np.linalg.norm(V_out - V_in, axis=1).max()) / diag if finite else float("inf"),
            "tilt": tilt_degrees(rigid_part(V_in, V_out).R, up) if finite else float("inf"),
            "seconds": seconds}


def bench(meshes=MESHES, scenarios=SCENARIOS, methods=METHODS) -> list[dict]:
    rows = []
    for path in meshes:
        mesh, F = load_quad_mesh(path)
        V = mesh.V
        grid = recognise_grid(F, len(V), V)
        for sc in scenarios:
            C = build(sc, V, grid)
            for name, fn in methods.items():
                t = time.perf_counter()
                W = fn(V, F, C, grid)
                rows.append({"mesh": Path(path).name, "scenario": sc["name"], "method": name,
                             **measure(V, W, F, C, time.perf_counter() - t)})
    return rows


def table(rows: list[dict]) -> str:
    """Markdown: medians over the meshes per scenario and method, then where shapemesh is ahead or behind."""
    keys = ["violation", "stretch", "fold", "bending", "planarity", "displacement", "tilt", "seconds"]
    fmt = {"violation": ".1e", "stretch": ".3f", "fold": ".1f", "bending": ".2f", "planarity": ".1e",
           "displacement": ".3f", "tilt": ".1f", "seconds": ".3f"}
    methods = list(dict.fromkeys(r["method"] for r in rows))
    out = ["| scenario | method | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 2)]
    for sc in dict.fromkeys(r["scenario"] for r in rows):
        for m in methods:
            sel = [r for r in rows if r["scenario"] == sc and r["method"] == m]
            out.append(f"| {sc} | {m} | " + " | ".join(format(float(np.median([r[k] for r in sel])), fmt[k])
                                                       for k in keys) + " |")
    out.append("")
    cases = sorted({(r["mesh"], r["scenario"]) for r in rows})
    get = {(r["mesh"], r["scenario"], r["method"]): r for r in rows}
    out.append("| shapemesh against | stretch lower | stretch higher | fold lower | fold higher | "
               "violation lower | violation higher |")
    out.append("|---|---|---|---|---|---|---|")
    for peer in [m for m in methods if m != "shapemesh"]:
        cnt = []
        for k in ("stretch", "fold", "violation"):
            ours = np.array([get[c + ("shapemesh",)][k] for c in cases])
            theirs = np.array([get[c + (peer,)][k] for c in cases])
            cnt += [int((ours < theirs).sum()), int((ours > theirs).sum())]
        out.append(f"| {peer} (of {len(cases)}) | " + " | ".join(map(str, cnt)) + " |")
    return "\n".join(out)


# -- the kinds beyond points and planes (issue 25): planarity and edge bounds -------------------------------------
#
# Each case is a constraints document for shapemesh and the same constraints in ShapeOp's own terms: its plane
# constraint on every quad that must be planar, its edge-strain constraint (a relative range) on every edge, its
# closeness constraints at the held vertices, with the bending and edge-strain terms of run_shapeop keeping the
# shape (weights as there, plane 100; and 'shapeop-strong': plane 1000, edge strain 100, pushed towards its
# constraints). ARAP has no planarity or length-range constraint, so it is left out of these cases. Residuals
# are each hard constraint's largest (points: distance from the target; planar: a vertex's distance from the
# plane of the other three of its quad; edges: how far outside its range an edge is), over the result's mean
# edge; stretch and fold as measure()'s.

KIND_MESHES = {"hypar": ROOT / "tests/data/hypar.obj", "planar shell": ROOT / "tests/data/quadmesh_planar.obj",
               "shell": ROOT / "tests/data/quadmesh.obj", "canopy": ROOT / "tests/data/canopy_12x7.obj",
               "vault": ROOT / "tests/data/vault_20x6.obj"}
KIND_CASES = [
    {"name": "planarize", "meshes": ["hypar", "shell"], "planar": True},
    {"name": "crown +10%, planar", "meshes": ["planar shell"], "planar": True, "crown": 0.10},
    {"name": "crown +10%, edges 0.95..1.05", "meshes": list(KIND_MESHES), "crown": 0.10, "edges": (0.95, 1.05)},
]


def kind_document(case: dict, V, grid, up=np.array([0.0, 0.0, 1.0])) -> tuple[dict, np.ndarray, np.ndarray]:
    """(the constraints document, held vertices, their targets) of a kinds case on mesh ``V``."""
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    entries, held, at = [], [], []
    if case.get("planar"):
        entries.append({"kind": "planar"})
    if "edges" in case:
        lo, hi = case["edges"]
        entries.append({"kind": "edge-length", "min": lo, "max": hi, "relative": True})
    if "crown" in case:
        M, N = grid.shape
        mid = int(grid.row(M // 2)[N // 2])
        held = _corners(grid) + [mid]
        at = [V[c] for c in held[:4]] + [V[mid] + case["crown"] * diag * up]
        entries += [{"kind": "point", "vertices": [int(i)], "at": [float(x) for x in p]} for i, p in zip(held, at)]
    return {"version": 1, "constraints": entries}, np.array(held, np.int64), np.array(at, float).reshape(-1, 3)


def kind_shapemesh(V, F, case, doc, held, at, grid):
    from shapemesh.app.shape import solve

    return solve(V, F, doc, method="project", grid=grid).V


def kind_shapeop(V, F, case, doc, held, at, grid, iterations=300, edge=10.0, bend=1.0, plane=100.0):
    from compas_shapeop.shapeop import Solver

    from shapemesh.mesh.topology import interior_edge_faces

    s = Solver()
    s.points = V
    for i, p in zip(held, at):
        s.add_closeness_constraint_with_position(int(i), 1e5, *map(float, p))
    lo, hi = case.get("edges", (1.0, 1.0))
    for u, v in mesh_edges(F):
        s.add_edge_strain_constraint(int(u), int(v), edge, float(lo), float(hi))
    T = triangles(F)
    f1, k1, f2, k2 = interior_edge_faces(T)
    for a, ka, c, kc in zip(f1, k1, f2, k2):
        u, v = T[a, ka], T[a, (ka + 1) % 3]
        s.add_bending_constraint([int(u), int(v), int(T[a, (ka + 2) % 3]), int(T[c, (kc + 2) % 3])], bend, 1.0, 1.0)
    if case.get("planar"):
        for q in F:
            s.add_plane_constraint([int(k) for k in q], plane)
    s.init()
    s.solve(iterations)
    return np.array(s.points, dtype=float)


def kind_shapeop_strong(V, F, case, doc, held, at, grid):
    """ShapeOp pushed towards its constraints: plane weight 1000, edge-strain weight 100."""
    return kind_shapeop(V, F, case, doc, held, at, grid, plane=1e3, edge=1e2)


KIND_METHODS = {"shapemesh": kind_shapemesh, "shapeop": kind_shapeop, "shapeop-strong": kind_shapeop_strong}


def kind_measure(V_in, V_out, F, case, held, at, seconds) -> dict:
    """The hard constraints' residuals (each over the result's mean edge), stretch, fold, time."""
    from shapemesh.constrain.kinds import planarity as quad_planarity

    E = mesh_edges(F)
    L_in = np.linalg.norm(V_in[E[:, 1]] - V_in[E[:, 0]], axis=1)
    L_out = np.linalg.norm(V_out[E[:, 1]] - V_out[E[:, 0]], axis=1)
    mean = float(L_out.mean())
    ratio = L_out / L_in
    out = {"points": float(np.linalg.norm(V_out[held] - at, axis=1).max(initial=0.0)) / mean,
           "planar": float(quad_planarity(V_out, F).max()) / mean if case.get("planar") else None,
           "edges": None, "stretch": float(np.maximum(ratio, 1 / ratio).max()),
           "fold": fold_change(V_in, V_out, F)[0], "seconds": seconds}
    if "edges" in case:
        lo, hi = case["edges"]
        out["edges"] = float(np.maximum(np.maximum(L_out - hi * L_in, lo * L_in - L_out), 0).max()) / mean
    return out


def bench_kinds(cases=KIND_CASES, methods=KIND_METHODS) -> list[dict]:
    rows = []
    for case in cases:
        for key in case["meshes"]:
            mesh, F = load_quad_mesh(KIND_MESHES[key])
            V = mesh.V
            grid = recognise_grid(F, len(V), V)
            doc, held, at = kind_document(case, V, grid)
            for name, fn in methods.items():
                t = time.perf_counter()
                W = fn(V, F, case, doc, held, at, grid)
                rows.append({"mesh": key, "case": case["name"], "method": name,
                             **kind_measure(V, W, F, case, held, at, time.perf_counter() - t)})
    return rows


def kind_table(rows: list[dict]) -> str:
    """Markdown: every case and mesh, the methods side by side; then the count of cases ahead and behind."""
    keys = ["points", "planar", "edges", "stretch", "fold", "seconds"]
    fmt = {"points": ".1e", "planar": ".1e", "edges": ".1e", "stretch": ".3f", "fold": ".1f", "seconds": ".2f"}
    methods = list(dict.fromkeys(r["method"] for r in rows))
    head = "| case | mesh | " + " | ".join(f"{k} ({m})" for k in keys for m in methods) + " |"
    out = [head, "|" + "---|" * (2 + len(keys) * len(methods))]
    get = {(r["case"], r["mesh"], r["method"]): r for r in rows}
    cases = list(dict.fromkeys((r["case"], r["mesh"]) for r in rows))
    for c in cases:
        cells = []
        for k in keys:
            for m in methods:
                v = get[c + (m,)][k]
                cells.append("-" if v is None else format(v, fmt[k]))
        out.append(f"| {c[0]} | {c[1]} | " + " | ".join(cells) + " |")
    out += ["", "| shapemesh against | on | ahead | behind | even |", "|---|---|---|---|---|"]
    for peer, k, what in [(p, k, what) for p in methods if p != "shapemesh"
                          for k, what in (("hard", "every hard constraint to 1e-9 of the mean edge"),
                                          ("stretch", "stretch"), ("fold", "fold change"))]:
        ahead = behind = even = 0
        for c in cases:
            a, b = get[c + ("shapemesh",)], get[c + (peer,)]
            if k == "hard":
                ours = max(v for kk, v in a.items() if kk in ("points", "planar", "edges") and v is not None)
                theirs = max(v for kk, v in b.items() if kk in ("points", "planar", "edges") and v is not None)
                ok_a, ok_b = ours <= 1e-9, theirs <= 1e-9
                ahead += ok_a and not ok_b
                behind += ok_b and not ok_a
                even += ok_a == ok_b
            else:
                ahead += a[k] < b[k] - 1e-9
                behind += a[k] > b[k] + 1e-9
                even += abs(a[k] - b[k]) <= 1e-9
        out.append(f"| {peer} | {what} (of {len(cases)}) | {ahead} | {behind} | {even} |")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--markdown", type=Path)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--kinds", action="store_true", help="the planarity and edge-bound cases (KIND_CASES) instead")
    args = ap.parse_args()
    if args.kinds:
        rows = bench_kinds()
        md = kind_table(rows)
    else:
        rows = bench(methods={m: METHODS[m] for m in args.methods.split(",")})
        md = table(rows)
    print(md)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    if args.markdown:
        args.markdown.write_text(md + "\n")


if __name__ == "__main__":
    main()
