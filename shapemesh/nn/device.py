"""Which torch device a command runs on."""

from __future__ import annotations

import torch

from shapemesh.errors import ParameterError, ShapemeshError, mention
from shapemesh.nn.distributed import launched, local_rank

DEVICE_CHOICES = ("auto", "cpu", "cuda")


def resolve_device(name: str = "auto") -> torch.device:
    """``'auto'`` (CUDA when present, else CPU), ``'cpu'``, ``'cuda'`` or ``'cuda:K'``.

    Under ``torchrun`` (see :mod:`shapemesh.nn.distributed`), ``'cuda'`` and
    ``'auto'`` mean this process's GPU, ``cuda:LOCAL_RANK``: one process per GPU.

    Raises
    ------
    ParameterError
        CUDA asked for and not available, or too few GPUs for torchrun's
        processes (parameter ``device``).
    ShapemeshError
        An unknown name.
    """
    name = str(name).strip().lower()
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and launched() and torch.cuda.is_available():  # without CUDA: the error below
        if local_rank() >= torch.cuda.device_count():
            raise ParameterError("device", f"cuda: torchrun's process {local_rank()} on this machine has no GPU of "
                                 f"its own (this machine has {torch.cuda.device_count()}): start at most that "
                                 f"many processes per machine ({mention('nproc_per_node')})")
        name = f"cuda:{local_rank()}"
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or name.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ParameterError("device", f"{name}: CUDA is not available on this machine "
                                 f"(torch {torch.__version__}, built with CUDA {torch.version.cuda or 'no'}); "
                                 f"use {mention('device')} cpu or auto")
        index = name.partition(":")[2]
        if index and (not index.isdigit() or int(index) >= torch.cuda.device_count()):
            raise ParameterError("device", f"{name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
        return torch.device(name)
    raise ShapemeshError(f"unknown device {name!r}; choose one of {', '.join(DEVICE_CHOICES)}")
