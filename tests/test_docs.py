"""The docs as a test: every shell block of README.md and docs/guide.md runs, in order, as a new user would.

How the blocks are read (keep to this when you add a section to the guide):

* A fenced block with no info string, or ``sh``, ``bash``, ``shell`` or ``console``, is shell. Any other info
  string (``python``, ``text`` for a diagram, an output, a list of options) is not run.
* In a shell block every line is a command (``\\`` joins a line to the next; ``#`` starts a comment), unless
  some lines start with ``$ ``: then only those are commands and the other lines are their output, not checked.
* **Skipping.** A block that cannot run in CI says so: the fence ```` ```console-skip ```` or a first line
  ``# docs-test: skip (reason)``. Keep these few (``make`` targets, which install; several GPUs or
  machines; ``serve``, which does not return).
* **Exit codes.** A command must exit 0; a block whose first line is ``# docs-test: exit 3`` may also exit 3
  (``constrain``'s met-only-by-distorting, a result the docs show).
* **Quick sizes.** The commands run as written in a scratch copy of the repository, with an empty model store
  (``SHAPEMESH_HOME``), ``shapemesh`` on the PATH, and sizes cut so the whole runs in minutes (what
  ``SHAPEMESH_DOCS_QUICK=1``, named in docs/guide.md, means): ``gen -n`` at most 120 (``--val`` at
  most 30), 2 epochs for every ``train`` (and ``--batch-size 40``), ``models build`` on 260 meshes with
  2 epochs each, ``eval`` and ``reconstruct`` of a dataset on 4 meshes. Everything else (file names, the
  order, the options) is the docs' own, so a file no earlier step made, a typo or a refused rerun fails here.

README.md and docs/guide.md each run in their own scratch copy, from the top.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ("README.md", "docs/guide.md")
SHELL = {"", "sh", "bash", "shell", "console"}
SKIP_FENCE = "console-skip"
SKIP_LINE = re.compile(r"#\s*docs-test:\s*skip\b")
EXIT_LINE = re.compile(r"#\s*docs-test:\s*exit\s+([\d ,]+)")


def blocks(text: str):
    """The fenced blocks of a Markdown text: (line number, info string, body lines)."""
    out, info, body, start = [], None, [], 0
    for k, line in enumerate(text.splitlines(), 1):
        fence = re.match(r"^\s*(```+|~~~+)\s*([\w+-]*)", line)
        if info is None and fence:
            info, body, start = fence.group(2).lower(), [], k
        elif info is not None and re.match(r"^\s*(```+|~~~+)\s*$", line):
            out.append((start, info, body))
            info = None
        elif info is not None:
            body.append(line)
    return out


OPERATORS = {"&&", "||", ";", "|", "&"}


def words(line: str) -> list[str]:
    """A command line's words and operators (``&&``, ``|``, ...), its comment gone."""
    lex = shlex.shlex(line, posix=True, punctuation_chars=True)
    lex.whitespace_split, lex.commenters = True, "#"
    return list(lex)


def join(ws: list[str]) -> str:
    """Words back into a command line, operators as operators."""
    return " ".join(w if w in OPERATORS else shlex.quote(w) for w in ws)


def commands(body: list[str]) -> list[str]:
    """A shell block's commands: continuation lines joined, comments and blanks gone, ``$ `` prompts honoured."""
    lines = [line.strip() for line in body]
    if any(line.startswith("$ ") for line in lines):
        lines = [line[2:] for line in lines if line.startswith("$ ")]
    out, pending = [], ""
    for line in lines:
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line = pending + line
        pending = ""
        ws = words(line)
        if ws:
            out.append(join(ws))
    return out


def runnable(path: str):
    """(line, commands, allowed exit codes) for each block of ``path`` to run; the skipped ones left out."""
    out = []
    for line, info, body in blocks((ROOT / path).read_text()):
        if info == SKIP_FENCE or info not in SHELL:
            continue
        head = next((b.strip() for b in body if b.strip()), "")
        if SKIP_LINE.match(head):
            continue
        codes = {0}
        m = EXIT_LINE.match(head)
        if m:
            codes |= {int(c) for c in re.split(r"[ ,]+", m.group(1).strip())}
        out.append((line, commands(body), codes))
    return out


