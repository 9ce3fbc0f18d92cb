"""report.html in a real browser: headless Chromium at a 1280 px wide window (1280 x 800
first screen).

The page is checked as a reader's browser lays it out: the decision paragraph
(``<section id="decision">``) lies within the first screen, every image has loaded
(``naturalWidth > 0``), no table runs past the page's width, and the page itself does not
scroll sideways. A screenshot of the first screen is kept as a test artefact (in
``$ESSIZE_ARTEFACTS``, default ``build/test-artefacts/``; the path is printed).

How, without a browser driver: a copy of the page gets a ``<script>`` that, once the page
has loaded, measures it and writes the measurements as JSON into ``<pre
id="essize-check">``; ``chromium --headless --dump-dom`` prints the DOM after the load,
and the JSON is read back from it. A second call with ``--screenshot`` takes the picture
of the unaltered page. The same checks on a deliberately broken page (a 3,000 px table, a
missing image, the decision below the fold) must report each failure, so the machinery
can fail.

Chromium is Debian's ``chromium`` package (``.ci/run`` installs it when missing); the
binary is ``$ESSIZE_CHROMIUM`` or the first of :data:`CHROMIUM_NAMES` on the PATH. The
tests skip only when no binary is found.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import struct
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from essize.cli import app

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
WIDTH_PX, HEIGHT_PX = 1280, 800           # the window: the first screen of a laptop
DECISION = "#decision"                    # the report's decision paragraph
PNG = b"\x89PNG\r\n\x1a\n"
runner = CliRunner()

# measures the page once it has loaded (images decoded, layout done) and appends the
# JSON to <pre id="essize-check">; every length in CSS px, in page coordinates (the page
# is at its top: scrollY = 0)
CHECK_JS = """
(function () {
  function measure() {
    var doc = document.documentElement;
    var el = document.querySelector(%(selector)s);
    var box = el ? el.getBoundingClientRect() : null;
    var out = {
      inner_width_px: window.innerWidth,
      inner_height_px: window.innerHeight,
      client_width_px: doc.clientWidth,
      scroll_width_px: doc.scrollWidth,
      decision: box ? {top_px: box.top + window.scrollY, bottom_px: box.bottom + window.scrollY,
                       height_px: box.height} : null,
      images: Array.prototype.map.call(document.images, function (im, i) {
        return {index: i, complete: im.complete, natural_width_px: im.naturalWidth,
                alt: im.alt || "", src: (im.getAttribute("src") || "").slice(0, 40)};
      }),
      tables: Array.prototype.map.call(document.querySelectorAll("table"), function (t, i) {
        var b = t.getBoundingClientRect();
        var head = document.evaluate("preceding::*[self::h1 or self::h2 or self::h3 or "
          + "self::h4][1]", t, null, XPathResult.FIRST_ORDERED_NODE_TYPE, null).singleNodeValue;
        var cap = (t.caption || head || {textContent: ""}).textContent.trim().slice(0, 60);
        return {index: i, caption: cap, left_px: b.left + window.scrollX,
                right_px: b.right + window.scrollX, width_px: b.width};
      })
    };
    var pre = document.createElement("pre");
    pre.id = "essize-check";
    pre.textContent = JSON.stringify(out);
    document.body.appendChild(pre);
  }
  if (document.readyState === "complete") { measure(); }
  else { window.addEventListener("load", measure); }
})();
"""


def chromium_binary() -> str | None:
    """The Chromium to use: ``$ESSIZE_CHROMIUM``, else the first of
    :data:`CHROMIUM_NAMES` on the PATH; None when there is none."""
    given = os.environ.get("ESSIZE_CHROMIUM")
    if given:
        return shutil.which(given) or (given if Path(given).is_file() else None)
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.fixture(scope="module")
def chromium() -> str:
    binary = chromium_binary()
    if binary is None:
        pytest.skip("no Chromium binary found (looked for $ESSIZE_CHROMIUM and "
                    + ", ".join(CHROMIUM_NAMES) + " on the PATH); .ci/run installs Debian's "
                    "chromium package with apt-get when it can")
    return binary


def artefact_dir() -> Path:
    """Where the screenshots go: ``$ESSIZE_ARTEFACTS`` or ``build/test-artefacts``."""
    folder = Path(os.environ.get("ESSIZE_ARTEFACTS") or ROOT / "build" / "test-artefacts")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _chromium(binary: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    """One headless Chromium call at the test window's size (``--no-sandbox``: root in a
    container has no user namespace for the sandbox)."""
    cmd = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
           "--hide-scrollbars", "--no-first-run", "--no-default-browser-check",
           f"--user-data-dir={profile}", f"--window-size={WIDTH_PX},{HEIGHT_PX}",
           "--virtual-time-budget=10000", *args]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    assert res.returncode == 0, f"{cmd}\nexit {res.returncode}\n{res.stderr[-2000:]}"
    return res


def page_checks(binary: str, page: Path, work: Path, selector: str = DECISION) -> dict:
    """The measurements of ``page`` as laid out by Chromium (see :data:`CHECK_JS`): a
    copy with the measuring script is written to ``work`` (beside the page's folder's
    files, so relative image paths resolve the same) and its DOM read back."""
    text = page.read_text(encoding="utf-8")
    script = "<script>" + CHECK_JS % {"selector": json.dumps(selector)} + "</script>"
    if "</body>" in text:
        head, _, tail = text.rpartition("</body>")
        text = head + script + "</body>" + tail
    else:
        text += script
    copy = page.with_name(f".essize-check-{page.name}")
    copy.write_text(text, encoding="utf-8")
    try:
        dom = _chromium(binary, work / "profile", "--dump-dom", copy.as_uri()).stdout
    finally:
        copy.unlink()
    found = re.search(r'<pre id="essize-check">(.*?)</pre>', dom, re.S)
    assert found, f"the measuring script wrote nothing; the DOM begins: {dom[:500]!r}"
    return json.loads(html.unescape(found.group(1)))


def problems(checks: dict) -> list[str]:
    """What is wrong with a page's measurements, one line per problem (empty: none)."""
    out = []
    # the first screen is the page's top HEIGHT_PX px (the screenshot's height; the window
    # of a headless --dump-dom is as wide, but its innerHeight is smaller, ~657 px)
    if checks["inner_width_px"] != WIDTH_PX:
        out.append(f"window {checks['inner_width_px']} px wide, not {WIDTH_PX}")
    decision = checks["decision"]
    if decision is None:
        out.append(f"no {DECISION} element")
    elif decision["height_px"] <= 0 or decision["bottom_px"] > HEIGHT_PX:
        out.append(f"{DECISION} ends at {decision['bottom_px']:.0f} px (height "
                   f"{decision['height_px']:.0f} px), not within the first screen of "
                   f"{HEIGHT_PX} px")
    if not checks["images"]:
        out.append("no images")
    for im in checks["images"]:
        if not im["complete"] or im["natural_width_px"] <= 0:
            out.append(f"image {im['index']} ({im['alt'] or im['src']!r}) did not load")
    page_width = checks["client_width_px"]
    for t in checks["tables"]:
        if t["right_px"] > page_width + 0.5 or t["left_px"] < -0.5:
            out.append(f"table {t['index']} ({t['caption']!r}) spans {t['left_px']:.0f}-"
                       f"{t['right_px']:.0f} px, beyond the page's {page_width} px")
    if checks["scroll_width_px"] > checks["inner_width_px"]:
        out.append(f"the page is {checks['scroll_width_px']} px wide, wider than the "
                   f"{checks['inner_width_px']} px window")
    return out


