"""What the application functions share: output checks, worker counts, progress callbacks."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Callable, ContextManager

from shapemesh.errors import ParameterError, ShapemeshError
from shapemesh.fileio import atomic_path, check_writable, existing_file

# A progress callback: ``progress(total, description)`` opens a context that yields ``advance(k=1)``.
Progress = Callable[[int, str], ContextManager[Callable[..., None]]]


@contextlib.contextmanager
def no_progress(total: int, description: str):
    """The default :data:`Progress`: says nothing."""
    yield lambda k=1: None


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
