"""The projector layer in a real browser: viser 1.1.1 draws scene labels with WebGL (signed-distance
glyphs, no DOM text), so these tests poll pixel conditions of the canvas."""

from __future__ import annotations

import numpy as np

from .browser import FIRST_SCREEN, PANEL_LEFT_PX, lab_page, poll_value, screenshot_rgb, show_tab

TOP_ROWS = 0.4  # the captions sit above the beams, in the upper part of the view


def text_mask(img: np.ndarray) -> np.ndarray:
    """Near-black pixels (the labels' glyphs) in the upper part of the 3D view."""
    top = img[: int(TOP_ROWS * img.shape[0]), :PANEL_LEFT_PX]
    return top.max(axis=2) < 60


def lines(mask: np.ndarray) -> list[int]:
    """Heights [px] of the horizontal bands of rows that contain glyph pixels."""
    rows = mask.sum(axis=1) > 2
    bands, run = [], 0
    for r in rows:
        if r:
            run += 1
        elif run:
            bands.append(run)
            run = 0
    return bands + ([run] if run else [])


def large_captions(mask: np.ndarray) -> bool:
    """The headline's three lines (28 px font: bands ≥ 18 px) and the beams' captions (22 px)."""
    bands = lines(mask)
    return sum(b >= 18 for b in bands) >= 3 and sum(b >= 15 for b in bands) >= 4


def test_captions_are_large_and_follow_the_clock(browser, url):
    with lab_page(browser, url, FIRST_SCREEN) as (page, errors):
        page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")  # "software WebGL"
        show_tab(page, "Simulate")  # AVC on beside off, with their captions
        mask = poll_value(lambda: text_mask(screenshot_rgb(page)), large_captions, page=page, interval_s=0.25,
                          what="large caption text above the beams", describe=lambda m: f"bands {lines(m)}")
        page.get_by_role("button", name="▶ Play").click()
        poll_value(lambda: text_mask(screenshot_rgb(page)), lambda m: (m != mask).sum() > 50, page=page,
                   interval_s=0.25, what="the headline's time to change on Play",
                   describe=lambda m: f"{(m != mask).sum()} pixels changed")
        assert errors == []
