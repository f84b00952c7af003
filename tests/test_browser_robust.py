"""The Robust tab in Chromium: the comparison table after its button, the N × stiffness map with
axis titles and a colour bar; with both shown (the margins folded) within 1.5 screens at 1280×720."""

from __future__ import annotations

from app.robust import MARGINS_FOLDER

from .browser import FIRST_SCREEN, lab_page, reveal, settled_panel_height, show_tab, wait_text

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
        reveal(page, page.get_by_text("critical delay"), MARGINS_FOLDER)
        page.get_by_text(MARGINS_FOLDER, exact=True).click()  # folded again, as it opens
        page.get_by_text("critical delay").first.wait_for(state="hidden")
        reveal(page, page.get_by_role("button", name="Compute N × stiffness map"), MAP_FOLDER).first.click()
        page.wait_for_function(f"{TITLES}.some(t => t.includes(\"N of the design model\"))")
        titles = page.evaluate(TITLES)
        assert "joint stiffness" in titles
        assert any("worst decay on the real beam (1/s)" in t for t in titles)  # the colour bar
        wait_text(page, "framed: the current N = 10")
        height = settled_panel_height(page)  # the comparison and the map shown, the margins folded
        assert height <= 1.5 * SMALL["height"], f"the Robust tab is {height} px tall"
        assert errors == []
