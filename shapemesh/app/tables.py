"""A result's table as text: what ``console.print(table)`` writes, for a result's ``summary``."""

from __future__ import annotations

import io


def table_text(table, console=None) -> str:
    """``table`` (a rich renderable) as the text ``console.print`` writes, less its final newline.

    Parameters
    ----------
    table : rich renderable
    console : rich.console.Console, optional
        The console the text is for: its width and colours (the CLI's stdout). Without one: 80 columns,
        no colours.

    Returns
    -------
    str
    """
    from rich.console import Console  # only for a table: most results are one line

    if console is None:
        console = Console(file=io.StringIO(), width=80, color_system=None)
    with console.capture() as captured:
        console.print(table)
    text = captured.get()
    return text[:-1] if text.endswith("\n") else text