def quick(cmd: str) -> str:
    """A documented command line at quick sizes (see the module's docstring), each of its commands."""
    out, part = [], []
    for w in words(cmd):
        if w in OPERATORS:
            out, part = out + quick_one(part) + [w], []
        else:
            part.append(w)
    return join(out + quick_one(part))


def quick_one(w: list[str]) -> list[str]:
    """One command's words at quick sizes."""
    w = list(w)
    try:
        i = w.index("shapemesh")
    except ValueError:
        return w
    sub = w[i + 1:i + 3]

    def cap(flag, value, *aliases, add=True):
        for f in (flag, *aliases):
            if f in w:
                k = w.index(f)
                w[k + 1] = str(min(int(w[k + 1]), value)) if w[k + 1].isdigit() else str(value)
                return
        if add:
            w.extend([flag, str(value)])

    if sub[:1] == ["gen"]:
        cap("-n", 120, "--count")
        cap("--val", 30, add=False)
    elif sub[:1] == ["train"]:
        cap("--epochs", 2)
        cap("--batch-size", 40)
    elif sub == ["models", "build"]:
        cap("--count", 260)
        cap("--int-epochs", 2)
        cap("--ae-epochs", 2)
    elif sub[:1] in (["eval"], ["reconstruct"]) and len(w) > i + 2 and w[i + 2].endswith(".h5"):
        cap("--limit", 4)
    return w


CASES = [pytest.param(doc, id=doc) for doc in DOCS]


def test_the_reader_finds_blocks_markers_and_prompts():
    text = "\n".join(["```", "shapemesh gen --size 8 -n 6000 \\", "    -o g.h5   # a comment", "```",
                      "```console-skip", "make reproduce", "```", "```python", "import shapemesh", "```",
                      "```", "# docs-test: skip (a server)", "shapemesh serve", "```",
                      "```console", "$ shapemesh info a.obj", "grid 8x8 quads", "```"])
    found = blocks(text)
    assert [info for _, info, _ in found] == ["", "console-skip", "python", "", "console"]
    assert commands(found[0][2]) == ["shapemesh gen --size 8 -n 6000 -o g.h5"]
    assert commands(found[4][2]) == ["shapemesh info a.obj"]
    assert quick("shapemesh gen --size 8 -n 6000 -o g.h5") == "shapemesh gen --size 8 -n 120 -o g.h5"
    assert quick("shapemesh train integrator g.h5 -o m.pt --epochs 500") == \
        "shapemesh train integrator g.h5 -o m.pt --epochs 2 --batch-size 40"
    assert quick("shapemesh gen --size 8 -n 6000 -o g.h5 && shapemesh featurize g.h5") == \
        "shapemesh gen --size 8 -n 120 -o g.h5 && shapemesh featurize g.h5"
    assert commands(["shapemesh constrain t.obj --fix-plane 1,1,0=2.5:vertices=0,9,18  # x + y = 2.5"]) == \
        ["shapemesh constrain t.obj --fix-plane 1,1,0=2.5:vertices=0,9,18"]


@pytest.mark.slow
@pytest.mark.parametrize("doc", CASES)
def test_every_shell_block_runs_as_written(doc, tmp_path):
    todo = runnable(doc)
    assert todo, f"{doc}: no shell blocks found"
    work = tmp_path / "repo"
    shutil.copytree(ROOT, work, ignore=shutil.ignore_patterns(".git", ".venv", "reproduce*", "demo-out", "__pycache__",
                                                               ".pytest_cache", "*.egg-info"))
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "PYTHONPATH": str(work), "SHAPEMESH_HOME": str(tmp_path / "store"),
           "SHAPEMESH_DOCS_QUICK": "1", "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1"), "COLUMNS": "120"}
    if not shutil.which("shapemesh", path=env["PATH"]):
        pytest.skip("no shapemesh command beside this Python (install the package)")
    for line, cmds, codes in todo:
        for cmd in cmds:
            run = quick(cmd)
            r = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", run], cwd=work, env=env, capture_output=True,
                               text=True, timeout=900)
            assert r.returncode in codes, (f"{doc}:{line}: `{cmd}` exited {r.returncode} (ran as `{run}`)\n"
                                           f"{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
            assert "Traceback" not in r.stderr, f"{doc}:{line}: `{cmd}`\n{r.stderr[-3000:]}"