def screenshot(binary: str, page: Path, png: Path, work: Path) -> Path:
    """A screenshot of the first screen of ``page`` at the test window's size."""
    png.unlink(missing_ok=True)
    _chromium(binary, work / "profile-shot", f"--screenshot={png}", page.as_uri())
    return png


def png_size(png: Path) -> tuple[int, int]:
    """(width, height) in px from a PNG's IHDR chunk."""
    data = png.read_bytes()
    assert data[:8] == PNG, f"{png} is not a PNG"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """A report of the template study of essize init, on its weekday only (one load
    scenario instead of three: the same pages and plots, a third of the network runs)."""
    folder = tmp_path_factory.mktemp("browser")
    study = folder / "study.yaml"
    res = runner.invoke(app, ["init", str(study)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["run", str(study), "--out", str(folder / "report"), "--set",
                              "scenarios=[{name: weekday, days_per_year: 365}]"])
    assert res.exit_code == 0, res.output
    return folder / "report" / "report.html"


def test_report_at_1280_px_leads_with_the_decision_and_fits(chromium: str, report: Path,
                                                             tmp_path: Path,
                                                             record_property) -> None:
    checks = page_checks(chromium, report, tmp_path)
    shot = screenshot(chromium, report, artefact_dir() / "report-1280.png", tmp_path)
    (shot.with_suffix(".json")).write_text(json.dumps(checks, indent=1), encoding="utf-8")
    print(f"screenshot of report.html at {WIDTH_PX} x {HEIGHT_PX} px: {shot}")
    record_property("screenshot", str(shot))
    assert png_size(shot) == (WIDTH_PX, HEIGHT_PX)
    assert len(checks["images"]) >= 4                 # trip, surplus x2, alternatives
    assert len(checks["tables"]) >= 2
    found = problems(checks)
    assert not found, "\n".join([*found, f"screenshot: {shot}"])


BROKEN = """<!doctype html>
<html><head><meta charset="utf-8"><title>broken</title></head><body>
<h1>A page that fails every check</h1>
<div style="height: 1500px">filler that pushes the decision below the first screen</div>
<section id="decision"><p>Build nothing.</p></section>
<img src="missing.png" alt="a plot that is not there">
<table style="width: 3000px"><caption>too wide</caption><tr><td>1</td><td>2</td></tr></table>
</body></html>
"""

GOOD = """<!doctype html>
<html><head><meta charset="utf-8"><title>good</title></head><body>
<section id="decision"><p>Build 600 kW of inverters at SS1.</p></section>
<img src="data:image/png;base64,%s" alt="one pixel">
<table><caption>fits</caption><tr><td>1</td><td>2</td></tr></table>
</body></html>
"""
# a 1 x 1 px PNG
PIXEL = ("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAA"
         "AABJRU5ErkJggg==")


def test_the_checks_fail_on_a_broken_page_and_pass_on_a_good_one(chromium: str,
                                                                   tmp_path: Path) -> None:
    broken = tmp_path / "broken.html"
    broken.write_text(BROKEN, encoding="utf-8")
    checks = page_checks(chromium, broken, tmp_path)
    assert checks["inner_width_px"] == WIDTH_PX
    assert checks["decision"]["bottom_px"] > HEIGHT_PX
    assert [im["natural_width_px"] for im in checks["images"]] == [0]
    assert checks["tables"][0]["width_px"] == pytest.approx(3000, abs=1)
    assert checks["scroll_width_px"] > WIDTH_PX
    found = problems(checks)
    assert len(found) == 4, found
    assert "#decision ends at" in found[0]
    assert "did not load" in found[1]
    assert "table 0 ('too wide')" in found[2]
    assert "wider than the 1280 px window" in found[3]

    good = tmp_path / "good.html"
    good.write_text(GOOD % PIXEL, encoding="utf-8")
    checks = page_checks(chromium, good, tmp_path)
    assert [im["natural_width_px"] for im in checks["images"]] == [1]
    assert problems(checks) == []
    assert page_checks(chromium, good, tmp_path, selector="#nothing")["decision"] is None
