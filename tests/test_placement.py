"""Placement map: every pair's design equals design_pd's, feasibility included; poles and peaks."""
import threading

import numpy as np
import pytest

from beamavc_core import (DesignError, ParameterError, Rayleigh, build_model, closed_loop, design_pd,
                          modal_analysis, placement, placement_map, secular, stability, state)
from beamavc_core.damping import modal_decay
from beamavc_core.scenario import Scenario
from beamavc_core.simulate import simulate

# (N, mode, σ, Ω as a multiple of ω_d or None): each has feasible and infeasible pairs but the first
CASES = [(10, 0, 5.0, None), (10, 0, 500.0, None), (10, 1, 5.0, 1.7), (10, 2, 5000.0, None),
         (10, 3, 500.0, None), (20, 1, 500.0, None), (20, 0, 5.0, 1.7), (20, 3, 5000.0, None)]


@pytest.mark.parametrize("n,d,sigma,om", CASES)
@pytest.mark.parametrize("design_on", ["undamped", "damped"])
def test_map_agrees_with_design_pd_pair_by_pair(n, d, sigma, om, design_on, damping):
    md = modal_analysis(build_model(n=n))
    omega = None if om is None else om * md.omega_rad_s[d]
    pm = placement_map(md, damping, mode=d, sigma_per_s=sigma, omega_rad_s=omega, design_on=design_on)
    for r in range(n):
        for q in range(n):
            try:
                des = design_pd(md, damping, sensor=r, actuator=q, mode=d, sigma_per_s=sigma,
                                omega_rad_s=omega, design_on=design_on)
            except DesignError:
                assert not pm.feasible[r, q] and pm.F[r, q] == 0 and pm.spectral_abscissa[r, q] == 0
                continue
            assert pm.feasible[r, q]
            assert pm.F[r, q] == pytest.approx(des.F, rel=1e-9, abs=1e-12)
            assert pm.T[r, q] == pytest.approx(des.T, rel=1e-9, abs=1e-12)
            assert pm.residue[r, q] == pytest.approx(des.residue, rel=1e-12)
    np.testing.assert_array_equal(pm.F, pm.F.T)
    np.testing.assert_array_equal(pm.feasible, pm.feasible.T)


def test_map_has_infeasible_cells_in_the_cases():
    md = modal_analysis(build_model(n=10))
    assert not placement_map(md, None, mode=1, sigma_per_s=5.0, omega_rad_s=1.7 * md.omega_rad_s[1]).feasible.all()


def test_node_case_is_infeasible_as_design_pd():
    """N = 68, r = q = 33 (element 34) on a node of mode 3: design_pd raises, the map says no."""
    md = modal_analysis(build_model(n=68))
    with pytest.raises(DesignError):
        design_pd(md, sensor=33, actuator=33, mode=2, sigma_per_s=5.0)
    pm = placement_map(md, Rayleigh(), mode=2, sigma_per_s=5.0)
    assert not pm.feasible[33, 33]
    for r, q in [(67, 0), (33, 67), (10, 50)]:
        design_pd(md, sensor=r, actuator=q, mode=2, sigma_per_s=5.0)
        assert pm.feasible[r, q]


@pytest.mark.parametrize("n", [5, 12])
def test_spectral_abscissa_is_the_closed_loops(n, damping):
    md = modal_analysis(build_model(n=n))
    pm = placement_map(md, damping, mode=0, sigma_per_s=5.0)
    for r, q in [(n - 1, 0), (0, n - 1), (2, 2), (n - 1, n - 1)]:
        cl = closed_loop(md, damping, sensor=r, actuator=q, F=pm.F[r, q], T=pm.T[r, q])
        assert pm.spectral_abscissa[r, q] == pytest.approx(cl.spectral_abscissa, rel=1e-8, abs=1e-8)
        assert pm.stable[r, q] == cl.stable


def test_peak_control_force_matches_simulation(paper5, damping):
    pm = placement_map(paper5, damping, mode=0, sigma_per_s=5.0, scenario=Scenario(), duration_s=0.2, dt_s=1e-3)
    for r, q in [(4, 0), (0, 4), (3, 3)]:
        res = simulate(paper5, damping, Scenario(), sensor=r, actuator=q, F=pm.F[r, q], T=pm.T[r, q], duration_s=0.2,
                       dt_s=1e-3, method="exact")
        assert pm.peak_control_force_n[r, q] == pytest.approx(np.abs(res.control_force_n).max(), rel=1e-7)
    assert placement_map(paper5, damping, mode=0, sigma_per_s=5.0).peak_control_force_n is None


