"""Rewrite the 'Every case' table of docs/bad-input.md from a run of tests/test_hardening.py::test_bad_input.

    .venv/bin/python docs/bad_input_table.py

The messages are the commands' real ones, as the test recorded them (temporary
folders shortened to file names).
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


def rows() -> list[str]:
    with tempfile.TemporaryDirectory() as d:
        xml = Path(d) / "junit.xml"
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "tests/test_hardening.py::test_bad_input", f"--junitxml={xml}"], cwd=ROOT, check=True)
        out = []
        for case in ET.parse(xml).getroot().iter("testcase"):
            name = case.get("name")
            props = {p.get("name"): p.get("value") for p in case.iter("property")}
            cid = name[name.index("[") + 1:-1]
            command, _, what = cid.partition(": ")
            # a temporary test folder (.../pytest-N/bad0/) goes; what the test put below it stays
            message = re.sub(r"/\S*?/pytest-\d+/[^/\s'\"]+/", "", props["message"]).replace("|", "\\|")
            out.append(f"| {command} | {what} | `{message}` | {props['exit_code']} | "
                       f"`tests/test_hardening.py::{name}` |")
    return out


def main():
    text = PAGE.read_text()
    head = "| command | case | message | exit | test |\n|---|---|---|---|---|\n"
    start = text.index(head) + len(head)
    end = text.index("\n\n", start)
    new = rows()
    text = text[:start] + "\n".join(new) + text[end:]
    total = sum(1 for line in text.splitlines() if line.startswith("| ") and "tests/test_hardening.py::" in line)
    text = re.sub(r"\d+ cases in all\.", f"{total} cases in all.", text, count=1)
    PAGE.write_text(text)
    print(f"{PAGE}: {len(new)} cases")


if __name__ == "__main__":
    main()
