"""The Explore folder in-process: maps, region, fidelity, export and load against the core."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

import beamavc_core as core
from beamavc_core.fidelity import fidelity_curves
from beamavc_core.placement import placement_map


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
    img = lab.explore.map_image.image
    assert img.dtype == np.uint8 and img.shape[0] == img.shape[1] >= 300
    assert f"{int(ref.feasible.sum())} of 100 placements" in lab.explore.map_md.content
    # peak control force (tip release, 0.5 s) for N ≤ 30: the current cell against simulate()
    d = core.design_pd(snap.modes, sensor=9, actuator=0, mode=0, sigma_per_s=5.0)
    sim = core.simulate(snap.modes, core.Rayleigh(), core.Scenario(), sensor=9, actuator=0, F=d.F, T=d.T,
                        duration_s=0.5,
                        dt_s=1e-3, method="exact")
    assert m.peak_control_force_n[9, 0] == pytest.approx(np.abs(sim.control_force_n).max(), rel=1e-7)
    assert "peak force" in lab.explore.map_md.content
    # the best placement, applied, gives that worst decay rate
    best = lab.explore.best.value
    click(lab.explore.use_best)
    drain(lab)
    p = lab.snapshot.params
    assert best.startswith(f"r = {p.sensor + 1}, q = {p.actuator + 1}:")
    assert lab.snapshot.loop.spectral_abscissa == pytest.approx(ref.spectral_abscissa[p.sensor, p.actuator], rel=1e-7)
    assert lab.snapshot.loop.spectral_abscissa == pytest.approx(ref.spectral_abscissa[ref.feasible].min(), rel=1e-7)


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
    n, *series = lab.explore.fidelity_plot.data
    ref = fidelity_curves(core.Beam(), [int(x) for x in n], modes=3)
    np.testing.assert_allclose(series[0], ref.ratio["paper"][:, 0])
    np.testing.assert_allclose(series[3], ref.ratio["consistent"][:, 0])
    assert abs(series[3][-1] - 1) < 1.1 / n[-1]  # Euler–Bernoulli reached like 1/N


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


def test_pole_map_marks_every_pole_in_its_place():
    """Each marker sits where its pole maps: check the pixel at the paper design's unstable mode 2."""
    from app.polemap import BOTTOM, H, LEFT, RIGHT, TOP, W, pole_map

    modes = core.modal_analysis(core.build_model(n=5))
    cl = core.closed_loop(modes, core.Rayleigh(), sensor=4, actuator=0, F=66.8, T=20.7)
    img = pole_map(cl.open_loop_mode_poles, cl.damped.mode_poles, cl.undamped.mode_poles, None)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    unstable = cl.damped.mode_poles[1]
    assert unstable.real > 0
    # the shaded right half-plane holds a blue (closed-loop) marker: mode 2 grows
    blue = (img[..., 2] > 150) & (img[..., 0] < 80)
    pink = (img[..., 0] > 240) & (img[..., 1] > 215) & (img[..., 1] < 240)
    cols = np.nonzero(pink.any(axis=0))[0]
    x0 = cols.min()
    assert blue[TOP:H - BOTTOM, x0:W - RIGHT].sum() > 10
    stable_cl = core.closed_loop(modes, core.Rayleigh(), sensor=4, actuator=4, F=0.0, T=5.0)
    img2 = pole_map(stable_cl.open_loop_mode_poles, stable_cl.damped.mode_poles, stable_cl.damped.mode_poles, None)
    blue2 = (img2[..., 2] > 150) & (img2[..., 0] < 80)
    pink2 = (img2[..., 0] > 240) & (img2[..., 1] > 215) & (img2[..., 1] < 240)
    x2 = np.nonzero(pink2.any(axis=0))[0].min()
    assert blue2[TOP:H - BOTTOM, x2:W - RIGHT].sum() == 0 and blue2[TOP:H - BOTTOM, LEFT:x2].sum() > 10


def test_placement_map_refuses_large_n_in_words(lab):
    lab.panels.n.value = 80
    drain(lab)
    click(lab.explore.map_button)
    drain(lab)
    assert lab.explore.map is None
    assert "N ≤ 60" in lab.panels.status.content and not lab.explore.job_progress.visible
