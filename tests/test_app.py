"""In-process tests: a real ViserServer, GUI values set from Python, readouts checked against the core."""

from __future__ import annotations

import math
import threading

import numpy as np
import plotly.graph_objects as go
import pytest

import beamavc_core as core
from app import charts, plots
from app.panels import PLAYBACK, tab_of
from app.compute import compute
from app.params import PRESETS, TABS, Params, element_index, remap_element

from .polling import DEADLINE_S, poll_value, wait_until
from .reference import (PAPER_SECTION5_F, PAPER_SECTION5_T, REGRESSION_SECTION5_UNDAMPED_F, SECTION5_F_ABS,
                        SECTION5_T_ABS)

FIG7 = "Paper Fig. 7 (N = 5, r = 5, q = 1)"


def settle(lab):
    """Wait until every recomputation the last inputs asked for has been published."""
    assert lab.wait_idle(timeout_s=DEADLINE_S)


@pytest.fixture
def frames(lab):
    """frames(k): wait until the frame loop has ticked this laboratory k more times (it draws
    what changed before the first of them returned)."""
    ticks, tick = [0], lab.tick

    def counting(now):
        tick(now)
        ticks[0] += 1

    lab.tick = counting

    def wait(k: int = 2) -> None:
        target = ticks[0] + k
        wait_until(lambda: ticks[0] >= target, what=f"{k} frames of the laboratory")
    return wait


def reference(n, r, q, d, sigma=5.0):
    beam = core.Beam()
    modes = core.modal_analysis(core.build_model(beam, n))
    return modes, core.design_pd(modes, sensor=r, actuator=q, mode=d, sigma_per_s=sigma)


def number_after(text: str, key: str) -> float:
    tail = text.split(key, 1)[1].strip()
    return float(tail.split()[0].replace("−", "-"))


def test_fig7_preset_shows_the_undamped_design(lab):
    """The Fig. 7 preset designs on the undamped receptance, as the paper: T is the paper's 20.7;
    F = 70.89 is a regression value (the paper's F = 66.8 is the damped design's, test below)."""
    lab.panels.presets[FIG7].value = True
    settle(lab)
    p = lab.panels
    assert (p.n.value, p.sensor.value, p.actuator.value, p.mode.value) == (5, 5, 1, 1)
    _, design = reference(5, 4, 0, 0)
    md = p.design_md.content
    assert number_after(md, "F =") == pytest.approx(design.F, rel=1e-3)
    assert number_after(md, "T =") == pytest.approx(design.T, rel=1e-3)
    assert number_after(md, "T =") == pytest.approx(PAPER_SECTION5_T, abs=SECTION5_T_ABS)
    assert number_after(md, "F =") == pytest.approx(REGRESSION_SECTION5_UNDAMPED_F, abs=0.005)  # regression, 4 digits


def test_verdict_names_spillover_modes(lab):
    lab.panels.presets[FIG7].value = True
    settle(lab)
    modes, design = reference(5, 4, 0, 0)
    cl = core.closed_loop(modes, core.Rayleigh(), sensor=4, actuator=0, F=design.F, T=design.T)
    text = lab.panels.verdict_md.content
    assert ("UNSTABLE" in text) == (not cl.stable)
    for k in cl.unstable_modes:
        assert str(k + 1) in text.split("mode(s)")[1]
    lab.panels.presets["Collocated at the tip"].value = True
    settle(lab)
    assert "STABLE" in lab.panels.verdict_md.content and "UNSTABLE" not in lab.panels.verdict_md.content


def test_pole_table_matches_closed_loop(lab):
    lab.panels.presets["Paper Tab. 1 (N = 10)"].value = True
    settle(lab)
    modes, design = reference(10, 9, 0, 0)
    cl = core.closed_loop(modes, core.Rayleigh(), sensor=9, actuator=0, F=design.F, T=design.T)
    rows = [r for r in lab.panels.pole_md.content.splitlines()[2:] if r.startswith("|")]
    assert len(rows) == 10
    bare = core.closed_loop(modes, None, sensor=9, actuator=0, F=design.F, T=design.T).sigma_closed
    for k, row in enumerate(rows):
        cells = [float(c.strip().replace("−", "-").removesuffix("⚠")) for c in row.strip("|").split("|")]
        assert cells[0] == k + 1 and (k in cl.unstable_modes) == ("⚠" in row)
        assert cells[1] == pytest.approx(cl.sigma_open[k], rel=1e-3)
        assert cells[2] == pytest.approx(cl.sigma_closed[k], rel=1e-3, abs=1e-9)
        assert cells[3] == pytest.approx(cl.xi_closed[k], rel=0.05, abs=1e-3)
        assert cells[4] == pytest.approx(cl.omega_closed_rad_s[k] / (2 * np.pi), rel=5e-3)
        assert cells[5] == pytest.approx(bare[k], rel=1e-3, abs=1e-9)
    series = {t.name: t for t in go.Figure(lab.panels.decay_plot.figure.to_dict()).data}
    np.testing.assert_allclose(series["closed loop"].customdata, cl.sigma_closed)
    np.testing.assert_allclose(series["no damping"].customdata,
                               core.closed_loop(modes, None, sensor=9, actuator=0, F=design.F, T=design.T).sigma_closed)
    np.testing.assert_allclose(series["closed loop"].x, np.arange(1, 11))


