"""Loop delay: exact design, poles on the exact characteristic equation, critical delay, simulation."""
import numpy as np
import pytest
import scipy.optimize as so

from beamavc_core import Beam, ParameterError, Rayleigh, Scenario
from beamavc_core.closed_loop import closed_loop
from beamavc_core.delay import (
    delay_margin,
    delayed_poles,
    design_pd_delayed,
    relative_residual,
    simulate_delayed,
)
from beamavc_core.design import design_pd
from beamavc_core.modal import modal_analysis
from beamavc_core.model import build_model
from beamavc_core.plant import beam_plant
from beamavc_core.simulate import simulate
from beamavc_core.state import (
    feedback_vectors,
    force_input,
    open_loop_matrix,
    output_maps,
    state_from_physical,
)

MODES5 = modal_analysis(build_model(Beam(), 5))


def test_zero_delay_design_is_the_cramer_solution():
    ref = design_pd(MODES5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    d = design_pd_delayed(MODES5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0, delay_s=0.0)
    assert d.F == pytest.approx(ref.F, rel=1e-10) and d.T == pytest.approx(ref.T, rel=1e-10)


@pytest.mark.parametrize("tau", [1e-4, 1e-3, 3e-3])
@pytest.mark.parametrize("design_on, damping", [("undamped", None), ("damped", Rayleigh())])
def test_delayed_design_places_the_pole(tau, design_on, damping):
    d = design_pd_delayed(MODES5, Rayleigh(), sensor=4, actuator=0, mode=0, sigma_per_s=5.0,
                          delay_s=tau, design_on=design_on)
    assert d.residual < 1e-12
    poles = delayed_poles(MODES5, damping, sensor=4, actuator=0, F=d.F, T=d.T, delay_s=tau)
    assert poles.converged
    assert np.min(np.abs(poles.poles - d.target)) < 1e-8 * abs(d.target)


@pytest.mark.parametrize("tau", [0.0, 2e-4, 2e-3, 8e-3, 2e-2, 5e-2])
def test_delayed_poles_satisfy_the_exact_equation(tau):
    plant = beam_plant(Beam(), 5)
    kw = {"sensor": plant.coordinate(4), "actuator": plant.coordinate(4), "F": 30.0, "T": 4.0, "delay_s": tau}
    p = delayed_poles(plant.modes, Rayleigh(), **kw)
    assert p.converged and p.poles.size == 6
    # recomputed independently of the stored residual
    assert np.max(relative_residual(plant.modes, Rayleigh(), s=p.poles, **kw)) < 1e-8


def test_zero_delay_poles_are_the_loop_eigenvalues():
    """Newton on χ at τ = 0 against the eigenvalues of the closed-loop state matrix."""
    p = delayed_poles(MODES5, Rayleigh(), sensor=4, actuator=0, F=66.8, T=20.7, delay_s=0.0, count=5)
    ref = closed_loop(MODES5, Rayleigh(), sensor=4, actuator=0, F=66.8, T=20.7).damped.mode_poles
    for z in ref:
        assert np.min(np.abs(p.poles - z)) < 1e-9 * abs(z)


def _abscissa(modes, r, q, F, T, tau):
    return delayed_poles(modes, Rayleigh(), sensor=r, actuator=q, F=F, T=T, delay_s=tau).spectral_abscissa


@pytest.mark.parametrize("plant_kind", ["model", "beam"])
def test_critical_delay_matches_a_direct_scan(plant_kind):
    """Collocated tip velocity feedback: the first τ of a direct scan with a pole in the RHP."""
    modes, r = (MODES5, 4) if plant_kind == "model" else (beam_plant(Beam(), 5).modes, 19)
    F, T = 0.0, 5.0
    dm = delay_margin(modes, Rayleigh(), sensor=r, actuator=r, F=F, T=T)
    assert dm.stable_at_delay and np.isfinite(dm.critical_delay_s) and dm.lower_delay_s == 0.0
    taus = np.linspace(0.0, 1.5 * dm.critical_delay_s, 31)
    ab = np.array([_abscissa(modes, r, r, F, T, t) for t in taus])
    first = int(np.argmax(ab > 0))
    assert first > 0 and np.all(ab[:first] < 0)
    tau_scan = so.brentq(lambda t: _abscissa(modes, r, r, F, T, t), taus[first - 1], taus[first], xtol=1e-12)
    assert tau_scan == pytest.approx(dm.critical_delay_s, rel=1e-6)


def test_unstable_design_has_zero_critical_delay():
    dm = delay_margin(MODES5, Rayleigh(), sensor=4, actuator=0, F=66.8, T=20.7)
    assert not dm.stable_at_delay and dm.critical_delay_s == 0.0


def _trapezoid_reference(modes, damping, scenario, r, q, F, T, lag, steps, h):
    """The trapezoidal rule on ż = A0 z + b u(t), u_i = kᵀ z_{i−lag}, in scaled modal coordinates."""
    A0 = open_loop_matrix(modes, damping)
    b, k = feedback_vectors(modes, r, q, F, T)
    y0, v0 = scenario.initial_state(modes)
    z = [state_from_physical(modes, y0, v0)]
    eye = np.eye(A0.shape[0])
    left, right = eye - h / 2 * A0, eye + h / 2 * A0
    u = lambda i: k @ z[max(i - lag, 0)]
    for i in range(steps):
        z.append(np.linalg.solve(left, right @ z[i] + h / 2 * b * (u(i) + u(i + 1))))
    Y, _ = output_maps(modes)
    return np.array(z) @ Y.T


def _forced_reference(modes, damping, scenario, r, q, F, T, lag, steps, h):
    """The trapezoidal rule on ż = A0 z + b u + f p(t), u_i = kᵀ z at t_i − lag·h (lag need not be
    whole: linear between the neighbouring steps; the initial state before t = 0), one step at a time."""
    A0 = open_loop_matrix(modes, damping)
    b, k = feedback_vectors(modes, r, q, F, T)
    f = force_input(modes, scenario.force_vector(modes))
    p = scenario.force_at(h * np.arange(steps + 1))
    y0, v0 = scenario.initial_state(modes)
    z = [state_from_physical(modes, y0, v0)]
    eye = np.eye(A0.shape[0])
    left, right = eye - h / 2 * A0, eye + h / 2 * A0
    m, frac = int(np.floor(lag)), lag - np.floor(lag)
    u = lambda i: (1 - frac) * (k @ z[max(i - m, 0)]) + frac * (k @ z[max(i - m - 1, 0)])  # noqa: E731
    for i in range(steps):
        z.append(np.linalg.solve(left, right @ z[i] + h / 2 * b * (u(i) + u(i + 1)) + h / 2 * f * (p[i] + p[i + 1])))
    Y, W = output_maps(modes)
    return np.array(z) @ Y.T, np.array(z) @ W.T, np.array([u(i) for i in range(steps + 1)])


@pytest.mark.parametrize("lag, every, kind", [(3.0, 1, "step"), (7.4, 10, "harmonic"), (400.0, 1, "release"),
                                              (0.5e3 + 0.25, 20, "impulse")])
def test_delayed_simulation_in_blocks_matches_step_by_step(lag, every, kind):
    """Blocks of steps (delays shorter and longer than a block, fractional delays, forcing) and
    every k-th step: the one-step-at-a-time trapezoidal rule's y, ẏ and u at those steps."""
    h, steps = 1e-4, 3000
    sc = Scenario(kind, frequency_hz=23.0) if kind == "harmonic" else Scenario(kind)
    res = simulate_delayed(MODES5, Rayleigh(), sc, sensor=4, actuator=1, F=40.0, T=2.0, delay_s=lag * h,
                           duration_s=steps * h, dt_s=h, every=every)
    y, vel, u = (a[::every] for a in _forced_reference(MODES5, Rayleigh(), sc, 4, 1, 40.0, 2.0, lag, steps, h))
    assert res.t_s == pytest.approx(h * np.arange(0, steps + 1, every), abs=1e-15) and not res.diverged
    for got, ref in ((res.y_m, y), (res.v_m_s, vel), (res.control_force_n, u)):
        assert got.shape == ref.shape and np.max(np.abs(got - ref)) < 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize("lag", [1, 7, 30])
def test_delayed_simulation_matches_a_stepped_reference(lag):
    h, steps = 1e-4, 2000
    sc = Scenario("release")
    res = simulate_delayed(MODES5, Rayleigh(), sc, sensor=4, actuator=4, F=10.0, T=3.0,
                           delay_s=lag * h, duration_s=steps * h, dt_s=h)
    ref = _trapezoid_reference(MODES5, Rayleigh(), sc, 4, 4, 10.0, 3.0, lag, steps, h)
    assert np.max(np.abs(res.y_m - ref)) < 1e-9 * np.max(np.abs(ref))
    assert res.control_force_n[0] == pytest.approx(-10.0 * res.y_m[0, 4])


def test_zero_delay_simulation_is_the_undelayed_loop():
    kw = {"sensor": 4, "actuator": 0, "F": 20.0, "T": 5.0, "duration_s": 0.1, "dt_s": 1e-4}
    a = simulate_delayed(MODES5, Rayleigh(), Scenario("release"), delay_s=0.0, **kw)
    b = simulate(MODES5, Rayleigh(), Scenario("release"), method="newmark", **kw)
    assert np.allclose(a.y_m, b.y_m, rtol=0, atol=1e-12 * np.abs(b.y_m).max())


def test_fractional_delay_is_between_its_neighbours_and_bad_input_is_named():
    kw = {"sensor": 4, "actuator": 4, "F": 10.0, "T": 3.0, "duration_s": 0.05, "dt_s": 1e-4}
    lo, mid, hi = (simulate_delayed(MODES5, Rayleigh(), Scenario("release"), delay_s=t, **kw).y_m[:, 4]
                   for t in (5e-4, 5.5e-4, 6e-4))
    assert np.max(np.abs(mid - (lo + hi) / 2)) < 0.05 * np.max(np.abs(lo - hi)) + 1e-12
    with pytest.raises(ParameterError, match="delay_s"):
        simulate_delayed(MODES5, Rayleigh(), Scenario("release"), delay_s=5e-5, **kw)
    with pytest.raises(ParameterError, match="delay_s"):
        design_pd_delayed(MODES5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0, delay_s=-1e-3)


def test_delayed_design_is_stable_between_its_crossings():
    """Section 5's pair designed for τ = 1 ms: unstable without the delay, stable at it; the
    stable interval's ends from the crossing formula match a scan of the rightmost pole."""
    d = design_pd_delayed(MODES5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0, delay_s=1e-3)
    dm = delay_margin(MODES5, Rayleigh(), sensor=4, actuator=0, F=d.F, T=d.T, delay_s=1e-3)
    assert dm.stable_at_delay and 0.0 < dm.lower_delay_s < 1e-3 < dm.critical_delay_s
    for edge in (dm.lower_delay_s, dm.critical_delay_s):
        inside = _abscissa(MODES5, 4, 0, d.F, d.T, edge + (1e-3 - edge) * 1e-3)
        outside = _abscissa(MODES5, 4, 0, d.F, d.T, edge - (1e-3 - edge) * 1e-3)
        assert inside < 0 < outside


def test_delay_bad_input_is_named():
    with pytest.raises(ParameterError, match="delay_s"):
        delayed_poles(MODES5, Rayleigh(), sensor=4, actuator=0, F=1.0, T=1.0, delay_s=float("nan"))
    with pytest.raises(ParameterError, match="pade_order"):
        delayed_poles(MODES5, Rayleigh(), sensor=4, actuator=0, F=1.0, T=1.0, delay_s=1e-3, pade_order=0)
    with pytest.raises(ParameterError, match="sensor"):
        delay_margin(MODES5, Rayleigh(), sensor=5, actuator=0, F=1.0, T=1.0)


@pytest.mark.parametrize("share", [0.8, 1.2])
def test_delayed_simulation_grows_at_the_rightmost_poles_rate(share):
    """Below the critical delay the response decays, above it grows, at Re of the rightmost
    root of χ (the envelope's slope over the second second; Newmark at dt = 1e-4 s)."""
    kw = {"sensor": 4, "actuator": 4, "F": 0.0, "T": 5.0}
    h = 1e-4
    tau = round(share * delay_margin(MODES5, Rayleigh(), **kw).critical_delay_s / h) * h
    lead = delayed_poles(MODES5, Rayleigh(), delay_s=tau, **kw).poles[0]
    res = simulate_delayed(MODES5, Rayleigh(), Scenario("release"), delay_s=tau, duration_s=2.0, dt_s=h, **kw)
    y, t = res.y_m[:, 4], res.t_s
    w = int(2 * np.pi / lead.imag / h)
    starts = range(y.size // 2, y.size - w, w)
    slope = np.polyfit([t[i] for i in starts], np.log([np.abs(y[i:i + w]).max() for i in starts]), 1)[0]
    assert np.sign(slope) == np.sign(lead.real)
    assert slope == pytest.approx(lead.real, rel=0.05)
