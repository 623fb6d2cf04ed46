"""Training on several processes: PyTorch's DistributedDataParallel under ``torchrun``.

``torchrun`` starts the processes and tells each its place through the
environment (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, and where to meet:
``MASTER_ADDR``, ``MASTER_PORT``); shapemesh has no launcher of its own::

    torchrun --nproc-per-node 2 -m shapemesh train integrator DATA.h5 -o m.pt

:func:`start` joins the process group (gloo on the CPU, NCCL on CUDA) and
:func:`shapemesh.nn.train.fit` does the rest:

* every rank shuffles with the same seed and builds the same global batch,
  then keeps its contiguous slice of it (:meth:`Group.shard`), so the global
  batch size, the optimiser steps per epoch and the learning-rate schedule
  are a one-process run's;
* each rank's loss is weighted by its share of the batch before DDP averages
  the gradients, so a step's gradient is the mean over the whole global batch
  (as in one process) even when the shares differ;
* random draws (the symmetry augmentation's) come from torch's global
  generator, seeded alike on every rank; each rank draws for the whole global
  batch and keeps its slice, so the generators stay in step without talking
  and the draws are those of a one-process run (which is also why a
  checkpoint resumes on any number of processes);
* the validation loss is summed over the ranks' slices of the validation
  split (:meth:`Group.sum`), so every rank has the same number and the
  best-epoch and divergence checks agree;
* rank 0 alone writes files and prints.

A plain run (no ``torchrun``, or ``torchrun`` with one process) never touches
``torch.distributed``: it is exactly the one-process loop.
"""

from __future__ import annotations

import atexit
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

from shapemesh.errors import ShapemeshError

_ENV = ("RANK", "WORLD_SIZE", "LOCAL_RANK")


def launched() -> bool:
    """Whether ``torchrun`` (or another launcher setting its variables) started this process."""
    return all(k in os.environ for k in _ENV)


def _env_int(name: str) -> int:
    try:
        return int(os.environ[name]) if launched() else 0
    except ValueError:
        raise ShapemeshError(f"{name}={os.environ[name]!r} in the environment is not a number "
                             "(set by torchrun; unset it for a plain run)") from None


def rank() -> int:
    """This process's rank among all processes (0 without torchrun)."""
    return _env_int("RANK")


def local_rank() -> int:
    """This process's rank on its machine: which GPU it uses (0 without torchrun)."""
    return _env_int("LOCAL_RANK")


def world_size() -> int:
    """How many processes train together (1 without torchrun)."""
    return _env_int("WORLD_SIZE") if launched() else 1


def is_main() -> bool:
    """Whether this process writes files and prints (rank 0, or a plain run)."""
    return rank() == 0


@dataclass(frozen=True)
class Group:
    """The processes training together, as :func:`shapemesh.nn.train.fit` sees them.

    Attributes
    ----------
    rank, size : int
    device : torch.device
        Where the tensors the group reduces live (NCCL reduces only CUDA tensors).
    """

    rank: int
    size: int
    device: torch.device

    @property
    def main(self) -> bool:
        return self.rank == 0

    def shard(self, n: int) -> slice:
        """This rank's contiguous part of ``n`` rows (the parts differ by at most one row)."""
        return slice(self.rank * n // self.size, (self.rank + 1) * n // self.size)

    def sum(self, *values: float) -> list[float]:
        """The sums over all ranks of each of ``values`` (float64: the same on every rank)."""
        t = torch.tensor(values, dtype=torch.float64, device=self.device)
        dist.all_reduce(t)
        return t.tolist()

    def wrap(self, model: nn.Module) -> nn.Module:
        """``model`` in DistributedDataParallel (its weights broadcast from rank 0)."""
        return _DDP(model, device_ids=[self.device.index] if self.device.type == "cuda" else None)


class _DDP(nn.parallel.DistributedDataParallel):
    """DDP that passes unknown attributes on to the wrapped module.

    A loss function is written for the bare module and may call its helpers
    (e.g. the autoencoder's ``normalise``, which uses buffers only); the
    forward pass itself, where the gradients come from, goes through DDP.
    """

    def __getattr__(self, name):
        try:
            return super().__getattr__(name)
        except AttributeError:
            if name == "module":  # not set yet (inside DDP's own __init__): no recursion
                raise
            return getattr(self.module, name)


def start(device: torch.device) -> Group | None:
    """Join the processes ``torchrun`` started (once per process); None for a plain run.

    Parameters
    ----------
    device : torch.device
        This process's device (see :func:`shapemesh.nn.device.resolve_device`,
        which picks ``LOCAL_RANK``'s GPU under torchrun): gloo on the CPU,
        NCCL on CUDA.
    """
    if world_size() <= 1:
        return None
    if not dist.is_available():
        raise ShapemeshError(f"this torch ({torch.__version__}) has no torch.distributed: train in one process")
    if not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend=backend)
        atexit.register(_stop)
    return Group(dist.get_rank(), dist.get_world_size(), device)


def _stop():
    if dist.is_initialized():
        dist.destroy_process_group()


__all__ = ["Group", "is_main", "launched", "local_rank", "rank", "start", "world_size"]