def test_fig7_verdict_names_spillover_with_and_without_damping(lab):
    lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"].value = True
    settle(lab)
    text = lab.panels.verdict_md.content
    assert "UNSTABLE" in text and "destabilises mode(s) 2" in text
    assert "Without the Rayleigh damping: mode(s) 2, 4 would grow" in text


def test_design_on_damped_model_places_the_pole_in_the_damped_loop(lab):
    lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"].value = True
    lab.panels.design_damped.value = True
    settle(lab)
    modes = core.modal_analysis(core.build_model(core.Beam(), 5))
    ref = core.design_pd(modes, core.Rayleigh(), sensor=4, actuator=0, mode=0, sigma_per_s=5.0,
                         design_on="damped")
    assert lab.snapshot.design.F == pytest.approx(ref.F)
    assert ref.F == pytest.approx(PAPER_SECTION5_F, abs=SECTION5_F_ABS)  # the paper's F
    assert number_after(lab.panels.design_md.content, "F =") == pytest.approx(ref.F, abs=0.005)
    assert lab.snapshot.loop.damped.mode_poles[0] == pytest.approx(complex(-5.0, modes.omega_rad_s[0]), rel=1e-8)


def test_newmark_traces_are_newmark_steps(lab):
    """The traces sit on whole Newmark steps: equal to stepping Newmark at dt = 1e-4 s."""
    from beamavc_core.simulate import newmark_stepping
    lab.panels.presets["Paper Fig. 7 (N = 5, r = 5, q = 1)"].value = True
    lab.panels.duration.value = 0.2
    settle(lab)
    m, d = lab.snapshot.motion, lab.snapshot.design
    ref = newmark_stepping(lab.snapshot.modes, core.Rayleigh(), core.Scenario(), sensor=4, actuator=0, F=d.F, T=d.T,
                           duration_s=0.2, dt_s=1e-4)
    idx = np.rint(m.t_s / 1e-4).astype(int)
    np.testing.assert_allclose(m.t_s, idx * 1e-4, atol=1e-12)
    np.testing.assert_allclose(m.tip_on, ref.y_m[idx, -1], atol=1e-9 * np.abs(ref.y_m).max())
    y_on = np.array([m.at(t)[0] for t in m.t_s])  # the beam drawn at each step: Newmark's
    np.testing.assert_allclose(y_on, ref.y_m[idx], atol=1e-9 * np.abs(ref.y_m).max())


def test_mode_readout_and_table_match_modal_analysis(lab):
    lab.panels.n.value = 7
    settle(lab)
    lab.panels.shown_mode.value = 3
    modes = core.modal_analysis(core.build_model(core.Beam(), 7))
    eb = core.euler_bernoulli_frequencies_hz(core.Beam(), 7)
    md = lab.panels.mode_md.content
    assert "Mode 3" in md
    assert number_after(md, "f =") == pytest.approx(modes.f_hz[2], rel=1e-3)
    assert number_after(md, "Euler–Bernoulli:") == pytest.approx(eb[2], rel=1e-3)
    assert f"clamp): {modes.node_counts[2]}" in md
    assert number_after(md, "1 :") == pytest.approx(modes.f_hz[2] / plots.DISPLAY_MODE_HZ, rel=1e-2)
    table = lab.panels.freq_md.content.splitlines()[2:]
    assert len(table) == 7
    assert float(table[6].split("|")[2]) == pytest.approx(modes.f_hz[6], rel=1e-3)


def test_static_tip_readout(lab):
    lab.panels.n.value = 20
    settle(lab)
    y = core.self_weight_deflection(core.build_model(core.Beam(), 20))
    assert number_after(lab.panels.static_md.content, "(self-weight):**") == pytest.approx(y[-1] * 1e3, rel=1e-3)
    assert y[-1] < 0


