"""``shapemesh models ...``: the model store (thin over :mod:`shapemesh.store`)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from shapemesh.cli.common import Group, command, exit_codes_help, result, say
from shapemesh.errors import ShapemeshError

models_app = typer.Typer(help="The model store: default models built here, used when a command gets no --model.\n\n" + exit_codes_help(),
                         cls=Group, no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)


def parse_size(text: str):
    """``'8'``, ``'8x8'`` -> GridSize(8, 8); ``'12x7'`` -> GridSize(12, 7) (built as 7 x 12, the longer side along x)."""
    from shapemesh.mesh.grid import GridSize

    try:
        return GridSize.parse(text)
    except ValueError:
        raise ShapemeshError(f"--size {text!r}: expected N or MxN, e.g. --size 8 or --size 12x7") from None


# One pair of accuracy figures, the same in `models list` and `models build` (their helps say which).
def accuracy(e: dict) -> tuple[str, str]:
    """A store entry's two accuracy figures, as both commands print them."""
    shape = e["autoencoder"].get("val_shape_error")
    return (f"{e['integrator']['val_mse']:.3g}",
            "n/a" if shape is None else f"{100 * shape:.2f}%")


@command(models_app, "list")
def list_models(as_json: str = typer.Option(None, "--json", metavar="PATH", help="Write the entries as JSON to "
                                             "PATH ('-': stdout), as eval --json does.")):
    """What the store holds: grid (rows x columns), recipe, data, size on disk, validation figures.

    Accuracy, on the entry's validation meshes: the integration network's vertex MSE in the canonical frame (grids
    scaled to a longer side of 2), and the autoencoder's reconstruction error, the RMS vertex distance after the
    best rigid alignment over the bounding-box diagonal, as 'shapemesh reconstruct' measures it (under 0.5% is
    close).
    """
    from rich.table import Table

    from shapemesh.cli.common import out_console
    from shapemesh.mesh.grid import GridSize
    from shapemesh.store import entries, home

    damaged: list = []
    es = entries(damaged=damaged)
    for d, why in damaged:  # one line each; the listing goes on
        say(f"note: {d} is no built entry ({why}): 'shapemesh models build --size ... --force' rebuilds it")
    if as_json == "-":
        typer.echo(json.dumps(es, indent=2))
        return
    if as_json is not None:
        from shapemesh.app.common import check_output, write_json

        check_output(Path(as_json), force_suffix=(".json",))
        write_json(Path(as_json), es)
        result(f"wrote {as_json}: {len(es)} entries")
        return
    if not es:
        result(f"the model store ({home()}) is empty; build a model with 'shapemesh models build --size 8'")
        return
    t = Table(title=f"model store: {home()}", caption="grid: rows x columns; integrator MSE: its validation vertex "
              "MSE (canonical frame); reconstruction: the autoencoder's error, % of the diagonal (see --help)")
    for c in ("model", "grid", "data", "integrator MSE", "reconstruction", "on disk", "built in", "built"):
        t.add_column(c)
    for e in es:
        r = e["recipe"]
        t.add_row(e["name"], GridSize.label_of(GridSize.from_file(e["size"])), f"{r['count']} {e['family']}, seed {e['seed']}",
                  *accuracy(e), f"{e['bytes'] / 2 ** 20:.1f} MiB", f"{e['seconds']:.0f} s", e["built"])
    out_console.print(t)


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
    from shapemesh.store import BuildRecipe, build

    n = parse_size(size)
    defaults = BuildRecipe()
    pick = lambda given, default: default if given is None else given  # noqa: E731
    recipe = BuildRecipe(count=pick(count, defaults.count), int_epochs=pick(int_epochs, defaults.int_epochs),
                         ae_epochs=pick(ae_epochs, defaults.ae_epochs))
    if recipe.count <= recipe.val + 10 or recipe.int_epochs < 1 or recipe.ae_epochs < 1:
        raise ShapemeshError(f"--count must exceed {recipe.val + 10} and the epochs must be at least 1")
    try:
        e = build(n, family=family, recipe=recipe, seed=seed, device=device, force=force, say=say)
    except KeyboardInterrupt as stop:  # not bad input (2): the signal's own code, as every command
        from shapemesh.cli.common import Terminated, fail

        terminated = isinstance(stop, Terminated)
        fail(f"{'terminated' if terminated else 'interrupted'}; the store's entry was left as it was",
             143 if terminated else 130)
    mse, shape = accuracy(e)
    result(f"{e['name']}: integrator validation MSE {mse} (the mean shape's {e['integrator']['mean_shape_mse']:.3g}), "
           f"autoencoder reconstruction error {shape} of the diagonal; built in {e['seconds']:.0f} s; {e['path']}")


@command(models_app, "path")
def model_path(size: str = typer.Option(None, "--size", help="Print the autoencoder file of this grid size.")):
    """Where the store is (or, with --size, the autoencoder file commands use for that grid size)."""
    from shapemesh.store import default_autoencoder, home

    typer.echo(str(default_autoencoder(parse_size(size))) if size else str(home()))
