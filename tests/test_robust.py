"""The Robust tab in-process: the numbers it shows against dense solves of the physical systems,
a direct delay scan and stepped exact responses; stale marking, Cancel, the map."""
import math

import numpy as np
import plotly.graph_objects as go
import pytest
import scipy.linalg as sla

import beamavc_core as core
from app.params import PRESETS, Params
from beamavc_core.delay import delayed_poles
from beamavc_core.fe_beam import fe_beam
from beamavc_core.modal import euler_bernoulli_frequencies_hz
from beamavc_core.plant import beam_plant

from .conftest import dense_fe_poles, loop_matrices, physical_state_matrix
from .polling import wait_until

SECTION5 = PRESETS["Paper Fig. 7 (N = 5, r = 5, q = 1)"]
TIP5 = Params(n=5, sensor=4, actuator=4, load_element=4)  # the collocated tip pair at N = 5
RTOL_SHOWN = 6e-3  # the table shows 3 significant digits


def click(button):
    button.value = True  # viser buttons fire on_click when set from Python


def compare(lab, params):
    lab.apply(params)
    assert lab.wait_idle(60) and lab.snapshot.params == params
    click(lab.robust.compare_button)
    assert lab.wait_idle(120)
    assert lab.robust.job_md.content == ""
    return lab.robust.table_md.content


def row(table: str, controller: str, plant: str) -> list[str]:
    """The cells of one row of the comparison table (markdown)."""
    start = f"| {controller} {plant} |"
    line = next(x for x in table.splitlines() if x.startswith(start))
    return [c.strip() for c in line.split("|")[2:-1]]


def shown(cell: str) -> float:
    return float(cell.split()[0].replace("−", "-"))


def lumped_poles(modes, damping, r, q, F, T):
    """Every pole of the PD loop on the lumped model: eq. 28 in physical coordinates, dense."""
    return sla.eigvals(physical_state_matrix(modes.model, *loop_matrices(modes.model, damping, r, q, F, T)))


def beam_poles(n, damping, r, q, F, T):
    """Every pole of the PD loop on the full FE beam, sensor and actuator at the ends of the design
    model's elements r and q (0-based) of n."""
    model = beam_plant(core.Beam(), n).modes.model
    per = model.fe_elements // n
    return dense_fe_poles(fe_beam(core.Beam(), model.fe_elements), damping, (r + 1) * per, (q + 1) * per, F, T)


def nearest(poles, s):
    return complex(poles[np.argmin(np.abs(poles - s))])


def peak_force(modes, damping, r, q, F, T, element, force_n, duration_s=0.5, dt_s=1e-4):
    """max |u| of the PD loop after a release: the dense physical state stepped by expm(A dt)."""
    model = modes.model
    A = physical_state_matrix(model, *loop_matrices(model, damping, r, q, F, T))
    p = np.zeros(model.n)
    p[element] = force_n
    x = np.concatenate([np.linalg.solve(model.K, p), np.zeros(model.n)])
    phi = sla.expm(A * dt_s)
    peak = 0.0
    for _ in range(int(round(duration_s / dt_s)) + 1):
        peak = max(peak, abs(F * x[r] + T * x[model.n + r]))
        x = phi @ x
    return peak


def test_section5_pd_row_is_the_dense_solve_on_both_plants(lab):
    table = compare(lab, SECTION5)
    snap, damping = lab.snapshot, core.Rayleigh()
    F, T = snap.design.F, snap.design.T
    assert f"F = {F:.4g} N/m, T = {T:.4g} N s/m" in table
    model = lumped_poles(snap.modes, damping, 4, 0, F, T)
    beam = beam_poles(5, damping, 4, 0, F, T)
    w1_model = snap.modes.omega_rad_s[0]
    w1_beam = 2 * math.pi * euler_bernoulli_frequencies_hz(core.Beam(), 1)[0]
    for plant, poles, w1 in (("model", model, w1_model), ("beam", beam, w1_beam)):
        cells = row(table, "PD", plant)
        assert shown(cells[0]) == pytest.approx(-nearest(poles, 1j * w1).real, rel=RTOL_SHOWN)  # mode 1
        assert shown(cells[1]) == pytest.approx(-poles.real.max(), rel=RTOL_SHOWN)  # the slowest
        assert poles.real.max() > 0 and cells[3] == "**unstable** (2)" and cells[1].endswith("(2)")
    assert shown(row(table, "PD", "model")[2]) == pytest.approx(
        peak_force(snap.modes, damping, 4, 0, F, T, element=4, force_n=9.81), rel=RTOL_SHOWN)
    assert "release of 9.81 N at element 5" in table


