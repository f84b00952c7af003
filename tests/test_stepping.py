"""Saturated Newmark stepping (O(N) per step in modal coordinates) against an independent
reference: Newmark written out in physical coordinates, M ÿ + C ẏ + K y = p + u e_q, with the
force held at the limit on steps whose linear force would exceed it."""
import numpy as np
import pytest
import scipy.linalg as sla

from beamavc_core import ParameterError, Rayleigh, Scenario, build_model, modal_analysis, simulate
from beamavc_core.simulate import newmark_stepping

from .conftest import loop_matrices


def physical_newmark(md, damping, scenario, r, q, F, T, steps, h, limit):
    """Average-acceleration Newmark (β = 1/4, γ = 1/2) in y, ẏ, ÿ; linear step first, then
    the step again with u = ±limit where |u| > limit. Returns (y (steps + 1, N), u)."""
    m = md.model
    M, K = m.M, m.K
    Kc, Cc = loop_matrices(m, damping, r, q, F, T)
    C = np.zeros_like(K) if damping is None else damping.matrix(m)
    c0, c1 = 4.0 / h ** 2, 2.0 / h
    closed, opened = sla.lu_factor(Kc + c1 * Cc + c0 * M), sla.lu_factor(K + c1 * C + c0 * M)
    p = scenario.force_vector(md)
    ft = scenario.force_at(h * np.arange(steps + 1))
    e = np.zeros(md.n)
    e[q] = 1.0
    y, v = scenario.initial_state(md)
    u = float(np.clip(-(F * y[r] + T * v[r]), -limit, limit))
    a = np.linalg.solve(M, ft[0] * p - C @ v - K @ y + u * e)
    ys, us = [y], [u]
    for i in range(1, steps + 1):
        rhs = ft[i] * p + M @ (c0 * y + 2 * c1 * v + a)
        y1 = sla.lu_solve(closed, rhs + Cc @ (c1 * y + v))
        v1 = c1 * (y1 - y) - v
        u = -(F * y1[r] + T * v1[r])
        if abs(u) > limit:
            u = float(np.clip(u, -limit, limit))
            y1 = sla.lu_solve(opened, rhs + C @ (c1 * y + v) + u * e)
            v1 = c1 * (y1 - y) - v
        a = c0 * (y1 - y) - 2 * c1 * v - a
        y, v = y1, v1
        ys.append(y)
        us.append(u)
    return np.array(ys), np.array(us)


@pytest.mark.parametrize("n,scenario,limit", [(5, Scenario(), 2.0), (5, Scenario("step", 2, 3.0), 0.5),
                                              (12, Scenario("harmonic", None, 1.0, 30.0), 0.05),
                                              (30, Scenario("impulse", 10, 0.01), 0.3)])
def test_saturated_stepping_equals_physical_newmark(n, scenario, limit):
    md = modal_analysis(build_model(n=n))
    damping = Rayleigh()
    F, T = 66.8, 20.7
    res = newmark_stepping(md, damping, scenario, sensor=n - 1, actuator=0, F=F, T=T, duration_s=0.1,
                           dt_s=1e-4, force_limit_n=limit)
    ref_y, ref_u = physical_newmark(md, damping, scenario, n - 1, 0, F, T, 1000, 1e-4, limit)
    assert not res.diverged and res.y_m.shape == ref_y.shape
    assert np.any(np.abs(ref_u) >= limit) and np.abs(res.control_force_n).max() <= limit
    np.testing.assert_allclose(res.y_m, ref_y, atol=1e-8 * np.abs(ref_y).max())
    np.testing.assert_allclose(res.control_force_n, ref_u, atol=1e-8 * limit)


def test_unsaturated_stepping_equals_the_closed_form_at_n50():
    """Without a limit the loop is linear: Newmark's closed form (eigen-coordinates) is exact."""
    md = modal_analysis(build_model(n=50))
    kw = dict(sensor=49, actuator=0, F=66.8, T=20.7, duration_s=0.05, dt_s=1e-4)
    a = simulate(md, Rayleigh(), Scenario(), **kw, method="newmark")
    b = newmark_stepping(md, Rayleigh(), Scenario(), **kw)
    np.testing.assert_allclose(b.y_m, a.y_m, atol=1e-9 * np.abs(a.y_m).max())


def test_diverging_saturated_run_stops_at_the_beam_length():
    md = modal_analysis(build_model(n=5))
    res = newmark_stepping(md, None, Scenario(), sensor=4, actuator=0, F=-5e5, T=0.0, duration_s=5.0,
                           dt_s=1e-4, force_limit_n=1e6)
    assert res.diverged and "grows without bound" in res.message
    assert np.all(np.isfinite(res.y_m)) and np.abs(res.y_m).max() <= 0.5 and res.t_s[-1] < 5.0


def test_cost_estimate_refuses_the_issue_run():
    """Issue 8: 2×10⁷ saturated steps were allowed (~17 min; the sample cap allows them at N = 1)."""
    md = modal_analysis(build_model(n=1))
    with pytest.raises(ParameterError, match=r"Newmark steps at N = 1 would take about \d+ s \(allowed: 10 s\)"):
        newmark_stepping(md, Rayleigh(), Scenario(), sensor=0, actuator=0, F=66.8, T=20.7, duration_s=199.0,
                         dt_s=1e-5, force_limit_n=1.0)
