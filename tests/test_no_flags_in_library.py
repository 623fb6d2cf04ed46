"""The library speaks in parameters, the command line in flags (docs/architecture.md, "Errors").

No library module (anything outside ``cli/``, ``app/``, ``serve/`` and
``__main__``) has a command-line flag (``--lr``) in a string literal other than a
docstring: a message that names another parameter uses
:func:`shapemesh.errors.mention`, and the CLI spells it as the flag. Comments
and docstrings are prose and may quote commands.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "shapemesh"
ABOVE_THE_LIBRARY = {"cli", "app", "serve", "__main__.py"}
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
# A shapemesh command line quoted whole (``'shapemesh models build --size 8'``) is the same text for every
# reader, a Python caller too: the command to run, not the spelling of one of this function's parameters.
QUOTED_COMMAND = re.compile(r"shapemesh(?: [a-z][a-z0-9-]*)+ --[a-z][a-z0-9-]*")
# Modules with text that is neither an error nor progress, checked in their raise statements only, and why.
PAGES = {
    "report.py": "the results page of make reproduce: documentation that quotes the commands that made it",
}


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                out.add(id(first.value))
    return out


def flags_in(source: str, raises_only: bool = False) -> list[tuple[int, str]]:
    """(line, flag) for each flag in a string literal of ``source`` that is no docstring."""
    tree = ast.parse(source)
    docs = _docstrings(tree)
    roots = [n for n in ast.walk(tree) if isinstance(n, ast.Raise)] if raises_only else [tree]
    found = []
    for root in roots:
        for node in ast.walk(root):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                found += [(node.lineno, f) for f in FLAG.findall(QUOTED_COMMAND.sub("", node.value))]
    return sorted(set(found))


def test_the_check_sees_flags_and_only_flags():
    src = '''"""Prose: --lr is fine here."""
def f(x):
    """So here: --size 8."""
    # and --here
    raise ValueError(f"try a smaller --lr (got {x})")
HINT = "build with 'shapemesh models build --size 8'"
NOT = ["a -- b", "x--y", "-n", "ok"]
PAGE = "`integrate --method gn`"
'''
    assert flags_in(src) == [(5, "--lr"), (8, "--method")]
    assert flags_in(src, raises_only=True) == [(5, "--lr")]


def test_no_library_module_spells_a_flag():
    found = {}
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] in ABOVE_THE_LIBRARY:
            continue
        flags = flags_in(path.read_text(), raises_only=str(rel) in PAGES)
        if flags:
            found[str(rel)] = flags
    assert not found, f"flags in library string literals (use shapemesh.errors.mention): {found}"
