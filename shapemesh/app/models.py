"""models list, models build, models path: the model store (:mod:`shapemesh.store`) for the command line."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from shapemesh.app.common import Progress, check_output, silent, write_json
from shapemesh.app.tables import table_text
from shapemesh.app.types import Options, Result
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.grid import GridSize
from shapemesh import store  # store.build through the module: a test stands in for it (monkeypatch)
from shapemesh.store import BuildRecipe, default_autoencoder, entries, home


def parse_size(text: str) -> GridSize:
    """``'8'``, ``'8x8'`` -> GridSize(8, 8); ``'12x7'`` -> GridSize(12, 7) (built as 7 x 12, the longer side along x)."""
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


@dataclass(frozen=True)
class ListOptions(Options):
    """models list's options: ``json``, a path to write the entries to as JSON ('-': the summary is the JSON)."""

    json: str | None = None


@dataclass
class ModelList(Result):
    """What :func:`list_models` found: the store's built ``entries`` (dicts, as :func:`shapemesh.store.entries`
    gives them), the ``damaged`` folders (``(folder, why)``), the store's ``home`` and where the JSON went."""

    entries: list[dict]
    home: Path
    damaged: list = field(default_factory=list)
    json: str | None = None

    def table(self):
        """The entries as a rich table."""
        from rich.table import Table

        t = Table(title=f"model store: {self.home}", caption="grid: rows x columns; integrator MSE: its validation "
                  "vertex MSE (canonical frame); reconstruction: the autoencoder's error, % of the diagonal (see "
                  "--help)")
        for c in ("model", "grid", "data", "integrator MSE", "reconstruction", "on disk", "built in", "built"):
            t.add_column(c)
        for e in self.entries:
            r = e["recipe"]
            t.add_row(e["name"], GridSize.label_of(GridSize.from_file(e["size"])), f"{r['count']} {e['family']}, seed {e['seed']}",
                      *accuracy(e), f"{e['bytes'] / 2 ** 20:.1f} MiB", f"{e['seconds']:.0f} s", e["built"])
        return t

    def summary(self, console=None) -> str:
        """The JSON (for ``json`` '-'), the file written, the empty store's hint, or the table as ``console``
        prints it."""
        if self.json == "-":
            return json.dumps(self.entries, indent=2)
        if self.json is not None:
            return f"wrote {self.json}: {len(self.entries)} entries"
        if not self.entries:
            return f"the model store ({self.home}) is empty; build a model with 'shapemesh models build --size 8'"
        return table_text(self.table(), console)

    def to_json(self) -> dict:
        return {"home": str(self.home), "entries": self.entries, "damaged": [[str(d), why] for d, why in self.damaged]}


def list_models(options: ListOptions = ListOptions(), say: Callable[[str], None] = silent) -> ModelList:
    """What the store holds (models list); a note through ``say`` for each folder that is no built entry."""
    o = options.check()
    damaged: list = []
    es = entries(damaged=damaged)
    for d, why in damaged:  # one line each; the listing goes on
        say(f"note: {d} is no built entry ({why}): 'shapemesh models build --size ... --force' rebuilds it")
    if o.json is not None and o.json != "-":
        check_output(Path(o.json), force_suffix=(".json",))
        write_json(Path(o.json), es)
    return ModelList(entries=es, home=home(), damaged=damaged, json=o.json)


@dataclass(frozen=True)
class BuildOptions(Options):
    """models build's options.

    Attributes
    ----------
    size : int or (int, int)
        The grid size (:func:`parse_size` reads the command line's).
    family : str
        The dataset family (gen's): mix, eigen or shells.
    seed : int
        Seeds the data and both trainings: the same seed, the same model.
    count, int_epochs, ae_epochs : int, optional
        The recipe's (:class:`~shapemesh.store.BuildRecipe`) by default.
    device : str
        'auto', 'cpu' or 'cuda'.
    force : bool
        Rebuild an entry that exists.
    """

    size: object
    family: str = "mix"
    seed: int = 0
    count: int | None = None
    int_epochs: int | None = None
    ae_epochs: int | None = None
    device: str = "auto"
    force: bool = False

    def recipe(self) -> BuildRecipe:
        """The store's recipe with this build's count and epochs."""
        defaults = BuildRecipe()
        pick = lambda given, default: default if given is None else given  # noqa: E731
        return BuildRecipe(count=pick(self.count, defaults.count), int_epochs=pick(self.int_epochs, defaults.int_epochs),
                           ae_epochs=pick(self.ae_epochs, defaults.ae_epochs))

    def check(self) -> "BuildOptions":
        recipe = self.recipe()
        if recipe.count <= recipe.val + 10 or recipe.int_epochs < 1 or recipe.ae_epochs < 1:
            raise ShapemeshError(f"--count must exceed {recipe.val + 10} and the epochs must be at least 1")
        return self


class BuildInterrupted(ShapemeshError):
    """Ctrl-C (exit 130) or SIGTERM/SIGHUP (exit 143) during a build: the store's entry is as it was."""

    exit_code = 130


@dataclass
class Built(Result):
    """What :func:`build_model` built: the store's ``entry`` (its info, as ``models list`` shows it)."""

    entry: dict

    def summary(self) -> str:
        e = self.entry
        mse, shape = accuracy(e)
        return (f"{e['name']}: integrator validation MSE {mse} (the mean shape's "
                f"{e['integrator']['mean_shape_mse']:.3g}), autoencoder reconstruction error {shape} of the "
                f"diagonal; built in {e['seconds']:.0f} s; {e['path']}")

    def to_json(self) -> dict:
        return dict(self.entry)


def build_model(options: BuildOptions, progress: Progress | None = None,
                say: Callable[[str], None] = silent) -> Built:
    """Build the store's default model for a grid size: data, integration network, autoencoder (models build).

    Raises
    ------
    BuildInterrupted
        On Ctrl-C or SIGTERM/SIGHUP (not bad input: the signal's own exit code).
    """
    o = options.check()
    try:
        e = store.build(o.size, family=o.family, recipe=o.recipe(), seed=o.seed, device=o.device, force=o.force,
                  progress=progress, say=say)
    except KeyboardInterrupt as stop:
        terminated = type(stop) is not KeyboardInterrupt  # the CLI's Terminated (SIGTERM, SIGHUP)
        err = BuildInterrupted(f"{'terminated' if terminated else 'interrupted'}; the store's entry was left as it was")
        err.exit_code = 143 if terminated else 130
        raise err from None
    return Built(entry=e)


@dataclass
class ModelPath(Result):
    """Where the store is, or (for a size) the autoencoder file commands use for that grid size."""

    path: Path

    def summary(self) -> str:
        return str(self.path)


def model_path(size=None) -> ModelPath:
    """The store's folder, or with ``size`` the autoencoder file of that grid size (models path)."""
    return ModelPath(path=default_autoencoder(size) if size else home())
