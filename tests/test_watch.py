"""constrain --watch (shapemesh/app/watch.py): a solve per settled change of the mesh or constraints file.

Facts checked on the loop itself (no clock: a fake sleep): one solve at the start, one per change once it
has held still, none for a change still being written, errors said and watched past. And the command in a
process: a line per solve, the output rewritten when the constraints file changes, a broken file said in
one line while the last good output stays, Ctrl-C ending with 130.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from shapemesh.app.watch import signature, watch
from shapemesh.errors import ShapemeshError
from shapemesh.mesh.obj import read_obj
from tests.conftest import DATA


def test_a_change_is_solved_once_when_it_holds_still(tmp_path):
    f = tmp_path / "c.json"
    f.write_text("{}")
    lines, script = [], []

    def solve():
        return f"solve {f.read_text()}"

    def sleep(_):
        if script:
            script.pop(0)()

    def write(text, ns):
        def go():
            f.write_text(text)
            os.utime(f, ns=(ns, ns))
        return go

    # a write in three parts, then nothing: solved once, as written last
    script[:] = [write('{"a', 10 ** 9), write('{"a": 1', 2 * 10 ** 9), write('{"a": 1}', 3 * 10 ** 9)]
    watch([f], solve, lines.append, poll=1e-3, settle=0.0, sleep=sleep, solves=2)
    assert lines == ["solve {}", 'solve {"a": 1}']


def test_errors_are_said_and_the_watch_goes_on(tmp_path):
    f = tmp_path / "m.obj"
    f.write_text("x")
    lines, calls = [], []

    def solve():
        calls.append(1)
        if len(calls) == 1:
            raise ShapemeshError("m.obj:1: bad line")
        return "ok"

    def sleep(_):
        if len(calls) == 1 and f.read_text() == "x":
            f.write_text("xy")

    watch([f], solve, lines.append, poll=1e-3, settle=0.0, sleep=sleep, solves=2)
    assert lines == ["error: m.obj:1: bad line (watching on)", "ok"]


def test_a_missing_file_is_a_change_too(tmp_path):
    f = tmp_path / "gone.obj"
    assert signature([f]) == (None,)
    f.write_text("v 0 0 0\n")
    assert signature([f])[0][1] == 8


@pytest.mark.slow  # a process that imports the solver, about 10 s
def test_the_command_resolves_on_every_save_and_ends_with_130(tmp_path):
    src = tmp_path / "hypar.obj"
    src.write_bytes((DATA / "hypar.obj").read_bytes())
    doc = tmp_path / "c.json"
    out = tmp_path / "out.obj"

    def put(offset):
        doc.write_text(json.dumps({"version": 1, "constraints": [
            {"kind": "plane", "row": 0, "axis": "x", "offset": offset}]}))

    put(0.3)
    p = subprocess.Popen([sys.executable, "-m", "shapemesh", "constrain", str(src), "--constraints", str(doc),
                          "--method", "project", "-o", str(out), "--watch"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        assert "watching" in p.stderr.readline()
        first = p.stderr.readline()
        assert "wrote" in first and "met" in first, first
        row = None
        V = read_obj(out).V
        from shapemesh.mesh.topology import recognise_grid

        mesh = read_obj(src)
        row = recognise_grid(mesh.quads(), len(mesh.V), mesh.V).row(0)
        assert (V[row, 0] == 0.3).all()
        time.sleep(0.05)
        put(-0.4)
        second = p.stderr.readline()
        assert "wrote" in second, second
        assert (read_obj(out).V[row, 0] == -0.4).all()
        doc.write_text('{"version": 1, "constraints": [')   # a broken save: said, the output kept
        third = p.stderr.readline()
        assert third.startswith("error:") and "watching on" in third, third
        assert (read_obj(out).V[row, 0] == -0.4).all()
        p.send_signal(signal.SIGINT)
        assert p.wait(60) == 130
        assert "stopped watching" in p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
