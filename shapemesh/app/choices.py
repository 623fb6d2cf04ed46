"""The values some options take, for the CLI's help: light to import (no h5py, torch or scipy), as every
``shapemesh`` start, ``--help`` included, imports them."""

from __future__ import annotations

from shapemesh.integration import METHODS  # integrate's and eval's --method(s): gn, lm-thesis, net, net+gn
from shapemesh.mesh.grid import GridSize

__all__ = ["METHODS", "parse_size"]


def parse_size(text: str) -> GridSize:
    """``--size N|MxN`` as written: ``'8'`` -> GridSize(8, 8), ``'12x7'`` -> GridSize(12, 7); ValueError for
    anything else (:meth:`GridSize.parse`)."""
    return GridSize.parse(text)
