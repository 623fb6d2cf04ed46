"""The model store: default models, built here, for commands run without ``--model``.

Nothing can be downloaded, so the toolkit carries a recipe instead of
weights: ``shapemesh models build --size 8`` makes a dataset, trains the
integration network and the autoencoder, and keeps the two model files and
their figures in the store. Commands that need a model and get no
``--model`` take the store's for the mesh's grid size.

Layout (one home for it)::

    $SHAPEMESH_HOME/                       default: the platform's cache folder + /shapemesh
        models/
            8x8-mix/                       grid size and data family (gen --family)
                autoencoder.pt             the autoencoder (its integrator embedded)
                integrator.pt              the integration network alone
                info.json                  recipe, seed, figures, sizes, times
                *.losses.png               training curves
            8x8-mix.lock                   held while a build of 8x8-mix runs

A build runs in a temporary folder beside the entry and is renamed into place
when complete, under the lock, so two builds of one entry at once do the work
once, and an interrupted build leaves the entry as it was: Ctrl-C removes the
temporary folder at once, and what a killed process (SIGKILL, out of memory)
left is cleared by the next build of that entry.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from shapemesh import __version__
from shapemesh.errors import ParameterError, ShapemeshError, mention
from shapemesh.mesh.grid import GridSize



@dataclass
class BuildRecipe:
    """The default recipe: sizes and epochs measured to build an 8x8 model in about 4 minutes on 2 cores.

    Attributes
    ----------
    count : int
        Meshes generated (``val`` of them held out).
    int_epochs : int
        Epochs of the integration network (the 'improved' recipe).
    ae_epochs : int
        Epochs of the autoencoder (the 'improved' recipe).
    latent : int
        Its latent dimension.
    """

    count: int = 4000
    val: int = 200
    int_epochs: int = 200
    ae_epochs: int = 150
    latent: int = 256


def home() -> Path:
    """The store's folder: ``$SHAPEMESH_HOME``, else the platform's user cache folder + ``shapemesh``."""
    env = os.environ.get("SHAPEMESH_HOME")
    if env:
        return Path(env).expanduser()
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "shapemesh"


# The family the store builds by default: trained on eigen and shell data, it
# reconstructed held-out eigen meshes, held-out shells and the Rhino hypar more
# closely than the eigen-trained model (benchmarks/bench_families.py,
# docs/benchmarks.md). Models of the other families are used when built.
FAMILY = "mix"
FAMILY_ORDER = ("mix", "eigen", "shells")


def store_size(size: GridSize) -> GridSize:
    """The size an entry is built and named for: a rectangle with its longer side along x, as ``gen`` makes it.

    ``size`` may be an int ``n`` or a pair too (:meth:`GridSize.of`), as in every function here that takes one;
    None (meshes that are no grid) names the 0x0 entry, which is never built: the look-up's one-line error.
    """
    return GridSize.of(size).landscape() if size is not None else GridSize(0, 0)


def entry_name(size: GridSize, family: str = FAMILY) -> str:
    """``8x8-mix``, ``7x12-mix`` (for a 12 x 7 or a 7 x 12 grid: one entry serves both)."""
    return f"{store_size(size).label}-{family}"


def entry_path(size: GridSize, family: str = FAMILY, root: Path | None = None) -> Path:
    return (root or home()) / "models" / entry_name(size, family)


def find_entry(size: GridSize, family: str | None = None, root: Path | None = None) -> Path | None:
    """The built entry for ``size`` (``family``'s, or the first built of :data:`FAMILY_ORDER`), or None."""
    for f in (family,) if family else FAMILY_ORDER:
        p = entry_path(size, f, root)
        if (p / "autoencoder.pt").is_file() and (p / "integrator.pt").is_file():
            return p
    return None


def build_command(size: GridSize) -> str:
    return f"shapemesh models build --size {store_size(size).short}"


def entries(root: Path | None = None, damaged: list | None = None) -> list[dict]:
    """What the store holds: one dict per built entry (its info.json, plus ``path`` and ``bytes``).

    An entry is built when it holds both networks and an info.json with every key, of the right kind
    (:func:`entry_problem`); any other is not offered (``models build`` rebuilds it), and, with ``damaged``
    (a list), ``(folder, why)`` is added to it.
    """
    folder = (root or home()) / "models"
    out = []
    for d in sorted(folder.glob("*x*-*")) if folder.is_dir() else []:
        if d.name.startswith(".") or not d.is_dir():  # a build in progress, or one a killed process left
            continue
        meta, why = read_entry(d)
        if why is not None:
            if damaged is not None:
                damaged.append((d, why))
            continue
        meta["path"] = str(d)
        meta["bytes"] = sum(f.stat().st_size for f in d.iterdir() if f.is_file())
        out.append(meta)
    return out


# What info.json must hold: key -> the kinds of its value (a nested dict: its own keys).
_NUMBER = (int, float)
INFO_KEYS = {"name": (str,), "size": (int, list), "family": (str,), "seed": (int,), "recipe": {"count": (int,)},
             "integrator": {"val_mse": _NUMBER}, "autoencoder": {"val_vertex_mse": (*_NUMBER, type(None))},
             "seconds": _NUMBER, "built": (str,)}


def entry_problem(meta, keys=INFO_KEYS, where: str = "") -> str | None:
    """Why ``meta`` (an info.json's content) is not a store entry's, in words; None if it is."""
    if not isinstance(meta, dict):
        return f"info.json's '{where}' is not a JSON object" if where else "info.json is not a JSON object"
    for key, kinds in keys.items():
        name = f"{where}.{key}" if where else key
        if key not in meta:
            return f"info.json has no '{name}'"
        value = meta[key]
        if isinstance(kinds, dict):
            why = entry_problem(value, kinds, name)
            if why is not None:
                return why
        elif not isinstance(value, kinds) or isinstance(value, bool) \
                or (isinstance(value, float) and not math.isfinite(value)):
            return f"info.json's '{name}' is {json.dumps(value)[:40]}"
    if where:
        return None
    try:
        GridSize.from_file(meta["size"])
    except (TypeError, ValueError):
        return f"info.json's 'size' is {json.dumps(meta['size'])[:40]}"
    return None


def read_entry(d: Path) -> tuple[dict | None, str | None]:
    """An entry folder's info.json and None, or None and why it is no built entry."""
    for name in ("integrator.pt", "autoencoder.pt", "info.json"):
        if not (d / name).is_file():
            return None, f"no {name}"
    try:
        meta = json.loads((d / "info.json").read_text())
    except (OSError, ValueError, UnicodeDecodeError) as e:
        return None, f"info.json cannot be read ({type(e).__name__})"
    why = entry_problem(meta)
    return (meta, None) if why is None else (None, why)


def _default(size: GridSize, family: str | None, root: Path | None, filename: str, other: str) -> Path:
    p = find_entry(size, family, root)
    if p is None:
        raise ShapemeshError(f"no {store_size(size).label} model in the model store ({(root or home()) / 'models'}): build one "
                             f"with '{build_command(size)}' (a few minutes), or give {other}")
    return p / filename


def default_autoencoder(size: GridSize, family: str | None = None, root: Path | None = None) -> Path:
    """The store's autoencoder for grids of ``size`` (either orientation), or a one-line error naming the build command.

    ``family`` None: the default family's if built, else another built family's (:func:`find_entry`).
    """
    return _default(size, family, root, "autoencoder.pt", f"{mention('model')} AE.pt")


def default_integrator(size: GridSize, family: str | None = None, root: Path | None = None) -> Path:
    """The store's integration network for grids of ``size`` (either orientation), or a one-line error."""
    return _default(size, family, root, "integrator.pt", f"{mention('model')} INT.pt")


@contextlib.contextmanager
def _lock(path: Path, on_wait=None):
    """An exclusive lock file; ``on_wait()`` is called once if another process holds it."""
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if on_wait:
                on_wait()
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def build(size: GridSize, *, family: str = FAMILY, recipe: BuildRecipe | None = None, seed: int = 0,
          device: str = "auto", force: bool = False, progress=None, root: Path | None = None,
          say=None) -> dict:
    """Build the store's model for grids of ``size`` (data, integrator, autoencoder).

    Parameters
    ----------
    size : GridSize
        ``(M, N)`` (or an int ``n`` or a pair, :meth:`GridSize.of`); a rectangle is built with its longer side along x.
    family : str
        The dataset family (``gen --family``'s): 'eigen', 'shells' or 'mix'.
    recipe : BuildRecipe, optional
    seed : int
        Seeds the data and both trainings: the same seed gives the same model.
    force : bool
        Rebuild an entry that exists.
    progress : callable, optional
        Told of each training's epochs (:func:`shapemesh.nn.train.fit`'s ``progress``).
    say : callable(str), optional
        Where the stage lines go.

    Returns
    -------
    dict
        The entry's info (as :func:`entries` lists it).
    """
    from shapemesh.data.featurize import featurize_dataset
    from shapemesh.data.generate import FAMILIES, GenSettings, write_dataset
    from shapemesh.nn.autoencoder import train_autoencoder
    from shapemesh.nn.integrator import train_integrator
    from shapemesh.render import plot_losses

    if family not in FAMILIES:
        raise ShapemeshError(f"unknown family {family!r}; the store builds {', '.join(FAMILIES)}")
    size = store_size(size)
    if not (1 <= min(size) and 2 <= max(size) <= 64):
        raise ParameterError("size", f"must be between 2 and 64 for the store's recipe (got {size.label})")
    recipe = recipe or BuildRecipe()
    say = say or (lambda s: None)
    final = entry_path(size, family, root)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ShapemeshError(f"cannot create the model store at {final.parent}: {e.strerror or e} "
                             "(set SHAPEMESH_HOME to a writable folder)") from None
    lock = final.parent / f"{final.name}.lock"
    with _lock(lock, on_wait=lambda: say(f"another build of {final.name} is running; waiting for it")):
        # What a killed build left (SIGKILL, out of memory): its temporary
        # folder, or the old entry it was replacing. Under the lock nobody
        # else is building this entry, so all of it is stale.
        old = sorted(final.parent.glob(f".old-{final.name}-*"))
        if old and not final.exists():
            os.replace(old[-1], final)  # a kill between the two renames: the old entry comes back
        for stale in [*final.parent.glob(f".build-{final.name}-*"), *final.parent.glob(f".old-{final.name}-*")]:
            shutil.rmtree(stale, ignore_errors=True)
        built = [e for e in entries(root) if e["path"] == str(final)]
        if built and not force:
            say(f"{final.name} is already built ({final}); {mention('force')} rebuilds it")
            return built[0]
        tmp = final.parent / f".build-{final.name}-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        t0 = time.perf_counter()
        try:
            data = tmp / "data.h5"
            say(f"[1/3] {recipe.count} {size.label} grids of family {family} and their features")
            write_dataset(data, GenSettings(size=size, count=recipe.count, val=recipe.val, seed=seed, family=family))
            featurize_dataset(data)
            say(f"[2/3] integration network, improved recipe, {recipe.int_epochs} epochs")
            si = train_integrator(data, tmp / "integrator.pt", epochs=recipe.int_epochs, recipe="improved",
                                  seed=seed, device=device, progress=progress, plot=plot_losses)
            say(f"[3/3] autoencoder, improved recipe, latent {recipe.latent}, {recipe.ae_epochs} epochs")
            sa = train_autoencoder(data, tmp / "integrator.pt", tmp / "autoencoder.pt", recipe="improved",
                                   epochs=recipe.ae_epochs, latent=recipe.latent, seed=seed, device=device,
                                   progress=progress, plot=plot_losses)
            for f in tmp.iterdir():  # keep the models and their curves; the data and checkpoints go
                if f.suffix in (".h5", ".ckpt", ".csv") or f.name.startswith("."):
                    f.unlink()
            import torch

            info = {"name": final.name, "size": size.to_file(), "family": family, "seed": seed, "recipe": asdict(recipe),
                    "integrator": {"val_mse": si["val_mse"], "val_mse_rigid": si["val_mse_rigid"],
                                   "mean_shape_mse": si["mean_shape_mse"], "seconds": si["seconds"]},
                    "autoencoder": {"val_feature_mse": sa["val_feature_mse"],
                                    "val_vertex_mse": sa.get("val_vertex_mse"),
                                    "val_shape_error": sa.get("val_shape_error"), "seconds": sa["seconds"]},
                    "seconds": time.perf_counter() - t0, "built": time.strftime("%Y-%m-%d %H:%M:%S"),
                    "shapemesh": __version__, "torch": torch.__version__}
            (tmp / "info.json").write_text(json.dumps(info, indent=2) + "\n")
            old = final.parent / f".old-{final.name}-{os.getpid()}"
            if final.exists():
                os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return next(e for e in entries(root) if e["path"] == str(final))
