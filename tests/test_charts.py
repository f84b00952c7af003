"""The Plotly charts (app/charts.py) against the core results they draw: axes with units, colour
bars, legends, hover, honest log-like ticks, no NaN/inf in the JSON; then in Chromium."""
import json
import math
import re

import numpy as np
import pytest

import beamavc_core as core
from app import charts
from beamavc_core.fidelity import fidelity_curves
from beamavc_core.judge import beam_stability_map
from beamavc_core.placement import placement_map
from beamavc_core.region import stability_region

UNITS = ("1/s", "rad/s", "N/m", "N s/m", "1/kg", "(N)", "f_n,EB", "mode number", "log scale", "= clamp")
SUPER = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def as_number(text: str) -> float:
    """A tick label read back: '−100', '0.56', '10⁴', '2.5×10⁻³'."""
    t = text.replace("−", "-")
    if "10" in t and any(c in t for c in "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"):
        head, _, power = t.rpartition("10")
        sign = -1.0 if head.startswith("-") else 1.0
        mant = head.strip("-").rstrip("×") or "1"
        return sign * float(mant) * 10.0 ** int(power.translate(SUPER))
    return float(t)


def walk(x):
    """Every scalar in a JSON document."""
    if isinstance(x, dict):
        for v in x.values():
            yield from walk(v)
    elif isinstance(x, list):
        for v in x:
            yield from walk(v)
    else:
        yield x


def document(fig) -> dict:
    """The figure's JSON, validated by plotly property by property (charts builds it unvalidated)."""
    import plotly.graph_objects as go

    go.Figure(fig.to_dict())  # raises on any unknown property or bad value
    text = fig.to_json()
    assert "NaN" not in text and "Infinity" not in text and "bdata" not in text
    doc = json.loads(text)
    assert all(not isinstance(v, float) or math.isfinite(v) for v in walk(doc))
    return doc


def axis_title(doc, axis: str) -> str:
    return doc["layout"][axis]["title"]["text"]


def honest_ticks(doc, axis: str, inverse) -> None:
    """Each tick label names the value the tick stands at."""
    ax = doc["layout"][axis]
    assert len(ax["tickvals"]) >= 3
    for u, text in zip(ax["tickvals"], ax["ticktext"]):
        assert as_number(text) == pytest.approx(float(inverse(u)), rel=0.03, abs=1e-12), (u, text)


def check_axes(doc) -> None:
    for axis in ("xaxis", "yaxis"):
        title = axis_title(doc, axis)
        assert any(u in title for u in UNITS), title
        assert doc["layout"][axis]["automargin"]  # tick labels never clipped


@pytest.fixture(scope="module")
def paper5():
    return core.modal_analysis(core.build_model(core.Beam(), 5))


@pytest.fixture(scope="module")
def fig7_loop(paper5):
    return core.closed_loop(paper5, core.Rayleigh(), sensor=4, actuator=0, F=core.defaults.PAPER_F_N_M,
                            T=core.defaults.PAPER_T_N_S_M)


