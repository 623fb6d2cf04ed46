"""``shapemesh models ...``: the model store (over :mod:`shapemesh.app.models`)."""

from __future__ import annotations

import typer

from shapemesh.cli.common import Group, command, exit_codes_help, out_console, progress_bar, result, say

models_app = typer.Typer(help="The model store: default models built here, used when a command gets no --model.\n\n" + exit_codes_help(),
                         cls=Group, no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)


@command(models_app, "list")
def list_models(as_json: str = typer.Option(None, "--json", metavar="PATH", help="Write the entries as JSON to "
                                             "PATH ('-': stdout), as eval --json does.")):
    """What the store holds: grid (rows x columns), recipe, data, size on disk, validation figures.

    Accuracy, on the entry's validation meshes: the integration network's vertex MSE in the canonical frame (grids
    scaled to a longer side of 2), and the autoencoder's reconstruction error, the RMS vertex distance after the
    best rigid alignment over the bounding-box diagonal, as 'shapemesh reconstruct' measures it (under 0.5% is
    close).
    """
    from shapemesh.app.models import ListOptions, list_models as list_

    result(list_(ListOptions(json=as_json), say=say).summary(out_console))


@command(models_app, "build")
def build_model(
    size: str = typer.Option(..., "--size", help="Grid size: N, or MxN for a rectangle (either orientation)."),
    family: str = typer.Option("mix", "--family", help="Dataset family (gen's): mix (eigen and shells: measured "
                               "best, docs/benchmarks.md), eigen (the thesis's data) or shells."),
    seed: int = typer.Option(0, "--seed", help="Seeds the data and both trainings: the same seed, the same model."),
    count: int = typer.Option(None, "--count", help="Meshes to generate \\[default: 4000]."),
    int_epochs: int = typer.Option(None, "--int-epochs", help="Integration network epochs \\[default: 200]."),
    ae_epochs: int = typer.Option(None, "--ae-epochs", help="Autoencoder epochs \\[default: 150]."),
    device: str = typer.Option("auto", "--device", help="auto, cpu or cuda."),
    force: bool = typer.Option(False, "--force", help="Rebuild an entry that exists."),
):
    """Build the default model for a grid size: data, integration network, autoencoder (minutes).

    It prints the figures 'shapemesh models list' shows: the integration network's validation vertex MSE in the
    canonical frame and the autoencoder's reconstruction error in % of the diagonal (see 'models list --help').
    """
    from shapemesh.app.models import BuildOptions, build_model as build, parse_size

    options = BuildOptions(size=parse_size(size), family=family, seed=seed, count=count, int_epochs=int_epochs,
                           ae_epochs=ae_epochs, device=device, force=force)
    result(build(options, progress=progress_bar, say=say).summary())


@command(models_app, "path")
def model_path(size: str = typer.Option(None, "--size", help="Print the autoencoder file of this grid size.")):
    """Where the store is (or, with --size, the autoencoder file commands use for that grid size)."""
    from shapemesh.app.models import model_path as path_of, parse_size

    result(path_of(parse_size(size) if size else None).summary())