def test_section5_margins_are_those_of_the_loop(lab):
    compare(lab, SECTION5)
    c, snap = lab.robust.comparison, lab.snapshot
    text = lab.robust.margins_md.content
    F, T = snap.design.F, snap.design.T
    gm = c.margins["model"].margins.gain_margin
    # at gain × gm a pole sits on the jω axis (the phase crossover): the dense solve agrees
    poles = lumped_poles(snap.modes, core.Rayleigh(), 4, 0, gm * F, gm * T)
    wpc = c.margins["model"].margins.phase_crossover_rad_s
    assert abs(nearest(poles, 1j * wpc) - 1j * wpc) < 1e-6 * wpc
    assert f"| gain margin | {gm:.4g} (" in text
    assert "| critical delay | 0 (unstable) | 0 (unstable) |" in text  # unstable without any delay
    # E, ρ ∓ 5 %: the same gains on the changed model, dense; the pole nearest the nominal one
    nominal = nearest(lumped_poles(snap.modes, core.Rayleigh(), 4, 0, F, T), 1j * snap.modes.omega_rad_s[0])
    for label, name, value in (("E", "youngs_modulus_pa", 210e9), ("ρ", "density_kg_m3", 7800.0)):
        cells = next(x for x in text.splitlines() if x.startswith(f"| {label} ")).split("|")[2].split("/")
        for cell, factor in zip(cells, (0.95, 1.05)):
            changed = core.modal_analysis(core.build_model(core.Beam(**{name: factor * value}), 5))
            moved = nearest(lumped_poles(changed, core.Rayleigh(), 4, 0, F, T), nominal)
            assert float(cell.split()[0]) == pytest.approx(abs(moved - nominal), rel=2e-3)


def lumped_loop_gain(model, damping, r, q, F, T, w):
    """L(jω) = (F + jωT) H_rq(jω), H from the dense dynamic stiffness −ω²M + jωC + K."""
    C = damping.alpha_per_s * model.M + damping.beta_s * model.K
    return (F + 1j * w * T) * np.linalg.inv(-w ** 2 * model.M + 1j * w * C + model.K)[r, q]


def test_collocated_tip_pair_dvf_passive_and_delay_margin_a_direct_scan(lab):
    table = compare(lab, TIP5)
    c, snap, damping = lab.robust.comparison, lab.snapshot, core.Rayleigh()
    dvf = next(r.controller for r in c.rows if r.controller.kind == "dvf")
    assert f"g = {dvf.gain:.4g} N s/m" in table
    for plant, poles in (("model", lumped_poles(snap.modes, damping, 4, 4, 0.0, dvf.gain)),
                         ("beam", beam_poles(5, damping, 4, 4, 0.0, dvf.gain))):
        assert poles.real.max() < 0  # velocity feedback, collocated: every mode decays
        cells = row(table, "DVF", plant)
        assert cells[3] == "stable" and shown(cells[1]) == pytest.approx(-poles.real.max(), rel=RTOL_SHOWN)
    assert all(np.all(r.sigma >= 0) for r in c.rows if r.controller.kind == "dvf")
    # PD's mode 1 on the beam, dense FE
    F, T = snap.design.F, snap.design.T
    w1 = 2 * math.pi * euler_bernoulli_frequencies_hz(core.Beam(), 1)[0]
    assert shown(row(table, "PD", "beam")[0]) == pytest.approx(
        -nearest(beam_poles(5, damping, 4, 4, F, T), 1j * w1).real, rel=RTOL_SHOWN)
    # the phase margin at the gain crossover, from the dense dynamic stiffness of the lumped model;
    # the peak force on the beam from the reduced beam's physical matrices stepped by expm
    m = c.margins["model"].margins
    L = lumped_loop_gain(snap.modes.model, damping, 4, 4, F, T, m.gain_crossover_rad_s)
    assert abs(L) == pytest.approx(1.0, rel=1e-6)
    pm = (180.0 + np.degrees(np.angle(L))) % 360.0
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert f"| phase margin | {pm:.3g}° |" in lab.robust.margins_md.content
    plant = beam_plant(core.Beam(), 5)
    assert shown(row(table, "PD", "beam")[2]) == pytest.approx(
        peak_force(plant.modes, damping, 19, 19, F, T, element=19, force_n=9.81), rel=RTOL_SHOWN)
    # the critical delay shown: stable just below it, unstable just above (delayed loop's poles)
    text = lab.robust.margins_md.content
    delays = next(x for x in text.splitlines() if x.startswith("| critical delay"))
    for k, (plant, modes, r) in enumerate((("model", snap.modes, 4), ("beam", beam_plant(core.Beam(), 5).modes, 19))):
        tau = c.margins[plant].delay.critical_delay_s
        assert delays.split("|")[2 + k].strip() == f"{tau * 1e3:.4g} ms"
        below, above = (delayed_poles(modes, damping, sensor=r, actuator=r, F=F, T=T, delay_s=f * tau)
                        for f in (0.99, 1.01))
        assert below.stable and not above.stable


