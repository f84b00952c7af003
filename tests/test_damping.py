"""Rayleigh damping: modal ratios, the paper's quoted values, fitting."""
import numpy as np
import pytest

from beamavc_core import ParameterError, Rayleigh, build_model, modal_analysis


def test_modal_damping_matrix_is_diagonal_two_sigma(damping):
    md = modal_analysis(build_model(n=12))
    Cm = md.shapes.T @ damping.matrix(md.model) @ md.shapes
    two_sigma = 2 * damping.sigma(md.omega_rad_s)
    np.testing.assert_allclose(Cm, np.diag(two_sigma), atol=1e-8 * two_sigma.max())
    np.testing.assert_allclose(damping.xi(md.omega_rad_s) * md.omega_rad_s, damping.sigma(md.omega_rad_s))


def test_paper_values_section5(paper5, damping):
    """Paper: ξ of the first mode ≈ 0.004, its σ ≈ 0.6 (0.55 computed)."""
    assert damping.xi(paper5.omega_rad_s[0]) == pytest.approx(0.004, abs=0.0005)
    assert damping.sigma(paper5.omega_rad_s[0]) == pytest.approx(0.55, abs=0.01)


def test_fit_round_trip():
    r = Rayleigh(0.3, 2e-5)
    fit = Rayleigh.fit(20.0, float(r.xi_at_hz(20.0)), 400.0, float(r.xi_at_hz(400.0)))
    assert fit.alpha_per_s == pytest.approx(0.3) and fit.beta_s == pytest.approx(2e-5)


@pytest.mark.parametrize("args", [(10, 0.01, 10, 0.02), (10, 0.5, 1000, 0.0001), (-1, 0.01, 10, 0.01),
                                  (10, float("nan"), 100, 0.01)])
def test_fit_rejects_impossible_pairs(args):
    with pytest.raises(ParameterError):
        Rayleigh.fit(*args)


@pytest.mark.parametrize("alpha,beta", [(-0.1, 0), (0, -1e-5), (float("inf"), 0)])
def test_negative_or_infinite_damping_rejected(alpha, beta):
    with pytest.raises(ParameterError, match="alpha|beta"):
        Rayleigh(alpha, beta)
