"""What the application functions share: output checks, worker counts, progress callbacks."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Callable, ContextManager

from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import atomic_path, check_writable, existing_file, human_size

# A progress callback: ``progress(total, description)`` opens a context that yields ``advance(k=1)``. Training
# (shapemesh.nn.train.fit) also gives ``done=`` (steps already behind, on resume) and ``advance(description=)``.
Progress = Callable[..., ContextManager[Callable[..., None]]]


@contextlib.contextmanager
def no_progress(total: int, description: str, done: int = 0):
    """The default :data:`Progress`: says nothing."""
    yield lambda k=1, description=None: None


def silent(message: str) -> None:
    """The default ``say``: notes (``--workers 64: using 2``) go nowhere."""


# What a command's output is, in words: an existing file of another kind is not replaced.
MAKES = {"dataset": "a shapemesh dataset", "integrated": "meshes from 'shapemesh integrate'",
         "integrator": "an integrator model", "autoencoder": "an autoencoder model"}


def check_output(path, *inputs, force_suffix: tuple[str, ...] | None = None, makes: str | None = None) -> Path:
    """Check an output path before any work: suffix, a writable folder, not a folder itself, not one of the inputs,
    and, with ``makes`` (a key of :data:`MAKES`), not an existing file of another kind (a gen dataset where
    integrate writes, an autoencoder where train integrator writes, someone else's HDF5 or torch file).
    """
    p = Path(path)
    if force_suffix and p.suffix.lower() not in force_suffix:
        raise ShapemeshError(f"output {p} must end in {' or '.join(force_suffix)}")
    check_writable(p)
    for i in inputs:
        if i is not None and Path(i).exists() and p.exists() and p.resolve() == Path(i).resolve():
            raise ShapemeshError(f"output {p} is also an input; choose another name")
    if makes is not None and p.is_file() and p.stat().st_size > 0:
        if makes in ("integrator", "autoencoder"):
            from shapemesh.nn.checkpoint import model_kind as kind_of  # lazy: torch, only for a model output
        else:
            from shapemesh.data.store import dataset_kind as kind_of  # lazy: h5py, only when the file exists
        kind, what = kind_of(p)
        if kind != makes:
            raise ShapemeshError(f"output {p} exists and is {what}, not {MAKES[makes]}: refusing to replace it "
                                 "(remove it, or choose another name)")
    return p


def cap_workers(workers: int, work: int, say: Callable[[str], None] = silent) -> int:
    """``workers`` (0: auto) capped at this machine's cores and at the work, saying so when it caps.

    More processes than cores only share them, and each costs its start-up
    and its memory; more than the pieces of work have nothing to do.
    """
    if workers < 0:
        raise ParameterError("workers", f"must be 0 (auto) or more (got {workers})")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    cap = max(1, min(cores, work))
    if workers > cap:
        why = (f"this machine has {cores} core{'s' * (cores != 1)}" if cap == cores else
               "there is 1 mesh" if work == 1 else f"there are {work} meshes")
        say(f"--workers {workers}: using {cap} ({why})")
        return cap
    return workers


# A command that writes one OBJ per mesh (interp, explore) writes at most this many into its folder.
MAX_FILES = 10_000
# What one mesh of nv vertices costs along a path or a walk, over every array that holds it (the steps, the
# vertex blend, the integration's working copies, the features): about 36 float64s per vertex.
BYTES_PER_VERTEX = 288


# A picture (interp's strip.png, explore.png) draws at most this many meshes: each is a 2 x 1.5 inch panel.
MAX_PANELS = 256


def check_panels(param: str, value: int, panels: int) -> None:
    """Refuse up front a picture of more panels than :data:`MAX_PANELS` (10000 steps drew a strip 3 million
    pixels wide)."""
    if panels > MAX_PANELS:
        raise ParameterError(param, f"{value} is too many to draw: --png draws at most {MAX_PANELS} meshes (it would "
                             f"be {panels}); give fewer, or leave out --png")


def available_memory() -> int:
    """Bytes of memory this machine can give now (MemAvailable; the free pages elsewhere)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: the work will say


def check_count(param: str, value: int, meshes: int, nv: int, per: int = 1) -> None:
    """Refuse up front a count whose meshes cannot fit: more OBJ files than :data:`MAX_FILES`, or more memory
    than the machine has free (``interp --steps 100000000`` ran 20 s and 1.5 GB before running out).

    Parameters
    ----------
    param : str
        The parameter (the command's flag, in the CLI's message), e.g. 'steps'.
    value : int
        Its value.
    meshes : int
        The meshes (and OBJ files) it makes.
    nv : int
        Vertices per mesh.
    per : int
        Meshes per unit of ``value`` (explore: two per step and direction), for the largest value that fits.

    Raises
    ------
    ParameterError
    """
    need, free = meshes * nv * BYTES_PER_VERTEX, available_memory()
    if meshes > MAX_FILES:
        why = f"it makes {meshes} meshes, one OBJ file each (at most {MAX_FILES})"
    elif need > free:
        why = f"its {meshes} meshes need about {human_size(need)} of memory, and {human_size(free)} are free"
    else:
        return
    fits = min(MAX_FILES, free // max(nv * BYTES_PER_VERTEX, 1))  # meshes
    most = max(1, value + (fits - meshes) // max(per, 1))  # floor division of a negative: rounds down, so it fits
    raise ParameterError(param, f"{value} is too many: {why}; give at most {most}")


def weld_for(path, weld: float | None) -> float | None:
    """``weld``, which only an OBJ input takes."""
    if weld is not None and Path(path).suffix.lower() != ".obj":
        raise ParameterError("weld", f"merges the vertices of an OBJ mesh; {path} is not an .obj")
    return weld


def write_json(path, data) -> None:
    """``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def file_kind(path: Path) -> str:
    """'h5', 'obj', 'pt' or 'ckpt' by the suffix of an existing file (a one-line error otherwise)."""
    existing_file(path)
    suffix = Path(path).suffix.lower()
    kinds = {".h5": "h5", ".hdf5": "h5", ".obj": "obj", ".3dm": "obj", ".pt": "pt", ".ckpt": "ckpt"}
    if suffix in kinds:
        return kinds[suffix]
    raise ShapemeshError(f"{path}: unknown file type {suffix or '(none)'}; expected .h5, .obj, .3dm, .pt or .ckpt")
