"""Support for browser tests: the app in a subprocess, Debian's chromium via Playwright, polling.

Nothing here waits a fixed time. Every wait polls one specific condition (a DOM node, a readout's
text, a pixel count) until a generous deadline, because the suite must pass on a loaded 2-core
machine. Everything started is stopped in `finally`.

Use: conftest.py's session fixtures `browser` (one Chromium) and `url` (one app; `running_app()`
for a server with its own arguments or directory), `lab_page(browser, url)` per test (a fresh context),
`wait_text`, `wait_for_blue_beam` and `poll_value` for everything a test waits for; see
tests/test_browser.py.

Chromium missing is a failure with a clear message; set BEAMAVC_SKIP_BROWSER=1 to skip instead.
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

from .conftest import free_port
from .polling import DEADLINE_S, poll_value, wait_until  # noqa: F401 (re-exported for browser tests)

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync")
SKIP_ENV = "BEAMAVC_SKIP_BROWSER"
ROOT = Path(__file__).resolve().parents[1]
VIEWPORT = {"width": 1500, "height": 950}
PANEL_LEFT_PX = 1090  # the GUI panel's left edge in VIEWPORT: the 3D view is to its left
#: The design readout "F = 70.89 N/m, T = 20.71 N s/m": only there once the first result is drawn
#: (unlike a bare "F =", which also matches hidden Explore text such as "paper's F = 66.8").
DESIGN_READOUT = re.compile(r"F = -?[\d.]+(e[-+]?\d+)? N/m, T = ")

# The tallest scrolling element inside the control panel: its content height in pixels.
PANEL_HEIGHT_JS = """() => {
  const els = [...document.querySelectorAll('*')].filter(e => {
    const s = getComputedStyle(e);
    return (s.overflowY === 'auto' || s.overflowY === 'scroll') && e.clientHeight > 100
        && e.getBoundingClientRect().left > window.innerWidth / 2;
  });
  return Math.max(...els.map(e => e.scrollHeight), 0);
}"""

# ---------------------------------------------------------------- the app in a subprocess

@dataclass
class App:
    """A running `python -m app`; its combined stdout/stderr is collected by a reader thread."""

    proc: subprocess.Popen
    port: int
    cwd: Path
    lines: list[str] = field(default_factory=list)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def output(self) -> str:
        return "".join(self.lines)


@contextmanager
def running_app(*args: str, cwd: Path = ROOT, env: dict | None = None,
                timeout_s: float = DEADLINE_S) -> Iterator[App]:
    """Start `python -m app --host 127.0.0.1 --port <free> *args` and wait for its "open http" line.

    The output is read by a thread (so a silent or chatty app can neither hang the test nor fill
    the pipe); the app is terminated (killed if it must be) on exit.
    """
    port = free_port()
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.Popen([sys.executable, "-m", "app", "--host", "127.0.0.1", "--port", str(port), *args],
                            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    app = App(proc, port, Path(cwd))
    started: queue.Queue = queue.Queue()

    def pump():
        for line in proc.stdout:
            app.lines.append(line)
            if "open http" in line:
                started.put(True)
        started.put(False)  # end of output: the app exited

    reader = threading.Thread(target=pump, name=f"app-{port}-output", daemon=True)
    reader.start()
    try:
        try:
            ok = started.get(timeout=timeout_s)
        except queue.Empty:
            raise AssertionError(f"the app printed no 'open http' line in {timeout_s:g} s:\n"
                                 + app.output()[-2000:]) from None
        assert ok and proc.poll() is None, "the app exited:\n" + app.output()[-2000:]
        yield app
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)
        reader.join(timeout=30)
        proc.stdout.close()


# ---------------------------------------------------------------- chromium and pages

def require_chromium() -> None:
    """Fail loudly when Debian's chromium is missing; skip only if BEAMAVC_SKIP_BROWSER=1 asks to."""
    if os.path.exists(CHROMIUM):
        return
    if os.environ.get(SKIP_ENV) == "1":
        pytest.skip(f"{CHROMIUM} is not installed and {SKIP_ENV}=1")
    pytest.fail(f"{CHROMIUM} is not installed: `apt-get install -y chromium` (the README's test command), "
                f"or set {SKIP_ENV}=1 to skip the browser tests", pytrace=False)


