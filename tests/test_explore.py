"""The Explore folder in-process: maps, region, fidelity, export and load against the core."""
import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import plotly.graph_objects as go
import pytest
import scipy.linalg as sla

import beamavc_core as core
from app import costs, plots
from app.params import Params
from beamavc_core.fidelity import fidelity_curves
from beamavc_core.placement import placement_map
from beamavc_core.plant import plant_for
from beamavc_core.ranking import RANK_DIGITS, rank_placements

from .conftest import loop_matrices, physical_state_matrix


def drain(lab):
    """Wait for the jobs and recomputations the clicks started (jobs may request recomputations)."""
    for _ in range(3):
        assert lab.wait_idle(60)


def click(button):
    button.value = True  # viser buttons fire on_click when set from Python


def test_placement_map_matches_the_core_and_one_by_one_designs(lab):
    click(lab.panels.presets["Paper Tab. 1 (N = 10)"])
    drain(lab)
    click(lab.explore.map_button)
    drain(lab)
    m, snap = lab.explore.map, lab.snapshot
    ref = placement_map(snap.modes, core.Rayleigh(), mode=0, sigma_per_s=5.0, workers=1)
    np.testing.assert_array_equal(m.feasible, ref.feasible)
    np.testing.assert_allclose(m.spectral_abscissa, ref.spectral_abscissa, rtol=1e-9, atol=1e-12)
    for r, q in [(9, 0), (9, 9), (4, 7), (0, 0)]:  # independent: design_pd and closed_loop one by one
        d = core.design_pd(snap.modes, sensor=r, actuator=q, mode=0, sigma_per_s=5.0)
        cl = core.closed_loop(snap.modes, core.Rayleigh(), sensor=r, actuator=q, F=d.F, T=d.T)
        assert m.feasible[r, q] and m.F[r, q] == pytest.approx(d.F, rel=1e-9)
        assert m.spectral_abscissa[r, q] == pytest.approx(cl.spectral_abscissa, rel=1e-7, abs=1e-9)
    heat = go.Figure(lab.explore.map_chart.figure.to_dict()).data[0]
    assert heat.type == "heatmap" and len(heat.z) == 10 and lab.explore.map_chart.visible
    assert f"{int(ref.feasible.sum())} of 100 placements" in lab.explore.map_md.content
    # peak control force (tip release, 0.5 s) for N ≤ 30: the current cell against simulate()
    d = core.design_pd(snap.modes, sensor=9, actuator=0, mode=0, sigma_per_s=5.0)
    sim = core.simulate(snap.modes, core.Rayleigh(), core.Scenario(), sensor=9, actuator=0, F=d.F, T=d.T,
                        duration_s=0.5,
                        dt_s=1e-3, method="exact")
    assert m.peak_control_force_n[9, 0] == pytest.approx(np.abs(sim.control_force_n).max(), rel=1e-7)
    assert "peak force" in lab.explore.map_md.content
    # the ranked first placement (the core's ranking, for the load case's release), applied
    ranked = rank_placements(placement_map(snap.modes, core.Rayleigh(), mode=0, sigma_per_s=5.0,
                                           scenario=core.Scenario(element=9)),
                             snap.modes, core.Rayleigh())
    best = lab.explore.best.value
    first = ranked[0]
    assert best == f"1 · r = {first.sensor + 1}, q = {first.actuator + 1}"
    assert f"1. **r = {first.sensor + 1}, q = {first.actuator + 1}**" in lab.explore.ranking_md.content
    note = lab.explore.ranking_note.content  # in view while the whole list is folded
    assert f"Ranked first: **r = {first.sensor + 1}, q = {first.actuator + 1}**, peak |u| " in note
    assert f"|u| {plots.fmt(first.peak_control_force_n, RANK_DIGITS)} N" in note
    assert len(lab.explore.best.options) == len(ranked) == 8
    click(lab.explore.use_best)
    drain(lab)
    p = lab.snapshot.params
    assert (p.sensor, p.actuator) == (first.sensor, first.actuator)
    assert lab.snapshot.loop.stable and lab.snapshot.loop.sigma_closed[0] >= 5.0
    assert -lab.snapshot.loop.spectral_abscissa == pytest.approx(first.worst_decay_per_s, rel=1e-7)


