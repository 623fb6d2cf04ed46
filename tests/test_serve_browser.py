"""The page of shapemesh serve in a real browser: Playwright on headless Chromium (Debian's chromium).

Load the hypar, put its corners on the ground from the side panel, drag the middle vertex up by the mouse:
the served mesh then meets both constraints exactly, and the page's status line says what the service
says. The screenshot is docs/img/serve.png (docs/guide.md), written when SHAPEMESH_SCREENSHOT names a path.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = next((p for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser") if Path(p).exists()), None)
HOW = ("the browser test needs Playwright and Chromium: pip install playwright (no browser download: "
       "it drives the system's) and apt-get install chromium")
if CHROMIUM is None or shutil.which(CHROMIUM) is None:
    pytest.skip(f"no Chromium at /usr/bin/chromium: {HOW}", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason=f"no Playwright: {HOW}")
httpx = pytest.importorskip("httpx")

from tests.test_serve import running  # noqa: E402

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.mark.slow  # a browser start, a few seconds
def test_dragging_a_vertex_in_the_page_meets_the_constraints_and_says_so(tmp_path):
    shot = Path(os.environ.get("SHAPEMESH_SCREENSHOT", tmp_path / "serve.png"))
    with running() as url, sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 760})
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            page.wait_for_function("window.shapemesh && window.shapemesh.ready", timeout=30000)
            sid = page.evaluate("window.shapemesh.session")
            for k, box in enumerate(("#ground", "#rowplanes"), 1):
                page.check(box)
                page.wait_for_function(f"window.shapemesh.result.constraints.constraints.length === {2 * k - 1}",
                                       timeout=30000)
            x, y = page.evaluate("window.shapemeshScreen(40)")
            page.mouse.move(x, y)
            page.mouse.down()
            for k in range(1, 13):
                page.mouse.move(x, y - 10 * k)
                time.sleep(0.03)
            page.mouse.up()
            page.wait_for_function("!window.shapemesh.busy && !window.shapemesh.pending", timeout=30000)
            time.sleep(0.3)  # the last answer drawn
            status = page.text_content("#status")
            page.screenshot(path=str(shot))
        finally:
            browser.close()
        served = httpx.get(f"{url}api/sessions/{sid}/result", timeout=30).json()
        grid = httpx.get(f"{url}api/sessions/{sid}", timeout=30).json()["mesh"]["grid"]
    assert not errors, errors
    V = np.array(served["vertices"])
    doc = served["constraints"]["constraints"]
    pin = [e for e in doc if e["kind"] == "point"]
    ground = [e for e in doc if e["kind"] == "plane" and e.get("axis") == "z"]
    rows = [e for e in doc if e["kind"] == "plane" and "row" in e]
    assert len(pin) == 1 and pin[0]["vertices"] == [40] and len(ground) == 1 and len(rows) == 2
    assert np.array_equal(V[40], pin[0]["at"])                       # the dragged vertex where it was left
    assert (V[ground[0]["vertices"], 2] == ground[0]["offset"]).all()  # the corners on the ground, exactly
    assert pin[0]["at"][2] > 1.5 + 0.1                                # dragged up (the hypar's middle is at 1.5)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    for e in rows:                                                    # each boundary row on its plane
        assert np.abs(V[grid["rows"][e["row"]]] @ e["normal"] - e["offset"]).max() < 1e-9 * diag
    assert served["report"]["residual_max_over_diagonal"] < 1e-9
    assert status == served["status_line"] and served["status"] in status
    assert served["settled"] is True                                   # released: the full solve
    assert shot.stat().st_size > 10_000
