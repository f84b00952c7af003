"""Stability region in the (F, T) plane against closed_loop at sampled grid points."""
import numpy as np
import pytest

from beamavc_core import (ParameterError, build_model, closed_loop, default_ranges, design_pd,
                          modal_analysis, stability_region, state)
from beamavc_core.region import TARGET_RTOL


@pytest.mark.parametrize("n,r,q", [(5, 4, 0), (10, 9, 9), (10, 2, 7)])
def test_region_agrees_with_closed_loop(n, r, q, damping):
    md = modal_analysis(build_model(n=n))
    des = design_pd(md, sensor=r, actuator=q, mode=0, sigma_per_s=5.0)
    F_range, T_range = default_ranges(des)
    loop = dict(sensor=r, actuator=q, F_range=F_range, T_range=T_range, points=(21, 17))
    reg = stability_region(md, damping, **loop, mode=0, sigma_per_s=5.0)
    plain = stability_region(md, damping, **loop)
    np.testing.assert_allclose(plain.spectral_abscissa, reg.spectral_abscissa, rtol=1e-9, atol=1e-9)
    rng = np.random.default_rng(n + r + q)
    for i, j in zip(rng.integers(0, 21, 40), rng.integers(0, 17, 40)):
        cl = closed_loop(md, damping, sensor=r, actuator=q, F=reg.F_values[i], T=reg.T_values[j])
        assert reg.stable[i, j] == cl.stable
        assert reg.spectral_abscissa[i, j] == pytest.approx(cl.spectral_abscissa, rel=1e-8, abs=1e-8)
        assert reg.mode_decay_per_s[i, j] == pytest.approx(cl.sigma_closed[0], rel=1e-8, abs=1e-8)
        assert reg.meets_target[i, j] == (cl.sigma_closed[0] >= 5.0 * (1 - TARGET_RTOL))


def test_region_has_both_sides_and_the_design_meets_its_target(paper5, damping):
    des = design_pd(paper5, damping, sensor=4, actuator=0, mode=0, sigma_per_s=5.0, design_on="damped")
    reg = stability_region(paper5, damping, sensor=4, actuator=0, F_range=(0.0, 2 * des.F),
                           T_range=(0.0, 2 * des.T), points=(3, 3),
                           mode=0, sigma_per_s=5.0)
    assert reg.F_values[1] == pytest.approx(des.F) and reg.T_values[1] == pytest.approx(des.T)
    assert reg.meets_target[1, 1] and not reg.meets_target[0, 0]
    assert reg.stable[0, 0]  # no control: the damped beam
    big = stability_region(paper5, damping, sensor=4, actuator=0, F_range=(-1e4, 1e4), T_range=(-100.0, 100.0),
                           points=(15, 15))
    assert big.stable.any() and not big.stable.all()


def test_default_ranges_include_zero(paper5):
    des = design_pd(paper5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    (f0, f1), (t0, t1) = default_ranges(des)
    assert f0 == pytest.approx(-3 * abs(des.F)) and f1 == pytest.approx(3 * abs(des.F)) and t0 < 0 < t1


@pytest.mark.parametrize("kwargs,match", [
    (dict(F_range=(1.0, 1.0)), "F_range"), (dict(T_range=(0.0, float("inf"))), "T"),
    (dict(F_range=3.0), "F_range"), (dict(points=(1, 5)), "points"), (dict(points=(5, 10_000)), "points"),
    (dict(mode=0), "together"), (dict(sensor=5), "sensor"), (dict(progress="x"), "progress")])
def test_bad_region_inputs(paper5, kwargs, match):
    args = dict(sensor=4, actuator=0, F_range=(-1.0, 1.0), T_range=(-1.0, 1.0), points=(3, 3)) | kwargs
    with pytest.raises((ParameterError, TypeError), match=match):
        stability_region(paper5, None, **args)


@pytest.mark.parametrize("n,r,q", [(30, 29, 0), (30, 12, 12), (60, 59, 3)])
def test_region_abscissa_equals_dense_eigenvalues(n, r, q, damping):
    """The structured abscissa at sampled grid points against LAPACK on the dense loop matrix."""
    md = modal_analysis(build_model(n=n))
    des = design_pd(md, sensor=r, actuator=q, mode=0, sigma_per_s=5.0)
    F_range, T_range = default_ranges(des)
    reg = stability_region(md, damping, sensor=r, actuator=q, F_range=F_range, T_range=T_range, points=(15, 13))
    rng = np.random.default_rng(n + r)
    for i, j in zip(rng.integers(0, 15, 25), rng.integers(0, 13, 25)):
        lam = np.linalg.eigvals(state.closed_loop_matrix(md, damping, r, q, reg.F_values[i], reg.T_values[j]))
        floor = 1e3 * np.finfo(float).eps * np.abs(lam).max()  # LAPACK's own accuracy
        assert abs(reg.spectral_abscissa[i, j] - lam.real.max()) <= 1e-9 * abs(lam.real.max()) + floor
        assert reg.stable[i, j] == (lam.real.max() < 0)


def test_region_progress_may_cancel(paper5):
    class Cancelled(Exception):
        pass

    def stop(fraction):
        raise Cancelled

    with pytest.raises(Cancelled):
        stability_region(paper5, None, sensor=4, actuator=0, F_range=(-1.0, 1.0), T_range=(-1.0, 1.0), points=(5, 5),
                         progress=stop)
