"""Rewrite the 'Every case' and 'Faults' tables of docs/bad-input.md from a run of the bad-input tests
(tests/test_bad_input_*.py, one file per command group, and tests/test_hardening.py).

    .venv/bin/python docs/bad_input_table.py

The messages are the commands' real ones, as the tests recorded them
(temporary folders shortened to file names): test_bad_input's cases for the
first table; the tests that record a ``case`` property (full disks, folders
that cannot be written, ...) for the second.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "bad-input.md"
TESTS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "tests").glob("test_bad_input_*.py")) + ["tests/test_hardening.py"]


def rows() -> tuple[list[str], list[str]]:
    """The rows of the two tables: test_bad_input's cases, and the fault tests'."""
    with tempfile.TemporaryDirectory() as d:
        xml = Path(d) / "junit.xml"
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        *TESTS, f"--junitxml={xml}"], cwd=ROOT, check=True)
        cases, faults = [], []
        for case in ET.parse(xml).getroot().iter("testcase"):
            name = case.get("name")
            test_file = case.get("classname").replace(".", "/") + ".py"  # tests.test_hardening -> its file
            props = {p.get("name"): p.get("value") for p in case.iter("property")}
            if name.startswith("test_bad_input["):
                cid = name[name.index("[") + 1:-1]
                command, _, what = cid.partition(": ")
                rows_ = cases
            elif "case" in props:
                command, what, rows_ = props["command"], props["case"], faults
            else:
                continue
            # a temporary test folder (.../pytest-N/bad0/) goes; what the test put below it stays
            message = re.sub(r"/\S*?/pytest-\d+/[^/\s'\"]+/", "", props["message"]).replace("|", "\\|")
            rows_.append(f"| {command} | {what} | `{message}` | {props['exit_code']} | "
                         f"`{test_file}::{name}` |")
    return cases, faults


def _replace_table(text: str, head: str, new: list[str]) -> str:
    start = text.index(head) + len(head)
    end = text.index("\n\n", start)
    return text[:start] + "\n".join(new) + text[end:]


def main():
    text = PAGE.read_text()
    cases, faults = rows()
    text = _replace_table(text, "| command | case | message | exit | test |\n|---|---|---|---|---|\n", cases)
    text = _replace_table(text, "| command | fault | message | exit | test |\n|---|---|---|---|---|\n", faults)
    new = cases + faults
    total = sum(1 for line in text.splitlines() if line.startswith("| ") and any(f"`{f}::" in line for f in TESTS))
    text = re.sub(r"\d+ cases in all\.", f"{total} cases in all.", text, count=1)
    PAGE.write_text(text)
    print(f"{PAGE}: {len(new)} cases")


if __name__ == "__main__":
    main()
