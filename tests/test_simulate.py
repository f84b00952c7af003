"""Time responses: closed forms against matrix exponentials and stepped Newmark."""
import importlib

import numpy as np
import pytest
import scipy.linalg as sla

from beamavc_core import ParameterError, build_model, modal_analysis
from beamavc_core.scenario import Scenario
from beamavc_core.simulate import closed_form_response, newmark_stepping, simulate

from .conftest import loop_matrices, physical_state_matrix

sim = importlib.import_module("beamavc_core.simulate")  # the package exports a function of that name

F5, T5 = 66.8, 20.7


def augmented_expm_reference(md, damping, scenario, r, q, F, T, avc, times, velocities=False):
    """Exact y(t) (and ẏ(t) beside it with `velocities`) from expm of the physical state augmented
    with the forcing's own ODE."""
    n, m = md.n, md.model
    K, C = loop_matrices(m, damping, r, q, F if avc else 0.0, T if avc else 0.0)
    A = physical_state_matrix(m, K, C)
    p = scenario.force_vector(md)
    bf = np.concatenate([np.zeros(n), np.linalg.solve(m.M, p)])
    y0, v0 = scenario.initial_state(md)
    if scenario.kind == "step":  # w' = 0, w(0) = 1
        Aa = np.block([[A, bf[:, None]], [np.zeros((1, 2 * n + 1))]])
        x0 = np.concatenate([y0, v0, [1.0]])
    elif scenario.kind == "harmonic":  # [s, c]' = ω[c, −s], force = s
        w = 2 * np.pi * scenario.frequency_hz
        Aa = np.zeros((2 * n + 2, 2 * n + 2))
        Aa[:2 * n, :2 * n] = A
        Aa[:2 * n, 2 * n] = bf
        Aa[2 * n, 2 * n + 1], Aa[2 * n + 1, 2 * n] = w, -w
        x0 = np.concatenate([y0, v0, [0.0, 1.0]])
    else:
        Aa, x0 = A, np.concatenate([y0, v0])
    return np.array([(sla.expm(Aa * t) @ x0)[:2 * n if velocities else n] for t in times])


@pytest.mark.parametrize("scenario", [Scenario(), Scenario("impulse", 2, 0.01), Scenario("step", 1, 3.0),
                                      Scenario("harmonic", 4, 1.0, 40.0)])
@pytest.mark.parametrize("avc", [False, True])
def test_exact_closed_form_equals_matrix_exponential(paper5, damping, scenario, avc):
    times = np.array([0.0, 0.0137, 0.21, 0.5])
    ref = augmented_expm_reference(paper5, damping, scenario, 4, 0, F5, T5, avc, times)
    ours = closed_form_response(paper5, damping, scenario, sensor=4, actuator=0, F=F5, T=T5, avc=avc,
                                method="exact").evaluate(times)
    np.testing.assert_allclose(ours.y_m, ref, atol=1e-9 * np.abs(ref).max() + 1e-15)
    if avc:  # u = −(F y_r + T ẏ_r)
        np.testing.assert_allclose(ours.control_force_n, -(F5 * ours.y_m[:, 4] + T5 * ours.v_m_s[:, 4]), atol=1e-12)


@pytest.mark.parametrize("scenario", [Scenario(), Scenario("step", 2, 1.0), Scenario("harmonic", 4, 1.0, 25.0)])
def test_newmark_closed_form_equals_stepped_newmark(paper5, damping, scenario):
    kw = dict(avc=True, duration_s=0.2, dt_s=2e-4)
    a = simulate(paper5, damping, scenario, sensor=4, actuator=0, F=F5, T=T5, method="newmark", **kw)
    b = newmark_stepping(paper5, damping, scenario, sensor=4, actuator=0, F=F5, T=T5, **kw)
    scale = np.abs(b.y_m).max()
    np.testing.assert_allclose(a.y_m, b.y_m, atol=1e-9 * scale)
    np.testing.assert_allclose(a.control_force_n, b.control_force_n, atol=1e-9 * np.abs(b.control_force_n).max())


def test_newmark_without_damping_keeps_energy():
    md = modal_analysis(build_model(n=20))
    res = newmark_stepping(md, None, Scenario(), sensor=19, actuator=0, F=0.0, T=0.0, avc=False, duration_s=0.5,
                           dt_s=1e-4)
    M, K = md.model.M, md.model.K
    energy = (0.5 * np.einsum("ti,ij,tj->t", res.v_m_s, M, res.v_m_s)
              + 0.5 * np.einsum("ti,ij,tj->t", res.y_m, K, res.y_m))
    assert np.ptp(energy) <= 1e-10 * energy[0]
    assert energy[0] == pytest.approx(0.5 * 9.81 * res.y_m[0, -1], rel=1e-12)  # ½ p·y0


