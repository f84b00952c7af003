"""Property-based: any input gives a result without NaN, or a clear BeamAVCError."""
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from beamavc_core import BeamAVCError, Rayleigh, build_model, closed_loop, design_pd, modal_analysis
from beamavc_core.scenario import Scenario
from beamavc_core.simulate import simulate

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(-3, 40), r=st.integers(-2, 42), q=st.integers(-2, 42), d=st.integers(-1, 5),
       sigma=numbers, omega=st.one_of(st.none(), numbers))
def test_design_and_loop_never_return_nan(n, r, q, d, sigma, omega):
    try:
        md = modal_analysis(build_model(n=n))
        des = design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
    except BeamAVCError as exc:
        assert str(exc)
        return
    assert math.isfinite(des.F) and math.isfinite(des.T)
    cl = closed_loop(md, Rayleigh(), sensor=r, actuator=q, F=des.F, T=des.T)
    assert np.all(np.isfinite(cl.poles)) and np.all(np.isfinite(cl.sigma_closed))
    assert np.min(np.abs(cl.poles_undamped - des.target)) <= 1e-6 * abs(des.target)


@settings(max_examples=40, deadline=None)
@given(F=st.floats(-1e4, 1e4), T=st.floats(-100, 100), alpha=st.floats(0, 5), beta=st.floats(0, 1e-4),
       kind=st.sampled_from(["release", "impulse", "step", "harmonic"]), freq=st.floats(0.5, 500),
       method=st.sampled_from(["exact", "newmark"]))
def test_simulation_finite_or_reported(F, T, alpha, beta, kind, freq, method):
    md = modal_analysis(build_model(n=4))
    try:
        scenario = Scenario(kind, None, 1.0, freq if kind == "harmonic" else None)
        res = simulate(md, Rayleigh(alpha, beta), scenario, sensor=3, actuator=0, F=F, T=T,
                       duration_s=2.0, dt_s=2e-3, method=method)
    except BeamAVCError as exc:
        assert "frequency_hz" in str(exc)
        return
    for arr in (res.y_m, res.v_m_s, res.control_force_n):
        assert np.all(np.isfinite(arr))
    assert res.diverged == (res.t_s.size < 1001)
    assert np.abs(res.y_m).max(initial=0) <= 0.5
