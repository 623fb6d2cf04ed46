"""The results page of ``make reproduce``: the thesis's Chapter 6, ours beside theirs.

:func:`write_report` reads a run folder that the Makefile's ``reproduce``
targets fill, and writes a Markdown page and its figures. It computes nothing
that a command has not already measured except the integration comparisons
(two meshes per size, integrated again by each method) and the interpolation
figures read back from the step files.

The run folder, for each grid size N (this is the one description of it; the
Makefile's targets make these files)::

    gridsN.h5                     gen + featurize: 6000 meshes, 5800 train / 200 val
    intN-thesis.pt                train integrator --recipe thesis   (+ .losses.csv)
    intN-improved.pt              train integrator --recipe improved (+ .losses.csv)
    aeN.pt                        train autoencoder --recipe improved over intN-improved.pt (+ .losses.csv)
    aeN-thesis.pt                 train autoencoder --recipe thesis over intN-improved.pt (+ .losses.csv)
    reconstructN.json             reconstruct gridsN.h5 --model aeN.pt (validation split, net+gn)
    reconstructN-thesis.json      the same with aeN-thesis.pt
    evalN.json                    eval --methods net,net+gn,gn,lm-thesis (improved network)
    evalN-thesis.json             eval --methods net (thesis recipe)
    aN.obj, bN.obj                validation meshes 0 and 1, integrated by gn
    interpN/step_*.obj, strip.png interp aN bN, feature space, gn (continuation)
    interpN-net/...               interp aN bN --method net (the integration network alone)
    interpN-latent/...            interp aN bN --space latent
    interpN-latent-net/...        interp aN bN --space latent --method net
    constrainN/CASE.{obj,json,png} constrain aN (default, auto): point_dxD, squeezeS, plane_xC
    constrainN-latent/...         the same, --method latent
    constrainN-thesis/...         the same, the thesis's search with aeN-thesis.pt
    scenariosN.json               benchmarks/bench_constrain.py: design scenarios, every pipeline

and for each rectangular grid R (``make reproduce RECT=12x7``, the default;
``gen --size 12x7`` makes 7 rows of 12 quads): gridsR.h5, intR-improved.pt,
aeR.pt, evalR.json, reconstructR.json, aR.obj and constrainR/ as above.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import time
from pathlib import Path

import numpy as np

from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import atomic_path

# The thesis's Figure 6.2 ("error per data set", MSE over 200 validation meshes).
THESIS_FIG_6_2 = {
    "network": {4: 0.018586, 8: 0.084803, 16: 0.050732},
    "lm": {4: 0.078949, 8: 0.155008, 16: 1.001953},
}

# Where shapemesh departs from the thesis, and why: the one list (results.md
# shows it; the README links to it).
DEPARTURES = [
    '**Smooth deformations.** The thesis says its coefficients were "biased to higher magnitude eigenvalues", '
    'which gives rough meshes, but its figures show smooth ones. shapemesh damps toward the smooth end: mode '
    "k's coefficient has standard deviation `amplitude * (lambda_1/lambda_k)^decay`, with defaults "
    '`--amplitude 0.8 --decay 2 --inplane 0.25` (decay 2 keeps the expected bending energy finite, so meshes '
    'stay smooth at every grid size; in-plane offsets are a quarter of the out-of-plane ones, so grids bend '
    'like shells and do not fold).',
    '**Canonical frame.** Each sample is centred, then rotated by default to the rotation that best fits it '
    "to the flat start grid (`--align grid`), which depends continuously on the shape. The thesis's "
    'principal-axes frame is `--align pca` (signs made deterministic, rotation proper); it jumps where two '
    'principal variances cross, which a network has to learn around.',
    "**Laplacian normalisation.** SPEC's per-face `1/|f|` (the thesis prints `sqrt(2)/||A||`, equal only with "
    'the Frobenius norm).',
    '**Exact integration first.** `integrate --method gn` (sparse Gauss-Newton from a layout built from the '
    'features) is exact on every mesh; the network is kept for what it is good at (speed in batch, a '
    "differentiable decoder) and `net+gn` refines its output. The thesis's Levenberg-Marquardt from the flat "
    'grid is `--method lm-thesis`.',
    "**Two training recipes.** `train integrator --recipe thesis` is the thesis's network and training as "
    'described (8 x 128 ELU, raw features and coordinates, constant learning rate). `--recipe improved` '
    'standardises the inputs, predicts offsets from the mean shape, trains on the 16 exact symmetric images '
    "of every mesh (the square's symmetries, with and without a mirror), warms the learning rate up to 3e-3 "
    'and decays it by a cosine, and uses a 4 x 192 ELU MLP (with a 64-unit input layer above 1024 features, '
    'for speed): 10x to 12x lower validation error than the thesis recipe on the same data '
    '(docs/benchmarks.md).',
    '**Frozen integrator, standardised autoencoder loss.** The autoencoder trains over a frozen integration '
    'network (so it stays the map from consistent features to vertices) with MSE on standardised features '
    "(the thesis's raw MSE weighs lengths and angles by their units).",
    "**Two autoencoder recipes.** `train autoencoder --recipe thesis` is the thesis's (5 x 512, latent 256, "
    "constant 1e-3, batch 1000, the last epoch). The default, `--recipe improved`, is PCA plus a learned "
    "correction: fixed linear paths on the principal components of the training features beside 3 x 512 "
    "MLPs whose outputs start at zero and are scaled by what PCA leaves (so training starts from PCA and "
    "each step changes the loss in proportion to it), trains on the 16 symmetric images of every mesh, warms up and decays by "
    "a cosine, clips the gradient norm at 1, uses AdamW's weight decay and keeps the best validation epoch, "
    "150 epochs at batch 250. The constraint and interpolation rows use it; the thesis rows use the thesis "
    "recipe's model.",
    "**Constraints that hold, shapes that keep.** Constraints are linear rows (points, axis planes, general "
    "planes, several in one call); a projection moves each constrained vertex only where its constraints "
    "leave it free and fits lengths, angles and a smooth change, so constraints hold to round-off. Motions "
    "that keep the vertical (translations, turns about the up axis; `--motion rigid` for any) are free in "
    "every stage (first the motion that best meets the constraints, then the shape change), so constraints "
    "such a motion can meet are met by one. Every result is measured against the input (edge-length ratios, "
    "the fold change over both diagonal splits of every quad and every edge between two quads, bending "
    "energy); beyond `--max-stretch` (1.25) or `--max-fold` (20 degrees) it is reported as distorted and "
    "`constrain` exits with code 3. `--no-project` gives the thesis's result alone.",
    "**The default is what measured best.** Every pipeline is measured against the projection alone on the "
    "design scenarios below; `constrain`'s default, `--method auto`, is the projection, with the latent "
    "pipeline tried where the projection distorts (the better kept): each learned space rescued some of the "
    "cases the projection distorted, and lost others the projection met.",
    "**Grid lines.** In our canonical numbering row 0 runs along x, so 'row 0 onto a plane x = c' would "
    'collapse the row; the plane experiment uses column 0, the grid line of constant x.',
    "**Latent search over the input's change.** `constrain --method latent` searches "
    "`decode(l) + V_in - decode(l0)` rather than `decode(l)`: at the start the mesh is the input itself, "
    "not its reconstruction, and what the autoencoder cannot express of it stays (`--no-detail` is the "
    "thesis's search). The thesis gives no w; ours is 1e4 (the thesis rows on this page use 100). The "
    "grid numbering it searches in is chosen from the shape (the symmetry the autoencoder reconstructs "
    "best), so a renumbered file gives the same search.",
    "**16x16 thesis-recipe autoencoder: 250 epochs**, as the thesis's Figure 6.9 says it trained it; 4x4 "
    "and 8x8 train the stated 400.",
    "**Absolute figures.** The thesis does not give its generator's constants, so our data are not its data: "
    "absolute MSE figures compare loosely with the thesis's; what holds is the comparison of methods on the "
    'same data.',
]


def _load_json(path: Path):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ShapemeshError(f"{path} is missing: run `make reproduce` (or the step that makes it)") from None
    except json.JSONDecodeError as e:
        raise ShapemeshError(f"{path} is not valid JSON ({e.msg}, line {e.lineno})") from None


def _need(path: Path) -> Path:
    if not path.exists():
        raise ShapemeshError(f"{path} is missing: run `make reproduce` (or the step that makes it)")
    return path


def _sci(x: float, digits: int = 2) -> str:
    if x is None or not np.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    return f"{x:.{digits}e}".replace("e-0", "e-").replace("e+0", "e+")


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _by_method(rows: list[dict]) -> dict[str, dict]:
    return {r["method"]: r for r in rows}


def spike_ratio(val_loss, after: int = 10) -> float:
    """The largest validation loss after epoch ``after`` over the best before it (1: never above its best)."""
    v = np.asarray([np.nan if x is None else x for x in val_loss], dtype=float)
    if len(v) <= after:
        return 1.0
    best = np.fmin.accumulate(v)
    return max(1.0, float(np.nanmax(v[after:] / best[after - 1:-1])))


def _collapse(run: Path, n: int, name: str = "ae{n}-thesis") -> str:
    """A sentence when an autoencoder ended far above its best validation loss (a spike it never left)."""
    tr = _training(run / f"{name.format(n=n)}.pt")
    if tr.get("fit", {}).get("keep_best"):
        return ""  # its weights are those of its best epoch, whatever came after
    h = tr.get("history", {})
    v = np.asarray(h.get("val_loss", []), dtype=float)
    if len(v) < 2 or not v[-1] > 2 * v.min():
        return ""
    best, epochs = int(np.argmin(v)), h.get("epoch", list(range(1, len(v) + 1)))
    spike = int(np.flatnonzero(v[best:] > 2 * v[best])[0]) + best
    # Standardised features: a loss of 1 is what predicting the mean shape scores.
    what = ("so it decodes every latent vector to nearly the mean shape, and the thesis rows here show what "
            "a collapsed model does" if v[-1] > 0.5 else
            f"{v[-1] / v.min():.1f} times its best")
    return (f"This run's {n}x{n} autoencoder at the thesis's settings spiked at epoch {epochs[spike]} and never "
            f"recovered: its validation loss ended at {v[-1]:.3g}, against {v.min():.3g} at its best (epoch "
            f"{epochs[best]}), {what}; the improved recipe keeps its best epoch. ")


def _training(model_path: Path) -> dict:
    from shapemesh.nn.checkpoint import load_model

    m = load_model(_need(model_path))
    return m.training


class _Figures:
    """Writes figures into the figures folder and names them relative to the page."""

    def __init__(self, folder: Path, page: Path):
        self.folder, self.page = folder, page
        folder.mkdir(parents=True, exist_ok=True)

    def path(self, name: str) -> Path:
        return self.folder / name

    def link(self, name: str) -> str:
        return os.path.relpath(self.folder / name, self.page.parent).replace(os.sep, "/")

    def copy(self, src: Path, name: str) -> str:
        with atomic_path(self.folder / name) as tmp:
            shutil.copyfile(_need(src), tmp)
        return self.link(name)


def _integration_section(run: Path, sizes: list[int], figs: _Figures, say) -> list[str]:
    evals = {n: _by_method(_load_json(run / f"eval{n}.json")) for n in sizes}
    thesis_net = {n: _by_method(_load_json(run / f"eval{n}-thesis.json"))["net"] for n in sizes}
    rows_def = [
        ("thesis: integration network (reported)", lambda n: (THESIS_FIG_6_2["network"].get(n), None, None)),
        ("thesis: Levenberg-Marquardt, MATLAB (reported)", lambda n: (THESIS_FIG_6_2["lm"].get(n), None, None)),
        ("ours: lm-thesis (the thesis's LM, flat start)", lambda n: _cells(evals[n]["lm-thesis"])),
        ("ours: network, thesis recipe", lambda n: _cells(thesis_net[n])),
        ("ours: network, improved recipe", lambda n: _cells(evals[n]["net"])),
        ("ours: gn (exact)", lambda n: _cells(evals[n]["gn"])),
        ("ours: net+gn", lambda n: _cells(evals[n]["net+gn"])),
    ]
    out = ["## Integration: the thesis's Figure 6.2", "",
           "Validation split, features as stored (float32). MSE: mean over meshes of the "
           "per-mesh mean squared vertex error in the canonical frame, the thesis's measure. Outliers: meshes "
           "whose RMS vertex error after a rigid alignment exceeds 1% of their bounding-box diagonal. Time: "
           "ms per mesh on this machine (network: whole batch; gn and net+gn after the one-off solver "
           "planning).", ""]
    head = ["method"] + [f"{n}x{n} MSE" for n in sizes] + [f"{n}x{n} outliers" for n in sizes] + \
        [f"{n}x{n} ms/mesh" for n in sizes]
    rows = []
    for name, fn in rows_def:
        cells = [fn(n) for n in sizes]
        rows.append([name] + [_sci(c[0]) for c in cells] + ["-" if c[1] is None else str(c[1]) for c in cells]
                    + ["-" if c[2] is None else f"{c[2]:.3g}" for c in cells])
    out += [_table(head, rows), ""]

    # Figures 6.3-6.5: an LM success and an LM failure per size.
    out += ["### Integration examples: the thesis's Figures 6.3-6.5", "",
            "For each size, the validation mesh where `lm-thesis` does best (top) and where it does worst "
            "(bottom), integrated by each method; panel titles give the vertex MSE against the ground truth.", ""]
    for n in sizes:
        name = f"integration{n}.png"
        say(f"integration examples {n}x{n}")
        _comparison(run, n, evals[n]["lm-thesis"], figs.path(name))
        out += [f"![{n}x{n}: ground truth, lm-thesis, networks, net+gn]({figs.link(name)})", ""]
    return out


def _cells(row: dict):
    return row["mse"], row["outliers"], row["ms_per_mesh"]


def _comparison(run: Path, n: int, lm_row: dict, path: Path) -> None:
    from shapemesh.data.store import open_dataset
    from shapemesh.integration import integrate
    from shapemesh.nn.checkpoint import load_model
    from shapemesh.render import render_comparison

    per = np.asarray(lm_row.get("per_mesh_mse_aligned") or [], float)
    if per.size == 0:
        raise ShapemeshError(f"{run / f'eval{n}.json'} has no per-mesh errors: re-run its eval "
                             "(delete the file and run make reproduce)")
    picks = [int(np.argmin(per)), int(np.argmax(per))]
    with open_dataset(_need(run / f"grids{n}.h5")) as ds:
        idx = ds.split("val")[picks]
        X, T, layout, F = ds.features(idx), ds.vertices(idx), ds.layout(), ds.faces
        align = ds.settings.get("align", "grid")
    nets = {"thesis": load_model(_need(run / f"int{n}-thesis.pt")),
            "improved": load_model(_need(run / f"int{n}-improved.pt"))}
    common = dict(size=n, align=align, workers=1)
    others = {
        "lm-thesis": integrate(X, layout, T.shape[1], method="lm-thesis", **common).V,
        "network (thesis recipe)": integrate(X, layout, T.shape[1], method="net", model=nets["thesis"], **common).V,
        "network (improved)": integrate(X, layout, T.shape[1], method="net", model=nets["improved"], **common).V,
        "net+gn": integrate(X, layout, T.shape[1], method="net+gn", model=nets["improved"], **common).V,
    }
    render_comparison(T, others, F, path, row_labels=[f"LM best (val {picks[0]})", f"LM worst (val {picks[1]})"],
                      title=f"{n}x{n} validation meshes")


def _loss_section(run: Path, sizes: list[int], figs: _Figures) -> list[str]:
    from shapemesh.render import plot_losses

    out = ["## Training: the thesis's Figures 6.1 and 6.9", ""]
    rows = []
    for n in sizes:
        runs = {}
        for recipe in ("thesis", "improved"):
            model = run / f"int{n}-{recipe}.pt"
            tr = _training(model)
            runs[recipe] = _need(run / f"int{n}-{recipe}.losses.csv")
            rows.append([f"{n}x{n}", f"integrator, {recipe} recipe", str(tr.get("fit", {}).get("epochs", "-")),
                         _sci(tr.get("val_mse", tr.get("val_loss", float("nan")))),
                         f"{tr.get('history', {}).get('seconds', [float('nan')])[-1]:.0f}"])
        name = f"integrator_losses{n}.png"
        plot_losses(runs, figs.path(name), title=f"integration network {n}x{n} (vertex MSE; normalised "
                    "for improved)")
        out += [f"![integrator losses {n}x{n}]({figs.link(name)})", ""]
    ae_runs = {}
    for n in sizes:
        for name, recipe in ((f"ae{n}-thesis", "thesis"), (f"ae{n}", "improved")):
            tr = _training(run / f"{name}.pt")
            ae_runs[f"{n}x{n} {recipe}"] = _need(run / f"{name}.losses.csv")
            rows.append([f"{n}x{n}", f"autoencoder, {recipe} recipe", str(tr.get("fit", {}).get("epochs", "-")),
                         f"{_sci(tr.get('val_feature_mse'))} (features), {_sci(tr.get('val_vertex_mse'))} "
                         "(vertices)", f"{tr.get('history', {}).get('seconds', [float('nan')])[-1]:.0f}"])
    plot_losses(ae_runs, figs.path("autoencoder_losses.png"), title="autoencoder (standardised feature MSE)")
    out += [f"![autoencoder losses]({figs.link('autoencoder_losses.png')})", "",
            "Final validation loss and training time on this machine (one thread per job, `make -j2`):", "",
            _table(["grid", "model", "epochs", "validation MSE", "train s"], rows), "",
            "The improved integrator's curve is its loss on normalised outputs, so its level is not the "
            "vertex MSE; the table gives the vertex MSE of both.", ""]
    return out


RECONSTRUCTION_GOAL = 0.005


def _shape_space_section(run: Path, sizes: list[int]) -> list[str]:
    """How well each autoencoder reconstructs the validation meshes, and whether its training spiked."""
    out = ["## The learned shape space: reconstruction", "",
           "Every validation mesh sent through the latent space (`shapemesh reconstruct`: encode, decode, "
           "integrate by net+gn). Error: RMS vertex distance after the best rigid alignment over the "
           "bounding-box diagonal; the goal is at most 0.5% on average. Spikes: the largest validation loss "
           "after the 10th epoch over the best before it (the goal is below 2). The thesis recipe's loss is "
           "that of its last epoch, the improved recipe's that of its best (kept).", ""]
    rows = []
    for n in sizes:
        for suffix, recipe in (("-thesis", "thesis"), ("", "improved")):
            r = _load_json(run / f"reconstruct{n}{suffix}.json")
            tr = _training(run / f"ae{n}{suffix}.pt")
            h = tr.get("history", {})
            spikes = spike_ratio(h.get("val_loss", []))
            latent = tr.get("recipe_settings", {}).get("latent", 256)
            rows.append([f"{n}x{n}", recipe, str(latent), str(len(h.get("epoch", []))),
                         str(h.get("best_epoch") or int(np.nanargmin(np.asarray(h["val_loss"], float))) + 1),
                         f"{spikes:.2f}", f"{100 * r['mean_error']:.2f}%", f"{100 * r['median_error']:.2f}%",
                         f"{100 * r['max_error']:.2f}%", f"{r['over_0.5%']} / {r['meshes']}",
                         "yes" if r["mean_error"] <= RECONSTRUCTION_GOAL and spikes < 2 else "no"])
    out += [_table(["grid", "recipe", "latent", "epochs", "best epoch", "spikes", "mean error", "median",
                    "max", "meshes over 0.5%", "goal met"], rows), "",
            "The improved recipe starts from PCA (fixed linear paths on the principal components of the "
            "training features, the MLPs' outputs at zero) and keeps its best epoch, so it cannot end worse "
            "than PCA on the validation split; `benchmarks/bench_autoencoder.py` measures it against PCA and "
            "smaller latent sizes (docs/benchmarks.md).", ""]
    return out


def _interp_section(run: Path, sizes: list[int], figs: _Figures) -> list[str]:
    from shapemesh.mesh.obj import read_obj

    out = ["## Interpolation: the thesis's Figures 6.6-6.8", "",
           "Validation meshes 0 and 1 of each size, 6 steps. Top row of each strip: ours (linear in lengths "
           "and angles, each step integrated by Gauss-Newton from the previous step, or by the network alone; "
           "or linear between autoencoder encodings); bottom row: "
           "the thesis's alternative, vertex positions blended directly. Length deviation: the largest distance "
           "of a step's edge lengths from the straight line between A's and B's, over the mean length (a "
           "vertex blend shortens every edge that turns, so a bending shape shrinks).", ""]
    rows = []
    kinds = (("features, gn", ""), ("features, net alone", "-net"), ("latent, gn", "-latent"),
             ("latent, net alone", "-latent-net"))
    for n in sizes:
        A, B = read_obj(_need(run / f"a{n}.obj")), read_obj(_need(run / f"b{n}.obj"))
        diag = float(np.linalg.norm(A.V.max(0) - A.V.min(0)))
        for label, suffix in kinds:
            folder = run / f"interp{n}{suffix}"
            info = _load_json(folder / "interp.json")
            steps = sorted(folder.glob("step_*.obj"))
            V0, V1 = read_obj(steps[0]).V, read_obj(steps[-1]).V
            b_index = np.asarray(info.get("b_index", np.arange(len(B.V))))  # B matched to A's numbering
            ends = max(np.abs(V0 - A.V).max(), np.abs(V1 - B.V[b_index]).max()) / diag
            jumps = info.get("jump_ratio", {})
            rows.append([f"{n}x{n}", label, _sci(ends), _sci(max(info["length_deviation"])),
                         _sci(max(info["vertex_blend_length_deviation"])),
                         f"{jumps.get('ours', float('nan')):.2f} / {jumps.get('vertex_blend', float('nan')):.2f}",
                         f"{info['ms_per_step']:.1f}"])
            if suffix in ("", "-latent"):
                name = f"interp{n}{suffix}.png"
                out += [f"![{n}x{n} interpolation, {label}]({figs.copy(folder / 'strip.png', name)})", ""]
    out += [_table(["grid", "interpolation", "ends vs A and B (max error / diagonal)", "max length deviation",
                    "vertex blend's", "worst step / mean step: ours / vertex blend", "ms per step"], rows), "",
            "Every method and space returns A and B themselves as the first and last steps: each end's "
            "difference from its integrated image (the network's error, the autoencoder's reconstruction "
            "error) is blended out along the path. Worst step over mean step: the largest step-to-step "
            "vertex move (each vertex to itself, in place) over the mean one; a jump between fold basins shows as a "
            "ratio well above 2, and Gauss-Newton from the previous step (continuation) keeps to one branch. "
            "B is matched to A by the grid symmetry whose features are closest to A's (`--match auto`). Time: "
            "the integrations (and encoding and decoding) of all steps, on this machine, over the number of "
            "steps.", ""]
    return out


CASE = re.compile(r"(point_dx|squeeze|plane_x)(-?[0-9.]+)\.json$")
EXPERIMENTS = {"point_dx": ("one point", "corner (n, n) moved by dx along x"),
               "squeeze": ("two points", "corners (0, 0) and (n, n) squeezed by s in x and y"),
               "plane_x": ("line on plane", "column 0 onto the plane x = c")}


def _cases(folder: Path) -> list[tuple[str, float, Path]]:
    cases = sorted((m.group(1), float(m.group(2)), p) for p in folder.glob("*.json") if (m := CASE.search(p.name)))
    if not cases:
        raise ShapemeshError(f"{folder} has no constraint reports: run make reproduce")
    return cases


def _constrain_section(run: Path, sizes: list[int], figs: _Figures) -> list[str]:
    out = ["## Constraints: the thesis's Figures 6.10-6.18", "",
           "Validation mesh 0 of each size, constrained three ways (`shapemesh constrain`). *Thesis*: its "
           "latent-space L-BFGS over the decoded shape, w = 100, no free rigid motion, no projection "
           "(`--method latent --no-detail --weight 100 --motion none --no-project`; the thesis gives no w). "
           "*Latent*: shapemesh's latent search (the input moved by the decoded change, w = 1e4, the rigid "
           "motion free), then the exact projection (`--method latent`). *Default*: `--method auto`, the "
           "projection from the input and, where it distorts, the latent pipeline too, the less stretched "
           "kept. Residual: the largest distance of a constrained vertex from its target over the "
           "bounding-box diagonal. Stretch: the largest factor by which an edge grew or shrank against the "
           "input (rigid motions aside; above 1.25 the result is 'distorted', exit code 3). Roughness: RMS "
           "second difference along grid lines over the mean edge length (smaller is smoother). One point "
           "moved is met by a translation: the shape is free to move, so nothing bends.", ""]
    worst = 0.0
    for n in sizes:
        ours = _cases(run / f"constrain{n}")
        latent = {(k, v): p for k, v, p in _cases(run / f"constrain{n}-latent")}
        thesis = {(k, v): p for k, v, p in _cases(run / f"constrain{n}-thesis")}
        rows, pictures = [], []
        for kind, value, path in ours:
            r = _load_json(path)
            th = _load_json(thesis[(kind, value)]) if (kind, value) in thesis else None
            la = _load_json(latent[(kind, value)]) if (kind, value) in latent else None
            worst = max(worst, r["residual_max_over_diagonal"])
            label = EXPERIMENTS[kind][0]
            d = r["distortion"]
            rows.append([label, f"{value:+g}",
                         _sci(th["residual_max_over_diagonal"]) if th else "-",
                         f"{th['distortion']['stretch']:.3f}" if th else "-",
                         f"{la['distortion']['stretch']:.3f} / {la['roughness']:.3f}" if la else "-",
                         f"{r['method']}, {r['status']}", _sci(r["residual_max_over_diagonal"]),
                         f"{d['stretch']:.3f}", f"{d['dihedral_change_max_degrees']:.1f}",
                         f"{d['bending_energy_after'] / max(d['bending_energy_before'], 1e-12):.2f}",
                         f"{r['input_roughness']:.3f} / {r['roughness']:.3f}", f"{r['seconds']:.2f}"])
            png = path.with_suffix(".png")
            if la is not None and latent[(kind, value)].with_suffix(".png").exists():
                png = latent[(kind, value)].with_suffix(".png")  # it shows the latent search's stage too
            if png.exists():
                pictures.append((label, value, figs.copy(png, f"constrain{n}_{path.stem}.png")))
        out += [f"### {n}x{n}", "", *([_collapse(run, n), ""] if _collapse(run, n) else []),
                _table(["experiment", "value", "thesis: residual", "thesis: stretch", "latent: stretch / roughness",
                        "default: method, status", "residual", "stretch", "dihedral change (deg)",
                        "bending after / before", "roughness input / result", "s"], rows), ""]
        # One picture per experiment inline (the largest value), the rest linked.
        shown = {}
        for label, value, link in pictures:
            if label not in shown or abs(value) > abs(shown[label][0]):
                shown[label] = (value, link)
        for label, (value, link) in shown.items():
            out += [f"![{n}x{n} {label}, {value:+g}: input, latent search, result]({link})", ""]
        others = [f"[{label} {value:+g}]({link})" for label, value, link in pictures
                  if shown[label][1] != link]
        if others:
            out += ["Other cases: " + ", ".join(others) + ".", ""]
    out += [f"Largest residual of the default, over every case and size: {_sci(worst)} of the diagonal "
            f"(goal: below 1e-9). Time: the whole constraint solve (after reading the mesh and loading the model), while `make -j2` ran "
            "other jobs; docs/benchmarks.md has it on quiet cores.", ""]
    return out


PIPELINE_NAMES = {"project": "projection alone (a)", "thesis": "thesis's latent search (b)",
                  "latent": "latent search + projection (c)", "auto": "default: auto"}


def _verdict(summary: dict) -> str:
    """What the figures say about the default, in words (computed, so it cannot go stale)."""
    a, c, auto = (summary[k]["within_goal"] for k in ("project", "latent", "auto"))
    if auto >= max(a, c):
        return (f"The default, auto, kept {auto}: as many as the better of the two or more, at the projection's "
                "speed where the projection suffices.")
    return (f"The default, auto, kept {auto}, fewer than the better pipeline ({max(a, c)}): here the default "
            "should be revisited.")


def _scenario_section(run: Path, sizes: list[int]) -> list[str]:
    """The design scenarios of benchmarks/bench_constrain.py: does the learned space beat the projection?"""
    out = ["## Does the learned space earn its place?", "",
           "Design scenarios (`benchmarks/bench_constrain.py`, run by `make reproduce`) on validation meshes "
           "and the Rhino examples of each size, each mesh in a user frame (renumbered, rotated, scaled by 3.7, "
           "moved far off the origin): the four corners held and the middle raised by 5, 10 and 20% of the "
           "diagonal; grid row 0 onto the ground plane; two sides onto two planes 5% outside the mesh; two "
           "corners squeezed together by 5 and 10% of the diagonal. Pipelines: (a) the projection alone, from "
           "the input; (b) the thesis's latent search; (c) shapemesh's latent search then the projection; and "
           "the default, `auto`. 'Within goal': exact and every edge ratio within [0.8, 1.25]. Medians over "
           "the scenarios; bending: the discrete-shells bending energy after over before.", ""]
    for n in sizes:
        path = run / f"scenarios{n}.json"
        if not path.exists():
            continue
        data = _load_json(path)
        summary, rows = data["summary"], data["rows"]
        table = [[PIPELINE_NAMES.get(p, p), f"{s['met']} / {s['cases']}", str(s["distorted"]), str(s["approximate"]),
                  str(s["within_goal"]), f"{s['median_stretch']:.3f}", f"{s['median_bending_ratio']:.2f}",
                  f"{s['median_dihedral']:.1f}", f"{s['median_seconds']:.2f}"] for p, s in summary.items()]
        out += [f"### {n}x{n}", "",
                _table(["pipeline", "met", "distorted", "not met exactly", "within goal", "stretch",
                        "bending after / before", "dihedral change (deg)", "s"], table), ""]
        # Per scenario: where the learned space beat the projection, and where not.
        by = {}
        for r in rows:
            if not r["scenario"].startswith("thesis"):
                by.setdefault((r["mesh"], r["scenario"], r["case"]), {})[r["pipeline"]] = r
        better = [k for k, v in by.items() if v["latent"]["stretch"] < v["project"]["stretch"] - 1e-3]
        worse = [k for k, v in by.items() if v["latent"]["stretch"] > v["project"]["stretch"] + 1e-3]
        smoother = [k for k, v in by.items() if v["latent"]["bending_ratio"] < v["project"]["bending_ratio"] - 1e-2]
        cases = [[m, f"{sc} {c}", f"{v['project']['stretch']:.3f}", f"{v['latent']['stretch']:.3f}",
                  f"{v['auto']['stretch']:.3f} ({v['auto']['status']})",
                  f"{v['project']['bending_ratio']:.2f}", f"{v['latent']['bending_ratio']:.2f}",
                  f"{v['project']['dihedral_max']:.1f}", f"{v['latent']['dihedral_max']:.1f}"]
                 for (m, sc, c), v in by.items()]
        out += [_table(["mesh", "scenario", "stretch (a)", "stretch (c)", "stretch, default", "bending (a)",
                        "bending (c)", "dihedral (a)", "dihedral (c)"], cases), ""]

        def names(keys):
            kinds = sorted({f"{sc} {c}" for _, sc, c in keys})
            return ", ".join(kinds) if kinds else "none"

        sa, sc_ = summary["project"], summary["latent"]
        out += [f"**In words, {n}x{n}.** " + _collapse(run, n, "ae{n}") + f"The projection alone kept {sa['within_goal']} of {sa['cases']} scenarios "
                f"within the goal, the learned space (c) {sc_['within_goal']}, the default "
                f"{summary['auto']['within_goal']}; the thesis's search alone met none exactly "
                f"({summary['thesis']['met']} met). The learned space stretched the mesh less than the projection "
                f"in {len(better)} cases ({names(better)}) and more in {len(worse)} ({names(worse)}); it bent it "
                f"less (lower bending energy) in {len(smoother)} of {len(by)}. Its median dihedral change is "
                f"{sc_['median_dihedral']:.1f} deg against the projection's {sa['median_dihedral']:.1f}, and it "
                f"takes {sc_['median_seconds']:.2f} s against {sa['median_seconds']:.2f} s. "
                + _verdict(summary), ""]
    return out


def _run_time(run: Path) -> str:
    """The run's wall time, from its first file (a dataset) to its newest."""
    files = [p for p in run.rglob("*") if p.is_file()]
    first = min(p.stat().st_mtime for p in run.glob("grids*.h5"))
    last = max(p.stat().st_mtime for p in files)
    # A dataset is written at the end of its own gen and featurize; those took
    # seconds, so the span from it is the run's time to within them. File times
    # cannot tell a long training from an idle gap, so a folder remade in part
    # is only flagged, not measured; the training times are in their table.
    return (f"Run time: {(last - first) / 60:.0f} min of wall time from the first dataset to the last file "
            f"({len(files)} files in `{run.name}/`). make redoes only what is missing or out of date, so for a "
            "folder remade in part the span includes "
            "the time between the runs; each training's own time is in the table below.")


