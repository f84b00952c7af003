"""The projector layer in a real browser: viser 1.1.1 draws scene labels with WebGL (signed-distance
glyphs, no DOM text), so these tests poll pixel conditions of the canvas."""

from __future__ import annotations

import time
from io import BytesIO

import numpy as np

from .test_browser import PANEL_LEFT_PX, browser, open_lab, url  # noqa: F401 (fixtures)

TOP_ROWS = 0.4  # the captions sit above the beams, in the upper part of the view


def _text_mask(page) -> np.ndarray:
    """Near-black pixels (the labels' glyphs) in the upper part of the 3D view."""
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(int)
    top = img[: int(TOP_ROWS * img.shape[0]), :PANEL_LEFT_PX]
    return top.max(axis=2) < 60


def _lines(mask: np.ndarray) -> list[int]:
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


def _poll(fn, what, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while True:
        value = fn()
        if value is not None:
            return value
        assert time.monotonic() < deadline, f"{what() if callable(what) else what}: not met in {timeout_s} s"


def test_captions_are_large_and_live(browser, url):  # noqa: F811
    page, errors = open_lab(browser, url)
    page.add_style_tag(content=".mantine-Notifications-root{display:none !important}")  # "software WebGL"

    seen = []

    def captions_drawn():  # the headline's 3 lines (28 px font) and the beams' captions (22 px)
        m = _text_mask(page)
        seen[:] = bands = _lines(m)
        return m if sum(b >= 18 for b in bands) >= 3 and sum(b >= 15 for b in bands) >= 4 else None
    mask = _poll(captions_drawn, lambda: f"text bands ≥ 18 px and ≥ 15 px (last seen {seen})")
    # Play: the time in the headline changes (labels follow the simulation clock)
    page.get_by_role("button", name="▶ Play").click()
    _poll(lambda: True if (_text_mask(page) != mask).sum() > 50 else None, "the headline changes")
    assert errors == []
    page.close()