def test_r_and_q_follow_n_along_the_beam(lab):
    p = lab.panels
    p.n.value = 10
    p.sensor.value, p.actuator.value, p.mode.value = 10, 3, 7
    settle(lab)
    p.n.value = 5
    settle(lab)
    assert (p.sensor.value, p.actuator.value) == (5, 2)
    assert p.mode.value == 5 and p.sensor.max == p.actuator.max == p.mode.max == 5
    assert lab.snapshot.params.sensor == 4 and lab.snapshot.params.actuator == 1
    p.n.value = 200
    settle(lab)
    assert (p.sensor.value, p.actuator.value) == (200, 60)  # q = 3 of 10 is at 0.3 L, kept through N = 5
    assert lab.snapshot.params.n == 200 and lab.snapshot.design is not None


def test_r_beyond_n_is_rejected_with_message(lab):
    lab.panels.sensor.value = 50  # bypassing the slider's max, as a hostile client could
    settle(lab)
    status = lab.panels.status.content
    assert "Sensor r = 50" in status and "allowed: integers 1 to 10" in status
    assert lab.snapshot.params.sensor == 9  # last valid result still shown


def test_nan_sigma_is_rejected_and_recovers(lab):
    before = lab.panels.design_md.content
    lab.panels.sigma.value = float("nan")
    settle(lab)
    assert "σ" in lab.panels.status.content and "finite" in lab.panels.status.content
    assert lab.panels.design_md.content == before
    lab.panels.sigma.value = 7.0
    settle(lab)
    assert lab.panels.status.content == ""
    assert lab.snapshot.design.sigma_per_s == 7.0


def test_impossible_design_is_explained_and_beam_still_shown(lab):
    modes = core.modal_analysis(core.build_model(core.Beam(), 3))
    with pytest.raises(core.DesignError) as exc:
        core.design_pd(modes, sensor=0, actuator=0, mode=0, sigma_per_s=500.0)
    p = lab.panels
    p.n.value = 3
    p.sensor.value, p.actuator.value, p.mode.value = 1, 1, 1
    p.sigma.value = 500.0  # beyond the slider, as typed by a hostile client
    settle(lab)
    assert lab.snapshot.design is None and lab.snapshot.params.n == 3
    assert str(exc.value) in p.design_md.content and "No controller" in p.design_md.content
    assert "No closed loop" in p.verdict_md.content
    assert lab.snapshot.motion.end_s == pytest.approx(lab.snapshot.params.duration_s)


def test_play_moves_the_beam_and_force_arrow(lab, frames):
    lab.panels.tab.value = "Simulate"
    settle(lab)
    frames()
    positions = lambda: np.array(lab.scene.mesh.batched_positions)  # noqa: E731
    before = positions()
    lab.panels.speed.value = -1.0
    lab.panels.playback.value = PLAYBACK[0]
    after = poll_value(positions, lambda p: lab.t_s > 0 and not np.allclose(before, p),
                       what="the beam to move while playing", describe=lambda _: f"t = {lab.t_s} s")
    assert lab.t_s > 0 and lab.playing
    assert np.all(np.isfinite(after)) and not np.allclose(before, after)
    tip_t, tip_on, tip_off = lab.panels.tip_plot.data
    y_on, y_off, _ = lab.snapshot.motion.at(float(tip_t[-1]))
    assert tip_on[-1] == pytest.approx(y_on[-1] * 1e3, rel=1e-6, abs=1e-9)
    assert tip_off[-1] == pytest.approx(y_off[-1] * 1e3, rel=1e-6, abs=1e-9)
    lab.panels.playback.value = PLAYBACK[1]
    frames(1)  # a frame that was already advancing the clock has finished
    t = lab.t_s
    frames(3)
    assert lab.t_s == t
    lab.panels.playback.value = PLAYBACK[2]
    assert lab.t_s == 0.0


def test_diverging_simulation_stops_itself(lab):
    p = lab.panels
    p.presets[FIG7].value = True
    p.sigma.value = 50.0
    p.duration.value = 2.0
    settle(lab)
    motion = lab.snapshot.motion
    assert motion.end_s < 2.0 and "grows" in motion.message
    p.speed.value = 0.0
    p.playback.value = PLAYBACK[0]
    wait_until(lambda: not lab.playing, what="the diverging simulation to stop playing")
    assert not lab.playing and lab.t_s == pytest.approx(motion.end_s)
    assert "stopped itself" in p.status.content
    assert all(np.all(np.isfinite(a)) for a in p.tip_plot.data)