def _rect_section(run: Path, rects: list[str], figs: _Figures) -> list[str]:
    """The rectangular grids: the same integration, reconstruction and constraint figures, one table each."""
    out = ["## Rectangular grids", "",
           "The same workflow on a rectangular grid (`gen --size 12x7`: 7 rows of 12 quads, the longer side "
           "along x, square quads, 6000 meshes as above; the improved recipes; the 4 symmetries of a rectangle "
           "in the augmentation). The thesis has no rectangular experiment, so there is nothing of theirs to "
           "set beside these.", ""]
    rows, recon, cons, pictures, trained = [], [], [], [], []
    for r in rects:
        with _open(run / f"grids{r}.h5") as ds:
            label = f"{r} ({ds.size.label} quads)"
        ev = _by_method(_load_json(run / f"eval{r}.json"))
        for method in ("lm-thesis", "net", "gn", "net+gn"):
            if method in ev:
                mse, outliers, ms = _cells(ev[method])
                rows.append([label, method, _sci(mse), str(outliers), f"{ms:.3g}"])
        rc = _load_json(run / f"reconstruct{r}.json")
        ti, ta = _training(run / f"int{r}-improved.pt"), _training(run / f"ae{r}.pt")
        h = ta.get("history", {})
        trained.append(f"{label}: integrator {ti.get('fit', {}).get('epochs', '-')} epochs in "
                       f"{ti.get('history', {}).get('seconds', [float('nan')])[-1]:.0f} s (validation MSE "
                       f"{_sci(ti.get('val_mse', float('nan')))}), autoencoder {ta.get('fit', {}).get('epochs', '-')} "
                       f"epochs in {h.get('seconds', [float('nan')])[-1]:.0f} s")
        recon.append([label, f"{spike_ratio(h.get('val_loss', [])):.2f}", f"{100 * rc['mean_error']:.2f}%",
                      f"{100 * rc['median_error']:.2f}%", f"{100 * rc['max_error']:.2f}%",
                      f"{rc['over_0.5%']} / {rc['meshes']}"])
        for kind, value, path in _cases(run / f"constrain{r}"):
            c = _load_json(path)
            d = c["distortion"]
            cons.append([label, EXPERIMENTS[kind][0], f"{value:+g}", f"{c['method']}, {c['status']}",
                         _sci(c["residual_max_over_diagonal"]), f"{d['stretch']:.3f}",
                         f"{d['dihedral_change_max_degrees']:.1f}",
                         f"{c['input_roughness']:.3f} / {c['roughness']:.3f}"])
            if path.with_suffix(".png").exists() and kind == "plane_x" and value == max(
                    v for k, v, _ in _cases(run / f"constrain{r}") if k == "plane_x"):
                pictures.append((label, value, figs.copy(path.with_suffix(".png"), f"constrain{r}_{path.stem}.png")))
    out += ["Integration of the validation split (as in Figure 6.2's table: MSE in the canonical frame, "
            "outliers over 1% of the diagonal, ms per mesh):", "",
            _table(["grid", "method", "MSE", "outliers", "ms/mesh"], rows), "",
            "Reconstruction through the learned space (`shapemesh reconstruct`, net+gn; error as in the "
            "reconstruction section):", "",
            _table(["grid", "spikes", "mean error", "median", "max", "meshes over 0.5%"], recon), "",
            "Training (one thread, on this machine): " + "; ".join(trained) + ".", "",
            "Constraints on validation mesh 0 (`shapemesh constrain`, the default pipeline; the cases of the "
            "square grids' sweeps, the corner being vertex (M, N)):", "",
            _table(["grid", "experiment", "value", "method, status", "residual", "stretch", "dihedral change (deg)",
                    "roughness input / result"], cons), ""]
    for label, value, link in pictures:
        out += [f"![{label} column 0 onto x = {value:+g}: input, result]({link})", ""]
    return out


