"""Offline classroom: the dashboard loads, draws its Plotly charts and plays with nothing from the
internet, and the server writes no file at a client's request (headless Chromium via Playwright,
the app in a subprocess)."""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import urlsplit


from .browser import FIRST_SCREEN, new_page, open_lab, reveal, running_app, show_tab, wait_text, wait_until

LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1", "[::1]"}
DOWNLOADS = ("Download design (JSON)", "Download modes (CSV)", "Download simulation (CSV)")
DOWNLOADS_FOLDERS = ("Export and load",)  # the folder in the Explore tab that holds them
MAP_FOLDERS = ("Placement map (every r, q)",)  # the folder in the Explore tab
CHART_TITLES = ("Array.from(document.querySelectorAll('.js-plotly-plot .g-xtitle, .js-plotly-plot .g-ytitle'))"
                ".map(e => e.textContent)")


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


def download_each(page) -> list[str]:
    """Click every export button; each must stream its file to the browser. Returns the file names."""
    names = []
    show_tab(page, "Explore")
    for name in DOWNLOADS:
        button = reveal(page, page.get_by_role("button", name=name), *DOWNLOADS_FOLDERS)
        links = page.locator("a[download]")
        n_links = links.count()
        button.first.click()  # viser shows the file as a link in a notification
        wait_until(lambda links=links, n=n_links: links.count() > n, what=f"a download link after '{name}'", page=page)
        with page.expect_download() as info:
            links.last.click()
        names.append(info.value.suggested_filename)
        info.value.delete()
    return names


def test_offline_and_no_files_written(browser, tmp_path):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    requests, sockets, failed, frames = [], [], [], []
    with running_app(cwd=cwd, env=env) as app:
        page, errors = new_page(browser, accept_downloads=True)
        try:
            page.on("request", lambda r: requests.append(r.url))
            page.on("requestfailed", lambda r: failed.append(f"{r.url}: {r.failure}"))

            def on_ws(ws):
                sockets.append(ws.url)
                ws.on("framereceived", lambda _payload: frames.append(1))

            page.on("websocket", on_ws)
            open_lab(page, app.url, FIRST_SCREEN, wait_until="networkidle")

            # the Plotly charts (plotly.min.js comes over the websocket) draw with nothing fetched
            show_tab(page, "Control")
            page.wait_for_function(f"{CHART_TITLES}.some(t => t.includes('Re s (1/s)'))")
            loop_charts = page.locator(".js-plotly-plot").count()  # only the shown tab's charts are drawn
            show_tab(page, "Explore")
            reveal(page, page.get_by_role("button", name="Compute placement map"), *MAP_FOLDERS).first.click()
            page.wait_for_function(f"{CHART_TITLES}.some(t => t.includes('actuator q'))")
            charts_shown = loop_charts + page.locator(".js-plotly-plot").count()
            assert charts_shown >= 3 and page.locator(".js-plotly-plot .colorbar").count() >= 1

            before = len(frames)
            show_tab(page, "Simulate")
            page.get_by_role("button", name="▶ Play").click()
            wait_until(lambda: len(frames) - before > 10, what="more than 10 websocket frames while playing",
                       page=page)
            page.get_by_role("button", name="❚❚ Pause").click()

            # the export buttons stream a file to the browser: nothing may land in the server's cwd
            downloads = download_each(page)
            assert len(downloads) == len(DOWNLOADS), downloads
            show_tab(page, "Simulate")
            page.get_by_role("button", name="↺ Reset").click()
            wait_text(page, re.compile(r"t = 0\.000 s of .*\(paused\)"))
        finally:
            page.close()
    # the app has exited: whatever it wrote is on disk now
    assert listing(cwd) == [], f"the server wrote into its working directory (downloads {downloads})"
    assert requests, "no request was recorded"
    assert sockets and all(is_local(u) for u in sockets), sockets
    outside = sorted({u for u in requests if not is_local(u)})
    assert outside == [], f"requests leave this machine: {outside}"
    assert failed == [], failed
    assert errors == [], errors
    print(f"{len(requests)} requests, {len(sockets)} websocket(s), {charts_shown} Plotly charts, downloads {downloads}")