def test_scene_is_one_batched_mesh_resized_with_n(lab):
    """Control view: 2 beams × 37 elements, the sensor band and 3 arrow boxes."""
    lab.panels.tab.value = "Simulate"  # AVC on beside off (the first screen is the Beam tab)
    lab.panels.n.value = 37
    settle(lab)
    ghost = lambda: lab.scene.ghost  # noqa: E731 (drawn by the frame loop)
    wait_until(lambda: ghost() is not None and len(ghost().batched_positions) == 37, what="a 37-element ghost mesh")
    assert len(lab.scene.mesh.batched_positions) == 2 * 37 + 1 + 3
    assert np.all(np.isfinite(lab.scene.mesh.batched_wxyzs))


def test_views_switch_orientation(lab, frames):
    for tab, vertical in (("Beam", False), ("Modes", True), ("Control", True), ("Simulate", True)):
        lab.panels.tab.value = tab
        settle(lab)
        frames()
        pos = np.array(lab.scene.mesh.batched_positions)
        spread = np.ptp(pos, axis=0)
        assert (spread[2] > spread[0]) == vertical, tab
        assert "Exaggeration ×" in lab.panels.display_md.content


def test_newest_params_win_under_concurrent_callbacks(lab):
    values = list(range(2, 60, 3))

    def drag(v):
        lab.panels.n.value = v
    threads = [threading.Thread(target=drag, args=(v,)) for v in values]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    settle(lab)
    lab.request()
    settle(lab)
    assert lab.snapshot.params.n == lab.panels.n.value
    assert lab.snapshot.params == lab.panels.read_params()


def test_no_non_finite_text_reaches_the_browser(lab):
    lab.panels.presets[FIG7].value = True
    lab.panels.alpha.value = float("inf")
    settle(lab)
    for md in (lab.panels.status, lab.panels.design_md, lab.panels.pole_md, lab.panels.verdict_md):
        assert "nan" not in md.content.lower() or "= nan" in md.content
    assert "α (1/s) = inf" in lab.panels.status.content  # the GUI's label


def test_pure_helpers():
    assert element_index(1) == 0 and element_index(10.0) == 9
    assert remap_element(10, 10, 5) == 5 and remap_element(1, 10, 200) == 20
    assert all(1 <= remap_element(r, 7, n) <= n for r in range(1, 8) for n in (1, 3, 200))
    assert plots.fmt(math.nan) == "—" and plots.fmt(math.inf) == "—"
    assert plots.nice(0.0) == 1.0 and plots.nice(730.0) == 500.0
    snap = compute(PRESETS["Reset"])
    assert snap.params == Params()
    tip, force = plots.trace_data(snap, 10.0)
    assert len(tip[0]) <= plots.MAX_TRACE_POINTS + 1 and tip[0][-1] <= snap.motion.end_s


def test_table_numbers_formatted_column_wise_as_one_by_one():
    """`shorts` (a column at once, its common cases inline) gives `short`'s text for every value:
    each decade from 10⁻¹⁰ to 10¹⁰ both signs, the case edges, 0, −0, NaN and ±inf."""
    values = [s * m * 10.0 ** e for e in range(-10, 11) for m in (1.0, 1.2345, 9.9996) for s in (1, -1)]
    values += [0.0, -0.0, 1e-3, 999.95, 9999.5, 1e6, 999999.5, math.nan, math.inf, -math.inf]
    for digits in (2, 3, 4):
        assert plots.shorts(values, digits) == [plots.short(x, digits) for x in values]
    assert plots.shorts([-1234.5, 0.5, 2e-5], 3) == ["−1234", "0.5", "2e−5"]


def test_drag_bends_the_beam_and_release_simulates_from_there(lab, frames):
    """Drag element 7 sideways: the beam holds the static shape of a point load there; letting
    go releases it — the simulation starts from K⁻¹ p with p at element 7."""
    import asyncio
    from types import SimpleNamespace

    from app.scene import control_layouts

    lab.panels.tab.value = "Simulate"
    settle(lab)
    frames()  # the exaggeration factor of the current snapshot has been drawn
    snap = lab.snapshot
    lay = control_layouts(snap.modes.model.beam.length_m)[0]
    w_shown = 0.03  # metres on screen, i.e. 0.03 / exaggeration of real deflection
    factor = lab._factor
    pos = tuple(lay.origin + lay.lateral * w_shown + lay.axis * 0.3)
    drag = lambda phase: asyncio.run(lab._on_drag(SimpleNamespace(phase=phase, instance_index=6, end_position=pos)))  # noqa: E731
    drag("update")
    frames()  # the frame loop bends the beam (the drag callback only records it)
    K = snap.modes.model.K
    unit = np.linalg.solve(K, np.eye(10)[6])
    np.testing.assert_allclose(lab._held, unit * (w_shown / factor) / unit[6], rtol=1e-9)
    assert not lab.playing
    drag("end")
    frames()
    settle(lab)
    p = lab.snapshot.params
    assert p.scenario == "release" and p.load_element == 6
    assert p.force_n == pytest.approx((w_shown / factor) / unit[6], rel=1e-5)
    np.testing.assert_allclose(lab.snapshot.motion.at(0.0)[0], unit * p.force_n, rtol=1e-9)
    assert lab.playing and lab._held is None


