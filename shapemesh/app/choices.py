"""The values some options take, for the CLI's help: light to import (no h5py, torch or scipy), as every
``shapemesh`` start, ``--help`` included, imports them."""

from __future__ import annotations

from shapemesh.integrate.api import METHODS  # integrate's and eval's --method(s): gn, lm-thesis, net, net+gn
from shapemesh.mesh.grid import parse_size  # --size N|MxN: n or (M, N); ValueError for anything else

__all__ = ["METHODS", "parse_size"]
