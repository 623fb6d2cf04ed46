"""The values some options take, for the CLI's help: light to import (no h5py, torch or scipy), as every
``shapemesh`` start, ``--help`` included, imports them."""

from __future__ import annotations

from shapemesh.integrate.api import METHODS  # integrate's and eval's --method(s): gn, lm-thesis, net, net+gn

__all__ = ["METHODS"]
