"""Measured in a real browser (headless Chromium, page clock): the panel's height per tab (lesson box
open at step 1, each lesson step in its own tab, the box closed), and the
time from a σ change to the updated readout at N = 10, 50, 200. Optionally refreshes assets/.

    python benchmarks/bench_browser.py [--json PATH] [--screenshots] [--heights-only]
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the browser-test helpers in tests/browser.py
from tests.browser import PANEL_HEIGHT_JS, number_box, tab_button  # noqa: E402  (before numpy: pins BLAS)
from app.lesson import STEPS  # noqa: E402
from app.params import TABS  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
SIZES = ((1600, 1000), (1280, 720))
N_VALUES = (10, 50, 200)
REPEATS = 5


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def show_tab(page, tab: str) -> None:
    tab_button(page, tab).dispatch_event("click")
    page.get_by_role("button", name=f"● {tab}", exact=True).wait_for(timeout=60000)


def settled_height(page, reads: int = 3) -> int:
    """The panel's height once it is the same in `reads` reads 250 ms apart: the charts lay out after
    their container appears (a Plotly chart is first drawn 450 px high, then at its aspect)."""
    heights = [page.evaluate(PANEL_HEIGHT_JS)]
    while len(heights) < reads or len(set(heights[-reads:])) > 1:
        page.wait_for_timeout(250)
        heights.append(page.evaluate(PANEL_HEIGHT_JS))
    return heights[-1]


def change_ms(page, label: str, value: str, expect: str) -> float:
    """Page-clock time from typing `value` into `label` until the page shows the text `expect`."""
    page.evaluate("() => { window.__t0 = performance.now(); }")
    box = number_box(page, label)
    box.fill(value)
    box.press("Enter")
    page.wait_for_function("""(text) => {
        if (document.body.innerText.includes(text)) { window.__t1 = performance.now(); return true; }
        return false; }""", arg=expect, timeout=60000, polling="raf")
    return page.evaluate("() => window.__t1 - window.__t0")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--json", type=Path)
    parser.add_argument("--screenshots", action="store_true", help="refresh assets/screenshot.png and assets/tab-*.png")
    parser.add_argument("--heights-only", action="store_true", help="measure the panel heights only")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in proc.stdout:
        if "open http" in line:
            break
    out = {"panel_px": {}, "change_ms": {}}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--headless", "--no-sandbox", "--disable-gpu"])
            for width, height in SIZES:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.set_default_timeout(120000)  # a loaded machine: screenshots wait for fonts
                page.goto(f"http://127.0.0.1:{port}")
                page.get_by_text("Lesson 1 of").first.wait_for(timeout=60000)
                page.wait_for_timeout(1500)
                shots = args.screenshots and width == 1600
                if shots:
                    for close in page.locator(".mantine-Notification-closeButton").all():
                        close.dispatch_event("click")
                    page.screenshot(path=str(ROOT / "assets" / "screenshot.png"))
                for k, step in enumerate(STEPS):  # each lesson step in its own tab, its text shown
                    show_tab(page, "Lesson")
                    page.get_by_role("button", name=step.title).dispatch_event("click")
                    page.get_by_role("button", name=f"● {step.tab}", exact=True).wait_for(timeout=60000)
                    page.get_by_text(f"Lesson {k + 1} of").first.wait_for(timeout=60000)
                    key = f"{step.tab}, {width}×{height}, lesson step {k + 1}"
                    out["panel_px"][key] = (settled_height(page), height)
                show_tab(page, "Lesson")
                page.get_by_role("button", name=STEPS[0].title).dispatch_event("click")
                page.get_by_text("Lesson 1 of").first.wait_for(timeout=60000)
                for lesson_box in ("open", "closed"):
                    if lesson_box == "closed":
                        page.get_by_role("button", name="Close", exact=True).first.dispatch_event("click")
                        page.get_by_text("Lesson 1 of").first.wait_for(state="hidden", timeout=15000)
                    for tab in TABS:
                        show_tab(page, tab)
                        key = f"{tab}, {width}×{height}, lesson box {lesson_box}"
                        out["panel_px"][key] = (settled_height(page), height)
                        if shots and lesson_box == "closed":
                            page.wait_for_timeout(1200)
                            page.screenshot(path=str(ROOT / "assets" / f"tab-{tab.lower().replace(' ', '-')}.png"))
                if shots:  # the lesson at its most telling step: the paper's gains over 3 s
                    show_tab(page, "Lesson")
                    page.get_by_role("button", name="4 · Spillover: the paper's gains over 3 s").dispatch_event("click")
                    page.get_by_text("(playing)").first.wait_for(timeout=60000)
                    page.wait_for_timeout(8000)
                    page.screenshot(path=str(ROOT / "assets" / "tab-lesson.png"))
                if width == 1600 and not args.heights_only:
                    show_tab(page, "Lesson")  # back to the first screen's design (collocated, N = 10)
                    page.get_by_role("button", name="1 · The beam and its weight").dispatch_event("click")
                    page.get_by_text("Lesson 1 of").first.wait_for(timeout=60000)
                    for n in N_VALUES:
                        show_tab(page, "Beam")
                        number_box(page, "N elements").fill(str(n))
                        number_box(page, "N elements").press("Enter")
                        page.get_by_text(f"N = {n}, joint stiffness").first.wait_for(timeout=60000)
                        show_tab(page, "Control")
                        times = []
                        for k in range(REPEATS):
                            sigma = f"{4.1 + 0.2 * k:.1f}"
                            times.append(change_ms(page, "Target σ (1/s)", sigma, f"s = −{sigma} ±"))
                        out["change_ms"][n] = times
                page.close()
            browser.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    print("| tab, viewport | panel height (px) | screens |\n| --- | ---: | ---: |")
    for key, (px, h) in out["panel_px"].items():
        print(f"| {key} | {px} | {px / h:.2f} |")
    print("\n| N | σ change → readout (page clock, median of 5) | min–max |\n| ---: | ---: | ---: |")
    for n, times in out["change_ms"].items():
        print(f"| {n} | {statistics.median(times):.0f} ms | {min(times):.0f}–{max(times):.0f} ms |")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