def test_newmark_converges_to_exact_at_second_order(paper5, damping):
    ref = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, duration_s=0.1, dt_s=1e-3,
                   method="exact")
    errors = []
    for dt in (1e-4, 5e-5, 2.5e-5):
        res = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, duration_s=0.1, dt_s=dt,
                       method="newmark")
        step = int(round(1e-3 / dt))
        errors.append(np.abs(res.y_m[::step] - ref.y_m).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)


def test_diverging_loop_is_stopped_and_explained(paper5):
    """The paper's design without damping destabilises modes 2 and 4: growth is reported."""
    res = simulate(paper5, None, Scenario(), sensor=4, actuator=0, F=F5, T=T5, duration_s=20.0, dt_s=1e-3,
                   method="exact")
    assert res.diverged and "grows without bound" in res.message
    assert res.t_s[-1] < 20.0 and np.all(np.isfinite(res.y_m)) and np.abs(res.y_m).max() <= 0.5
    stepped = newmark_stepping(paper5, None, Scenario(), sensor=4, actuator=0, F=F5, T=T5, duration_s=20.0, dt_s=1e-3)
    assert stepped.diverged and np.all(np.isfinite(stepped.y_m))


def test_saturation_limits_the_force_and_is_inactive_when_large(paper5, damping):
    kw = dict(duration_s=0.3, dt_s=1e-4, method="newmark")
    lin = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, **kw)
    big = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, force_limit_n=1e6, **kw)
    np.testing.assert_allclose(big.y_m, lin.y_m, atol=1e-12)
    sat = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, force_limit_n=2.0, **kw)
    assert np.abs(lin.control_force_n).max() > 5.0
    assert np.abs(sat.control_force_n).max() <= 2.0 + 1e-12
    with pytest.raises(ParameterError, match="force_limit_n needs method"):
        simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, force_limit_n=2.0, duration_s=0.1,
                 dt_s=1e-3, method="exact")


def test_avc_off_sends_no_force_and_decays_at_rayleigh_rate(paper5, damping):
    res = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, avc=False, duration_s=2.0,
                   dt_s=1e-3, method="exact")
    assert np.all(res.control_force_n == 0)
    env0 = np.abs(res.y_m[:200, -1]).max()
    env1 = np.abs(res.y_m[-200:, -1]).max()
    sigma1 = damping.sigma(paper5.omega_rad_s[0])
    assert env1 / env0 == pytest.approx(np.exp(-sigma1 * 1.9), rel=0.05)


@pytest.mark.parametrize("kwargs,match", [(dict(duration_s=0), "duration_s"), (dict(dt_s=-1), "dt_s"),
                                          (dict(dt_s=float("nan")), "dt_s"), (dict(method="euler"), "method"),
                                          (dict(duration_s=500.0, dt_s=1e-5), "samples")])
def test_bad_simulation_inputs(paper5, damping, kwargs, match):
    args = dict(duration_s=0.1, dt_s=1e-3) | kwargs
    with pytest.raises(ParameterError, match=match):
        simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5, **args)


def test_harmonic_at_an_undamped_resonance_is_refused(paper5):
    f1 = paper5.f_hz[0]
    with pytest.raises(ParameterError, match="natural frequency"):
        closed_form_response(paper5, None, Scenario("harmonic", None, 1.0, f1), sensor=4, actuator=0, F=0, T=0,
                             avc=False, method="exact")


@pytest.mark.parametrize("bad", [dict(kind="kick"), dict(force_n=float("inf")), dict(kind="harmonic"),
                                 dict(kind="harmonic", frequency_hz=-2.0)])
def test_bad_scenarios(bad):
    with pytest.raises(ParameterError):
        Scenario(**bad)


