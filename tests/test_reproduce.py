"""make reproduce-quick: the whole thesis workflow, tiny, so the pipeline cannot rot."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from shapemesh.cli import app
from tests.conftest import picture

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_reproduce_quick_writes_the_results_page(tmp_path):
    quick = tmp_path / "quick"
    r = subprocess.run(["make", "-s", "reproduce-quick", f"QUICK={quick}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    page = (quick / "results.md").read_text()
    for heading in ("Figure 6.2", "Figures 6.1 and 6.9", "Figures 6.3-6.5", "Figures 6.6-6.8", "Figures 6.10-6.18",
                    "Does the learned space earn its place?", "In words, 4x4", "Rectangular grids",
                    "departs from the thesis"):
        assert heading in page
    # Every picture the page shows exists.
    links = re.findall(r"\]\(([^)]+\.png)\)", page)
    assert len(links) >= 8
    for link in links:
        picture(quick / link)
    # The exact methods are exact, and every constraint holds after projection.
    gn = re.search(r"\| ours: gn \(exact\) \| ([0-9.e+-]+) \|", page)
    assert gn and float(gn.group(1)) < 1e-12
    worst = re.search(r"Largest residual of the default, over every case and size: (\S+) of the diagonal", page)
    assert worst and float(worst.group(1)) < 1e-9
    # The rectangular grid (RECT=5x3: 3 rows of 5 quads) went through the same workflow, gn exact there too.
    rect = re.search(r"\| 5x3 \(3x5 quads\) \| gn \| ([0-9.e+-]+) \|", page)
    assert rect and float(rect.group(1)) < 1e-12
    # A re-run finds everything up to date and does nothing.
    again = subprocess.run(["make", "-s", "-q", f"{quick}/results.md", f"R={quick}", "SIZES=4", f"RESULTS_MD={quick}/results.md",
                            f"RESULTS={quick}/results", "POINT_DX=0.3", "SQUEEZE=0.2", "PLANE_X=-1.1", "RECT=5x3"],
                           cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 0, again.stdout + again.stderr


def test_report_needs_a_run(tmp_path):
    r = CliRunner().invoke(app, ["report", str(tmp_path / "nothing"), "-o", str(tmp_path / "r.md")])
    assert r.exit_code == 2 and "is not a folder: run `make reproduce` first" in r.output
    (tmp_path / "run").mkdir()
    r = CliRunner().invoke(app, ["report", str(tmp_path / "run"), "-o", str(tmp_path / "r.md"), "--sizes", "4"])
    assert r.exit_code == 2 and "grids4.h5 is missing" in r.output
    r = CliRunner().invoke(app, ["report", str(tmp_path / "run"), "-o", str(tmp_path / "r.md"), "--sizes", "four"])
    assert r.exit_code == 2 and "expected grid sizes" in r.output
    assert not (tmp_path / "r.md").exists()