def test_drag_updates_only_record_and_the_frame_loop_bends_once_per_grab(lab, frames, monkeypatch):
    """A flood of drag updates costs viser's event loop nothing: the frame loop bends the beam
    from the newest one, solving K u = e_i once per grab; the shape is the newest position's."""
    import asyncio
    from types import SimpleNamespace

    from app.scene import control_layouts

    lab.panels.tab.value = "Simulate"
    settle(lab)
    frames()
    solves, real = [], core.tip_force_deflection
    monkeypatch.setattr(core, "tip_force_deflection", lambda *a, **k: solves.append(a) or real(*a, **k))
    lay = control_layouts(lab.snapshot.modes.model.beam.length_m)[0]
    factor = lab._factor

    async def drags():
        for k in range(1, 41):
            pos = tuple(lay.origin + lay.lateral * (0.001 * k) + lay.axis * 0.3)
            await lab._on_drag(SimpleNamespace(phase="update", instance_index=4, end_position=pos))
    asyncio.run(drags())
    frames()
    unit = np.linalg.solve(lab.snapshot.modes.model.K, np.eye(10)[4])
    np.testing.assert_allclose(lab._held, unit * (0.04 / factor) / unit[4], rtol=1e-9)  # the 40th, newest
    assert len(solves) == 1
    pos = tuple(lay.origin + lay.lateral * 0.02 + lay.axis * 0.3)
    asyncio.run(lab._on_drag(SimpleNamespace(phase="end", instance_index=4, end_position=pos)))
    frames()
    settle(lab)
    assert lab._held is None and lab.snapshot.params.load_element == 4
    assert lab.snapshot.params.force_n == pytest.approx((0.02 / factor) / unit[4], rel=1e-5)


# -- one source of state, tabs, lesson, honest states (issue 9) -------------------------------

def counts(lab):
    assert lab.wait_idle()
    return lab.callbacks, lab.computations


def test_one_user_change_is_one_callback_and_one_computation(lab):
    before = counts(lab)
    omega, F, T = lab.panels.omega.value, lab.panels.manual_F.value, lab.panels.manual_T.value
    lab.panels.sigma.value = 7.5
    after = counts(lab)
    assert (after[0] - before[0], after[1] - before[1]) == (1, 1)
    assert lab.snapshot.design.sigma_per_s == 7.5
    # results are readouts: the Ω, F and T inputs still hold what they held
    assert (lab.panels.omega.value, lab.panels.manual_F.value, lab.panels.manual_T.value) == (omega, F, T)
    modes = core.modal_analysis(core.build_model(core.Beam(), lab.params.n))
    assert f"Ω = {plots.fmt(modes.omega_rad_s[0])} rad/s = ω_d" in lab.panels.design_md.content
    lab.panels.n.value = 7  # N moves r, q, d and the load with it: still one computation
    assert counts(lab)[1] == after[1] + 1
    real = lab.panels.real  # the Real beam tab: plant, controller, delay, one computation each
    for handle, value, caused in ((real.plant, "The real beam (FE Euler–Bernoulli)", 0),
                                  (real.controller, "DVF (velocity feedback)", 0), (real.delay, 1.0, 0),
                                  (real.dvf_rule, False, 1)):  # unticked: the Laboratory writes g's start
        before = counts(lab)
        handle.value = value
        now = counts(lab)
        assert (now[0] - before[0], now[1] - before[1]) == (1 + caused, 1), handle.label
    assert (lab.params.plant, lab.params.controller, lab.params.delay_s) == ("beam", "dvf", 1e-3)


@pytest.mark.parametrize("name", list(PRESETS))
def test_a_preset_is_one_computation(lab, name):
    _, computed = counts(lab)
    unchanged = lab.params == PRESETS[name]
    lab.panels.presets[name].value = True
    assert counts(lab)[1] == computed + (0 if unchanged else 1)
    assert lab.snapshot.params == PRESETS[name] == lab.params


