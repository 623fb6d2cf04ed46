"""The console script itself: typer's own usage errors come out as one line, as ours do."""

import subprocess
import sys

import pytest
from typer.testing import CliRunner

from shapemesh.cli import app

MAIN = "import sys; from shapemesh.cli import main; sys.argv[0] = 'shapemesh'; main()"


def shapemesh(*args):
    return subprocess.run([sys.executable, "-c", MAIN, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args, message", [
    (["gen", "--size", "four", "-o", "x.h5"], "error: Invalid value for '--size'"),
    # each a Python start-up (a second on two cores): typer's other usage errors in the slow lane
    pytest.param(["train", "integrator", "d.h5", "-o", "x.pt", "--recipe", "best"],
                 "'best' is not one of 'thesis', 'improved'", marks=pytest.mark.slow),
    pytest.param(["bogus"], "error: No such command 'bogus'", marks=pytest.mark.slow),
    pytest.param(["gen", "--size", "4"], "error: Missing option '-n' / '--count'", marks=pytest.mark.slow),
    (["gen", "--size", "4", "-n", "0", "-o", "x.h5"], "error: -n must be at least 1 (got 0)"),
])
def test_usage_errors_are_one_line(args, message, tmp_path):
    r = shapemesh(*args)
    assert r.returncode == 2
    assert message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stdout == ""


@pytest.mark.slow  # two Python start-ups; test_cli_dataset checks --version and --help in-process
def test_help_and_version_still_work():
    assert shapemesh("--version").stdout.strip().startswith("shapemesh ")
    r = shapemesh("gen", "--help")
    assert r.returncode == 0 and "--size" in r.stdout


@pytest.mark.parametrize("argv, shown", [
    (["constrain", "--help"], "[default: IN.constrained.obj]"),
    (["gen", "--help"], "[default: 200, or a fifth when -n < 1000]"),
    (["featurize", "--help"], "[default: the dataset itself"),
    (["models", "build", "--help"], "[default: 4000]"),
    (["train", "integrator", "--help"], "[default: 1e-3 (thesis)"),
])
def test_help_shows_defaults_written_in_the_text(argv, shown):
    """rich reads '[default: ...]' as markup and drops it unless escaped."""
    r = CliRunner().invoke(app, argv, env={"COLUMNS": "200"})
    assert r.exit_code == 0 and shown in " ".join(r.output.split())


def test_parameter_errors_speak_names_in_python_and_flags_on_the_command_line():
    import typer
    from typer.testing import CliRunner

    from shapemesh.cli.common import command
    from shapemesh.errors import ParameterError

    e = ParameterError("max_stretch", "must be above 1 (got 0.5)")
    assert str(e) == "max_stretch must be above 1 (got 0.5)"
    assert e.as_flag() == "--max-stretch must be above 1 (got 0.5)"
    assert e.as_flag({"max_stretch": "-s"}) == "-s must be above 1 (got 0.5)"
    app = typer.Typer()

    @command(app, "go", flags={"count": "-n"})
    def go(which: str):
        raise ParameterError(which, "must be at least 1 (got 0)")

    @command(app, "other")
    def other():  # pragma: no cover - a second command, so typer keeps the names
        pass

    r = CliRunner().invoke(app, ["go", "count"])
    assert r.exit_code == 2 and r.output.strip() == "error: -n must be at least 1 (got 0)"
    r = CliRunner().invoke(app, ["go", "max_stretch"])
    assert r.exit_code == 2 and r.output.strip() == "error: --max-stretch must be at least 1 (got 0)"
