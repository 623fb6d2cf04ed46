"""The help of every command: exit codes in each, flags shown as flags, one meaning per option name, paragraphs
that wrap as sentences (tests the whole command tree, so a new command is checked as soon as it is added)."""

from __future__ import annotations

import re

import pytest
import typer
from typer.testing import CliRunner

from shapemesh.cli import app
from shapemesh.cli.common import help_text

runner = CliRunner()


def _commands(group=None, path=()):
    """Every command path of the CLI: (), ('gen',), ('train', 'integrator'), ..."""
    group = group if group is not None else typer.main.get_command(app)
    yield path, group
    for name, sub in getattr(group, "commands", {}).items():
        yield from _commands(sub, (*path, name))


COMMANDS = [p for p, _ in _commands()]


def _help(path) -> str:
    r = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "100", "NO_COLOR": "1"})
    assert r.exit_code == 0, r.output
    return r.output


def _words(text: str) -> str:
    """The help's words, wrapping undone."""
    return " ".join(text.split())


@pytest.mark.parametrize("path", COMMANDS, ids=lambda p: " ".join(p) or "shapemesh")
def test_help_names_exit_codes_and_shows_flags_as_flags(path):
    text = _words(_help(path))
    assert "Exit codes: 0 " in text and "2 bad input" in text, text
    assert "<bool>" not in text, text
    assert "Traceback" not in text


def test_constrain_help_names_its_own_exit_code_and_the_top_level_all_of_them():
    assert "3 met only by distorting" in _words(_help(("constrain",)))
    top = _words(_help(()))
    for code in ("0 done", "1 the system failed", "2 bad input", "3 constrain", "130 interrupted"):
        assert code in top, top


def test_one_meaning_per_option_name():
    """An option name is a flag in every command that has it, or takes a value in every one (--png was a flag in
    interp and explore and a path in constrain; --json a flag in models list and a path in eval)."""
    kinds: dict[str, set] = {}
    for path, cmd in _commands():
        for p in getattr(cmd, "params", []):
            for opt in getattr(p, "opts", []):
                if opt.startswith("--"):
                    kinds.setdefault(opt, set()).add((bool(getattr(p, "is_flag", False)), " ".join(path)))
    mixed = {opt: sorted(k) for opt, k in kinds.items() if len({flag for flag, _ in k}) > 1}
    assert not mixed, mixed


def test_every_device_option_defaults_to_auto():
    for path, cmd in _commands():
        for p in getattr(cmd, "params", []):
            if "--device" in getattr(p, "opts", []):
                assert p.default == "auto", path


def test_help_paragraphs_are_one_line_each_so_rich_wraps_them_as_sentences():
    doc = """First line.

    A paragraph written
    over three lines
    of a docstring.
    """
    assert help_text(doc, {3: "three"}).split("\n\n") == [
        "First line.", "A paragraph written over three lines of a docstring.",
        "Exit codes: 0 done; 1 the system failed (a full disk, out of memory); 2 bad input (one line on stderr, "
        "nothing written); 3 three; 130 interrupted (Ctrl-C; nothing half-written)."]


def test_interp_help_wraps_its_description_as_sentences():
    """The description's second paragraph came out broken after 'each' and 'over its' (the docstring's own line
    breaks kept, then wrapped again): every line of it now runs to the width but the last."""
    text = _help(("interp",))
    block = text[text.index("Writes OUT/"):text.index("Exit codes")].rstrip().splitlines()
    widths = [len(line.rstrip()) for line in block if line.strip()]
    assert len(widths) >= 2 and all(w > 80 for w in widths[:-1]), block


def test_no_option_help_loses_text_to_rich_markup():
    """A help text's '[default 0: auto, ...]' was read as rich markup and vanished ('Processes for gn . ')."""
    text = _help(("integrate",))
    assert re.search(r"--workers\s+<int>\s+Processes for gn: 0", text), text


def test_models_list_json_takes_a_path_like_eval(tmp_path):
    """--json means a path in every command ('-': stdout); models list's was a flag."""
    import json

    r = runner.invoke(app, ["models", "list", "--json", str(tmp_path / "m.json")])
    assert r.exit_code == 0 and json.loads((tmp_path / "m.json").read_text()) == [], r.output
    assert "wrote" in r.stdout
    r = runner.invoke(app, ["models", "list", "--json", "-"])
    assert r.exit_code == 0 and json.loads(r.stdout) == []
    r = runner.invoke(app, ["models", "list", "--json", str(tmp_path / "m.txt")])
    assert r.exit_code == 2 and "must end in .json" in r.stderr