def test_r_and_q_round_trip_through_n(lab):
    p = lab.panels
    lab.apply(Params(n=10, sensor=9, actuator=0))
    for n in (1, 10, 3, 200, 10):
        p.n.value = n
    assert counts(lab)
    assert (p.sensor.value, p.actuator.value) == (10, 1) and (lab.params.sensor, lab.params.actuator) == (9, 0)
    lab.apply(Params(n=10, sensor=2, actuator=6))  # r = 3, q = 7: at 0.3 L and 0.7 L
    p.n.value = 1
    p.n.value = 10
    assert counts(lab) and (p.sensor.value, p.actuator.value) == (3, 7)


def test_lesson_steps_set_inputs_tab_and_recompute_once(lab):
    from app import lesson

    expected = {  # (tab, N, r, q) each step should set, 1-based as in the paper
        0: ("Beam", 10, 10, 10), 1: ("Modes", 10, 10, 10), 2: ("Control", 5, 5, 1),
        3: ("Simulate", 5, 5, 1), 4: ("Simulate", 5, 5, 5), 5: ("Explore", 10, 10, 10),
        6: ("Simulate", 10, 10, 10)}
    assert len(lesson.STEPS) >= 6
    for k, (tab, n, r, q) in expected.items():
        _, computed = counts(lab)
        lab.panels.lesson_steps[k].value = True
        assert counts(lab)[1] <= computed + 1  # one recomputation (none if nothing changed)
        p = lab.panels
        assert (p.tab.value, p.n.value, p.sensor.value, p.actuator.value) == (tab, n, r, q)
        assert lab.snapshot.params == lab.params and lab.view.tab == tab
        assert [name for name, c in p.tabs.items() if c.visible] == [tab]
        assert p.lesson_md.visible and f"Lesson {k + 1} of" in p.lesson_md.content
        assert 3 <= p.lesson_md.content.count("\n- ") <= 6
    lab.panels.lesson_nav.value = "◀ Back"
    assert lab.lesson_step == 5 and lab.panels.tab.value == "Explore"


