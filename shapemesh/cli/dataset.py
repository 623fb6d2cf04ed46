"""Commands over meshes and datasets: gen, featurize, info, render (over :mod:`shapemesh.app.dataset`, :mod:`shapemesh.app.info`).

The app modules are imported inside each command: they load h5py, which ``--help`` need not wait for.
"""

from __future__ import annotations

from pathlib import Path

import typer

from shapemesh.cli import app
from shapemesh.cli.common import WELD_HELP, command, grid_size_option, out_console, progress_bar, result


@command(app, flags={"count": "-n"})
def gen(
    size: str = typer.Option(..., "--size", metavar="N|MxN", callback=grid_size_option, help="Grid size: N for N x N quads, (N+1)^2 "
                             "vertices; "
                             "MxN (e.g. 12x7) for a rectangle, generated with its longer side along x (7 rows of "
                             "12 quads, both 12x7 and 7x12)."),
    count: int = typer.Option(..., "-n", "--count", help="Number of meshes."),
    out: Path = typer.Option(None, "-o", "--out", help="Output dataset (.h5) \\[default: gridsN.h5 or gridsMxN.h5 "
                             "here, which replaces only a dataset gen made]."),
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
    from shapemesh.app.dataset import GenOptions, GenSettings, generate

    settings = GenSettings(size=size, count=count, val=val, seed=seed, modes=modes, amplitude=amplitude,
                           inplane=inplane, decay=decay, lam=lam, align=align, family=family, detail=detail)
    result(generate(GenOptions(settings=settings, out=out), progress=progress_bar).summary())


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
    from shapemesh.app.dataset import FeaturizeOptions, featurize as featurize_

    result(featurize_(FeaturizeOptions(src=src, out=out, weld=weld, float64=float64), progress=progress_bar).summary())


@command(app)
def info(file: Path = typer.Argument(..., help="A .h5 dataset, .pt model, .ckpt training checkpoint or .obj mesh."),
         weld: float = typer.Option(None, "--weld", metavar="TOL", help=WELD_HELP)):
    """What a file holds; for an OBJ its grid size and which vertices form row 0 and column 0."""
    from shapemesh.app.info import InfoOptions, describe

    result(describe(InfoOptions(file=file, weld=weld)).summary(out_console))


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
    from shapemesh.app.dataset import RenderOptions, render as render_

    result(render_(RenderOptions(file=file, out=out, index=tuple(index) if index else None, count=count, title=title,
                                 weld=weld)).summary())
