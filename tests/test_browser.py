"""Browser tests: the real app in a subprocess, driven by headless Chromium via Playwright.

Every wait polls a condition with a deadline (tests/browser.py); nothing sleeps a fixed time.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from .browser import (PANEL_LEFT_PX, ROOT, blue_beam_mask, chromium, lab_page, poll_value, running_app,
                      screenshot_rgb, set_number, wait_for_blue_beam, wait_text)

BEAM_REGION = (slice(150, 700), slice(150, PANEL_LEFT_PX))  # rows, columns: the 3D view beside the panel
# viser 1.1.1's own drag handler logs this Chromium notice on pointer drags; nothing else may
PASSIVE_NOTICE = "preventDefault inside passive event listener"


@pytest.fixture(scope="module")
def url():
    with running_app() as app:
        yield app.url


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


def beam_view(img: np.ndarray) -> np.ndarray:
    return img[BEAM_REGION].astype(float)


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of the 3D view's pixels that differ by more than 30 in some channel."""
    return float((np.abs(beam_view(a) - beam_view(b)).max(axis=2) > 30).mean())


def test_page_loads_with_controls_and_no_console_errors(browser, url):
    with lab_page(browser, url) as (page, errors):
        for label in ("N elements", "Sensor r", "Actuator q", "Control mode d", "Target σ (1/s)", "Show",
                      "Load case", "Playback speed (log₁₀)", "Exaggeration (log₁₀)"):
            assert page.locator("label", has_text=label).count() >= 1, label
        for button in ("▶ Play", "❚❚ Pause", "↺ Reset"):
            assert page.get_by_role("button", name=button).count() == 1
        wait_for_blue_beam(page)  # the scene is drawn too: the page has done all its first work
        assert errors == []


def test_moving_n_and_r_changes_readouts(browser, url):
    with lab_page(browser, url) as (page, errors):
        wait_text(page, "N = 10, joint stiffness")
        set_number(page, "N elements", "5")
        wait_text(page, "N = 5, joint stiffness")
        wait_text(page, "r = 5, q = 1, d = 1")
        set_number(page, "Sensor r", "2")
        wait_text(page, "r = 2, q = 1, d = 1")
        assert errors == []


def test_each_browser_has_its_own_laboratory(browser, url):
    with lab_page(browser, url) as (first, _), lab_page(browser, url) as (second, _):
        set_number(first, "N elements", "4")
        wait_text(first, "N = 4, joint stiffness")
        # the second browser then makes its own change; once it shows that, a shared laboratory
        # would have shown the first one's change there and this one's in the first browser
        set_number(second, "N elements", "6")
        wait_text(second, "N = 6, joint stiffness")
        assert second.get_by_text("N = 4, joint stiffness").count() == 0
        assert first.get_by_text("N = 4, joint stiffness").count() == 1
        assert first.get_by_text("N = 6, joint stiffness").count() == 0


def test_simulate_moves_the_beam(browser, url, tmp_path):
    """Play the Fig. 7 preset: the beams move. BEAMAVC_UPDATE_SCREENSHOT=1 also refreshes
    the README's assets/screenshot.png from this page."""
    with lab_page(browser, url) as (page, errors):
        page.get_by_role("button", name="Paper Fig. 7 (N = 5, r = 5, q = 1)").click(force=True)
        wait_text(page, "F = 70.89")
        wait_text(page, "r = 5, q = 1, d = 1")
        before = wait_for_blue_beam(page)
        assert beam_view(before).std() > 5, "the 3D view is blank"
        set_number(page, "Playback speed (log₁₀)", "-1.5")
        page.get_by_role("button", name="▶ Play").click()
        after = poll_value(lambda: screenshot_rgb(page), lambda img: changed_fraction(img, before) > 0.001,
                           what="the beam to move (> 0.1 % of the 3D view's pixels changed)", page=page,
                           interval_s=0.25, describe=lambda img: f"{changed_fraction(img, before):.5f} changed")
        page.get_by_role("button", name="❚❚ Pause").click()
        wait_text(page, "(paused)")
        assert beam_view(after).std() > 5
        for close in page.locator(".mantine-Notification-closeButton").all():
            close.click()
        update = os.environ.get("BEAMAVC_UPDATE_SCREENSHOT")
        shot = ROOT / "assets" / "screenshot.png" if update else tmp_path / "shot.png"
        page.screenshot(path=str(shot), animations="disabled")
        assert errors == []


def test_dragging_the_beam_bends_it_and_letting_go_plays(browser, url):
    """A real pointer drag on the blue (AVC on) beam: it bends while held, then rings."""
    with lab_page(browser, url) as (page, errors):
        before = wait_for_blue_beam(page)
        ys, xs = np.nonzero(blue_beam_mask(before))
        upper = ys < ys.min() + 0.35 * (ys.max() - ys.min())
        x0, y0 = int(np.median(xs[upper])), int(np.median(ys[upper]))
        page.mouse.move(x0, y0)
        page.mouse.down()
        page.mouse.move(x0 + 80, y0, steps=10)
        poll_value(lambda: screenshot_rgb(page), lambda img: np.abs(beam_view(img) - beam_view(before)).mean() > 0.5,
                   what="the beam to bend while dragged", page=page, interval_s=0.25,
                   describe=lambda img: f"mean change {np.abs(beam_view(img) - beam_view(before)).mean():.3f}")
        page.mouse.up()
        wait_text(page, "(playing)")
        assert not [e for e in errors if PASSIVE_NOTICE not in e], errors
