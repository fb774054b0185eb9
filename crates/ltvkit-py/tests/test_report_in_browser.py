"""The report in a real browser: headless Chromium opens `report.html` and every figure renders
at a non-zero size with no broken image and no console error; a screenshot is kept. The PNG
figures have the sizes their SVGs declare."""

import os
import re
import shutil
import struct

import pytest

from conftest import REPO

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def need(what, present):
    """Missing tools fail in CI (which installs them) and skip elsewhere."""
    if not present:
        if os.environ.get("CI"):
            pytest.fail(what)
        pytest.skip(what)


def png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


def svg_size(path):
    match = re.search(r'<svg width="(\d+)" height="(\d+)"', path.read_text())
    assert match, path
    return int(match.group(1)), int(match.group(2))


@pytest.fixture(scope="module")
def report(tmp_path_factory, cli):
    out = tmp_path_factory.mktemp("browser") / "report"
    cli("paper", "--quick", "--quiet", "--seeds", 2, "--out", out)
    return out


def test_every_figure_renders_in_headless_chromium(report):
    need("chromium is not installed (apt-get install chromium)", CHROMIUM)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    need("playwright is not installed (pip install playwright)", sync_playwright)
    errors = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto((report / "report.html").as_uri(), wait_until="load")
        sizes = page.eval_on_selector_all(
            "figure svg", "els => els.map(e => [e.getBoundingClientRect().width,"
            " e.getBoundingClientRect().height])")
        broken = page.eval_on_selector_all(
            "img", "els => els.filter(e => !e.complete || e.naturalWidth === 0).length")
        headings = page.eval_on_selector_all("h2, h3", "els => els.map(e => e.textContent)")
        shot = REPO / "target" / "browser" / "report.png"
        shot.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(shot), full_page=True)
        browser.close()
    figures = sorted((report / "figures").glob("*.svg"))
    assert len(sizes) == len(figures) >= 24, (len(sizes), len(figures))
    assert all(w > 100 and h > 100 for w, h in sizes), sizes
    assert broken == 0
    assert errors == []
    for section in ["Reproduction: the paper beside this study", "Explaining experiments",
                    "Reconfiguration severity", "The paper's claims"]:
        assert section in headings, headings
    assert shot.stat().st_size > 50_000


def test_every_png_has_the_size_of_its_svg(report):
    for svg in sorted((report / "figures").glob("*.svg")):
        png = svg.with_suffix(".png")
        assert png_size(png) == svg_size(svg), png.name
