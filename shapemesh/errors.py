"""The project's error types, and how a message names a parameter.

Anything a user can cause (a bad file, a bad option, a mesh that does not fit a
model) raises :class:`ShapemeshError`. The CLI catches it once and turns it into
one line on stderr and exit code 2; library users catch it like any exception.

A bad value of one argument of a library function raises
:class:`ParameterError`, which names the parameter (``steps must be at least
2``), so a Python user reads the name they passed; the CLI says the flag instead
(``--steps must be at least 2``), mapping names to flags in one place
(:func:`shapemesh.cli.common.command`).

A message that mentions another parameter, as a hint (``try a smaller lr``,
``weld 0.01 merges them``), writes it with :func:`mention`:
``ShapemeshError(f"... diverged; try a smaller {mention('lr')}")``. ``str(e)``
says the parameter's name (``try a smaller lr``); :meth:`ShapemeshError.as_flag`
(what the CLI prints) and :meth:`ShapemeshError.spelled` say its flag, by the
same mapping (``try a smaller --lr``). So no library module spells a flag, and
the command line's messages read as they always did. A mention survives
re-raising the error object; a message built from ``str(e)`` keeps the name.
"""

from __future__ import annotations

import re

# A mentioned parameter inside a message: the unit separator around its name. Never shown:
# str() and spelled() replace every mention.
_MARK = "\x1f"
_MENTION = re.compile(f"{_MARK}([A-Za-z_][A-Za-z0-9_]*){_MARK}")


def mention(param: str) -> str:
    """``param`` named in a message: its name in ``str(e)``, its flag on the command line.

    Parameters
    ----------
    param : str
        A parameter name (``lr``, ``max_stretch``), as :class:`ParameterError` takes.
    """
    return f"{_MARK}{param}{_MARK}"


def flag_of(param: str, flags: dict[str, str] | None = None) -> str:
    """The command-line flag of ``param``: ``flags[param]``, else ``--param-name``."""
    return (flags or {}).get(param, "--" + param.replace("_", "-"))


def plain(text: str) -> str:
    """``text`` with every :func:`mention` as the parameter's name."""
    return _MENTION.sub(lambda m: m.group(1), text)


def spelled(text: str, flags: dict[str, str] | None = None) -> str:
    """``text`` with every :func:`mention` as its flag (:func:`flag_of`)."""
    return _MENTION.sub(lambda m: flag_of(m.group(1), flags), text)


class ShapemeshError(Exception):
    """An error caused by the input, with a message that says what to fix.

    The message may :func:`mention` parameters: ``str(e)`` names them,
    :meth:`as_flag` gives their flags.
    """

    exit_code = 2

    def __str__(self) -> str:
        return plain(super().__str__())

    def spelled(self, flags: dict[str, str] | None = None) -> str:
        """The message with each mentioned parameter as its flag (``flags``: :func:`flag_of`'s)."""
        return spelled(super().__str__(), flags)

    def as_flag(self, flags: dict[str, str] | None = None) -> str:
        """The command line's message: :meth:`spelled` (a :class:`ParameterError` also names its own flag)."""
        return self.spelled(flags)


class ParameterError(ShapemeshError):
    """A bad value of the parameter ``param``: ``str(e)`` is ``f"{param} {message}"``.

    Parameters
    ----------
    param : str
        The library function's parameter name (``steps``, ``max_stretch``).
    message : str
        What is wrong, continuing the name: ``"must be at least 2 (got 1)"``; it may
        :func:`mention` other parameters.
    """

    def __init__(self, param: str, message: str):
        self.param, self.message = param, message
        super().__init__(f"{param} {message}")

    def __reduce__(self):  # pickled as its two arguments (an error crossing from a worker process)
        return type(self), (self.param, self.message)

    def as_flag(self, flags: dict[str, str] | None = None) -> str:
        """The message with the command-line flag for ``param`` (:func:`flag_of`), and for those it mentions."""
        return f"{flag_of(self.param, flags)} {spelled(self.message, flags)}"