def test_stability_region_pick_and_simulate(lab):
    click(lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"])
    drain(lab)
    click(lab.explore.region_button)
    drain(lab)
    reg = lab.explore.region
    assert reg.F_values[0] < lab.snapshot.design.F < reg.F_values[-1]
    lab.explore.pick_F.value, lab.explore.pick_T.value = 0.1, 0.05
    F, T = lab.explore._pick()
    cl = core.closed_loop(lab.snapshot.modes, core.Rayleigh(), sensor=4, actuator=0, F=F, T=T)
    assert ("UNSTABLE" in lab.explore.pick_md.content) == (not cl.stable)
    click(lab.explore.use_pick)
    drain(lab)
    p = lab.snapshot.params
    assert p.gains == (pytest.approx(F, abs=1e-6), pytest.approx(T, abs=1e-6))
    assert lab.snapshot.loop.stable == cl.stable and lab.playing
    assert "Gains by hand" in lab.panels.design_md.content


def test_fidelity_plot_is_the_core_curves(lab):
    click(lab.explore.fidelity_button)
    drain(lab)
    lines = [t for t in go.Figure(lab.explore.fidelity_chart.figure.to_dict()).data if t.x != (None,)]
    n = np.array(lines[0].x)
    ref = fidelity_curves(core.Beam(), [int(x) for x in n], modes=3)
    np.testing.assert_allclose(lines[0].y, ref.ratio["paper"][:, 0])
    np.testing.assert_allclose(lines[3].y, ref.ratio["consistent"][:, 0])
    assert abs(lines[3].y[-1] - 1) < 1.1 / n[-1]  # Euler–Bernoulli reached like 1/N


def test_export_and_load_round_trip(lab):
    sent = {}
    lab.explore._send_file = lambda name, content: sent.__setitem__(name, content)
    click(lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"])
    drain(lab)
    for button in (lab.explore.get_design, lab.explore.get_modes, lab.explore.get_sim):
        click(button)
    drain(lab)
    doc = json.loads(sent["beamavc-design.json"])
    assert doc["design"]["F"] == pytest.approx(lab.snapshot.design.F) and doc["design"]["sensor"] == 5
    modes_csv = sent["beamavc-modes.csv"].decode().splitlines()
    assert float(modes_csv[1].split(",")[1]) == pytest.approx(lab.snapshot.modes.f_hz[0])
    sim = sent["beamavc-simulation.csv"].decode().splitlines()
    assert sim[0].startswith("t_s,y1_m") and len(sim) == int(round(1.0 / 1e-4)) + 2
    # load it into a changed laboratory: everything comes back
    lab.panels.n.value = 12
    drain(lab)
    lab.explore.upload = SimpleNamespace(value=SimpleNamespace(content=sent["beamavc-design.json"]))
    lab.explore.submit("load")
    drain(lab)
    p = lab.snapshot.params
    assert (p.n, p.sensor, p.actuator, p.mode) == (5, 4, 0, 0)
    assert lab.snapshot.design.F == pytest.approx(doc["design"]["F"], rel=1e-9)
    lab.explore.upload = SimpleNamespace(value=SimpleNamespace(content=b'{"format": "x"}'))
    lab.explore.submit("load")
    drain(lab)
    assert "Not done" in lab.explore.io_md.content and lab.snapshot.params.n == 5


def test_placement_map_and_region_at_n_200_run_and_a_costly_request_is_refused_in_words(lab, monkeypatch):
    """N = 200 maps and regions fit the heavy budget now (they were capped at N = 60, then refused
    above ≈ 110); a request whose estimate exceeds the budget is refused in words, nothing started."""
    lab.panels.n.value = 200
    drain(lab)
    assert lab.explore._refusal("map", lab.snapshot) == "" == lab.explore._refusal("region", lab.snapshot)
    assert costs.map_s(200, False) < costs.HEAVY_BUDGET_S > costs.region_s(200, 25)
    monkeypatch.setattr(costs, "HEAVY_BUDGET_S", 0.5 * costs.map_s(200, False))
    click(lab.explore.map_button)
    drain(lab)
    assert lab.explore.map is None
    status = lab.panels.status.content
    assert f"would take about {costs.map_s(200, False):.0f} s" in status and "reduce N" in status
    assert not lab.explore.job_progress.visible


def test_ranking_is_withdrawn_when_n_changes(lab):
    click(lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"])
    drain(lab)
    click(lab.explore.map_button)
    drain(lab)
    assert lab.explore.best.visible and "**r = 4, q = 5**" in lab.explore.ranking_md.content
    lab.panels.n.value = 7
    drain(lab)
    assert not lab.explore.best.visible and not lab.explore.use_best.visible
    assert "made for N = 5" in lab.explore.ranking_md.content and "made for N = 5" in lab.explore.ranking_note.content


def test_using_the_best_placement_is_one_computation(lab):
    click(lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"])
    drain(lab)
    click(lab.explore.map_button)
    drain(lab)
    best = lab.explore.ranked[0]
    computed = lab.computations
    click(lab.explore.use_best)
    drain(lab)
    assert lab.computations == computed + 1
    p = lab.snapshot.params
    assert (p.sensor, p.actuator, p.gains) == (best.sensor, best.actuator, None)
    assert lab.panels.sensor.value == best.sensor + 1 and lab.panels.actuator.value == best.actuator + 1


def sent_files(lab) -> dict:
    sent = {}
    lab.explore._send_file = lambda name, content: sent.__setitem__(name, content)
    return sent


def csv_table(data: bytes) -> np.ndarray:
    return np.array([row.split(",") for row in data.decode().splitlines()[1:]], dtype=float)


def dense_march(A: np.ndarray, x0: np.ndarray, dt: float, steps: int) -> np.ndarray:
    """x(k dt) = e^{A dt}^k x0, k = 0…steps (the exact solution of ẋ = A x)."""
    phi = sla.expm(A * dt)
    out = [x0]
    for _ in range(steps):
        out.append(phi @ out[-1])
    return np.array(out)


def test_simulation_file_is_the_real_beam_tabs_loop(lab):
    """DVF by hand on the real beam, then PPF on the model: the file is the loop shown, checked against
    the exact solution of the dense physical equations (M ÿ + C ẏ + K y = e_q u)."""
    sent = sent_files(lab)
    base = dataclasses.replace(Params(), n=5, sensor=4, actuator=0, load_element=4, duration_s=0.3,
                               newmark_dt_s=1e-3, method="exact")
    damping = core.Rayleigh()
    modes = core.modal_analysis(core.build_model(core.Beam(), 5))
    g = 3.0
    lab.apply(dataclasses.replace(base, plant="beam", controller="dvf", dvf_gain=g))
    drain(lab)
    click(lab.explore.get_sim)
    drain(lab)
    got = csv_table(sent["beamavc-simulation.csv"])
    beam = plant_for(modes, plant="beam")
    model, r, q = beam.modes.model, beam.coordinate(4), beam.coordinate(0)
    K, C = loop_matrices(model, damping, r, q, 0.0, g)  # u = −g ẏ_r
    y0, v0 = beam.scenario(core.Scenario("release", 4)).initial_state(beam.modes)
    x = dense_march(physical_state_matrix(model, K, C), np.concatenate([y0, v0]), 1e-3, 300)
    np.testing.assert_allclose(got[:, 0], 1e-3 * np.arange(301), atol=1e-12)
    assert got.shape[1] == 1 + 5 + 1  # t, the N = 5 coordinates of the 3D view, the force
    scale = np.abs(x[:, :model.n]).max()
    np.testing.assert_allclose(got[:, 1:6], beam.at_design_coordinates(x[:, :model.n]), atol=1e-7 * scale)
    force = -g * x[:, model.n + r]
    np.testing.assert_allclose(got[:, 6], force, atol=1e-7 * np.abs(force).max())
    assert "DVF (velocity feedback) on the real beam" in lab.explore.io_md.content
    # PPF on the design model: [y, v, η, η̇] with u = g η, η̈ + 2ζω η̇ + ω² η = ω² y_r, η(0) = y_r(0)
    lab.apply(dataclasses.replace(base, controller="ppf", ppf_gain=200.0, ppf_mode=0))
    drain(lab)
    click(lab.explore.get_sim)
    drain(lab)
    got = csv_table(sent["beamavc-simulation.csv"])
    m = modes.model
    n, w, z = m.n, float(modes.omega_rad_s[0]), lab.snapshot.params.ppf_damping
    K, C = loop_matrices(m, damping, 4, 0, 0.0, 0.0)
    A = np.zeros((2 * n + 2, 2 * n + 2))
    A[:2 * n, :2 * n] = physical_state_matrix(m, K, C)
    A[n:2 * n, 2 * n] = np.linalg.inv(m.M)[:, 0] * 200.0
    A[2 * n, 2 * n + 1] = 1.0
    A[2 * n + 1, 4], A[2 * n + 1, 2 * n], A[2 * n + 1, 2 * n + 1] = w ** 2, -w ** 2, -2 * z * w
    y0, v0 = core.Scenario("release", 4).initial_state(modes)
    x = dense_march(A, np.concatenate([y0, v0, [y0[4], 0.0]]), 1e-3, 300)
    np.testing.assert_allclose(got[:, 1:6], x[:, :n], atol=1e-7 * np.abs(x[:, :n]).max())
    np.testing.assert_allclose(got[:, 6], 200.0 * x[:, 2 * n], atol=1e-7 * 200.0 * np.abs(x[:, 2 * n]).max())
    assert np.abs(got[:, 6]).max() > 0  # PD with F = T = 0 (the old file) would have no force


def test_region_pick_is_judged_and_simulated_on_the_shown_plant(lab):
    """The region is the design model's (said so); the pick's verdict and "Simulate this controller"
    are PD (F, T) on the real beam, the plant the user chose: dense eigenvalues of the reduced beam."""
    lab.apply(dataclasses.replace(Params(), n=5, sensor=4, actuator=0, load_element=4, plant="beam",
                                  controller="dvf"))
    drain(lab)
    click(lab.explore.region_button)
    drain(lab)
    assert lab.explore.region is None and "choose PD in the Real beam tab" in lab.panels.status.content
    lab.apply(dataclasses.replace(lab.params, controller="pd"))
    drain(lab)
    click(lab.explore.region_button)
    drain(lab)
    lab.explore.pick_F.value, lab.explore.pick_T.value = 0.3, -0.2
    drain(lab)
    F, T = lab.explore._pick()
    beam = plant_for(lab.snapshot.modes, plant="beam")
    K, C = loop_matrices(beam.modes.model, core.Rayleigh(), beam.coordinate(4), beam.coordinate(0), F, T)
    abscissa = np.linalg.eigvals(physical_state_matrix(beam.modes.model, K, C)).real.max()
    text = lab.explore.pick_md.content
    assert f"spectral abscissa {plots.fmt(abscissa)} 1/s" in text and "on the real beam" in text
    assert ("UNSTABLE" in text) == (abscissa > 0)
    lab.apply(dataclasses.replace(lab.params, controller="dvf"))  # the user switched back to DVF meanwhile
    drain(lab)
    click(lab.explore.use_pick)
    drain(lab)
    p = lab.snapshot.params
    assert (p.controller, p.plant) == ("pd", "beam") and p.gains == (round(F, 6), round(T, 6))
    assert lab.snapshot.loop.spectral_abscissa == pytest.approx(abscissa, rel=1e-6, abs=1e-9)
