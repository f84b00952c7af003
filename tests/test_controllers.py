"""Velocity feedback and PPF against theory: passivity, the filter's equation, the static limit."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from beamavc_core import Beam, ParameterError, Rayleigh, Scenario
from beamavc_core.compare import compare_controllers, default_controllers
from beamavc_core.controllers import (
    best_gain,
    controller_loop,
    controller_response,
    dvf,
    gain_bounds,
    ppf,
    tuned,
)
from beamavc_core.modal import modal_analysis
from beamavc_core.model import build_model
from beamavc_core.plant import beam_plant

MODES5 = modal_analysis(build_model(Beam(), 5))


@pytest.mark.parametrize("point", [0, 9, 19])
def test_collocated_dvf_never_destabilises_the_undamped_beam(point):
    """Energy only leaves through u = −g ẏ_r at r = q: no mode's decay below 0, any g > 0."""
    plant = beam_plant(Beam(), 5)
    for g in np.geomspace(1e-3, 1e5, 17):
        loop = controller_loop(plant.modes, None, controller=dvf(g), sensor=point, actuator=point)
        assert np.all(loop.sigma >= -1e-9 * np.abs(loop.mode_poles))
        assert np.all(loop.poles.real <= 1e-9 * np.abs(loop.poles))


def _ppf_characteristic(modes, damping, c, r, q, s):
    """1 − g G_f(s) H_rq(s), G_f = ω_f² / (s² + 2ζ_f ω_f s + ω_f²): zero at every loop pole."""
    sig = damping.sigma(modes.omega_rad_s)
    H = np.sum(modes.residue(r, q) / (s[:, None] ** 2 + 2 * sig * s[:, None] + modes.omega_rad_s ** 2), axis=1)
    wf, zf = c.filter_omega_rad_s, c.filter_damping
    Gf = wf ** 2 / (s ** 2 + 2 * zf * wf * s + wf ** 2)
    return 1.0 - c.gain * Gf * H, None


@pytest.mark.parametrize("r, q", [(4, 4), (4, 0), (2, 3)])
def test_ppf_poles_solve_the_loop_equation(r, q):
    c = ppf(800.0, float(MODES5.omega_rad_s[0]), 0.2)
    loop = controller_loop(MODES5, Rayleigh(), controller=c, sensor=r, actuator=q)
    s = loop.poles
    chi, _ = _ppf_characteristic(MODES5, Rayleigh(), c, r, q, s)
    h = 1e-6 * np.abs(s)
    dchi = (_ppf_characteristic(MODES5, Rayleigh(), c, r, q, s + h)[0]
            - _ppf_characteristic(MODES5, Rayleigh(), c, r, q, s - h)[0]) / (2 * h)
    assert np.all(np.abs(chi / dchi) <= 1e-9 * np.abs(s))  # Newton's distance to the root
    assert loop.poles.size == 2 * 5 + 2


def test_ppf_filter_pole_pair_where_asked():
    for zf in (0.05, 0.3, 0.9):
        c = ppf(0.0, 400.0, zf)
        loop = controller_loop(MODES5, Rayleigh(), controller=c, sensor=4, actuator=4)
        assert loop.filter_pole == pytest.approx(complex(-zf * 400.0, 400.0 * np.sqrt(1 - zf ** 2)), rel=1e-12)


def test_ppf_static_limit_is_one_over_static_receptance():
    """Collocated PPF: u = g y_r at DC; stable below g = 1/H_rr(0), a real pole past 0 above."""
    h0 = float(np.sum(MODES5.residue(4, 4) / MODES5.omega_rad_s ** 2))
    below = controller_loop(MODES5, Rayleigh(), controller=ppf(0.99 / h0, 300.0, 0.3), sensor=4, actuator=4)
    above = controller_loop(MODES5, Rayleigh(), controller=ppf(1.01 / h0, 300.0, 0.3), sensor=4, actuator=4)
    assert below.stable and not above.stable
    grow = above.poles[above.poles.real > 0]
    assert grow.size == 1 and grow[0].imag == 0.0


def test_ppf_response_against_an_ode_solver():
    """e^{A dt} on [z, η, η̇] against RK45 on the physical equations M ÿ + C ẏ + K y = e_q g η."""
    modes = modal_analysis(build_model(Beam(), 3))
    c, r, q = ppf(500.0, float(modes.omega_rad_s[0]), 0.25), 2, 1
    res = controller_response(modes, Rayleigh(), Scenario("release"), controller=c, sensor=r, actuator=q,
                              duration_s=0.05, dt_s=1e-4)
    M, K = modes.model.M, modes.model.K
    C = Rayleigh().matrix(modes.model)
    Minv = np.linalg.inv(M)
    y0, _ = Scenario("release").initial_state(modes)

    def rhs(_, x):
        y, v, eta, deta = x[:3], x[3:6], x[6], x[7]
        f = np.zeros(3)
        f[q] = c.gain * eta
        wf, zf = c.filter_omega_rad_s, c.filter_damping
        return np.concatenate([v, Minv @ (f - C @ v - K @ y), [deta, wf ** 2 * (y[r] - eta) - 2 * zf * wf * deta]])
    sol = solve_ivp(rhs, (0, 0.05), np.concatenate([y0, np.zeros(3), [y0[r], 0.0]]), t_eval=res.t_s,
                    rtol=1e-11, atol=1e-14, method="DOP853")
    assert np.max(np.abs(sol.y[:3].T - res.y_m)) < 1e-7 * np.max(np.abs(y0))
    assert np.max(np.abs(c.gain * sol.y[6] - res.control_force_n)) < 1e-6 * np.max(np.abs(res.control_force_n))