def test_progress_and_workers(paper5):
    seen = []
    a = placement_map(paper5, None, mode=0, sigma_per_s=5.0, progress=seen.append, workers=1)
    b = placement_map(paper5, None, mode=0, sigma_per_s=5.0, workers=3)
    assert seen and seen[-1] == 1.0 and seen == sorted(seen)
    np.testing.assert_array_equal(a.spectral_abscissa, b.spectral_abscissa)


@pytest.mark.parametrize("kwargs,match", [
    (dict(mode=5), "mode"), (dict(sigma_per_s=0.0), "sigma_per_s"), (dict(design_on="both"), "design_on"),
    (dict(omega_rad_s=float("nan")), "omega_rad_s"), (dict(scenario=Scenario("step")), "free vibration"),
    (dict(scenario="release"), "scenario"), (dict(progress=3), "progress"), (dict(workers=0), "workers")])
def test_bad_map_inputs(paper5, kwargs, match):
    args = dict(mode=0, sigma_per_s=5.0) | kwargs
    with pytest.raises((ParameterError, TypeError), match=match):
        placement_map(paper5, None, **args)


@pytest.mark.parametrize("n", [8, 30])
def test_structured_map_equals_one_by_one_designs(n, damping):
    """Every pair's map abscissa against design_pd + closed_loop made one pair at a time (N = 8
    and 30), and against LAPACK on the dense matrix (the map's solver is not LAPACK's)."""
    md = modal_analysis(build_model(n=n))
    pm = placement_map(md, damping, mode=0, sigma_per_s=5.0)
    rng = np.random.default_rng(n)
    pairs = ([(r, q) for r in range(n) for q in range(n)] if n <= 8
             else list(zip(rng.integers(0, n, 60), rng.integers(0, n, 60))))
    for r, q in pairs:
        des = design_pd(md, sensor=int(r), actuator=int(q), mode=0, sigma_per_s=5.0)
        assert pm.feasible[r, q]
        cl = closed_loop(md, damping, sensor=int(r), actuator=int(q), F=des.F, T=des.T)
        assert pm.spectral_abscissa[r, q] == pytest.approx(cl.spectral_abscissa, rel=1e-9, abs=1e-9)
        lam = np.linalg.eigvals(state.closed_loop_matrix(md, damping, int(r), int(q), des.F, des.T))
        scale = np.finfo(float).eps * np.abs(lam).max()
        assert abs(pm.spectral_abscissa[r, q] - lam.real.max()) <= 1e-9 * abs(lam.real.max()) + 1e3 * scale


def test_progress_may_cancel_a_map_promptly():
    """An exception from progress stops the map: queued batches are dropped, no worker lives on."""
    md = modal_analysis(build_model(n=40))
    calls = []

    class Cancelled(Exception):
        pass

    def progress(fraction):
        calls.append(fraction)
        raise Cancelled("cancelled")

    before = {t.ident for t in threading.enumerate()}
    with pytest.raises(Cancelled, match="cancelled"):
        placement_map(md, Rayleigh(), mode=0, sigma_per_s=5.0, progress=progress, workers=2)
    assert len(calls) == 1
    left = [t for t in threading.enumerate() if t.ident not in before and t.is_alive()]
    assert not left, left


