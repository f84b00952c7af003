"""The Robust tab in Chromium: the comparison table after its button, the N × stiffness map with
axis titles and a colour bar; the tab as it opens within 1.5 screens at 1280×720 (tests/browser.py)."""

from __future__ import annotations

from .browser import FIRST_SCREEN, PANEL_HEIGHT_JS, lab_page, reveal, show_tab, wait_text

SMALL = {"width": 1280, "height": 720}
MAP_FOLDER = "Stable on the real beam? (N × stiffness)"
TITLES = ("Array.from(document.querySelectorAll('.js-plotly-plot .g-xtitle, .js-plotly-plot .g-ytitle, "
          ".js-plotly-plot .colorbar .cbtitle')).map(e => e.textContent)")


def test_robust_tab_shows_the_table_and_the_map(browser, url):
    with lab_page(browser, url, FIRST_SCREEN, viewport=SMALL) as (page, errors):
        page.get_by_role("button", name="Close", exact=True).first.dispatch_event("click")  # the lesson box
        show_tab(page, "Robust")
        page.get_by_role("button", name="Compare controllers").dispatch_event("click")
        wait_text(page, "peak |u|")  # the table's header, rendered as a table
        table = page.locator("table", has_text="peak |u|").first
        assert table.locator("tr").count() == 7  # the header, 3 controllers × 2 plants
        assert "PD beam" in table.text_content() and "stable" in table.text_content()
        wait_text(page, "critical delay")
        height = page.evaluate(PANEL_HEIGHT_JS)  # as the tab opens: the map's folder closed
        assert 0 < height <= 1.5 * SMALL["height"], f"the Robust tab is {height} px tall"
        reveal(page, page.get_by_role("button", name="Compute N × stiffness map"), MAP_FOLDER).first.click()
        page.wait_for_function(f"{TITLES}.some(t => t.includes(\"N of the design model\"))")
        titles = page.evaluate(TITLES)
        assert "joint stiffness" in titles
        assert any("worst decay on the real beam (1/s)" in t for t in titles)  # the colour bar
        wait_text(page, "framed: the current N = 10")
        assert errors == []
