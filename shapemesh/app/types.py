"""The application boundary's two shapes: a command's options (checked once) and its result (printed once).

Every command has a frozen options dataclass and a result dataclass. The CLI builds the options from its
flags, calls one app function and prints ``result.summary()``; a Python caller or the service builds the
same options and reads the result's fields or ``to_json()``. So each option is declared twice, once for
the command line (typer) and once as a typed field here, and checked in one place (``check``), raising
:class:`~shapemesh.errors.ParameterError` that names the field (the CLI turns the name into the flag).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np


class Options:
    """Base of a command's frozen options dataclass.

    A subclass is ``@dataclass(frozen=True)``; its ``check`` raises ParameterError naming the field that is
    wrong, and returns ``self``, so ``options = XOptions(...).check()`` reads as one step.
    """

    def check(self):
        return self

    def replace(self, **changes):
        """A copy with ``changes`` (``dataclasses.replace``), checked again."""
        return dataclasses.replace(self, **changes).check()


def jsonable(value):
    """``value`` as JSON's types: paths as strings, numpy arrays and scalars as lists and numbers, dataclasses
    as dicts of their fields (recursively)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return value


class Result(ABC):
    """Base of a command's result dataclass: what it computed and wrote.

    ``summary()`` is what the CLI prints on stdout; ``to_json()`` the fields a program reads (by default
    every field that JSON can hold, a subclass narrows it).
    """

    @abstractmethod
    def summary(self) -> str:
        """The command's text on stdout (a table's result takes the console to render for)."""

    def to_json(self) -> dict:
        return jsonable(self)
