"""The laboratory's Motion: traces, peak, stop and a frame's positions against independent references."""
import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

import beamavc_core as core
from app.compute import compute_fresh, trace_times
from app.motion import PEAK_STRIDE, Motion, Track
from app.plots import auto_exaggeration
from app.params import Params

from .conftest import loop_matrices, physical_state_matrix


def whole_grids(snap):
    """AVC on and off at every coordinate and trace sample (the closed form's whole grid)."""
    p, t = snap.params, trace_times(snap.params)
    sc = core.Scenario(kind=p.scenario, element=p.load_element, force_n=p.force_n,
                       frequency_hz=p.frequency_hz if p.scenario == "harmonic" else None)
    F, T = (snap.loop.F, snap.loop.T)
    return [core.closed_form_response(snap.modes, snap.damping, sc, sensor=p.sensor, actuator=p.actuator, F=F, T=T,
                                      avc=avc, method=p.method, dt_s=p.newmark_dt_s
                                      ).evaluate_grid(t[1] - t[0], t.size, velocities=False) for avc in (True, False)]


def base(n: int, **kw) -> Params:
    return Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1, **kw)


def test_a_frame_between_samples_is_the_exact_solution_there():
    """y at a frame's time (not a trace sample) equals e^{At} x0 of the loop, AVC on and off, and
    the force −(F y_r + T ẏ_r) there."""
    p = base(10, method="exact")
    snap = compute_fresh(p)
    model, F, T = snap.modes.model, snap.loop.F, snap.loop.T
    y0 = np.linalg.solve(model.K, p.force_n * np.eye(10)[9])
    t = 0.123456
    y_on, y_off, u = snap.motion.at(t)
    refs = []
    for y, gains in ((y_on, (F, T)), (y_off, (0.0, 0.0))):
        K, C = loop_matrices(model, snap.damping, 9, 9, *gains)
        refs.append(sla.expm(physical_state_matrix(model, K, C) * t) @ np.concatenate([y0, np.zeros(10)]))
        np.testing.assert_allclose(y, refs[-1][:10], rtol=0, atol=1e-9 * np.abs(y0).max())
    assert u == pytest.approx(-(F * refs[0][9] + T * refs[0][19]), rel=1e-8)
    np.testing.assert_array_equal(snap.motion.at(5.0)[0], snap.motion.at(snap.motion.end_s)[0])  # held at the end


SCENARIOS = {"release": {}, "kick": dict(scenario="impulse", force_n=0.01), "step": dict(scenario="step"),
             "harmonic": dict(scenario="harmonic", frequency_hz=30.0), "drag": dict(force_n=-3.7)}


@pytest.mark.parametrize("method", ["newmark", "exact"])
@pytest.mark.parametrize("n", [10, 50])
@pytest.mark.parametrize("case", SCENARIOS)
def test_traces_and_peak_equal_the_whole_grid(case, n, method):
    """Tip, force and the exaggeration's peak as from every coordinate at every sample: the same
    numbers (the largest |y| of these load cases is at the tip)."""
    p = dataclasses.replace(base(n, method=method), **SCENARIOS[case])
    if case in ("kick", "drag", "harmonic"):
        p = dataclasses.replace(p, load_element=n // 2)
    snap = compute_fresh(p)
    m, (on, off) = snap.motion, whole_grids(snap)
    scale = max(np.abs(on.y_m).max(), np.abs(off.y_m).max())
    np.testing.assert_allclose(m.tip_on, on.y_m[:, -1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(m.tip_off, off.y_m[:, -1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(m.force_on, on.control_force_n, rtol=0, atol=1e-12 * np.abs(on.control_force_n).max())
    assert m.peak_m == pytest.approx(scale, rel=1e-12)
    assert auto_exaggeration(m.peak_m, 1.0) == auto_exaggeration(scale, 1.0)
    for k in (0, 1, 333, len(m.t_s) - 1):  # a frame at a sample: that sample's positions
        y_on, y_off, u = m.at(m.t_s[k])
        np.testing.assert_allclose(y_on, on.y_m[k], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(y_off, off.y_m[k], rtol=0, atol=1e-12 * scale)


def test_peak_is_the_tip_at_every_sample_and_every_coordinate_at_every_stride_th():
    """A 300 Hz load near the root: every PEAK_STRIDE-th sample alone misses the peak by a fifth;
    the tip at every sample holds it."""
    p = dataclasses.replace(base(20), scenario="harmonic", frequency_hz=300.0, load_element=1, gains=(0.0, 0.0))
    snap = compute_fresh(p)
    on, off = whole_grids(snap)
    y = np.abs(np.concatenate([on.y_m, off.y_m]))
    coarse = max(np.abs(on.y_m[::PEAK_STRIDE]).max(), np.abs(off.y_m[::PEAK_STRIDE]).max())
    assert coarse < 0.8 * y.max()
    assert snap.motion.peak_m == pytest.approx(max(coarse, y[:, -1].max()), rel=1e-12)
    assert snap.motion.peak_m == pytest.approx(y.max(), rel=1e-12)


def track(tip, peaks, stride, length):
    t = 1e-3 * np.arange(length)
    return Track(t, np.full(length, tip), np.zeros(length), np.asarray(peaks, dtype=float), stride,
                 lambda t_s: (np.zeros(3), 0.0))


def test_peak_takes_inner_coordinates_up_to_where_either_beam_stops():
    """Motion.of: an inner coordinate larger than the tip counts, but not after the other beam
    stopped (the samples shown end there)."""
    on = track(1.0, [1.0, 3.0, 7.0], PEAK_STRIDE, 2 * PEAK_STRIDE + 1)
    assert Motion.of(on.t_s, on, track(2.0, [2.0, 2.0, 2.0], PEAK_STRIDE, 2 * PEAK_STRIDE + 1)).peak_m == 7.0
    stopped = track(2.0, [2.0] * (PEAK_STRIDE + 1), 1, PEAK_STRIDE + 1)  # samples 0 … PEAK_STRIDE
    m = Motion.of(on.t_s, on, stopped)
    assert m.peak_m == 3.0 and m.end_s == on.t_s[PEAK_STRIDE] and len(m.t_s) == PEAK_STRIDE + 1
    shorter = track(2.0, [2.0] * PEAK_STRIDE, 1, PEAK_STRIDE)  # stops before the second coarse sample
    assert Motion.of(on.t_s, on, shorter).peak_m == 2.0


def test_a_diverging_loop_stops_where_any_coordinate_leaves_the_beam_length():
    snap = compute_fresh(base(10, gains=(-5e4, 0.0)))
    on, _ = whole_grids(snap)
    m = snap.motion
    assert on.diverged and m.message == on.message and "grows without bound" in m.message
    assert m.end_s == on.t_s[-1] and len(m.t_s) == len(on.t_s)
    np.testing.assert_allclose(m.tip_on, on.y_m[:, -1], rtol=1e-12)
    assert m.peak_m == pytest.approx(np.abs(on.y_m).max(), rel=1e-12)
    assert np.all(np.abs(m.at(m.end_s)[0]) <= snap.modes.model.beam.length_m)
