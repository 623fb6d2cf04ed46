"""Eigen-trained against mix-trained shape spaces: do broader data widen what the latent space reaches?

For one grid size (8x8: the size of the Rhino hypar examples) it builds two
model-store entries with the store's recipe (``shapemesh models build``), one
on ``gen --family eigen`` (the thesis's data) and one on ``--family mix``
(eigen and architectural shells), then measures each on

* **held-out data** of both families (new seeds, never trained on):
  reconstruction error (encode, decode, net+gn; RMS vertex distance after a
  rigid alignment over the diagonal);
* **the Rhino examples** of that size (tests/data, shared/examples): the same;
* **design scenarios** (benchmarks/bench_constrain.py's, in user frames) on
  held-out shells and the examples: how close the thesis's latent search alone
  gets (residual over the diagonal, before any projection), and how many
  scenarios shapemesh's latent pipeline keeps within the goal (exact, every
  edge ratio in [0.8, 1.25]) beside the projection alone.

    nice python benchmarks/bench_families.py [--size 8] [--meshes 2] [--json OUT.json]

Models go to ``--home`` (default /tmp/shapemesh-bench-families) and are reused.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402


def held_out(folder: Path, n: int, family: str, seed: int, count: int) -> Path:
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset

    path = folder / f"heldout-{family}-{n}.h5"
    if not path.exists():
        write_dataset(path, GenSettings(size=n, count=count, val=count, seed=seed, family=family))
        featurize_dataset(path)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=8)
    p.add_argument("--families", nargs="+", default=["eigen", "mix"])
    p.add_argument("--count", type=int, default=200, help="held-out meshes per family")
    p.add_argument("--meshes", type=int, default=2, help="held-out shells meshes for the scenarios")
    p.add_argument("--home", type=Path, default=Path("/tmp/shapemesh-bench-families"))
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    os.environ["SHAPEMESH_HOME"] = str(a.home)
    a.home.mkdir(parents=True, exist_ok=True)

    from bench_constrain import design_cases, examples, measure, user_frame
    from shapemesh.mesh.quad import load_quad_mesh
    from shapemesh.data.store import open_dataset
    from shapemesh.errors import spelled
    from shapemesh.mesh.grid import grid_faces
    from shapemesh.mesh.topology import recognise_grid
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.shape_space import reconstruct_dataset, reconstruct_mesh
    from shapemesh.store import build, entry_path

    n = a.size
    sets = {f: held_out(a.home, n, f, seed=1000 + k, count=a.count) for k, f in enumerate(("eigen", "shells"))}
    rhino = examples(n)
    results = {}
    for family in a.families:
        t0 = time.perf_counter()
        build(n, family=family, progress=False, say=lambda s: print(f"  [{family}] {spelled(s)}", flush=True))
        ae = load_model(entry_path(n, family) / "autoencoder.pt")
        res = {"build_seconds": time.perf_counter() - t0}
        for name, path in sets.items():
            with open_dataset(path) as ds:
                V, X = ds.vertices(), ds.features()
            _, err = reconstruct_dataset(V, X, ae)
            res[f"reconstruct_{name}"] = {"mean": float(err.mean()), "median": float(np.median(err)),
                                          "max": float(err.max())}
        res["reconstruct_examples"] = {}
        for path in rhino:
            m, F = load_quad_mesh(path)
            res["reconstruct_examples"][path.name] = reconstruct_mesh(m.V, F, ae).error
        # scenarios on held-out shells (user frames) and the examples
        F = grid_faces(n)
        jobs = []
        with open_dataset(sets["shells"]) as ds:
            for k in range(a.meshes):
                U, FU, perm, up = user_frame(ds.vertices([k])[0], F, seed=k)
                jobs += [(f"shells {k}", U, FU, C) for _, _, C in design_cases(U, n, up, perm)]
        for path in rhino:
            m, FE = load_quad_mesh(path)
            g = recognise_grid(FE, len(m.V))
            jobs += [(path.name, m.V, FE, C) for _, _, C in design_cases(m.V, n, np.array([0, 0, 1.0]), g.perm)]
        rows = {pipe: [measure(V, FF, ae, C, pipe) for _, V, FF, C in jobs] for pipe in ("project", "thesis",
                                                                                          "latent")}
        goal = lambda r: r["residual"] < 1e-9 and 0.8 <= r["ratio_min"] and r["ratio_max"] <= 1.25  # noqa: E731
        res["scenarios"] = {"cases": len(jobs),
                            "thesis_median_residual": float(np.median([r["residual"] for r in rows["thesis"]])),
                            "within_goal": {pipe: int(sum(goal(r) for r in rs)) for pipe, rs in rows.items()},
                            "median_stretch": {pipe: float(np.median([r["stretch"] for r in rs]))
                                               for pipe, rs in rows.items()}}
        results[family] = res
        print(f"{family}: {json.dumps(res)}", flush=True)

    print(f"\n{n}x{n}, store recipe; reconstruction error (mean / median, % of the diagonal):")
    print("| trained on | held-out eigen | held-out shells | " + " | ".join(p.name for p in rhino)
          + " | scenarios: thesis search residual (median) | within goal: projection / latent + projection |")
    print("|---|---|---|" + "---|" * len(rhino) + "---|---|")
    for family, r in results.items():
        cells = [f"{100 * r[f'reconstruct_{s}']['mean']:.2f} / {100 * r[f'reconstruct_{s}']['median']:.2f}"
                 for s in ("eigen", "shells")]
        cells += [f"{100 * r['reconstruct_examples'][p.name]:.2f}" for p in rhino]
        sc = r["scenarios"]
        cells += [f"{100 * sc['thesis_median_residual']:.2f}%",
                  f"{sc['within_goal']['project']} / {sc['within_goal']['latent']} of {sc['cases']}"]
        print(f"| {family} | " + " | ".join(cells) + " |")
    if a.json:
        a.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