@pytest.mark.parametrize("scenario", [Scenario(), Scenario("harmonic", 20, 1.0, 40.0)])
def test_grid_without_velocities_equals_matrix_exponential_at_n_50(damping, scenario):
    """The dashboard's traces (evaluate_grid from two exponential tables, no ẏ, tiny terms
    flushed) at N = 50 with overdamped modes: equal to evaluate()'s exponential per entry, and
    to expm of the physical state within its conditioning (both differ from it by 4e-8 of the
    peak at N = 50); the force against the full grid's −(F y_r + T ẏ_r)."""
    from beamavc_core import design_pd

    md = modal_analysis(build_model(n=50))
    des = design_pd(md, sensor=49, actuator=0, mode=0, sigma_per_s=5.0)
    resp = closed_form_response(md, damping, scenario, sensor=49, actuator=0, F=des.F, T=des.T, method="exact")
    fast = resp.evaluate_grid(1e-3, 1001, velocities=False)
    full = resp.evaluate_grid(1e-3, 1001)
    assert fast.v_m_s is None and full.v_m_s.shape == (1001, 50)
    idx = np.array([0, 1, 7, 137, 500, 1000])
    ref = augmented_expm_reference(md, damping, scenario, 49, 0, des.F, des.T, True, 1e-3 * idx)
    np.testing.assert_allclose(fast.y_m[idx], ref, atol=2e-7 * np.abs(ref).max())
    one_by_one = resp.evaluate(1e-3 * idx)
    np.testing.assert_allclose(fast.y_m[idx], one_by_one.y_m, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(fast.control_force_n[idx], one_by_one.control_force_n,
                               atol=1e-12 * np.abs(one_by_one.control_force_n).max())
    np.testing.assert_allclose(fast.y_m, full.y_m, rtol=0, atol=1e-12 * np.abs(full.y_m).max())
    force = -(des.F * full.y_m[:, 49] + des.T * full.v_m_s[:, 49])
    np.testing.assert_allclose(fast.control_force_n, force, atol=1e-9 * np.abs(force).max())


def test_newmark_grid_at_n_50_equals_stepped_newmark(damping):
    """Newmark's rates of the overdamped modes (ρ < 0: Im = π/h) through the fast grid."""
    md = modal_analysis(build_model(n=50))
    kw = dict(sensor=49, actuator=0, F=40.0, T=15.0)
    fast = closed_form_response(md, damping, Scenario(), **kw, method="newmark", dt_s=1e-4).evaluate_grid(
        1e-3, 101, velocities=False)
    ref = newmark_stepping(md, damping, Scenario(), **kw, duration_s=0.1, dt_s=1e-4)
    np.testing.assert_allclose(fast.y_m, ref.y_m[::10], atol=1e-9 * np.abs(ref.y_m).max())
    np.testing.assert_allclose(fast.control_force_n, ref.control_force_n[::10],
                               atol=1e-9 * np.abs(ref.control_force_n).max())


def test_grid_at_n_200_leaves_out_only_zeros(damping):
    """At N = 200 most modes' e^{λt} are 0 after a few samples: the grid's product leaves them
    out segment by segment (real_product with live); equal to evaluate()'s exponential per
    entry and product of every term, and grid_exponentials' rows are 0 from live on."""
    from beamavc_core import design_pd
    from beamavc_core.simulate import grid_exponentials

    md = modal_analysis(build_model(n=200))
    des = design_pd(md, sensor=199, actuator=199, mode=0, sigma_per_s=5.0)
    for method in ("exact", "newmark"):
        resp = closed_form_response(md, damping, Scenario(), sensor=199, actuator=199, F=des.F, T=des.T,
                                    method=method)
        E, live = grid_exponentials(resp._rate, 1e-3, 1001)
        assert live.min() < 100 and all(not E[i, live[i]:].any() for i in range(E.shape[0]))
        fast = resp.evaluate_grid(1e-3, 1001, velocities=False)
        idx = np.array([0, 1, 19, 20, 21, 64, 127, 128, 500, 999, 1000])
        one_by_one = resp.evaluate(1e-3 * idx)
        np.testing.assert_allclose(fast.y_m[idx], one_by_one.y_m, rtol=0, atol=1e-12 * np.abs(fast.y_m).max())
        np.testing.assert_allclose(fast.control_force_n[idx], one_by_one.control_force_n, rtol=0,
                                   atol=1e-12 * np.abs(fast.control_force_n).max())


def test_real_product_by_segments_equals_the_whole_product(monkeypatch):
    """Rows 0 from live[i] on (non-increasing, any values, complex and real rates): the same product by segments."""
    import importlib

    sim = importlib.import_module("beamavc_core.simulate")  # the package's `simulate` is the function
    rng = np.random.default_rng(5)
    k, nb, outputs = 60, 300, 9
    E = rng.normal(size=(k, nb)) + 1j * rng.normal(size=(k, nb))
    osc = rng.random(k) < 0.7
    E[~osc] = E[~osc].real
    live = np.sort(rng.choice([0, 1, 5, 40, 299, 300], size=k))[::-1]
    E[np.arange(nb)[None, :] >= live[:, None]] = 0.0
    coef = rng.normal(size=(outputs, k)) + 1j * rng.normal(size=(outputs, k))
    whole = (coef @ E).real.T
    monkeypatch.setattr(sim, "_PRUNE_ABOVE", 0)
    for e in (E, np.ascontiguousarray(E.T).T):  # E.T copied, or viewed
        np.testing.assert_allclose(sim.real_product(e, coef, live), whole, rtol=0, atol=1e-13 * np.abs(whole).max())
        np.testing.assert_allclose(sim.real_product(e, coef), whole, rtol=0, atol=1e-13 * np.abs(whole).max())


def test_initial_state_is_shared_and_read_only():
    """A released tip load's z0 = [ω∘η, 0] with η = Ω⁻² Vᵀ p (Vᵀ K V = Ω², modal statics), one
    read-only array for every loop on these modes and scenario; a kick's z0 = [0, Vᵀ p]."""
    from beamavc_core.state import initial_state

    md = modal_analysis(build_model(n=12))
    p = np.zeros(12)
    p[-1] = 9.81
    z = initial_state(md, Scenario())
    eta = md.shapes.T @ p / md.omega_rad_s ** 2
    np.testing.assert_allclose(z, np.concatenate([md.omega_rad_s * eta, np.zeros(12)]), rtol=0,
                               atol=1e-10 * np.abs(z).max())
    assert initial_state(md, Scenario()) is z and not z.flags.writeable
    kick = initial_state(md, Scenario("impulse", 11, 9.81))
    np.testing.assert_allclose(kick, np.concatenate([np.zeros(12), md.shapes.T @ p]), rtol=0,
                               atol=1e-12 * np.abs(kick).max())


SCENARIOS = [Scenario(), Scenario("impulse", 2, 0.01), Scenario("step", 1, 3.0), Scenario("harmonic", 4, 1.0, 40.0)]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_positions_at_one_time_equal_matrix_exponential(paper5, damping, scenario):
    """A frame's positions between the trace samples: the exact solution there, and u = −(F y_r + T ẏ_r)."""
    resp = closed_form_response(paper5, damping, scenario, sensor=4, actuator=0, F=F5, T=T5, method="exact")
    times = np.array([0.0, 1.234e-4, 0.0137, 0.3333, 0.99])
    ref = augmented_expm_reference(paper5, damping, scenario, 4, 0, F5, T5, True, times, velocities=True)
    at = resp.positions()
    for t, z in zip(times, ref):
        y, u = at(t)
        np.testing.assert_allclose(y, z[:5], rtol=0, atol=1e-9 * np.abs(ref[:, :5]).max() + 1e-15)
        assert u == pytest.approx(-(F5 * z[4] + T5 * z[9]), abs=1e-9 * np.abs(F5 * ref[:, 4]).max() + 1e-12)
    tip, _ = resp.positions(rows=[4, 1])(0.3333)
    np.testing.assert_allclose(tip, at(0.3333)[0][[4, 1]], rtol=1e-14)


def test_newmark_positions_at_whole_steps_are_newmark_steps(damping):
    md = modal_analysis(build_model(n=50))
    kw = dict(sensor=49, actuator=49, F=200.0, T=5.0)
    ref = newmark_stepping(md, damping, Scenario("step", 20, 2.0), **kw, duration_s=0.05, dt_s=1e-4)
    at = closed_form_response(md, damping, Scenario("step", 20, 2.0), **kw, method="newmark", dt_s=1e-4).positions()
    for k in (0, 7, 250, 500):
        y, u = at(k * 1e-4)
        np.testing.assert_allclose(y, ref.y_m[k], rtol=0, atol=1e-9 * np.abs(ref.y_m).max())
        assert u == pytest.approx(ref.control_force_n[k], abs=1e-9 * np.abs(ref.control_force_n).max())


@pytest.mark.parametrize("damped", [True, False])
@pytest.mark.parametrize("method", ["exact", "newmark"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_grid_rows_equal_the_whole_grid(damping, scenario, method, damped):
    """Only the tip and the force evaluated (few rows: `grid_sums`, without E; many rows: E's
    real_product): the same numbers as the whole grid's columns; the bound covers every coordinate."""
    md = modal_analysis(build_model(n=50))
    sc = Scenario(scenario.kind, 30, scenario.force_n, scenario.frequency_hz)
    resp = closed_form_response(md, damping if damped else None, sc, sensor=49, actuator=49, F=300.0, T=6.0,
                                method=method, dt_s=1e-4)
    whole = resp.evaluate_grid(1e-3, 1001, velocities=False)
    for rows in ([49, 10], np.arange(40)):  # 3 output rows < grid_width(1001) = 32 ≤ 41
        tip = resp.evaluate_grid(1e-3, 1001, velocities=False, rows=rows)
        np.testing.assert_array_equal(tip.t_s, whole.t_s)
        np.testing.assert_allclose(tip.y_m, whole.y_m[:, rows], rtol=0, atol=1e-12 * np.abs(whole.y_m).max())
        np.testing.assert_allclose(tip.control_force_n, whole.control_force_n, rtol=0,
                                   atol=1e-12 * np.abs(whole.control_force_n).max())
        assert not tip.diverged and tip.v_m_s is None
    assert np.abs(whole.y_m).max() <= resp.bound_m(1.0) <= 2.0 * np.abs(whole.y_m).max()
    with_v = resp.evaluate_grid(1e-3, 11, rows=[49])
    np.testing.assert_allclose(with_v.v_m_s[:, 0], resp.evaluate_grid(1e-3, 11).v_m_s[:, 49], rtol=1e-12)


@pytest.mark.parametrize("method", ["exact", "newmark"])
def test_grid_tip_at_n_200_equals_the_whole_grid_and_matrix_exponential(damping, method):
    """The app's trace at N = 200 (collocated at the tip, most rates below NEGLIGIBLE within the run,
    7 samples in a second block of E): `grid_sums` against the whole grid and an exponential per
    entry (`evaluate`), the exact method against expm of the physical state."""
    from beamavc_core import design_pd

    md = modal_analysis(build_model(n=200))
    des = design_pd(md, sensor=199, actuator=199, mode=0, sigma_per_s=5.0)
    resp = closed_form_response(md, damping, Scenario(), sensor=199, actuator=199, F=des.F, T=des.T,
                                method=method)
    count = sim._BLOCK + 7
    whole = resp.evaluate_grid(1e-4, count, velocities=False)
    tip = resp.evaluate_grid(1e-4, count, velocities=False, rows=[199])
    np.testing.assert_allclose(tip.y_m[:, 0], whole.y_m[:, 199], rtol=0, atol=1e-12 * np.abs(whole.y_m).max())
    np.testing.assert_allclose(tip.control_force_n, whole.control_force_n, rtol=0,
                               atol=1e-12 * np.abs(whole.control_force_n).max())
    idx = np.array([0, 1, 3, 60, 1000, count - 1])
    one_by_one = resp.evaluate(1e-4 * idx)
    np.testing.assert_allclose(tip.y_m[idx, 0], one_by_one.y_m[:, 199], rtol=0, atol=1e-12 * np.abs(whole.y_m).max())
    if method == "exact":  # within expm's conditioning (both differ from it by 4e-7 of the peak)
        ref = augmented_expm_reference(md, damping, Scenario(), 199, 199, des.F, des.T, True, 1e-4 * idx)
        np.testing.assert_allclose(tip.y_m[idx, 0], ref[:, 199], rtol=0, atol=1e-6 * np.abs(ref).max())


def test_live_samples_equal_the_comparison_at_every_sample():
    """The cut-off sample from the quotient, corrected: the first k with Re(rate)·(k·dt) < log NEGLIGIBLE,
    also at the borderline (a rate at the limit for some k, ±1 ulp), for growing, 0, −inf and NaN rates."""
    rng = np.random.default_rng(8)
    for count in (1, 2, 11, 1001):
        dt = 10 ** rng.uniform(-6, 0, 40)
        k = rng.integers(1, count + 2, 40)
        border = sim._NEGLIGIBLE_LOG / (dt * k)
        for re in (-10 ** rng.uniform(-3, 8, 40), border, np.nextafter(border, 0), np.nextafter(border, -np.inf),
                   np.array([0.0, -0.0, 1.0, -np.inf, np.nan, -1e-310, np.inf])):
            for step in dt[:5]:
                with np.errstate(invalid="ignore"):
                    dead = np.outer(re, step * np.arange(count)) < sim._NEGLIGIBLE_LOG
                expected = np.where(dead.any(axis=1), np.argmax(dead, axis=1), count)
                np.testing.assert_array_equal(sim.live_samples(re + 1j, step, count), expected)


def test_grid_rows_stop_where_any_coordinate_diverges(paper5):
    """A diverging loop: the bound cannot prove the run stays within the beam's length, so the rows
    stop exactly where the whole grid stops (its largest coordinate, not theirs), with its message."""
    resp = closed_form_response(paper5, None, Scenario(), sensor=4, actuator=0, F=F5, T=T5, method="exact")
    whole = resp.evaluate_grid(1e-3, 20001, velocities=False)
    rows = resp.evaluate_grid(1e-3, 20001, velocities=False, rows=[0])
    assert whole.diverged and rows.diverged and rows.message == whole.message
    assert resp.bound_m(20.0) > paper5.model.beam.length_m
    np.testing.assert_array_equal(rows.t_s, whole.t_s)
    np.testing.assert_array_equal(rows.y_m[:, 0], whole.y_m[:, 0])
    assert np.abs(rows.y_m).max() < 0.99 * np.abs(whole.y_m).max()  # the root's row is not the largest


def test_bad_grid_rows(paper5, damping):
    resp = closed_form_response(paper5, damping, Scenario(), sensor=4, actuator=0, F=F5, T=T5)
    with pytest.raises(ParameterError, match=r"rows = \[5\] must be coordinates 0 … 4"):
        resp.evaluate_grid(1e-3, 10, rows=[5])


@pytest.mark.parametrize("method", ["exact", "newmark"])
def test_positions_leave_out_only_negligible_rates(damping, method):
    """At N = 50 most exact rates are below NEGLIGIBLE after a few ms (left out of a frame's product):
    the positions still equal `evaluate`, which keeps every rate."""
    md = modal_analysis(build_model(n=50))
    resp = closed_form_response(md, damping, Scenario("harmonic", 30, 1.0, 30.0), sensor=49, actuator=49, F=300.0,
                                T=6.0, method=method, dt_s=1e-4)
    times = np.array([0.0, 1e-3, 0.0123, 0.5, 0.9999])
    ref = resp.evaluate(times)
    at = resp.positions()
    for k, t in enumerate(times):
        y, u = at(t)
        np.testing.assert_allclose(y, ref.y_m[k], rtol=0, atol=1e-12 * np.abs(ref.y_m).max())
        assert u == pytest.approx(ref.control_force_n[k], abs=1e-12 * np.abs(ref.control_force_n).max())


@pytest.mark.parametrize("velocities", [True, False])
def test_outputs_equal_the_dense_complex_product(velocities):
    """_outputs' split products (real columns as real, in runs or scattered) against [Y; W; kuᵀ] Z."""
    rng = np.random.default_rng(3)
    n = 12
    V, w = rng.normal(size=(n, n)), rng.uniform(1.0, 9.0, n)
    Y, W = np.hstack([V / w, np.zeros((n, n))]), np.hstack([np.zeros((n, n)), V])
    ku = rng.normal(size=2 * n)
    Z = rng.normal(size=(2 * n, 9)) + 1j * rng.normal(size=(2 * n, 9))
    for real in ([], [0, 1, 2], [1, 4, 8], list(range(9))):
        Zk = Z.copy()
        Zk[:, real] = Zk[:, real].real
        dense = np.vstack([Y, W, ku[None]] if velocities else [Y, ku[None]]) @ Zk
        np.testing.assert_allclose(sim._outputs(Y, W, ku, velocities)(Zk), dense, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("bad", ["high", "low", "nan_y", "inf_u", "nan_v"])
def test_truncate_stops_at_the_first_bad_sample(bad):
    """Either sign beyond the limit, or a non-finite value anywhere, stops the result there."""
    t = np.arange(6.0)
    y, vel, u = np.zeros((6, 3)), np.zeros((6, 3)), np.zeros(6)
    kept = sim._truncate(t, y, vel, u, 1.0, "exact", True, None)
    assert not kept.diverged and kept.y_m.shape == (6, 3)
    {"high": lambda: y.__setitem__((3, 1), 1.5), "low": lambda: y.__setitem__((3, 2), -1.5),
     "nan_y": lambda: y.__setitem__((3, 0), np.nan), "inf_u": lambda: u.__setitem__(3, np.inf),
     "nan_v": lambda: vel.__setitem__((3, 1), np.nan)}[bad]()
    y[5, 0] = 2.0  # a later bad sample too
    cut = sim._truncate(t, y, vel, u, 1.0, "exact", True, 0.5)
    assert cut.diverged and cut.y_m.shape == (3, 3) and cut.t_s[-1] == 2.0 and "+0.5 1/s" in cut.message
