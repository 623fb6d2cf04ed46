"""The project's error types.

Anything a user can cause (a bad file, a bad option, a mesh that does not fit a
model) raises :class:`ShapemeshError`. The CLI catches it once and turns it into
one line on stderr and exit code 2; library users catch it like any exception.

A bad value of one argument of a library function raises
:class:`ParameterError`, which names the parameter (``steps must be at least
2``), so a Python user reads the name they passed; the CLI says the flag instead
(``--steps must be at least 2``), mapping names to flags in one place
(:func:`shapemesh.cli.common.command`).
"""


class ShapemeshError(Exception):
    """An error caused by the input, with a message that says what to fix."""

    exit_code = 2


class ParameterError(ShapemeshError):
    """A bad value of the parameter ``param``: ``str(e)`` is ``f"{param} {message}"``.

    Parameters
    ----------
    param : str
        The library function's parameter name (``steps``, ``max_stretch``).
    message : str
        What is wrong, continuing the name: ``"must be at least 2 (got 1)"``.
    """

    def __init__(self, param: str, message: str):
        self.param, self.message = param, message
        super().__init__(f"{param} {message}")

    def as_flag(self, flags: dict[str, str] | None = None) -> str:
        """The message with the command-line flag for ``param``: ``flags[param]``, else ``--param-name``."""
        flag = (flags or {}).get(self.param, "--" + self.param.replace("_", "-"))
        return f"{flag} {self.message}"