def test_pole_map_puts_each_pole_where_it_is(fig7_loop):
    cl = fig7_loop
    target = complex(-5.0, 150.0)
    doc = document(charts.pole_map(cl.open_loop_mode_poles, cl.damped.mode_poles, cl.undamped.mode_poles, target))
    check_axes(doc)
    names = [t["name"] for t in doc["data"]]
    assert names == ["open loop", "closed loop", "no damping", "target μ"]
    axis = charts.LogAxis(1.0)
    closed = doc["data"][1]
    np.testing.assert_allclose(axis.inverse(closed["x"]), cl.damped.mode_poles.real, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(axis.inverse(closed["y"]), np.abs(cl.damped.mode_poles.imag), rtol=1e-9)
    assert "mode 2" in closed["text"][1] and "s = " in closed["text"][1] and "%{text}" in closed["hovertemplate"]
    # mode 2 grows under the paper's gains (the paper's spillover): its marker is in the shaded half
    shade = doc["layout"]["shapes"][0]
    assert cl.damped.mode_poles[1].real > 0 and shade["x0"] == 0 and closed["x"][1] > 0
    assert all(x < 0 for k, x in enumerate(closed["x"]) if k != 1)
    honest_ticks(doc, "xaxis", axis.inverse)
    honest_ticks(doc, "yaxis", axis.inverse)
    assert doc["layout"]["legend"]["orientation"] == "h"


def test_decay_chart_is_the_loops_decay_rates(fig7_loop):
    cl = fig7_loop
    doc = document(charts.decay(cl.sigma_open, cl.sigma_closed, cl.sigma_closed_undamped, 5.0))
    check_axes(doc)
    series = {t["name"]: t for t in doc["data"]}
    assert set(series) == {"open loop", "closed loop", "no damping", "target σ = 5"}
    colours = {t["marker"]["color"] for t in doc["data"] if "marker" in t}
    assert len(colours) == 3  # distinct per series
    np.testing.assert_allclose(series["closed loop"]["customdata"], cl.sigma_closed)
    np.testing.assert_allclose(charts.LogAxis(1.0).inverse(series["closed loop"]["y"]), cl.sigma_closed, rtol=1e-9)
    assert series["closed loop"]["x"] == [1, 2, 3, 4, 5]
    assert "mode %{x}" in series["closed loop"]["hovertemplate"]
    honest_ticks(doc, "yaxis", charts.LogAxis(1.0).inverse)
    texts = doc["layout"]["yaxis"]["ticktext"]
    assert any(t.startswith("−") for t in texts) and "1000" in texts  # issue 9: "−1,000" read "1,000"
    # NaN and inf in the input never reach the JSON
    document(charts.decay([1.0, np.nan], [np.inf, 2.0], None))


@pytest.fixture(scope="module")
def map10():
    modes = core.modal_analysis(core.build_model(core.Beam(), 10))
    return placement_map(modes, core.Rayleigh(), mode=1, sigma_per_s=5.0, omega_rad_s=1.7 * modes.omega_rad_s[1],
                         scenario=core.Scenario())


@pytest.mark.parametrize("field", list(charts.MAP_VIEWS))
def test_heatmap_z_is_the_maps_values(map10, field):
    m = map10
    assert not m.feasible.all() and m.stable.any() and (m.feasible & ~m.stable).any()
    doc = document(charts.placement_map(m, field, current=(9, 0), best=(3, 4)))
    check_axes(doc)
    heat = doc["data"][0]
    assert heat["type"] == "heatmap" and heat["colorbar"]["title"]["text"]
    assert any(u in heat["colorbar"]["title"]["text"] for u in UNITS)
    z = np.array([[np.nan if v is None else v for v in row] for row in heat["z"]])
    valid = np.ones_like(m.feasible) if field == "residue" else m.feasible
    assert np.array_equal(np.isfinite(z), valid)
    values = -m.spectral_abscissa if field == "spectral_abscissa" else getattr(m, field)
    log = charts.MAP_VIEWS[field][1] == "log"
    ticks = heat["colorbar"]
    if log:
        np.testing.assert_allclose(z[valid], np.log10(np.abs(values[valid])), rtol=1e-4)  # z: 5 digits
        if field == "peak_control_force_n":  # the colours span the stable cells' forces
            stable = np.log10(values[m.stable])
            assert heat["zmin"] == pytest.approx(stable.min()) and heat["zmax"] == pytest.approx(stable.max())
        inverse = charts.LogAxis(symmetric=False).inverse
    else:
        c = float(np.median(np.abs(values[valid]))) / 10
        inverse = charts.LogAxis(c).inverse
        np.testing.assert_allclose(inverse(z[valid]), values[valid], rtol=5e-4, atol=1e-12)  # z: 5 digits
        # stable (decaying) cells on the blue side of the colour scale, unstable on the red
        if field == "spectral_abscissa":
            assert heat["colorscale"][0][1] == "#b2182b" and heat["colorscale"][-1][1] == "#2166ac"
            assert heat["zmin"] < 0 < heat["zmax"]
    for u, text in zip(ticks["tickvals"], ticks["ticktext"]):
        assert as_number(text) == pytest.approx(float(inverse(u)), rel=0.03, abs=1e-12)
    hover = heat["hovertemplate"]
    for word in ("sensor r = %{y}", "actuator q = %{x}", "F = ", "T = ", "worst decay", "peak force"):
        assert word in hover
    custom = np.array([[[np.nan if v is None else v for v in cell] for cell in row] for row in heat["customdata"]])
    # hover values carry 5 significant digits (the hover shows 4)
    np.testing.assert_allclose(custom[..., 0][m.feasible], m.F[m.feasible], rtol=1e-4)
    np.testing.assert_allclose(custom[..., 4][m.feasible], m.peak_control_force_n[m.feasible], rtol=1e-4)
    assert heat["x"] == list(range(1, 11)) and heat["y"] == list(range(1, 11))  # 1-based at the edge
    frame = doc["layout"]["shapes"][0]
    assert (frame["x0"] + frame["x1"]) / 2 == 1 and (frame["y0"] + frame["y1"]) / 2 == 10
    star = doc["data"][1]
    assert star["x"] == [5] and star["y"] == [4]


def test_region_shows_design_paper_pick_and_target(paper5):
    design = core.design_pd(paper5, sensor=4, actuator=4, mode=0, sigma_per_s=5.0)
    reg = stability_region(paper5, core.Rayleigh(), sensor=4, actuator=4, F_range=(-20.0, 80.0),
                           T_range=(-5.0, 25.0), points=(21, 17),
                           mode=0, sigma_per_s=5.0)
    assert (reg.meets_target & reg.stable).any() and not reg.stable.all()
    doc = document(charts.stability_region(reg, (design.F, design.T), (10.0, 5.0)))
    check_axes(doc)
    assert axis_title(doc, "xaxis") == "F (N/m)" and axis_title(doc, "yaxis") == "T (N s/m)"
    heat, contour, *points = doc["data"]
    z = np.array(heat["z"], dtype=float)
    np.testing.assert_allclose(charts.LogAxis(float(np.median(np.abs(reg.spectral_abscissa))) / 10).inverse(z),
                               -reg.spectral_abscissa.T, rtol=5e-4, atol=1e-12)
    assert heat["colorbar"]["title"]["text"].endswith("(1/s)")
    np.testing.assert_array_equal(np.array(contour["z"]), (reg.meets_target & reg.stable).T.astype(float))
    marks = {p["name"]: (p["x"][0], p["y"][0], p["marker"]["size"]) for p in points}
    assert marks["design"][:2] == (design.F, design.T)
    assert marks["paper's gains"][:2] == (core.defaults.PAPER_F_N_M, core.defaults.PAPER_T_N_S_M)
    assert marks["your pick"][:2] == (10.0, 5.0) and marks["your pick"][2] >= 14
    assert "F = %{x" in heat["hovertemplate"] and "mode 1 decay" in heat["hovertemplate"]


def test_beam_map_is_the_core_map():
    """Section 5's placement (sensor at the tip, actuator nearest 0.2 L) over N = 1…12."""
    smap = beam_stability_map(n_values=range(1, 13))
    assert smap.stable_model.any() and not smap.stable_beam[:, 1:].any()  # the README's finding
    doc = document(charts.beam_map(smap, 0, current=(5, "paper")))
    assert axis_title(doc, "xaxis") == "N of the design model" and axis_title(doc, "yaxis") == "joint stiffness"
    assert all(doc["layout"][a]["automargin"] for a in ("xaxis", "yaxis"))
    heat, rings = doc["data"]
    assert heat["colorbar"]["title"]["text"] == "worst decay on the real beam (1/s)"
    z = np.array([[np.nan if v is None else v for v in r] for r in heat["z"]])
    assert np.array_equal(np.isfinite(z), smap.feasible)
    c = float(np.median(np.abs(smap.beam_abscissa[smap.feasible]))) / 10
    np.testing.assert_allclose(charts.LogAxis(c).inverse(z[smap.feasible]), -smap.beam_abscissa[smap.feasible],
                               rtol=5e-4)
    assert heat["x"] == list(range(1, 13)) and len(heat["y"]) == 2
    i, j = np.nonzero(smap.stable_model)
    assert rings["x"] == [int(n) for n in smap.n_values[j]] and rings["y"] == [heat["y"][k] for k in i]
    frame = doc["layout"]["shapes"][0]
    assert (frame["x0"] + frame["x1"]) / 2 == 5 and (frame["y0"] + frame["y1"]) / 2 == 0  # paper's row
    for word in ("N = %{x}", "worst decay on the beam", "mode 1 on the beam", "f₁ model / beam"):
        assert word in heat["hovertemplate"]
    assert heat["text"][0][4] == "on the model UNSTABLE, on the beam UNSTABLE"  # N = 5: the paper's case


def test_fidelity_chart_is_the_core_curves():
    curves = fidelity_curves(core.Beam(), [3, 5, 10, 40, 200], modes=3)
    doc = document(charts.fidelity(curves))
    check_axes(doc)
    assert doc["layout"]["xaxis"]["type"] == "log"
    lines = [t for t in doc["data"] if t["x"] != [None]]
    assert len(lines) == 6
    np.testing.assert_allclose(lines[0]["y"], curves.ratio["paper"][:, 0])
    np.testing.assert_allclose(lines[5]["y"], curves.ratio["consistent"][:, 2])
    assert {t["line"]["dash"] for t in lines} == {"dash", "solid"}
    assert len({t["line"]["color"] for t in lines}) == 3  # a colour per mode
    legend = [t["name"] for t in doc["data"] if t.get("showlegend", True)]
    assert {"mode 1", "mode 2", "mode 3", "paper 3EI/ΔL", "consistent EI/ΔL"} == set(legend)
    assert abs(lines[3]["y"][-1] - 1) < 1.1 / 200  # Euler–Bernoulli reached like 1/N (consistent)


def test_png_download_is_configured():
    for name in charts.ASPECT:
        cfg = charts.config(name)
        assert cfg["displayModeBar"] is True and "toImage" in cfg["modeBarButtons"][0]
        assert cfg["toImageButtonOptions"] == {"format": "png", "filename": f"beamavc-{name}", "scale": 3}


def test_large_map_json_stays_small():
    modes = core.modal_analysis(core.build_model(core.Beam(), 60))
    m = placement_map(modes, core.Rayleigh(), mode=0, sigma_per_s=5.0)
    size = len(charts.placement_map(m, "spectral_abscissa", current=(59, 0)).to_json())
    assert size < 400_000, size


@pytest.mark.parametrize("lo, hi", [(-4.0, 3.0), (0.0, 5.0), (-0.2, 0.1)])
def test_log_ticks_read_back_their_values(lo, hi):
    axis = charts.LogAxis(0.5)
    t = axis.ticks(lo, hi, ends=True)
    assert len(t["tickvals"]) >= 2 and sorted(t["tickvals"]) == t["tickvals"]
    for u, text in zip(t["tickvals"], t["ticktext"]):
        assert lo - 1e-9 <= u <= hi + 1e-9
        assert as_number(text) == pytest.approx(float(axis.inverse(u)), rel=0.03)
    assert re.fullmatch(r"[0-9.×⁰¹²³⁴⁵⁶⁷⁸⁹⁻−]+", "".join(t["ticktext"]))


# -- in Chromium ---------------------------------------------------------------
TITLES = "Array.from(document.querySelectorAll('.js-plotly-plot .g-xtitle, .js-plotly-plot .g-ytitle'))" \
         ".map(e => e.textContent)"
MAP_FOLDERS = ("Placement map (every r, q)",)  # the folder in the Explore tab


@pytest.fixture(scope="module")
def page(browser, url):
    """One Chromium page at 1600×1000 on the session's app (conftest.py, tests/browser.py)."""
    from .browser import FIRST_SCREEN, new_page, open_lab

    pg, errors = new_page(browser, viewport={"width": 1600, "height": 1000}, accept_downloads=True)
    pg.errors = errors
    try:
        open_lab(pg, url, FIRST_SCREEN)
        yield pg
    finally:
        pg.close()


def test_loop_charts_render_with_axis_titles(page):
    from .browser import show_tab

    show_tab(page, "Control")  # the pole map and σ per mode
    page.wait_for_function(f"{TITLES}.some(t => t.includes('Re s (1/s)'))")
    page.wait_for_function(f"{TITLES}.some(t => t.includes('mode number'))")
    titles = page.evaluate(TITLES)
    assert "Im s (rad/s)" in titles and "σ = −Re s (1/s)" in titles
    legend = page.evaluate("Array.from(document.querySelectorAll('.js-plotly-plot .legendtext'))"
                           ".map(e => e.textContent)")
    assert {"open loop", "closed loop", "no damping"} <= set(legend)
    # hover the closed-loop pole of mode 2 (Plotly's own hover call): mode and s are named
    pole_map = "Array.from(document.querySelectorAll('.js-plotly-plot')).find(g => g.textContent.includes('Im s'))"
    page.evaluate(f"Plotly.Fx.hover({pole_map}, [{{curveNumber: 1, pointNumber: 1}}])")
    page.wait_for_function("Array.from(document.querySelectorAll('.hoverlayer .hovertext'))"
                           ".some(e => e.textContent.includes('mode 2') && e.textContent.includes('s = '))")
    page.evaluate(f"Plotly.Fx.unhover({pole_map})")
    assert page.errors == []


def test_heatmap_hover_names_r_and_q_and_the_png_downloads(page):
    from .browser import poll_value, reveal, show_tab

    show_tab(page, "Explore")
    reveal(page, page.get_by_role("button", name="Compute placement map"), *MAP_FOLDERS).first.click()
    page.wait_for_function(f"{TITLES}.some(t => t.includes('actuator q'))")
    plot = page.locator(".js-plotly-plot", has=page.locator(".colorbar")).first
    assert "worst decay" in plot.locator(".colorbar").first.text_content()
    plot.scroll_into_view_if_needed()
    box = plot.locator(".nsewdrag").first.bounding_box()
    n, r, q = 10, 3, 4  # the default N; cell r = 3 (row 3 from the top), q = 4
    x, y = box["x"] + (q - 0.5) / n * box["width"], box["y"] + (r - 0.5) / n * box["height"]
    def hover_label() -> str:
        """Move onto the cell (again) and read Plotly's hover label, if it is shown yet."""
        page.mouse.move(x + 1, y)
        page.mouse.move(x, y)
        label = plot.locator(".hoverlayer .hovertext")
        return (label.first.text_content() or "") if label.count() else ""

    text = poll_value(hover_label, lambda t: "sensor r" in t, what="the heatmap's hover label", page=page)
    assert f"sensor r = {r}, actuator q = {q}" in text and "F = " in text and "peak force" in text, text
    with page.expect_download() as info:
        plot.locator(".modebar-btn[data-title*='PNG' i]").click()
    assert info.value.suggested_filename == "beamavc-placement-map.png"
    info.value.delete()
    assert page.errors == []


class _Handle:
    """What viserfix.set_figure reads and writes of a viser Plotly handle."""

    _config: dict = {}
    _plotly_json_str = ""
    _figure = None
    figure = property(lambda self: self._figure, lambda self, figure: setattr(self, "_figure", figure))


def test_loop_charts_are_each_laboratorys_own_and_wait_while_hidden():
    """Two laboratories' charts and pole tables: one hidden keeps its last figure and table and only
    records; shown again, `draw_due` draws the newest snapshot (its decay rates, against
    closed_loop); the other, shown all along, is drawn at once and never waits."""
    from app.compute import compute
    from app.params import Params

    first, second = compute(Params(n=6, sensor=5, actuator=5, load_element=5)), compute(
        Params(n=6, sensor=5, actuator=5, load_element=5, sigma_per_s=7.0))
    hidden, shown = charts.LoopCharts(_Handle(), _Handle(), _Handle()), charts.LoopCharts(
        _Handle(), _Handle(), _Handle())
    hidden.show(first)
    before, table = hidden._handles[1].figure, hidden._handles[2].content
    assert hidden.follow_tab("Beam") is False and shown.follow_tab(charts.LOOP_TAB) is False
    hidden.show(second)
    shown.show(second)
    assert hidden._handles[1].figure is before and shown._handles[1].figure is charts.loop_figures(second)[1]
    assert hidden._handles[2].content == table != shown._handles[2].content
    assert hidden.follow_tab(charts.LOOP_TAB) is True  # due: the GUI callback only records
    assert hidden._handles[1].figure is before
    hidden.draw_due()
    decay = hidden._handles[1].figure
    closed = next(t for t in decay.data if t["name"] == "closed loop")
    cl = second.loop
    np.testing.assert_allclose(closed["customdata"], cl.sigma_closed, rtol=1e-12)
    ref = core.closed_loop(second.modes, second.damping, sensor=5, actuator=5, F=cl.F, T=cl.T)
    np.testing.assert_allclose(closed["customdata"], ref.sigma_closed, rtol=1e-9)
    rows = [r for r in hidden._handles[2].content.splitlines()[2:] if r.startswith("|")]
    closed_column = [float(r.split("|")[3].replace("\u2212", "-")) for r in rows]
    np.testing.assert_allclose(closed_column, ref.sigma_closed, rtol=1e-3)
    assert hidden._handles[2].content == shown._handles[2].content
    assert hidden.follow_tab(charts.LOOP_TAB) is False  # drawn: nothing due any more