@pytest.mark.parametrize("kind, r, q", [("dvf", 4, 4), ("ppf", 4, 4), ("dvf", 1, 2)])
def test_gain_rule_is_a_stable_local_maximum(kind, r, q):
    """(1, 2): the bounded search meets unstable gains (it once warned on their infinite score)."""
    c = tuned(MODES5, Rayleigh(), kind=kind, sensor=r, actuator=q, mode=0)
    lo, hi = gain_bounds(MODES5, kind=kind, sensor=r, actuator=q, mode=0)
    assert lo <= c.gain <= hi
    at = controller_loop(MODES5, Rayleigh(), controller=c, sensor=r, actuator=q)
    assert at.stable
    for f in (0.97, 1.03):
        other = type(c)(c.kind, gain=min(max(c.gain * f, lo), hi), filter_omega_rad_s=c.filter_omega_rad_s,
                        filter_damping=c.filter_damping)
        near = controller_loop(MODES5, Rayleigh(), controller=other, sensor=r, actuator=q)
        assert near.target_sigma(0) <= at.target_sigma(0) * (1 + 1e-6) or not near.stable


def test_comparison_table_on_both_plants():
    cs = default_controllers(MODES5, Rayleigh(), sensor=4, actuator=4, mode=0, sigma_per_s=5.0,
                             design_on="damped")
    rows = compare_controllers(MODES5, Rayleigh(), controllers=cs, sensor=4, actuator=4, duration_s=0.2)
    assert [(r.plant, r.controller.kind) for r in rows] == [
        (p, k) for p in ("model", "beam") for k in ("pd", "dvf", "ppf")]
    pd_model = rows[0]
    assert pd_model.target_sigma == pytest.approx(5.0, rel=1e-6)  # placed in the damped loop
    # collocated DVF damps the real beam too (passivity), whatever model it was tuned on
    assert rows[4].stable and rows[4].target_sigma > 0
    for row in rows:
        assert np.isfinite(row.peak_force_n) and row.peak_force_n > 0


def test_controller_input_is_checked():
    with pytest.raises(ParameterError, match="controller"):
        dvf(1.0).__class__("lqr")
    with pytest.raises(ParameterError, match="filter_damping"):
        ppf(1.0, 100.0, -0.1)
    with pytest.raises(ParameterError, match="harmonic"):
        controller_response(MODES5, Rayleigh(), Scenario("harmonic", frequency_hz=10.0), controller=ppf(1.0, 100.0),
                            sensor=4, actuator=4, duration_s=0.01, dt_s=1e-4)


def test_gain_rule_bad_input_is_named():
    with pytest.raises(ParameterError, match="gain"):
        dvf(float("nan"))
    with pytest.raises(ParameterError, match="low"):
        best_gain(MODES5, Rayleigh(), template=dvf(1.0), sensor=4, actuator=4, mode=0, low=10.0, high=1.0)
    with pytest.raises(ParameterError, match="mode"):
        tuned(MODES5, Rayleigh(), kind="dvf", sensor=4, actuator=4, mode=5)
    with pytest.raises(ParameterError, match="controller"):
        tuned(MODES5, Rayleigh(), kind="pd", sensor=4, actuator=4, mode=0)


def test_ppf_tuned_on_the_paper_model_is_statically_unstable_on_the_beam():
    """The rule's gain is half the model's tip stiffness 1/H(0); the beam is softer than that
    (Euler–Bernoulli: H(0) = L³/3EI), so g H_beam(0) > 1 and a real pole crosses s = 0."""
    c = tuned(MODES5, Rayleigh(), kind="ppf", sensor=4, actuator=4, mode=0)
    h_beam = Beam().length_m ** 3 / (3 * Beam().bending_stiffness_n_m2)
    assert c.gain * h_beam > 1.0
    plant = beam_plant(Beam(), 5)
    loop = controller_loop(plant.modes, Rayleigh(), controller=c, sensor=19, actuator=19)
    grow = loop.poles[loop.poles.real > 0]
    assert grow.size == 1 and grow[0].imag == 0.0
