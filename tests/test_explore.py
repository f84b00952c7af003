"""The Explore folder in-process: maps, region, fidelity, export and load against the core."""
import json
from types import SimpleNamespace

import numpy as np
import plotly.graph_objects as go
import pytest

import beamavc_core as core
from app import costs
from beamavc_core.fidelity import fidelity_curves
from beamavc_core.placement import placement_map
from beamavc_core.ranking import rank_placements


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


def test_placement_map_refuses_large_n_in_words(lab):
    """N = 200 is allowed, but its estimated time is above the heavy budget: refused in words."""
    lab.panels.n.value = 200
    drain(lab)
    click(lab.explore.map_button)
    drain(lab)
    assert lab.explore.map is None
    status = lab.panels.status.content
    assert f"would take about {costs.map_s(200, False):.0f} s" in status and "reduce N" in status
    assert not lab.explore.job_progress.visible
    lab.panels.n.value = 100  # was refused by a cap at N = 60; now the estimate decides (below 20 s)
    drain(lab)
    assert lab.explore._refusal("map", lab.snapshot) == "" == lab.explore._refusal("region", lab.snapshot)


def test_ranking_is_withdrawn_when_n_changes(lab):
    click(lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"])
    drain(lab)
    click(lab.explore.map_button)
    drain(lab)
    assert lab.explore.best.visible and "**r = 4, q = 5**" in lab.explore.ranking_md.content
    lab.panels.n.value = 7
    drain(lab)
    assert not lab.explore.best.visible and not lab.explore.use_best.visible
    assert "made for N = 5" in lab.explore.ranking_md.content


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