@contextmanager
def chromium():
    """Headless Debian chromium under Playwright, closed on exit."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=list(CHROMIUM_ARGS))
        try:
            yield browser
        finally:
            browser.close()


def new_page(browser, **kwargs):
    """A page with VIEWPORT (unless given), DEADLINE_S for every Playwright action and wait (its own
    default, 30 s, is too short on a loaded machine), and a list collecting console and page errors."""
    page = browser.new_page(**({"viewport": VIEWPORT} | kwargs))
    page.set_default_timeout(DEADLINE_S * 1000)
    page.set_default_navigation_timeout(DEADLINE_S * 1000)
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    return page, errors


def open_lab(page, url: str, ready=DESIGN_READOUT, timeout_s: float = DEADLINE_S, **goto) -> None:
    """Load the laboratory and wait until `ready` (text or regex) is shown in a *visible* node.

    The default, the design readout "F = … N/m, T = …", appears once the server has computed and
    sent the first result. `goto` is passed to `page.goto` (e.g. wait_until="networkidle").
    """
    page.goto(url, timeout=timeout_s * 1000, **goto)
    visible(page, ready).wait_for(state="visible", timeout=timeout_s * 1000)


@contextmanager
def lab_page(browser, url: str, ready=DESIGN_READOUT, **kwargs):
    """`new_page` + `open_lab`; yields (page, errors) and closes the page on exit."""
    page, errors = new_page(browser, **kwargs)
    try:
        open_lab(page, url, ready)
        yield page, errors
    finally:
        page.close()


def visible(page, text):
    """The first visible node showing `text` (a string or regex)."""
    return page.get_by_text(text).filter(visible=True).first


def wait_text(page, text, timeout_s: float = DEADLINE_S) -> None:
    """Wait until `text` (a string or regex) is shown in a visible node."""
    visible(page, text).wait_for(state="visible", timeout=timeout_s * 1000)


def reveal(page, target, *headers: str, timeout_s: float = DEADLINE_S):
    """Make the locator `target` visible by clicking, in order, each of `headers` (the exact title
    of a collapsed folder, or a tab) that is shown while `target` is still hidden; return `target`.

    Fails (does not skip) when `target` does not become visible within the deadline.
    """
    for title in headers:
        if target.count() and target.first.is_visible():
            break
        header = page.get_by_text(title, exact=True).filter(visible=True)
        if header.count():
            header.first.click()
    target.first.wait_for(state="visible", timeout=timeout_s * 1000)
    return target


#: The first screen (lesson step 1, the Beam tab) once its first result is drawn.
FIRST_SCREEN = "Tip deflection (self-weight)"


def tab_button(page, tab: str):
    """The tab bar's button of `tab`, shown or not (its label carries a ○ or ● mark)."""
    return page.get_by_role("button", name=re.compile(f"^[○●] {re.escape(tab)}$")).first


def show_tab(page, tab: str) -> None:
    """Click a tab of the tab bar (a DOM click: notifications can cover the bar) and wait for it:
    its intro is shown and its button is marked."""
    tab_button(page, tab).dispatch_event("click")
    wait_text(page, f"{tab} —")
    page.get_by_role("button", name=f"● {tab}", exact=True).wait_for(state="visible")


def number_box(page, label: str):
    """The number box that viser shows beside a slider or number input labelled `label`."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    box = page.locator(f"[id='{target}']")
    if box.evaluate("e => e.tagName") != "INPUT":
        box = box.locator("xpath=..").locator("input:not([type=hidden])").first
    return box


def set_number(page, label: str, value: str) -> None:
    """Type into the number box beside a slider or number input, then Enter."""
    box = number_box(page, label)
    box.fill(value)
    box.press("Enter")


# ---------------------------------------------------------------- pixels

def screenshot_rgb(page) -> np.ndarray:
    """The page as an (H, W, 3) int array."""
    from PIL import Image

    png = page.screenshot(animations="disabled")
    with Image.open(BytesIO(png)) as img:
        return np.asarray(img.convert("RGB"), dtype=int)


def blue_beam_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the blue (AVC on) beam in the 3D view (app/scene.py's ON_COLORS, shaded)."""
    blue = (np.abs(img[..., 0] - 50) < 40) & (np.abs(img[..., 1] - 125) < 40) & (img[..., 2] > 160)
    blue[:, PANEL_LEFT_PX:] = False  # not the GUI panel
    return blue


def wait_for_blue_beam(page, min_pixels: int = 500, timeout_s: float = DEADLINE_S) -> np.ndarray:
    """Poll screenshots until the blue beam covers more than `min_pixels`; return that screenshot.

    Before the scene is drawn only the axis gizmo is blue (~90 pixels); the drawn beam at the
    default camera covers ~1 600.
    """
    return poll_value(lambda: screenshot_rgb(page), lambda img: blue_beam_mask(img).sum() > min_pixels,
                      timeout_s, f"more than {min_pixels} blue beam pixels", page, 0.25,
                      describe=lambda img: f"{blue_beam_mask(img).sum()} blue pixels")


def settled_panel_height(page, reads: int = 3) -> int:
    """The panel's scroll height once `reads` reads 0.25 s apart agree (charts lay out after their
    container appears: a Plotly chart is first drawn 450 px high, then at its aspect)."""
    heights: list[int] = []

    def read() -> list[int]:
        heights.append(page.evaluate(PANEL_HEIGHT_JS))
        return heights[-reads:]

    return poll_value(read, lambda last: len(last) == reads and len(set(last)) == 1 and last[0] > 0,
                      what="the panel's height to settle", page=page, interval_s=0.25)[-1]
