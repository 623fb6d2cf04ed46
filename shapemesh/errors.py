"""The project's one error type.

Anything a user can cause (a bad file, a bad option, a mesh that does not fit a
model) raises :class:`ShapemeshError`. The CLI catches it once and turns it into
one line on stderr and exit code 2; library users catch it like any exception.
"""


class ShapemeshError(Exception):
    """An error caused by the input, with a message that says what to fix."""

    exit_code = 2
