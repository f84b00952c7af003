"""Browser test of the Real beam tab: the per-mode table is shown and the plant switch changes the verdict."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from .browser import FIRST_SCREEN, chromium, lab_page, number_box, running_app, show_tab, wait_text


@pytest.fixture(scope="module")
def url():
    with running_app() as app:
        yield app.url


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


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
