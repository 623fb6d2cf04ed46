"""The thesis's three constraint experiments (Figures 6.10-6.18), latent search alone and with projection.

For a validation mesh of DATA and an autoencoder AE:

1. one point: the corner (n, n) moved along x by each offset of a sweep;
2. two points squeezed along a diagonal: corners (0, 0) and (n, n) moved
   toward each other in x and y (z kept);
3. a grid line onto a plane x = c: the line of constant x in the start grid
   (our column 0; the thesis calls it a row: in our numbering row 0 runs along
   x, so "row 0 onto x = c" would collapse it), for a sweep of c.

Prints, per case, the largest constraint residual over the bounding-box
diagonal after the latent search (the thesis's method) and after the
projection, the roughness (RMS second difference along grid lines over the
mean edge length) of input, latent result and projected result, and times.

    python benchmarks/bench_constrain.py --model AE.pt --data DATA.h5 [--index 0] [--png DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from shapemesh.constrain import Constraints, constrain_mesh
from shapemesh.data.store import open_dataset
from shapemesh.mesh.grid import column_vertices, grid_faces, vertex_index
from shapemesh.nn.checkpoint import load_model


def cases(V: np.ndarray, n: int):
    corner, origin = int(vertex_index(n, n, n)), int(vertex_index(n, 0, 0))
    for dx in (-0.4, -0.2, 0.2, 0.4):
        C = Constraints()
        C.add(corner, [True] * 3, V[corner] + [dx, 0, 0], "point", f"corner x{dx:+.1f}")
        yield "one point", f"dx={dx:+.1f}", C
    for s in (0.1, 0.2, 0.3):
        C = Constraints()
        C.add(origin, [True] * 3, V[origin] + [s, s, 0], "point", f"(0,0) +{s}")
        C.add(corner, [True] * 3, V[corner] - [s, s, 0], "point", f"(n,n) -{s}")
        yield "two points", f"squeeze {s:.1f}", C
    line = column_vertices(n, 0)
    for c in (-1.2, -1.1, -0.9, -0.8):
        C = Constraints()
        C.add(line, [True, False, False], [c, 0, 0], "plane", f"x={c}")
        yield "line on plane", f"x={c:+.1f}", C


def quick_model(folder: Path) -> tuple[Path, Path]:
    """A 4x4 dataset, integrator and autoencoder, a few epochs each: for a smoke run only."""
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import GenSettings, write_dataset
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.train import train_integrator

    data = folder / "grids4.h5"
    write_dataset(data, GenSettings(size=4, count=400, val=50, seed=0))
    featurize_dataset(data)
    train_integrator(data, folder / "int4.pt", recipe="improved", epochs=10, progress=False)
    train_autoencoder(data, folder / "int4.pt", folder / "ae4.pt", epochs=10, progress=False)
    return data, folder / "ae4.pt"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="autoencoder model file")
    ap.add_argument("--data", help="featurized dataset of the model's grid size")
    ap.add_argument("--quick", action="store_true", help="a smoke run on a tiny 4x4 model trained here (make bench)")
    ap.add_argument("--index", type=int, default=0, help="which validation mesh")
    ap.add_argument("--weight", type=float, default=1e4)
    ap.add_argument("--smooth", type=float, default=1.0, help="the projection's smoothness weight (0: off)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    ap.add_argument("--png", default=None, help="folder for one picture per case")
    a = ap.parse_args()
    if a.quick:
        a.data, a.model = quick_model(Path(tempfile.mkdtemp(prefix="shapemesh-bench-")))
    elif not (a.model and a.data):
        ap.error("--model and --data are needed (or --quick)")
    model = load_model(a.model)
    with open_dataset(a.data) as ds:
        V = ds.vertices([ds.split("val")[a.index]])[0]
    n = model.size
    F = grid_faces(n)
    rows = []
    print(f"{n}x{n}, validation mesh {a.index}, weight {a.weight}, smooth {a.smooth}")
    print(f"{'experiment':<14} {'case':<12} {'latent res/diag':>15} {'projected':>10} "
          f"{'rough in':>8} {'latent':>7} {'proj':>7} {'latent s':>8} {'proj s':>7} {'total s':>7}")
    for exp, case, C in cases(V, n):
        res = constrain_mesh(V, F, model, C, weight=a.weight, smooth=a.smooth)
        r = res.report
        lat, pro = r["latent"], r["projection"]
        rows.append({"experiment": exp, "case": case, "latent_residual": lat["residual_max_over_diagonal"],
                     "projected_residual": pro["residual_max_over_diagonal"], "roughness_input": r["input_roughness"],
                     "roughness_latent": lat["roughness"], "roughness_projected": pro["roughness"],
                     "latent_seconds": lat["seconds"], "projection_seconds": pro["seconds"],
                     "moved_max": pro["moved_max"], "seconds": r["seconds"], "feature_rms": pro["feature_rms"]})
        print(f"{exp:<14} {case:<12} {lat['residual_max_over_diagonal']:>15.2e} "
              f"{pro['residual_max_over_diagonal']:>10.1e} {r['input_roughness']:>8.3f} {lat['roughness']:>7.3f} "
              f"{pro['roughness']:>7.3f} {lat['seconds']:>8.2f} {pro['seconds']:>7.2f} {r['seconds']:>7.2f}")
        if a.png:
            from shapemesh.render import render_constrained

            out = Path(a.png)
            out.mkdir(parents=True, exist_ok=True)
            pts = C.mask.all(1)
            tag = f"{exp}-{case}".replace(" ", "_").replace("=", "")
            render_constrained({"input": V, "latent search": res.V_latent, "projected": res.V}, F,
                               out / f"{n}x{n}_{tag}.png", index=C.index,
                               targets=C.value[pts] if pts.any() else None,
                               planes=None if pts.any() else [("x", float(C.value[0, 0]))], title=f"{exp}, {case}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