@pytest.mark.parametrize("n", [20, 30])
def test_warm_started_map_equals_one_by_one_designs(n, damping, monkeypatch):
    """The loops AbscissaPlan leaves unsettled (large gains near the clamp) by warm-started chains,
    forced at small N (and AbscissaPlan's own completion of them off): the map equals the LAPACK
    path's, and cells near the clamp equal design_pd + closed_loop one pair at a time and a dense
    solve of the physical-size matrix."""
    md = modal_analysis(build_model(n=n))
    monkeypatch.setattr(secular, "LINES", 0)  # no counts right of a line (`AbscissaPlan._right_of_line`)
    monkeypatch.setattr(secular, "COMPLETE_SWEEPS", 0)
    before = secular.FALLBACKS
    ref = placement_map(md, damping, mode=0, sigma_per_s=5.0)
    dense_ref = secular.FALLBACKS - before
    monkeypatch.setattr(placement, "WARM_MIN_N", 0)
    before = secular.FALLBACKS
    pm = placement_map(md, damping, mode=0, sigma_per_s=5.0)
    dense_warm = secular.FALLBACKS - before
    assert dense_ref > placement.WARM_CHAINS and dense_warm < dense_ref  # the chains did the work
    np.testing.assert_array_equal(pm.feasible, ref.feasible)
    np.testing.assert_array_equal(pm.stable, ref.stable)
    np.testing.assert_allclose(pm.spectral_abscissa, ref.spectral_abscissa, rtol=1e-9, atol=1e-9)
    shared = placement_map(md, damping, mode=0, sigma_per_s=5.0, workers=3)  # chains shared out
    np.testing.assert_array_equal(shared.spectral_abscissa, pm.spectral_abscissa)
    for r, q in [(0, q) for q in range(n)] + [(1, n - 1), (n - 1, 1)]:
        des = design_pd(md, sensor=r, actuator=q, mode=0, sigma_per_s=5.0)
        cl = closed_loop(md, damping, sensor=r, actuator=q, F=des.F, T=des.T)
        assert pm.spectral_abscissa[r, q] == pytest.approx(cl.spectral_abscissa, rel=1e-9, abs=1e-9)
        assert pm.stable[r, q] == cl.stable
        lam = np.linalg.eigvals(state.closed_loop_matrix(md, damping, r, q, des.F, des.T))
        scale = np.finfo(float).eps * np.abs(lam).max()
        assert abs(pm.spectral_abscissa[r, q] - lam.real.max()) <= 1e-9 * abs(lam.real.max()) + 1e3 * scale


@pytest.mark.parametrize("n", [8, 30])
def test_completed_cells_equal_one_by_one_designs(n, damping, monkeypatch):
    """The loops whose local roots AbscissaPlan cannot settle (large gains near the clamp) get all
    2N roots by its completion (the counts right of a line off): every such cell equals design_pd
    + closed_loop made one pair at a time and a dense solve, and LAPACK solved fewer loops than
    there were such cells."""
    monkeypatch.setattr(secular, "LINES", 0)
    md = modal_analysis(build_model(n=n))
    V, w = md.shapes, md.omega_rad_s
    before = secular.FALLBACKS
    pm = placement_map(md, damping, mode=0, sigma_per_s=5.0)
    dense = secular.FALLBACKS - before
    r, q = np.triu_indices(n)
    plan = secular.AbscissaPlan(w, modal_decay(w, damping))
    _, _, ok = plan.abscissa(V[r] * V[q], pm.F[r, q], pm.T[r, q], complete=False)
    hard = list(zip(r[~ok], q[~ok]))
    assert len(hard) > dense
    for r, q in hard:
        des = design_pd(md, sensor=int(r), actuator=int(q), mode=0, sigma_per_s=5.0)
        cl = closed_loop(md, damping, sensor=int(r), actuator=int(q), F=des.F, T=des.T)
        assert pm.spectral_abscissa[r, q] == pytest.approx(cl.spectral_abscissa, rel=1e-9, abs=1e-9)
        assert pm.stable[r, q] == cl.stable
        lam = np.linalg.eigvals(state.closed_loop_matrix(md, damping, int(r), int(q), des.F, des.T))
        scale = np.finfo(float).eps * np.abs(lam).max()
        assert abs(pm.spectral_abscissa[r, q] - lam.real.max()) <= 1e-9 * abs(lam.real.max()) + 1e3 * scale


@pytest.mark.parametrize("n", [8, 30])
@pytest.mark.parametrize("d,sigma", [(0, 5.0), (1, 50.0), (0, 500.0)])
def test_map_abscissa_equals_lapack_cell_by_cell(n, d, sigma):
    """Every feasible cell's spectral abscissa and stability verdict equal those of LAPACK's poles
    of the same loop, whichever way AbscissaPlan certified it (σ = 500/s: loops whose Newton starts
    land twice on one pole, `AbscissaPlan._right_of_line`)."""
    md = modal_analysis(build_model(n=n))
    V, w = md.shapes, md.omega_rad_s
    pm = placement_map(md, Rayleigh(), mode=d, sigma_per_s=sigma)
    r, q = np.nonzero(pm.feasible)
    kk = placement.feedback_rows(V, w, r, pm.F[r, q], pm.T[r, q])
    lam = np.linalg.eigvals(placement.loop_stack(state.open_loop_matrix(md, Rayleigh()), V, q, kk))
    ref = lam.real.max(axis=1)
    tol = 1e-9 * np.abs(ref) + 1e3 * np.finfo(float).eps * np.abs(lam).max(axis=1)
    assert np.all(np.abs(pm.spectral_abscissa[r, q] - ref) <= tol)
    np.testing.assert_array_equal(pm.stable[r, q], ~np.any(stability.growing(lam), axis=1))
