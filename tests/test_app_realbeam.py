"""The Real beam tab: plant switch, controller choice and loop delay, checked against independent references."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

import beamavc_core as core
from app import realbeam
from app.compute import compute
from app.params import Params, problems
from beamavc_core.controllers import controller_loop, dvf, ppf, tuned
from beamavc_core.delay import delay_margin, design_pd_delayed, relative_residual
from beamavc_core.judge import compare_plants
from beamavc_core.plant import plant_for

from .conftest import loop_matrices, physical_state_matrix
from .polling import DEADLINE_S

COLLOCATED = Params(n=10, sensor=9, actuator=9, load_element=9)


def settle(lab):
    assert lab.wait_idle(timeout_s=DEADLINE_S)


def counts(lab):
    settle(lab)
    return lab.callbacks, lab.computations


def choose(handle, value):
    """Set a dropdown by its label (the way a browser does), or a number/slider/checkbox."""
    handle.value = value


def label_of(choices: dict, kind: str) -> str:
    return next(label for label, v in choices.items() if v == kind)


def model_and_beam(n=10):
    modes = core.modal_analysis(core.build_model(core.Beam(), n))
    return modes, plant_for(modes, plant="beam")


def dense_poles(model, damping, r, q, F, T):
    """Eigenvalues of the physical first-order system of the (reduced) beam with the PD law."""
    K, C = loop_matrices(model, damping, r, q, F, T)
    return np.linalg.eigvals(physical_state_matrix(model, K, C))


def test_plant_switch_to_beam_gives_compare_plants_verdict_and_dense_poles(lab):
    lab.apply(dataclasses.replace(lab.params, n=5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0,
                                  load_element=4), tab="Real beam")
    settle(lab)
    model_verdict = lab.panels.real.verdict_md.content
    before = counts(lab)
    choose(lab.panels.real.plant, label_of(realbeam._PLANTS, "beam"))
    after = counts(lab)
    assert (after[0] - before[0], after[1] - before[1]) == (1, 1)  # one change, one recomputation
    snap = lab.snapshot
    assert snap.params.plant == "beam"
    modes, beam = model_and_beam(5)
    damping = core.Rayleigh()
    d = core.design_pd(modes, damping, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    ref = compare_plants(modes, damping, sensor=4, actuator=0, F=d.F, T=d.T, mode=0)
    assert snap.loop.stable == ref.beam_loop.stable
    np.testing.assert_allclose(snap.loop.sigma_closed[:10], ref.beam_sigma_closed, rtol=1e-9, atol=1e-9)
    # independent: the dense eigenvalues of the reduced beam's physical matrices with the law
    lam = dense_poles(beam.modes.model, damping, beam.coordinate(4), beam.coordinate(0), d.F, d.T)
    assert snap.loop.spectral_abscissa == pytest.approx(lam.real.max(), rel=1e-6)
    upper = np.sort_complex(lam[lam.imag > 0])
    mine = np.sort_complex(snap.loop.poles[snap.loop.poles.imag > 0])
    np.testing.assert_allclose(mine, upper, rtol=1e-7)
    verdict = lab.panels.real.verdict_md.content
    assert "the real beam" in verdict and verdict != model_verdict
    assert ("STABLE" if lam.real.max() < 0 else "UNSTABLE") in verdict
    # the table and the gap line: the job's numbers are compare_plants'
    settle(lab)
    table = lab.panels.real.table_md.content
    rows = [r for r in table.splitlines() if r.startswith("| 1 |")]
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert float(cells[1]) == pytest.approx(ref.model_f_hz[0], rel=5e-4)
    assert float(cells[2]) == pytest.approx(ref.beam_f_hz[0], rel=5e-4)
    assert float(cells[4].split()[0]) == pytest.approx(ref.beam_sigma_closed[0], rel=5e-4)
    gap = lab.panels.real.gap_md.content
    ratio = modes.omega_rad_s[0] / beam.modes.omega_rad_s[0]
    assert f"{ratio:.4g} ×" in gap
    # the 3D view's beams still have N elements: the beam sampled at the model's coordinates
    assert snap.motion.at(0.0)[0].shape == (5,)
    res = core.closed_form_response(beam.modes, damping, beam.scenario(core.Scenario("release", 4)),
                                    sensor=beam.coordinate(4), actuator=beam.coordinate(0), F=d.F, T=d.T,
                                    avc=False, method=snap.params.method,
                                    dt_s=snap.params.newmark_dt_s).evaluate(snap.motion.t_s[:50])
    y_off = np.array([snap.motion.at(t)[1] for t in snap.motion.t_s[:50]])
    np.testing.assert_allclose(y_off, beam.at_design_coordinates(res.y_m), rtol=1e-9,
                               atol=1e-15)


def test_controller_switch_gives_controller_loop_poles(lab):
    lab.apply(COLLOCATED, tab="Real beam")
    settle(lab)
    modes, beam = model_and_beam(10)
    damping = core.Rayleigh()
    before = counts(lab)
    choose(lab.panels.real.controller, "DVF (velocity feedback)")
    assert counts(lab)[1] == before[1] + 1
    snap = lab.snapshot
    c = tuned(modes, damping, kind="dvf", sensor=9, actuator=9, mode=0)
    assert snap.judged.controller.gain == pytest.approx(c.gain, rel=1e-12) and snap.judged.by_rule
    ref = controller_loop(modes, damping, controller=c, sensor=9, actuator=9)
    np.testing.assert_allclose(snap.loop.damped.mode_poles, ref.mode_poles, rtol=1e-9)
    assert f"g = {c.gain:.4g} N s/m** (by the rule)" in lab.panels.real.controller_md.content
    # a gain by hand starts from the rule's value (one computation, the same loop) ...
    lab.panels.real.dvf_rule.value = False
    assert counts(lab)[1] == before[1] + 2
    assert lab.panels.real.dvf_gain.value == pytest.approx(c.gain, rel=1e-6) == lab.snapshot.judged.controller.gain
    # ... and then is the user's
    lab.panels.real.dvf_gain.value = 25.0
    settle(lab)
    assert lab.snapshot.judged.controller.gain == 25.0 and not lab.snapshot.judged.by_rule
    K, C = loop_matrices(modes.model, damping, 9, 9, 0.0, 25.0)
    lam = np.linalg.eigvals(physical_state_matrix(modes.model, K, C))
    assert lab.snapshot.loop.spectral_abscissa == pytest.approx(lam.real.max(), rel=1e-7)
    # PPF on the beam: the filter's pole pair in the loop, as controller_loop finds it there
    lab.panels.real.plant.value = label_of(realbeam._PLANTS, "beam")
    lab.panels.real.controller.value = "PPF (resonant filter)"
    settle(lab)
    snap = lab.snapshot
    g = tuned(modes, damping, kind="ppf", sensor=9, actuator=9, mode=0).gain
    ref = controller_loop(beam.modes, damping, controller=ppf(g, modes.omega_rad_s[0]),
                          sensor=beam.coordinate(9), actuator=beam.coordinate(9))
    np.testing.assert_allclose(snap.loop.damped.mode_poles, ref.mode_poles, rtol=1e-9)
    assert snap.judged.filter_pole == pytest.approx(ref.filter_pole, rel=1e-9)
    # independent of controller_loop: the eigenvalues of the physical beam with the filter state
    model = beam.modes.model
    n, r = model.n, beam.coordinate(9)
    wf, zf = modes.omega_rad_s[0], 0.3
    Minv = np.linalg.inv(model.M)
    C = damping.alpha_per_s * model.M + damping.beta_s * model.K
    A = np.zeros((2 * n + 2, 2 * n + 2))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n], A[n:2 * n, n:2 * n] = -Minv @ model.K, -Minv @ C
    A[n:2 * n, 2 * n] = g * Minv[:, r]
    A[2 * n, 2 * n + 1] = 1.0
    A[2 * n + 1, r], A[2 * n + 1, 2 * n], A[2 * n + 1, 2 * n + 1] = wf ** 2, -wf ** 2, -2 * zf * wf
    lam = sla.eigvals(A)
    assert snap.loop.spectral_abscissa == pytest.approx(lam.real.max(), rel=1e-7)
    # the AVC-on motion: released from the held load (the filter settled on it), e^{At} x0
    load = beam.coordinate(9)
    y0 = np.linalg.solve(model.K, snap.params.force_n * np.eye(n)[load])
    x0 = np.concatenate([y0, np.zeros(n), [y0[r], 0.0]])
    assert not snap.loop.stable  # the rule (on the model, √3 too stiff) exceeds the softer beam's static limit
    for k in (0, 60, 120):
        y = (sla.expm(A * snap.motion.t_s[k]) @ x0)[:n]
        np.testing.assert_allclose(snap.motion.at(snap.motion.t_s[k])[0], beam.at_design_coordinates(y), rtol=1e-6,
                                   atol=1e-9 * np.abs(y0).max())
    settle(lab)  # the table: the model's column is the PPF loop on the model
    on_model = controller_loop(modes, damping, controller=ppf(g, modes.omega_rad_s[0]), sensor=9, actuator=9)
    row = [c.strip() for c in lab.panels.real.table_md.content.splitlines()[3].strip("|").split("|")]
    assert row[0] == "1" and float(row[3].split()[0]) == pytest.approx(on_model.sigma[0], rel=5e-4)
    assert float(row[4].split()[0]) == pytest.approx(ref.sigma[0], rel=5e-4)
    assert "PPF g =" in lab.panels.summary_md.content and "real beam" in lab.panels.summary_md.content


def test_delay_gives_exact_roots_and_the_critical_delay(lab):
    lab.apply(dataclasses.replace(COLLOCATED, n=5, sensor=4, actuator=4, load_element=4), tab="Real beam")
    settle(lab)
    before = counts(lab)
    lab.panels.real.delay.value = 2.0  # ms
    assert counts(lab)[1] == before[1] + 1
    snap = lab.snapshot
    modes = snap.modes
    damping = core.Rayleigh()
    des = design_pd_delayed(modes, damping, sensor=4, actuator=4, mode=0, sigma_per_s=5.0, delay_s=2e-3)
    assert (snap.loop.F, snap.loop.T) == pytest.approx((des.F, des.T), rel=1e-12)
    kw = dict(sensor=4, actuator=4, F=des.F, T=des.T, delay_s=2e-3)
    shown = snap.loop.damped.mode_poles
    assert np.max(relative_residual(modes, damping, s=shown, **kw)) <= 1e-8
    # designed on the undamped model (as the paper): there the placed pole is a root of the
    # delayed loop, the delay compensated exactly
    assert snap.loop.undamped.mode_poles[0] == pytest.approx(des.target, rel=1e-8)
    assert relative_residual(modes, None, s=des.target, **kw) <= 1e-8
    settle(lab)
    m = delay_margin(modes, damping, **kw)
    assert realbeam_result(lab).critical_delay_s == pytest.approx(m.critical_delay_s, rel=1e-12)
    assert f"{m.critical_delay_s * 1e3:.4g} ms" in lab.panels.real.delay_md.content
    # and beside it, independently: at the critical delay a root sits on the jω axis
    at = dict(kw, delay_s=m.critical_delay_s)
    assert relative_residual(modes, damping, s=1j * m.crossing_rad_s, **at) <= 1e-8


def realbeam_result(lab):
    assert lab.real_beam.result is not None
    return lab.real_beam.result


def test_the_tab_job_runs_only_while_the_tab_is_shown(lab):
    lab.apply(COLLOCATED, tab="Control")
    settle(lab)
    assert lab.real_beam.result is None
    lab.set_tab("Real beam")
    settle(lab)
    assert "| mode | model f (Hz)" in realbeam_result(lab).table


def test_delayed_dvf_on_the_beam_has_exact_roots():
    snap = compute(Params(n=5, sensor=4, actuator=4, load_element=4, plant="beam", controller="dvf",
                          dvf_gain=2.0, delay_s=1e-3))
    beam = snap.judged.plant
    assert beam.kind == "beam" and snap.motion.at(0.0)[0].shape == (5,)
    tip = beam.coordinate(4)
    kw = dict(sensor=tip, actuator=tip, F=0.0, T=2.0, delay_s=1e-3)
    assert np.max(relative_residual(beam.modes, core.Rayleigh(), s=snap.loop.damped.mode_poles, **kw)) <= 1e-8
    assert np.max(relative_residual(beam.modes, None, s=snap.loop.undamped.mode_poles, **kw)) <= 1e-8
    assert snap.loop.spectral_abscissa == pytest.approx(snap.judged.delayed.spectral_abscissa, rel=1e-12)


def test_model_path_is_unchanged_by_the_new_fields():
    p = Params(n=10, sensor=9, actuator=0)
    a, b = compute(p), compute(dataclasses.replace(p, controller="dvf", dvf_gain=5.0))
    assert a.judged is None and b.judged is not None
    modes = core.modal_analysis(core.build_model(core.Beam(), 10))
    d = core.design_pd(modes, core.Rayleigh(), sensor=9, actuator=0, mode=0, sigma_per_s=5.0)
    assert (a.loop.F, a.loop.T) == (d.F, d.T)
    ref = controller_loop(modes, core.Rayleigh(), controller=dvf(5.0), sensor=9, actuator=0)
    np.testing.assert_allclose(b.loop.damped.mode_poles, ref.mode_poles, rtol=1e-9)


@pytest.mark.parametrize("change, words", [
    (dict(delay_s=0.01), "Loop delay τ (ms) = 10"),
    (dict(controller="ppf", delay_s=1e-3), "not modelled"),
    (dict(controller="ppf", scenario="step"), "free vibration only"),
    (dict(controller="dvf", dvf_gain=-1.0), "DVF gain g (N s/m)"),
    (dict(plant="moon"), "Judge on"),
    (dict(delay_s=1e-5), "shorter than"),
])
def test_bad_loop_inputs_are_named(change, words):
    msgs = " ".join(problems(dataclasses.replace(Params(), **change)))
    assert words in msgs


def test_every_new_input_has_a_hint(lab):
    assert [h.label for h in lab.panels.real.inputs if not h.hint] == []