def test_lesson_numbers_come_from_the_core_and_the_paper(lab):
    from app import lesson

    text = lesson.text(2)
    modes = core.modal_analysis(core.build_model(core.Beam(), 5))
    und = core.design_pd(modes, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    dam = core.design_pd(modes, core.Rayleigh(), sensor=4, actuator=0, mode=0, sigma_per_s=5.0, design_on="damped")
    assert f"F = {plots.fmt(und.F)} N/m, T = {plots.fmt(und.T)}" in text
    assert f"F = {plots.fmt(dam.F)}, T = {plots.fmt(dam.T)}" in text
    assert "printed F = 66.8, T = 20.7" in text  # the paper's Section 5, as printed
    assert und.T == pytest.approx(20.7, abs=0.05) and dam.F == pytest.approx(66.8, abs=0.1)
    table = lesson.text(1)
    for paper_hz in ("26.6", "167", "470", "922"):  # the paper's Tab. 1 as printed
        assert f"| {paper_hz} |" in table
    spill = lesson.text(3)
    cl = core.closed_loop(modes, core.Rayleigh(), sensor=4, actuator=0, F=66.8, T=20.7)
    assert cl.unstable_modes == [1] or list(cl.unstable_modes) == [1]
    assert f"σ = {plots.fmt(cl.sigma_closed[1], 3)} 1/s" in spill


def test_the_tab_bar_holds_every_tab_and_marks_the_shown_one(lab):
    """The bar's buttons are params.TABS in order, the shown one marked ●; a marked label (what a
    browser sends) selects its tab; an unknown one keeps the tab."""
    p = lab.panels
    assert [tab_of(label) for label in p.tab.options] == list(TABS)
    assert [label for label in p.tab.options if label.startswith("● ")] == ["● Beam"]  # the first screen
    lab.set_tab("Simulate")
    assert [label for label in p.tab.options if label.startswith("● ")] == ["● Simulate"]
    p.tab.value = "○ Modes"  # a click on the button as the browser shows it
    assert lab.view.tab == "Modes" and "● Modes" in p.tab.options and "○ Modes" not in p.tab.options
    assert p.tabs["Modes"].visible and not p.tabs["Simulate"].visible
    p.tab.value = "● Nowhere"
    assert lab.view.tab == "Modes"


def test_first_screen_is_stable_and_the_modes_tab_has_no_verdict(lab):
    assert lab.lesson_step == 0 and lab.view.tab == "Beam"
    assert lab.snapshot.loop.stable
    assert "UNSTABLE" not in lab.panels.verdict_md.content
    verdict_parent = lab.panels.verdict_md._impl.parent_container_id
    assert verdict_parent == lab.panels.tabs["Control"]._impl.uuid


def test_every_input_has_a_hint(lab):
    p = lab.panels
    inputs = p.params_inputs + p.view_inputs[1:] + (p.playback, p.save)  # not the tab bar
    missing = [h.label for h in inputs if not h.hint]
    assert missing == []
    for word in ("σ", "Ω", "clamp"):
        assert any(word in (h.hint or "") for h in inputs), word


def test_force_limit_saturates_the_actuator(lab):
    from beamavc_core.simulate import newmark_stepping

    lab.panels.lesson_steps[6].value = True  # collocated, σ = 50, limit 0.5 N
    assert counts(lab)
    p, snap = lab.params, lab.snapshot
    assert p.force_limit_n == 0.5 and lab.panels.force_limit.value == 0.5
    ref = newmark_stepping(snap.modes, core.Rayleigh(), core.Scenario(), sensor=9, actuator=9,
                           F=snap.loop.F, T=snap.loop.T, duration_s=p.duration_s, dt_s=p.newmark_dt_s,
                           force_limit_n=0.5)
    m = snap.motion
    np.testing.assert_allclose(m.force_on, np.interp(m.t_s, ref.t_s, ref.control_force_n), atol=1e-9)
    assert np.abs(m.force_on).max() <= 0.5 + 1e-12
    assert "⚠" in lab.panels.force_md.content and "saturated" in lab.panels.force_md.content
    lab.panels.method.value = "Exact (closed form)"
    assert counts(lab)
    assert "Actuator force limit (N) needs Integrator = Newmark" in lab.panels.status.content


def test_a_large_control_force_is_flagged(lab):
    """r = 8, q = 10, d = 2, σ = 50 (N = 10): stable, but the actuator works far harder than the load."""
    lab.apply(Params(n=10, sensor=7, actuator=9, mode=1, sigma_per_s=50.0))
    assert counts(lab)
    snap = lab.snapshot
    res = core.simulate(snap.modes, core.Rayleigh(), core.Scenario(), sensor=7, actuator=9, F=snap.loop.F,
                        T=snap.loop.T, duration_s=1.0, dt_s=1e-4)
    peak = float(np.abs(res.control_force_n[::10]).max())  # on the traces' grid: every 10th step
    assert peak > 5 * 9.81
    text = lab.panels.force_md.content
    assert f"{plots.fmt(peak / 9.81, 3)}× the applied load" in text and "⚠" in text
    assert "⚠" in lab.panels.verdict_md.content


def test_errors_use_the_gui_labels(lab):
    lab.panels.sigma.value = -1.0  # below the slider, as a hostile client could send
    assert counts(lab)
    text = lab.panels.design_md.content + lab.panels.status.content
    assert "Target σ (1/s)" in text and "sigma_per_s" not in text
    lab.panels.density.value = -5.0
    assert counts(lab)
    assert "Density ρ (kg/m³)" in lab.panels.status.content and "density_kg_m3" not in lab.panels.status.content


def test_a_dragged_load_shows_its_force(lab, frames):
    import asyncio
    from types import SimpleNamespace

    from app.scene import control_layouts

    lab.panels.tab.value = "Simulate"
    assert counts(lab)
    lay = control_layouts(lab.snapshot.modes.model.beam.length_m)[0]
    pos = tuple(lay.origin + lay.lateral * 0.05 + lay.axis * 0.3)
    for phase in ("update", "end"):
        asyncio.run(lab._on_drag(SimpleNamespace(phase=phase, instance_index=6, end_position=pos)))
        frames()
        if phase == "update":
            assert "Held by the pointer" in lab.panels.force_md.content
    assert counts(lab)
    force = lab.params.force_n
    assert lab.panels.force.value == pytest.approx(force)
    assert f"release of {plots.fmt(force)} N at element 7" in lab.panels.force_md.content


def test_unticking_omega_and_ticking_gains_start_from_the_design_in_one_computation(lab):
    lab.apply(Params(n=10, sensor=9, actuator=9))
    _, computed = counts(lab)
    modes = core.modal_analysis(core.build_model(core.Beam(), 10))
    lab.panels.omega_auto.value = False  # the user's own change: Ω starts at ω₁, shown in its input
    assert counts(lab)[1] == computed + 1
    assert lab.panels.omega.value == pytest.approx(modes.omega_rad_s[0], abs=1e-3)
    assert lab.params.omega_rad_s == lab.panels.omega.value and lab.panels.omega.visible
    design = core.design_pd(modes, sensor=9, actuator=9, mode=0, sigma_per_s=5.0)  # Ω = ω₁ by default
    assert lab.snapshot.design.F == pytest.approx(design.F, rel=1e-9)  # so the design did not move
    lab.panels.manual.value = True  # gains by hand start from the design
    assert counts(lab)[1] == computed + 2
    assert lab.params.gains == pytest.approx((design.F, design.T), rel=1e-5)
    assert lab.snapshot.loop.F == pytest.approx(design.F, rel=1e-5)


def test_live_traces_have_axis_titles_and_span_the_whole_run_before_play(lab):
    lab.panels.duration.value = 3.0
    assert lab.wait_idle() and not lab.playing
    end = lab.snapshot.motion.end_s
    assert end == pytest.approx(3.0, abs=lab.snapshot.params.newmark_dt_s * 10)
    m = lab.snapshot.motion
    largest = {"mm": 1e3 * max(np.abs(m.tip_on).max(), np.abs(m.tip_off).max()),
               "N": np.abs(m.force_on).max()}
    for plot, unit in ((lab.panels.tip_plot, "mm"), (lab.panels.force_plot, "N")):
        assert plot.scales["x"] == {"time": False, "range": (0.0, end)}
        assert [axis["label"] for axis in plot.axes] == ["time t (s)", plot.axes[1]["label"]]
        assert plot.axes[1]["label"].endswith(f"({unit})")
        y = plot.scales["y"]["range"]  # soft limits: ± the run's largest value, before any data is shown
        assert y["min"]["soft"] == -y["max"]["soft"] and y["min"]["mode"] == y["max"]["mode"] == 1
        assert largest[unit] <= y["max"]["soft"] <= 1.5 * largest[unit]


def test_loop_charts_of_a_hidden_tab_wait_until_it_is_shown(lab, monkeypatch):
    """σ changed on another tab: the pole map, decay chart and pole table are built once the Control
    tab is shown, by the worker (the tab's callback only records), then with the newest result (its
    closed-loop decay rates, against closed_loop)."""
    lab.apply(Params(n=8, sensor=7, actuator=7, load_element=7), tab="Control")
    settle(lab)
    shown, table = lab.panels.decay_plot.figure, lab.panels.pole_md.content
    lab.set_tab("Beam")
    for sigma in (6.0, 7.5):
        lab.panels.sigma.value = sigma
        settle(lab)
    assert lab.panels.decay_plot.figure is shown and lab.panels.pole_md.content == table  # hidden: not rebuilt
    built_by, loop_figures = [], charts.loop_figures
    monkeypatch.setattr(charts, "loop_figures", lambda snap: built_by.append(threading.current_thread())
                        or loop_figures(snap))
    lab.set_tab("Control")
    settle(lab)
    assert built_by and threading.current_thread() not in built_by
    modes = core.modal_analysis(core.build_model(core.Beam(), 8))
    design = core.design_pd(modes, sensor=7, actuator=7, mode=0, sigma_per_s=7.5)
    cl = core.closed_loop(modes, core.Rayleigh(), sensor=7, actuator=7, F=design.F, T=design.T)
    series = {t.name: t for t in go.Figure(lab.panels.decay_plot.figure.to_dict()).data}
    np.testing.assert_allclose(series["closed loop"].customdata, cl.sigma_closed, rtol=1e-9)
    assert lab.panels.pole_map.figure is not shown
    rows = [r for r in lab.panels.pole_md.content.splitlines()[2:] if r.startswith("|")]
    np.testing.assert_allclose([float(r.split("|")[3].replace("\u2212", "-")) for r in rows], cl.sigma_closed,
                               rtol=1e-3)


@pytest.mark.parametrize("a", [[], [0.0], [1.0, -3.0, 2.0], [np.nan, -2.0], [np.inf, 1.0], [-np.inf, np.nan],
                               np.linspace(-5e-3, 4e-3, 1001)])
def test_peak_is_the_largest_finite_magnitude(a):
    a = np.asarray(a, dtype=float)
    assert plots.peak_abs(a) == float(np.abs(np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)).max(initial=0.0))


def test_trace_axes_end_at_round_numbers():
    assert [plots.nice_up(x) for x in (0.5511, 5.645, 7.0, 7.01, 1.0, 1.2e-4, 0.0, float("nan"))] == [
        0.7, 7.0, 7.0, 10.0, 1.0, 1.5e-4, 1.0, 1.0]
