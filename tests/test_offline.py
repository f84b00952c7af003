"""Offline classroom: the dashboard loads, draws its Plotly charts and plays with nothing from the
internet, and the server writes no file at a client's request (headless Chromium via Playwright, the app in a subprocess)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from .conftest import free_port

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ROOT = Path(__file__).resolve().parents[1]
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1", "[::1]"}

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} is not installed")


def is_local(url: str) -> bool:
    """http(s)/ws(s) to this machine; data: is inline; blob: must belong to a local origin."""
    parts = urlsplit(url)
    if parts.scheme == "data":
        return True
    if parts.scheme == "blob":
        return is_local(url[len("blob:"):])
    return parts.scheme in ("http", "https", "ws", "wss") and parts.hostname in LOCAL_HOSTS


def listing(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


@pytest.fixture
def app_in(tmp_path):
    """The app with a fresh empty working directory; yields (url, cwd)."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    port = free_port()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    proc = subprocess.Popen([sys.executable, "-m", "app", "--host", "127.0.0.1", "--port", str(port)],
                            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if "open http" in line or time.monotonic() > deadline:
                break
        assert proc.poll() is None, "the app exited: " + "".join(seen)[-2000:]
        yield f"http://127.0.0.1:{port}", cwd
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        proc.stdout.close()


@pytest.fixture
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def open_folder(page, title: str) -> None:
    """Expand a collapsed GUI folder by its title, if the dashboard has it."""
    header = page.get_by_text(title, exact=True)
    if header.count():
        header.first.click()
        page.wait_for_timeout(300)


def test_offline_and_no_files_written(browser, app_in):
    url, cwd = app_in
    requests, sockets, failed, errors, frames = [], [], [], [], []
    page = browser.new_page(viewport={"width": 1500, "height": 950}, accept_downloads=True)
    page.on("request", lambda r: requests.append(r.url))
    page.on("requestfailed", lambda r: failed.append(f"{r.url}: {r.failure}"))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))

    def on_ws(ws):
        sockets.append(ws.url)
        ws.on("framereceived", lambda _payload: frames.append(1))

    page.on("websocket", on_ws)
    page.goto(url, wait_until="networkidle")
    page.get_by_text("N elements").first.wait_for(timeout=30000)
    page.get_by_text("F =").first.wait_for(timeout=30000)

    # the Plotly charts (plotly.min.js comes over the websocket) draw with nothing fetched
    titles = ("Array.from(document.querySelectorAll('.js-plotly-plot .g-xtitle, .js-plotly-plot .g-ytitle'))"
              ".map(e => e.textContent)")
    page.wait_for_function(f"{titles}.some(t => t.includes('Re s (1/s)'))", timeout=60000)
    open_folder(page, "5 · Explore beyond the paper")
    page.get_by_role("button", name="Compute placement map").click()
    page.wait_for_function(f"{titles}.some(t => t.includes('actuator q'))", timeout=60000)
    charts_shown = page.locator(".js-plotly-plot").count()
    assert charts_shown >= 3 and page.locator(".js-plotly-plot .colorbar").count() >= 1

    before = len(frames)
    page.get_by_role("button", name="▶ Play").click()
    page.wait_for_timeout(2000)
    assert len(frames) - before > 10, "the websocket carried (almost) no frames while playing"
    page.get_by_role("button", name="❚❚ Pause").click()

    # the export buttons stream a file to the browser: nothing may land in the server's cwd
    open_folder(page, "Export and load")
    downloads = []
    for name in ("Download design (JSON)", "Download modes (CSV)", "Download simulation (CSV)"):
        button = page.get_by_role("button", name=name)
        if button.count() and button.first.is_visible():
            links = page.locator("a[download]")
            n_links = links.count()
            button.first.click()  # viser shows the file as a link in a notification
            deadline = time.monotonic() + 15
            while links.count() <= n_links and time.monotonic() < deadline:
                page.wait_for_timeout(100)
            assert links.count() > n_links, f"{name}: no download link appeared"
            with page.expect_download(timeout=15000) as info:
                links.last.click()
            downloads.append(info.value.suggested_filename)
            info.value.delete()
    if page.get_by_text("Export and load", exact=True).count():
        assert len(downloads) == 3, downloads
    page.get_by_role("button", name="↺ Reset").click()
    page.wait_for_timeout(500)
    page.close()

    assert requests, "no request was recorded"
    assert sockets and all(is_local(u) for u in sockets), sockets
    outside = sorted({u for u in requests if not is_local(u)})
    assert outside == [], f"requests leave this machine: {outside}"
    assert failed == [], failed
    assert errors == [], errors
    time.sleep(0.5)
    assert listing(cwd) == [], f"the server wrote into its working directory (downloads {downloads})"
    print(f"{len(requests)} requests, {len(sockets)} websocket(s), {charts_shown} Plotly charts, downloads {downloads}")
