"""Commands over meshes and datasets: gen, featurize, info, render."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, check_output, command, grid_size_option, progress_bar, say, weld_for
from shapemesh.errors import ShapemeshError


@command(app)
def gen(
    size: str = typer.Option(..., "--size", metavar="N|MxN", callback=grid_size_option, help="Grid size: N for N x N quads, (N+1)^2 vertices; "
                             "MxN (e.g. 12x7) for a rectangle, generated with its longer side along x (7 rows of "
                             "12 quads, both 12x7 and 7x12)."),
    count: int = typer.Option(..., "-n", "--count", help="Number of meshes."),
    out: Path = typer.Option(..., "-o", "--out", help="Output dataset (.h5)."),
    val: int = typer.Option(None, "--val", help="Validation meshes \\[default: 200, or a fifth when -n < 1000]."),
    seed: int = typer.Option(0, "--seed", help="Seeds the coefficients and the split."),
    align: str = typer.Option("grid", "--align", help="Canonical frame: 'grid' (best rigid fit to the start "
                              "grid) or 'pca' (the thesis's principal axes)."),
    modes: int = typer.Option(100, "--modes", help="Smoothest eigenmodes used (capped at vertices - 1)."),
    amplitude: float = typer.Option(0.8, "--amplitude", help="Std of the smoothest mode's z coefficient (grid's "
                                    "longer side 2)."),
    inplane: float = typer.Option(0.25, "--inplane", help="In-plane (x, y) amplitude relative to z."),
    decay: float = typer.Option(2.0, "--decay", help="sigma_k = amplitude * (lambda_1/lambda_k)^decay."),
    lam: float = typer.Option(2.0, "--lam", help="Lambda of the Alexa-Wardetzky Laplacian."),
    family: str = typer.Option("eigen", "--family", help="eigen (the thesis's eigenmode deformations), shells "
                               "(hypars, barrel vaults, domes, saddles, translational and ruled surfaces at random "
                               "proportions and rises, with eigenmode detail on top) or mix (each mesh either)."),
    detail: float = typer.Option(0.3, "--detail", help="For shells: the eigenmode detail's amplitude relative to "
                                 "eigen's."),
):
    """Generate a dataset of grids deformed by smooth Laplacian eigenmodes (or shell surfaces, --family)."""
    from shapemesh.data.generate import GenSettings, write_dataset
    from shapemesh.mesh.grid import size_label

    check_output(out, force_suffix=(".h5", ".hdf5"), makes="dataset")
    settings = GenSettings(size=size, count=count, val=val, seed=seed, modes=modes, amplitude=amplitude,
                           inplane=inplane, decay=decay, lam=lam, align=align, family=family,
                           detail=detail).check()
    label = size_label(settings.size)  # the longer side along x: 7x12 for --size 12x7
    with progress_bar(count, f"gen {label}") as advance:
        write_dataset(out, settings, progress=advance)
    say(f"wrote {out}: {count} meshes of {label} quads ({count - settings.val} train, {settings.val} val)")


@command(app)
def featurize(
    src: Path = typer.Argument(..., help="A dataset (.h5) or a quad mesh (.obj)."),
    out: Path = typer.Option(None, "-o", "--out", help="Output .h5 \\[default: the dataset itself, in place; "
                             "for an OBJ, the same name with .h5]."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
    float64: bool = typer.Option(False, "--float64", help="Store the features as float64: twice the size; "
                                 "gn then integrates them exactly and about 4x faster (16x16: 2.3 against 10 ms "
                                 "per mesh)."),
):
    """Edge lengths and dihedral angles of every mesh (lengths first, then angles)."""
    from shapemesh.data.featurize import featurize_dataset, featurize_obj

    kind = _kind(src)
    weld_for(src, weld)
    if kind == "h5":
        from shapemesh.data.store import open_dataset

        with open_dataset(src, check_features=False) as ds:  # featurize replaces them
            count = ds.count
        dst = out or src
        in_place = dst.exists() and dst.resolve() == src.resolve()
        check_output(dst, force_suffix=(".h5", ".hdf5"), makes=None if in_place else "dataset")
        with progress_bar(count, "featurize") as advance:
            layout = featurize_dataset(src, dst, progress=advance, float64=float64)
        say(f"wrote {dst}: {count} x {layout.dim} {'float64' if float64 else 'float32'} features "
            f"({layout.n_lengths} lengths, {layout.n_angles} angles)")
    elif kind == "obj":
        dst = out or src.with_suffix(".h5")
        check_output(dst, src, force_suffix=(".h5", ".hdf5"), makes="dataset")
        if out is None:
            _refuse_replacing_another_file(dst, src)
        m = featurize_obj(src, weld)
        _write_obj_features(dst, m, src, float64)
        grid = f"a {m.grid.label} grid" if m.grid else "not a grid"
        say(f"wrote {dst}: {m.layout.dim} features ({m.layout.n_lengths} lengths, {m.layout.n_angles} angles) "
            f"of {src.name} ({len(m.V)} vertices, {len(m.F)} quads, {grid})")
    else:
        what = "a training checkpoint" if kind == "ckpt" else "a model file"
        raise ShapemeshError(f"{src}: featurize reads a dataset (.h5) or a quad mesh (.obj), not {what}")


def _refuse_replacing_another_file(dst: Path, src: Path) -> None:
    """The default output of ``featurize M.obj`` is M.h5: it may replace only an earlier ``featurize M.obj``'s.

    A dataset of that name (the one ``gen`` made, say) is not the user's to lose for a name they never typed.
    """
    if not dst.exists():
        return
    from shapemesh.data.store import open_dataset

    try:
        with open_dataset(dst, check_features=False) as ds:
            ours = ds.count == 1 and Path(str(ds.settings.get("source", ""))).name == src.name
            what = f"a dataset of {ds.count} mesh{'es' * (ds.count != 1)}"
    except ShapemeshError:
        ours, what = False, "not a shapemesh dataset"
    if not ours:
        raise ShapemeshError(f"{dst} exists and is not the output of an earlier 'featurize {src.name}' ({what}): "
                             f"give -o OUT.h5 to write the features elsewhere, or remove {dst}")


def _write_obj_features(dst, m, src, float64: bool = False):
    from shapemesh.data.store import write_features, write_meshes
    from shapemesh.fileio import atomic_path

    from shapemesh.fileio import WriteError

    extra = {"grid/perm": m.grid.perm} if m.grid else {}
    with atomic_path(dst) as tmp:
        tmp_h5 = tmp.with_name(tmp.name + ".h5")
        try:
            write_meshes(tmp_h5, m.V[None], m.F, size=m.grid.size if m.grid else 0,
                         settings={"source": str(src)}, extra=extra)
            dtype = np.float64 if float64 else np.float32
            write_features(tmp_h5, tmp, m.layout, [(0, m.features[None].astype(dtype))], dtype=dtype)
        except WriteError as e:  # the user knows the output, not the temporary file made on the way
            raise WriteError(str(e).replace(str(tmp_h5), str(dst)).replace(str(tmp), str(dst))) from None
        finally:
            tmp_h5.unlink(missing_ok=True)


def _kind(path: Path) -> str:
    from shapemesh.fileio import existing_file

    existing_file(path)
    suffix = path.suffix.lower()
    if suffix in (".h5", ".hdf5"):
        return "h5"
    if suffix == ".obj":
        return "obj"
    if suffix == ".pt":
        return "pt"
    if suffix == ".ckpt":
        return "ckpt"
    raise ShapemeshError(f"{path}: unknown file type {suffix or '(none)'}; expected .h5, .obj, .pt or .ckpt")


@command(app)
def info(file: Path = typer.Argument(..., help="A .h5 dataset, .pt model, .ckpt training checkpoint or .obj mesh."),
         weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP)):
    """What a file holds; for an OBJ its grid size and which vertices form row 0 and column 0."""
    from rich.table import Table

    from shapemesh.cli.common import out_console

    kind = _kind(file)
    weld_for(file, weld)
    t = Table(show_header=False, title=str(file), title_justify="left")
    if kind == "h5":
        from shapemesh.data.store import SCHEMA_VERSION, open_dataset
        from shapemesh.mesh.grid import size_label

        with open_dataset(file) as ds:
            t.add_row("kind", "shapemesh dataset (schema version %d)" % SCHEMA_VERSION)
            t.add_row("meshes", str(ds.count))
            t.add_row("grid", f"{size_label(ds.size)} quads (rows x columns)" if ds.size else "not a grid")
            t.add_row("vertices / faces", f"{ds.n_vertices} / {len(ds.faces)}")
            t.add_row("split", ", ".join(f"{k} {len(ds.h5['split'][k])}" for k in ds.h5.get("split", {})))
            if ds.has_features:
                L = ds.layout()
                t.add_row("features", f"{L.dim} ({L.n_lengths} lengths, {L.n_angles} angles)")
            else:
                t.add_row("features", "none (run shapemesh featurize)")
            for k, v in ds.settings.items():
                t.add_row(f"  {k}", str(v))
            extra = sorted(set(ds.h5.keys()) - {"vertices", "faces", "split", "features", "layout"})
            if extra:
                t.add_row("also", ", ".join(extra))
    elif kind == "obj":
        from shapemesh.mesh.obj import read_obj
        from shapemesh.mesh.topology import recognise_grid

        mesh = read_obj(file, weld)
        sizes = np.bincount([len(f) for f in mesh.faces])
        t.add_row("vertices", str(len(mesh.V)))
        t.add_row("faces", ", ".join(f"{c} with {k} vertices" for k, c in enumerate(sizes) if c))
        lo, hi = mesh.V.min(0), mesh.V.max(0)
        t.add_row("bounding box", f"{np.array2string(lo, precision=4)} .. {np.array2string(hi, precision=4)}")
        try:
            g = recognise_grid(mesh.quads(), len(mesh.V), mesh.V)
            t.add_row("grid", f"{g.label} quads (rows x columns)")
            t.add_row("row 0 (input indices)", " ".join(map(str, g.row(0))))
            t.add_row("column 0 (input indices)", " ".join(map(str, g.column(0))))
        except ShapemeshError as e:
            t.add_row("grid", f"no: {e}")
    else:
        from shapemesh.nn.checkpoint import describe_checkpoint, describe_model

        for k, v in (describe_checkpoint(file) if kind == "ckpt" else describe_model(file)).items():
            t.add_row(k, str(v))
    out_console.print(t)


@command(app)
def render(
    file: Path = typer.Argument(..., help="A .obj mesh or a .h5 dataset."),
    out: Path = typer.Option(..., "-o", "--out", help="Output PNG."),
    index: list[int] = typer.Option(None, "--index", help="Dataset meshes to draw (repeatable) \\[default: the first --count]."),
    count: int = typer.Option(8, "--count", help="How many dataset meshes to draw when no --index is given."),
    title: str = typer.Option(None, "--title", help="Figure title."),
    weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP),
):
    """Draw a mesh, or samples of a dataset, to a PNG."""
    from shapemesh import render as R

    check_output(out, file, force_suffix=(".png",))
    kind = _kind(file)
    weld_for(file, weld)
    if kind == "obj":
        from shapemesh.mesh.obj import read_obj

        mesh = read_obj(file, weld)
        R.render_mesh(mesh.V, mesh.quads(), out, title=title or file.name)
    elif kind == "h5":
        from shapemesh.data.store import open_dataset

        if count < 1:
            raise ShapemeshError(f"--count must be at least 1 (got {count})")
        with open_dataset(file) as ds:
            idx = list(index) if index else list(range(min(count, ds.count)))
            V = ds.vertices(idx)
            F = ds.faces
        from shapemesh.mesh.obj import MAX_COORDINATE

        with np.errstate(invalid="ignore"):
            far = ~(np.abs(V) <= MAX_COORDINATE).all(axis=(1, 2))
        if far.any():
            k = int(np.flatnonzero(far)[0])
            what = ("NaN or infinite coordinates" if not np.isfinite(V[k]).all()
                    else f"coordinates out of range (above {MAX_COORDINATE:g} in size)")
            raise ShapemeshError(f"{file}: mesh {idx[k]} has {what}")
        R.render_grid(V, F, out, titles=[f"mesh {i}" for i in idx], ncols=min(4, len(idx)))
    else:
        raise ShapemeshError(f"{file}: render draws .obj meshes and .h5 datasets")
    say(f"wrote {out}")