def _open(path: Path):
    from shapemesh.data.store import open_dataset

    return open_dataset(_need(path))


def write_report(run, sizes, out, figures, *, progress=None, rects=()) -> Path:
    """Write the results page of a ``make reproduce`` run.

    Parameters
    ----------
    run : path
        The run folder (layout in this module's docstring).
    sizes : list of int
        Grid sizes to report, e.g. [4, 8, 16].
    rects : list of str
        Rectangular grids, as the run folder names them (e.g. ['12x7']).
    out : path
        The Markdown page.
    figures : path
        Folder for its figures (created).
    progress : callable(str), optional
        Told what is being made.

    Returns
    -------
    Path of the page.
    """
    import torch

    run, out, figures = Path(run), Path(out), Path(figures)
    if not run.is_dir():
        raise ShapemeshError(f"{run} is not a folder: run `make reproduce` first")
    if not sizes:
        raise ParameterError("sizes", "is empty")
    say = progress or (lambda s: None)
    figs = _Figures(figures, out)
    from shapemesh.data.store import open_dataset

    with open_dataset(_need(run / f"grids{sizes[0]}.h5")) as ds:
        count, n_val = ds.count, len(ds.split("val"))
    page = ["# Results: the thesis's experiments, reproduced", "",
            "Generated by `make reproduce` (`shapemesh report`); do not edit by hand. "
            f"{count} meshes per size ({count - n_val} train, {n_val} validation), grid sizes "
            f"{', '.join(f'{n}x{n}' for n in sizes)}. Machine: {platform.machine()}, {os.cpu_count()} cores, "
            f"{platform.system()}, Python {platform.python_version()}, torch {torch.__version__}. "
            f"Written {time.strftime('%Y-%m-%d')}.", "",
            "The thesis's figures are quoted where it gives numbers; everything else on this page was measured "
            "by the run that wrote it.", "", _run_time(run), ""]
    say("training curves")
    page += _loss_section(run, sizes, figs)
    page += _integration_section(run, sizes, figs, say)
    page += _shape_space_section(run, sizes)
    say("interpolation")
    page += _interp_section(run, sizes, figs)
    say("constraints")
    page += _constrain_section(run, sizes, figs)
    page += _scenario_section(run, sizes)
    if rects:
        say("rectangular grids")
        page += _rect_section(run, list(rects), figs)
    page += ["## Where shapemesh departs from the thesis", ""] + [f"- {d}" for d in DEPARTURES] + [""]
    with atomic_path(out) as tmp:
        tmp.write_text("\n".join(page))
    return out
