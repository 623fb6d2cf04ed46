"""Exploring under constraints: the learned space's directions against the geometric tangent space.

For each mesh (the hypar, the two COMPAS shells, validation meshes of the datasets given) and each design
scenario (constraints met first by constrain's projection: the centre), every basis gives K = 8 alternatives
(``shapemesh explore -k 8``): ``tangent`` (no model), ``data`` and ``jacobian`` (an autoencoder for the grid
size, where one is given). Measured on the K chosen:

- diversity: mean pairwise RMS vertex distance after rigid alignment, over the design's diagonal, at two
  distortion limits: candidates stretching an edge of the design beyond 1.25 (the verdict's), or beyond 1.1
  (every edge within 0.9..1.1: equal distortion) dropped before the choice;
- quality: edge-ratio range against the design, largest dihedral change, bending energy after over before,
  roughness (RMS second difference over the mean edge);
- feasibility: the largest residual of any hard kind over the mean edge, candidates failed;
- time for K = 8 (after start-up: the model loaded and the centre constrained).

The latent-size table runs the 'data' basis with each autoencoder of --latent-models, and the largest one
through its first k principal directions (``--directions k``).

    OMP_NUM_THREADS=1 python benchmarks/bench_explore.py --models 8=AE8.pt,9=AE9.pt --data 8=GRIDS8.h5 \\
        --data 16=GRIDS16.h5 --latent-models 16=AE16.pt,32=AE32.pt --json OUT.json --png FIG.png
    python benchmarks/bench_explore.py --markdown OUT.json      # the tables of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from shapemesh.app.shape import solve
from shapemesh.cli.common import one_blas_thread
from shapemesh.constrain.explore import explore_design
from shapemesh.data.store import open_dataset
from shapemesh.mesh.topology import recognise_grid
from shapemesh.nn.checkpoint import load_model
from shapemesh.user_mesh import UserMesh

one_blas_thread()  # numpy's BLAS on one thread, as the shapemesh command runs it (import shapemesh does not)

HERE = Path(__file__).resolve().parent
EXAMPLES = [HERE.parent / "tests" / "data" / "hypar.obj", Path("/work/shared/examples/quadmesh.obj"),
            Path("/work/shared/examples/quadmesh_planar.obj")]


def scenarios(V: np.ndarray, grid) -> dict:
    """The design scenarios as constraints documents (the file's rows; up is z): the far side's two corners
    held and row 0 on the ground (under the lowest point); the four corners held and every face planar; the
    boundary on its curves with the corners held."""
    ground = float(V[:, 2].min())
    last = grid.row(grid_rows(grid))
    return {
        "corners + edge on ground": [{"kind": "point", "vertices": [int(last[0]), int(last[-1])]},
                                     {"kind": "plane", "row": 0, "axis": "z", "offset": ground}],
        "corners + planar": [{"kind": "point", "corners": True}, {"kind": "planar", "faces": "all"}],
        "boundary kept": [{"kind": "boundary", "hold_corners": True}],
    }


def grid_rows(grid) -> int:
    """The last row's number."""
    return grid.size.rows


def measure(V, c, F, grid, basis, model, max_stretch, directions=8, seed=0):
    t = time.perf_counter()
    a = explore_design(V, c.V, F, c.design, grid, basis=basis, k=8, seed=seed, directions=directions, per_step=8,
                       max_stretch=max_stretch, motion="rigid", model=model)
    seconds = time.perf_counter() - t
    reps = a.reports
    if not reps:
        return {"chosen": 0, "diversity": 0.0, "failed": a.summary["failed"], "seconds": seconds,
                "candidates": a.summary["candidates"]}
    return {"chosen": len(reps), "diversity": a.summary["diversity"], "candidates": a.summary["candidates"],
            "failed": a.summary["failed"], "over_stretched": a.summary["over_stretched"],
            "ratio_min": min(r["change"]["edge_ratio_min"] for r in reps),
            "ratio_max": max(r["change"]["edge_ratio_max"] for r in reps),
            "dihedral": max(r["change"]["dihedral_change_max_degrees"] for r in reps),
            "bending": float(np.mean([r["change"]["bending_energy_after"] / max(r["change"]["bending_energy_before"],
                                                                                 1e-300) for r in reps])),
            "roughness": float(np.mean([r["roughness"] for r in reps])),
            "residual": max(max((v["max_over_mean_edge"] for v in r["residuals"].values()), default=0.0)
                            for r in reps),
            "seconds": seconds, "V": a.V}


def meshes(data: dict, per: int):
    for path in EXAMPLES:
        u = UserMesh.read(path)
        yield path.name, u.V, u.F
    for n, h5 in data.items():
        with open_dataset(h5) as ds:
            idx = ds.split("val")[:per]
            V, F = ds.vertices(idx), ds.faces
        for i, v in zip(idx, V):
            yield f"val {n}x{n} #{int(i)}", np.asarray(v, float), np.asarray(F, np.int64)


def parse_map(text: str | None) -> dict:
    out = {}
    for item in (text or "").split(","):
        if item:
            k, v = item.split("=")
            out[int(k)] = v
    return out


def markdown(path: str) -> str:
    """The tables of docs/benchmarks.md from a --json file: every row, the mean per basis, the latent sizes."""
    d = json.loads(Path(path).read_text())
    out = ["| mesh | scenario | basis | diversity (1.25) | diversity (1.1), K | edge ratios | dihedral | bending | "
           "roughness | residual | failed | s |", "|" + "---|" * 12]
    for r in d["rows"]:
        out.append(f"| {r['mesh']} | {r['scenario']} | {r['basis']} | {100 * r['diversity']:.2f}% | "
                   f"{100 * r['diversity_1.1']:.2f}%, {r['chosen_1.1']} | {r.get('ratio_min', 0):.2f}..{r.get('ratio_max', 0):.2f} | "
                   f"{r.get('dihedral', 0):.1f} | {r.get('bending', 0):.2f} | {r.get('roughness', 0):.3f} | "
                   f"{r.get('residual', 0):.0e} | {r['failed']}/{r['candidates']} | {r['seconds']:.2f} |")
    out += ["", "| basis | cases | mean diversity (1.25) | mean diversity (1.1) | cases where it is the most diverse "
            "(1.1) | mean s |", "|---|---|---|---|---|---|"]
    both = {}
    for r in d["rows"]:
        both.setdefault((r["mesh"], r["scenario"]), {})[r["basis"]] = r
    # Every case where all three ran and one of them explored at all (the diversity of a few chosen counts as
    # it is; a centre crushed flat by its constraints leaves nothing to explore around).
    learned = [k for k, v in both.items() if len(v) == 3 and max(r["diversity"] for r in v.values()) > 1e-4]
    for b in ("tangent", "data", "jacobian"):
        rs = [both[k][b] for k in learned]
        wins = sum(max(both[k], key=lambda q: both[k][q]["diversity_1.1"]) == b for k in learned)
        out.append(f"| {b} | {len(rs)} | {100 * np.mean([r['diversity'] for r in rs]):.2f}% | "
                   f"{100 * np.mean([r['diversity_1.1'] for r in rs]):.2f}% | {wins} | "
                   f"{np.mean([r['seconds'] for r in rs]):.2f} |")
    if d["latent"]:
        out += ["", "| model | mesh | diversity (1.25) | diversity (1.1) | edge ratios | dihedral | s |",
                "|---|---|---|---|---|---|---|"]
        for r in d["latent"]:
            out.append(f"| {r['model']} | {r['mesh']} | {100 * r['diversity']:.2f}% | {100 * r['diversity_1.1']:.2f}% "
                       f"| {r.get('ratio_min', 0):.2f}..{r.get('ratio_max', 0):.2f} | {r.get('dihedral', 0):.1f} | "
                       f"{r['seconds']:.2f} |")
        models = sorted({r["model"] for r in d["latent"]}, key=lambda m: [r["model"] for r in d["latent"]].index(m))
        out += ["", "| model | mean diversity (1.25) | mean diversity (1.1) |", "|---|---|---|"]
        for m in models:
            rs = [r for r in d["latent"] if r["model"] == m]
            out.append(f"| {m} | {100 * np.mean([r['diversity'] for r in rs]):.2f}% | "
                       f"{100 * np.mean([r['diversity_1.1'] for r in rs]):.2f}% |")
    return "\n".join(out)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--models", help="N=AE.pt,...: the autoencoder per grid size for the learned bases")
    p.add_argument("--data", action="append", default=[], help="N=DATA.h5: validation meshes of that size")
    p.add_argument("--per", type=int, default=2, help="validation meshes per dataset")
    p.add_argument("--latent-models", help="L=AE.pt,...: autoencoders of latent size L (one grid size)")
    p.add_argument("--latent-meshes", type=int, default=2)
    p.add_argument("--json")
    p.add_argument("--png", help="picture: 8 alternatives per basis, quadmesh.obj with its edge on the ground")
    p.add_argument("--markdown", metavar="JSON", help="print the tables of docs/benchmarks.md from a --json file")
    args = p.parse_args()
    if args.markdown:
        print(markdown(args.markdown))
        return
    models = {n: load_model(Path(f)) for n, f in parse_map(args.models).items()}
    data = {}
    for d in args.data:
        data.update(parse_map(d))
    rows = []
    print(f"{'mesh':<22} {'scenario':<25} {'basis':<9} {'div1.25':>7} {'div1.1':>6} {'ratios':>11} {'dih':>5} "
          f"{'bend':>5} {'rough':>5} {'resid':>7} {'fail':>4} {'s':>5}")
    figure = {}
    for name, V, F in meshes(data, args.per):
        grid = recognise_grid(F, len(V), V)
        n = grid.size.rows
        for scen, doc in scenarios(V, grid).items():
            c = solve(V, F, {"version": 1, "constraints": doc}, method="project", grid=grid, motion="rigid")
            if c.status == "infeasible":
                print(f"{name:<22} {scen:<25} infeasible centre, skipped")
                continue
            for basis in ("tangent", "data", "jacobian"):
                model = models.get(n)
                if basis != "tangent" and model is None:
                    continue
                a = measure(V, c, F, grid, basis, model, 1.25)
                b = measure(V, c, F, grid, basis, model, 1.1)
                row = {"mesh": name, "grid": n, "scenario": scen, "basis": basis, "centre": c.status,
                       **{k: v for k, v in a.items() if k != "V"}, "diversity_1.1": b["diversity"],
                       "chosen_1.1": b["chosen"], "seconds_1.1": b["seconds"]}
                rows.append(row)
                if name == "quadmesh.obj" and scen == "corners + edge on ground" and "V" in a:
                    figure[basis] = (c.V, a["V"], F)
                print(f"{name:<22} {scen:<25} {basis:<9} {100 * a['diversity']:7.2f} {100 * b['diversity']:6.2f} "
                      f"{a.get('ratio_min', 0):5.2f}..{a.get('ratio_max', 0):4.2f} {a.get('dihedral', 0):5.1f} "
                      f"{a.get('bending', 0):5.2f} {a.get('roughness', 0):5.3f} {a.get('residual', 0):7.1e} "
                      f"{a['failed']:4d} {a['seconds']:5.2f}", flush=True)
    latent_rows = []
    lat = {L: load_model(Path(f)) for L, f in parse_map(args.latent_models).items()}
    if lat:
        n = next(iter(lat.values())).size.rows
        picks = [(name, V, F) for name, V, F in meshes({n: data[n]} if n in data else {}, args.latent_meshes)
                 if recognise_grid(F, len(V), V).size == (n, n)][:args.latent_meshes + 1]
        big = max(lat)
        runs = [(f"latent {L}, trained", lat[L], 8) for L in sorted(lat)]
        runs += [(f"latent {big} through its first {k}", lat[big], k) for k in sorted(lat) if k < big]
        print(f"\n{'model':<32} {'mesh':<22} {'div1.25':>7} {'div1.1':>6} {'ratios':>11} {'dih':>5} {'fail':>4} "
              f"{'s':>5}")
        for name, V, F in picks:
            grid = recognise_grid(F, len(V), V)
            doc = scenarios(V, grid)["corners + edge on ground"]
            c = solve(V, F, {"version": 1, "constraints": doc}, method="project", grid=grid, motion="rigid")
            for label, model, k in runs:
                if k >= model.config.latent:
                    continue
                a = measure(V, c, F, grid, "data", model, 1.25, directions=k)
                b = measure(V, c, F, grid, "data", model, 1.1, directions=k)
                latent_rows.append({"model": label, "mesh": name, **{q: v for q, v in a.items() if q != "V"},
                                    "diversity_1.1": b["diversity"]})
                print(f"{label:<32} {name:<22} {100 * a['diversity']:7.2f} {100 * b['diversity']:6.2f} "
                      f"{a.get('ratio_min', 0):5.2f}..{a.get('ratio_max', 0):4.2f} {a.get('dihedral', 0):5.1f} "
                      f"{a['failed']:4d} {a['seconds']:5.2f}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "latent": latent_rows}, indent=1))
    if args.png and figure:
        from shapemesh.render import render_strip

        order = [b for b in ("tangent", "data", "jacobian") if b in figure]
        F = figure[order[0]][2]
        render_strip(None, F, args.png, rows=[[figure[b][0], *figure[b][1]] for b in order], row_labels=order,
                     titles=["design"] + [f"alt {i + 1}" for i in range(8)], panel=(1.6, 1.3),
                     title="quadmesh.obj, corners held and row 0 on the ground: 8 alternatives per basis")
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