def test_gains_by_hand_and_stale_marking(lab):
    compare(lab, Params(n=5, sensor=4, actuator=0, load_element=4, gains=(10.0, 2.0)))
    table = lab.robust.table_md.content
    assert "PD (gains by hand): F = 10 N/m, T = 2 N s/m" in table and "Stale" not in table
    lab.panels.sigma.value = 7.0
    assert lab.wait_idle(60)
    for md in (lab.robust.table_md, lab.robust.margins_md):
        assert md.content.startswith("**Stale:** computed before Target σ (1/s) changed; "
                                     "press Compare controllers again.")
    lab.panels.sigma.value = 5.0
    assert lab.wait_idle(60)
    assert "Stale" not in lab.robust.table_md.content  # the inputs it was made for are back


def test_map_is_the_dense_verdict_and_cancel_stops_it(lab):
    lab.apply(SECTION5)
    assert lab.wait_idle(60)
    click(lab.robust.map_button)
    wait_until(lambda: lab.robust.job_progress.value > 0, what="the map's first column")
    click(lab.robust.cancel)
    assert lab.wait_idle(60)
    assert lab.robust.smap is None and lab.robust.job_md.content == "Cancelled computing the N × stiffness map."
    assert not lab.robust.job_progress.visible and not lab.robust.cancel.visible
    click(lab.robust.map_button)
    assert lab.wait_idle(120)
    smap, fig = lab.robust.smap, go.Figure(lab.robust.map_chart.figure.to_dict())  # validates it
    assert lab.robust.map_chart.visible and fig.layout.xaxis.title.text == "N of the design model"
    assert "(1/s)" in fig.data[0].colorbar.title.text
    damping = core.Rayleigh()
    for n, k, stiffness in ((3, 0, "paper"), (10, 0, "paper"), (3, 1, "consistent")):
        modes = core.modal_analysis(core.build_model(core.Beam(), n, stiffness))
        r, q = n - 1, max(round(0.2 * n), 1) - 1
        d = core.design_pd(modes, sensor=r, actuator=q, mode=0, sigma_per_s=5.0)
        on_model = lumped_poles(modes, damping, r, q, d.F, d.T).real.max()
        on_beam = beam_poles(n, damping, r, q, d.F, d.T).real.max()
        j = int(np.nonzero(smap.n_values == n)[0][0])
        assert smap.stable_model[k, j] == (on_model < 0) and smap.stable_beam[k, j] == (on_beam < 0)
        assert smap.beam_abscissa[k, j] == pytest.approx(on_beam, rel=1e-6)
    counts = [f"{s} {int(smap.stable_beam[k].sum())} of 40 ({int(smap.stable_model[k].sum())})"
              for k, s in enumerate(("paper", "consistent"))]
    assert f"(○ and on the model): {', '.join(counts)}; framed: the current N = 5." in lab.robust.map_md.content
    lab.panels.actuator.value = 2  # q moves along the beam: the map is for the old place
    assert lab.wait_idle(60)
    assert lab.robust.map_md.content.startswith("**Stale:** computed before Actuator q / N changed; press "
                                                "Compute N × stiffness map again.")


def test_every_input_has_a_hint(lab):
    for handle in (lab.robust.compare_button, lab.robust.map_button, lab.robust.cancel):
        assert handle.hint


def test_no_pd_design_still_compares_dvf_and_ppf(lab):
    table = compare(lab, Params(n=3, sensor=0, actuator=0, sigma_per_s=500.0, load_element=2))
    assert lab.snapshot.design is None
    assert f"- PD (current design): none — {lab.snapshot.design_error}" in table
    assert "| PD " not in table and row(table, "DVF", "beam") and row(table, "PPF", "model")
    assert lab.robust.margins_md.content.startswith("No PD controller")
