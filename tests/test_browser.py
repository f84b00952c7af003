"""Browser tests: the real app in a subprocess, driven by headless Chromium via Playwright.

Every wait polls a condition with a deadline (tests/browser.py); nothing sleeps a fixed time.
"""

from __future__ import annotations

import re
from io import BytesIO
from pathlib import Path

import numpy as np
from playwright.sync_api import expect

from app.laboratory import GIF_FRAMES, GIF_WIDTH_PX, RENDER_TIMEOUT_S
from app.lesson import STEPS
from app.params import TABS

from .browser import (DEADLINE_S, FIRST_SCREEN, PANEL_LEFT_PX, blue_beam_mask, lab_page, number_box,
                      poll_value, screenshot_rgb, set_number, settled_panel_height, show_tab, wait_for_blue_beam,
                      wait_text)

# a download waits as long as the server would for the browser's renders (software WebGL: a GIF
# frame took ~6 s at load 12, the whole GIF 118 s, just under Playwright's 120 s wait: a flake)
PNG_TIMEOUT_MS = 1000 * (DEADLINE_S + RENDER_TIMEOUT_S)
GIF_TIMEOUT_MS = 1000 * (DEADLINE_S + GIF_FRAMES * RENDER_TIMEOUT_S)
BEAM_REGION = (slice(150, 700), slice(150, PANEL_LEFT_PX))  # rows, columns: the 3D view beside the panel
# viser 1.1.1's own drag handler logs this Chromium notice on pointer drags; nothing else may
PASSIVE_NOTICE = "preventDefault inside passive event listener"
TAB_INPUTS = {  # labels that belong to one tab only
    "Beam": ("N elements", "Joint stiffness", "Damping"),
    "Modes": ("Show mode",),
    "Control": ("Sensor r", "Actuator q", "Control mode d", "Target σ (1/s)"),
    "Simulate": ("Load case", "Playback speed (log₁₀)", "Actuator force limit (N)"),
    "Real beam": ("Judge on", "Loop delay τ (ms)"),
    "Explore": ("Map shows",),
}


def beam_view(img: np.ndarray) -> np.ndarray:
    return img[BEAM_REGION].astype(float)


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of the 3D view's pixels that differ by more than 30 in some channel."""
    return float((np.abs(beam_view(a) - beam_view(b)).max(axis=2) > 30).mean())


