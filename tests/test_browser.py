"""Browser tests: the real app in a subprocess, driven by headless Chromium via Playwright."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest

from .conftest import free_port

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ROOT = Path(__file__).resolve().parents[1]
VIEWPORT = {"width": 1500, "height": 950}
PANEL_LEFT_PX = 1090  # the GUI panel's left edge in VIEWPORT
BEAM_REGION = (150, 150, PANEL_LEFT_PX, 700)  # left, top, right, bottom: the 3D view beside the panel

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} is not installed")


@pytest.fixture(scope="module")
def url():
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60
    for line in proc.stdout:
        if "open http" in line or time.monotonic() > deadline:
            break
    assert proc.poll() is None, "the app exited"
    yield f"http://127.0.0.1:{port}"
    proc.terminate()
    proc.wait(timeout=10)
    proc.stdout.close()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def open_lab(browser, url):
    page = browser.new_page(viewport=VIEWPORT)
    errors = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.get_by_text("N elements").first.wait_for(timeout=30000)
    page.get_by_text("F =").first.wait_for(timeout=30000)
    return page, errors


def set_number(page, label: str, value: str):
    """Type into the number box that viser shows beside a slider or number input."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    box = page.locator(f"[id='{target}']")
    if box.evaluate("e => e.tagName") != "INPUT":
        box = box.locator("xpath=..").locator("input:not([type=hidden])").first
    box.fill(value)
    box.press("Enter")


def beam_pixels(page) -> np.ndarray:
    from PIL import Image

    png = page.screenshot(animations="disabled")
    return np.asarray(Image.open(BytesIO(png)).convert("RGB").crop(BEAM_REGION), dtype=float)


def test_page_loads_with_controls_and_no_console_errors(browser, url):
    page, errors = open_lab(browser, url)
    for label in ("N elements", "Sensor r", "Actuator q", "Control mode d", "Target σ (1/s)", "Show",
                  "Load case", "Playback speed (log₁₀)", "Exaggeration (log₁₀)"):
        assert page.locator("label", has_text=label).count() >= 1, label
    for button in ("▶ Play", "❚❚ Pause", "↺ Reset"):
        assert page.get_by_role("button", name=button).count() == 1
    page.wait_for_timeout(500)
    assert errors == []
    page.close()


def test_moving_n_and_r_changes_readouts(browser, url):
    page, errors = open_lab(browser, url)
    assert page.get_by_text("N = 10, joint stiffness").count() == 1
    set_number(page, "N elements", "5")
    page.get_by_text("N = 5, joint stiffness").wait_for(timeout=10000)
    page.get_by_text("r = 5, q = 1, d = 1").wait_for(timeout=10000)
    set_number(page, "Sensor r", "2")
    page.get_by_text("r = 2, q = 1, d = 1").wait_for(timeout=10000)
    assert errors == []
    page.close()


def test_each_browser_has_its_own_laboratory(browser, url):
    first, _ = open_lab(browser, url)
    second, _ = open_lab(browser, url)
    set_number(first, "N elements", "4")
    first.get_by_text("N = 4, joint stiffness").wait_for(timeout=10000)
    second.wait_for_timeout(500)
    assert second.get_by_text("N = 10, joint stiffness").count() == 1
    first.close()
    second.close()


def test_simulate_moves_the_beam(browser, url, tmp_path):
    """Play the Fig. 7 preset: the beams move. BEAMAVC_UPDATE_SCREENSHOT=1 also refreshes
    the README's assets/screenshot.png from this page."""
    page, errors = open_lab(browser, url)
    page.get_by_role("button", name="Paper Fig. 7 (N = 5, r = 5, q = 1)").click(force=True)
    page.get_by_text("F = 70.89").wait_for(timeout=10000)
    page.wait_for_timeout(800)
    before = beam_pixels(page)
    assert before.std() > 5, "the 3D view is blank"
    set_number(page, "Playback speed (log₁₀)", "-1.5")
    page.get_by_role("button", name="▶ Play").click()
    page.wait_for_timeout(1500)
    page.get_by_role("button", name="❚❚ Pause").click()
    page.wait_for_timeout(500)
    after = beam_pixels(page)
    changed = np.abs(after - before).max(axis=2) > 30
    assert changed.mean() > 0.001, "the beam did not move"
    assert after.std() > 5
    for close in page.locator(".mantine-Notification-closeButton").all():
        close.click()
    shot = ROOT / "assets" / "screenshot.png" if os.environ.get("BEAMAVC_UPDATE_SCREENSHOT") else tmp_path / "shot.png"
    page.screenshot(path=str(shot), animations="disabled")
    assert errors == []
    page.close()


def test_dragging_the_beam_bends_it_and_letting_go_plays(browser, url):
    """A real pointer drag on the blue (AVC on) beam: it bends while held, then rings."""
    from PIL import Image

    page, errors = open_lab(browser, url)
    deadline = time.monotonic() + 30
    while True:  # until the frame loop has drawn the blue beam (above the axes widget's row)
        img = np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(int)
        blue = (np.abs(img[..., 0] - 50) < 40) & (np.abs(img[..., 1] - 125) < 40) & (img[..., 2] > 160)
        blue[:, PANEL_LEFT_PX:] = False  # not the GUI panel
        blue[BEAM_REGION[3]:] = False  # not viser's axes widget, bottom left
        ys, xs = np.nonzero(blue)
        if ys.size > 100:
            break
        assert time.monotonic() < deadline, "the blue beam is not on screen"
    upper = ys < ys.min() + 0.35 * (ys.max() - ys.min())
    x0, y0 = int(np.median(xs[upper])), int(np.median(ys[upper]))
    before = beam_pixels(page)
    page.mouse.move(x0, y0)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(x0 + 8 * k, y0)
        time.sleep(0.05)
    time.sleep(0.5)
    held = beam_pixels(page)
    assert np.abs(held - before).mean() > 0.5, "the beam did not bend while dragged"
    page.mouse.up()
    page.get_by_text("(playing)").first.wait_for(timeout=15000)
    # viser 1.1.1's own drag handler logs this Chromium notice on pointer drags; nothing else may
    assert not [e for e in errors if "preventDefault inside passive event listener" not in e], errors
    page.close()