def test_tabs_switch_and_show_only_their_inputs(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        for tab in ("Modes", "Control", "Simulate", "Real beam", "Explore", "Lesson", "Beam"):
            show_tab(page, tab)
            for other, labels in TAB_INPUTS.items():
                for label in labels:
                    expect(page.locator("label", has_text=label)).to_have_count(1 if other == tab else 0)
        show_tab(page, "Simulate")
        for button in ("▶ Play", "❚❚ Pause", "↺ Reset"):
            assert page.get_by_role("button", name=button).count() == 1
        wait_for_blue_beam(page)  # the scene is drawn too: the page has done all its first work
        assert page.locator("h3", has_text="Closed loop").count() == 0  # the verdict is the Control tab's
        show_tab(page, "Modes")
        assert page.locator("h3", has_text="Closed loop").count() == 0
        show_tab(page, "Control")
        expect(page.locator("h3", has_text="Closed loop STABLE")).to_have_count(1)
        assert errors == []


SMALL_SCREEN = {"width": 1280, "height": 720}  # a classroom projector
MAX_SCREENS = 1.5  # the panel of every tab scrolls at most this many viewport heights


def test_every_tab_fits_in_one_and_a_half_screens_at_1280x720(browser, url):
    """The panel's scroll height (as benchmarks/bench_browser.py measures it) in the states a user sees:
    every tab with the lesson box open, each lesson step in its own tab (its text shown), every tab
    with the box closed."""
    limit = MAX_SCREENS * SMALL_SCREEN["height"]
    tall: dict[str, int] = {}

    def measure(state: str) -> None:
        height = settled_panel_height(page)
        if height > limit:
            tall[state] = height

    with lab_page(browser, url, FIRST_SCREEN, viewport=SMALL_SCREEN) as (page, errors):
        for tab in TABS:  # lesson step 1 open: its text in the Beam and Lesson tabs, Back / Next elsewhere
            show_tab(page, tab)
            measure(f"{tab}, lesson step 1 open")
        for k, step in enumerate(STEPS):
            show_tab(page, "Lesson")
            page.get_by_role("button", name=step.title).dispatch_event("click")
            wait_text(page, f"{step.tab} —")
            wait_text(page, f"Lesson {k + 1} of {len(STEPS)}")  # the step's text, shown in its tab
            measure(f"{step.tab}, lesson step {k + 1}")
        page.get_by_role("button", name="Close", exact=True).dispatch_event("click")
        page.get_by_text(f"Lesson {len(STEPS)} of").first.wait_for(state="hidden")
        for tab in TABS:
            show_tab(page, tab)
            measure(f"{tab}, lesson box closed")
        assert tall == {}, f"taller than {limit:g} px: {tall}"
        assert errors == []


def test_the_tab_bar_marks_the_shown_tab(browser, url):
    """One button is marked ●: the tab shown, after a click and after a lesson step switches tabs."""
    def marked(page) -> list[str]:
        buttons = page.get_by_role("button", name=re.compile("^● "))
        return [name.removeprefix("● ") for name in buttons.all_inner_texts()]

    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        bar = page.get_by_role("button", name=re.compile("^[○●] "))
        assert [name[2:] for name in bar.all_inner_texts()] == list(TABS)
        assert marked(page) == ["Beam"]  # the first screen
        for tab in ("Simulate", "Modes", "Lesson"):
            show_tab(page, tab)
            assert marked(page) == [tab]
        page.get_by_role("button", name="3 · The paper's design").dispatch_event("click")
        wait_text(page, "Control —")
        expect(page.get_by_role("button", name="● Control", exact=True)).to_be_visible()
        assert marked(page) == ["Control"]
        assert errors == []


def test_lesson_steps_set_the_inputs_and_the_tab(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        show_tab(page, "Lesson")
        page.get_by_role("button", name="3 · The paper's design").dispatch_event("click")
        wait_text(page, "Lesson 3 of 7")
        wait_text(page, "Control —")
        expect(number_box(page, "Sensor r")).to_have_value("5")
        expect(number_box(page, "Actuator q")).to_have_value("1")
        wait_text(page, "F = 70.89 N/m, T = 20.71 N s/m")
        page.get_by_role("button", name="Next ▶").dispatch_event("click")
        wait_text(page, "Lesson 4 of 7")
        wait_text(page, "Simulate —")
        expect(number_box(page, "Duration (s)")).to_have_value("3")
        wait_text(page, "(playing)")  # the step plays the spillover
        page.get_by_role("button", name="◀ Back").dispatch_event("click")
        wait_text(page, "Lesson 3 of 7")
        wait_text(page, "Control —")
        assert errors == []


def test_png_and_gif_downloads(browser, url):
    from PIL import Image

    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        show_tab(page, "Simulate")
        wait_for_blue_beam(page)
        with page.expect_download(timeout=PNG_TIMEOUT_MS) as png:
            page.get_by_role("button", name="3D view (PNG)").dispatch_event("click")
        data = Path(png.value.path()).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and png.value.suggested_filename.endswith(".png")
        with Image.open(BytesIO(data)) as img:
            assert img.size[0] > 300 and np.asarray(img.convert("RGB")).std() > 5  # not blank
        with page.expect_download(timeout=GIF_TIMEOUT_MS) as gif:
            page.get_by_role("button", name="Animation (GIF)").dispatch_event("click")
        with Image.open(BytesIO(Path(gif.value.path()).read_bytes())) as anim:
            assert anim.format == "GIF" and anim.n_frames == GIF_FRAMES and anim.size[0] <= GIF_WIDTH_PX
            frames = []
            for k in (0, anim.n_frames // 3):
                anim.seek(k)
                frames.append(np.asarray(anim.convert("RGB"), dtype=float))
        assert np.abs(frames[0] - frames[1]).max() > 30  # the beams moved between frames
        assert errors == []


def test_moving_n_and_r_changes_readouts(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        wait_text(page, "N = 10, joint stiffness")
        set_number(page, "N elements", "5")
        wait_text(page, "N = 5, joint stiffness")
        show_tab(page, "Control")  # r and q stayed at the tip (the first screen is collocated)
        expect(number_box(page, "Sensor r")).to_have_value("5")
        expect(number_box(page, "Actuator q")).to_have_value("5")
        set_number(page, "Sensor r", "2")
        show_tab(page, "Simulate")
        wait_text(page, re.compile(r"r = 2, q = 5, F = [\d.]+ N/m"))
        assert errors == []


def test_each_browser_has_its_own_laboratory(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (first, _), lab_page(browser, url, FIRST_SCREEN) as (second, _):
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
    """Play the first screen's design in the Simulate tab: the beams move. (assets/ are refreshed by
    benchmarks/bench_browser.py --screenshots.)"""
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        show_tab(page, "Simulate")
        wait_text(page, "F = 4.481 N/m")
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
        page.screenshot(path=str(tmp_path / "shot.png"), animations="disabled")
        assert errors == []


def test_dragging_the_beam_bends_it_and_letting_go_plays(browser, url):
    """A real pointer drag on the blue (AVC on) beam: it bends while held, then rings."""
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        show_tab(page, "Simulate")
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


def test_real_beam_tab_shows_the_table_and_the_plant_switch_changes_the_verdict(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        show_tab(page, "Real beam")
        wait_text(page, "PD (pole placement) on the design model")
        wait_text(page, "Per mode, the same controller on both plants")
        expect(page.get_by_role("columnheader", name="beam f (Hz)")).to_have_count(1)
        expect(page.get_by_text("Critical delay", exact=False).filter(visible=True)).not_to_have_count(0)
        number_box(page, "Judge on").click()
        page.get_by_role("option", name="The real beam (FE Euler–Bernoulli)").click()
        wait_text(page, "PD (pole placement) on the real beam")
        expect(page.get_by_text("on the design model:", exact=False).filter(visible=True)).to_have_count(0)
        assert errors == []


# uPlot draws its ticks on a canvas: an axis with ticks has `_splits` (viser's testpoint exposes the charts).
# An explicit uPlot padding left charts mounted while a trace plays with no ticks at all.
TRACE_TICKS_JS = """() => Object.values((window.__viserTestpoints || {}).uplots || {})
  .map(v => v.chart.axes.map(a => (a._splits || []).length))"""


def test_lesson_spillover_step_shows_the_traces_axes(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        show_tab(page, "Lesson")
        page.get_by_role("button", name=STEPS[3].title).dispatch_event("click")
        wait_text(page, "Simulate —")
        wait_text(page, "(playing)")
        ticks = poll_value(lambda: page.evaluate(TRACE_TICKS_JS),
                           lambda charts: len(charts) == 2 and all(n >= 2 for axes in charts for n in axes),
                           DEADLINE_S, "ticks on both axes of both live traces", page, 0.25)
        assert len(ticks) == 2
        assert errors == []
