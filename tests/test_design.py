"""Partial pole placement (eqs. 23–25): poles land where asked; the paper's Section 5."""
import numpy as np
import pytest

from beamavc_core import (Beam, DesignError, ParameterError, build_model, closed_loop, design_pd,
                          modal_analysis)
from beamavc_core.design import solve_gains
from beamavc_core.receptance import receptance

from .conftest import loop_matrices, physical_state_matrix
from .reference import (PAPER_SECTION5_F, PAPER_SECTION5_SIGMA_PER_S, PAPER_SECTION5_T, REGRESSION_RTOL,
                        REGRESSION_SECTION5_DAMPED_T, REGRESSION_SECTION5_UNDAMPED_F, SECTION5_F_ABS, SECTION5_T_ABS)

CASES = [(5, 4, 0, 0, 5.0, None), (5, 4, 4, 1, 40.0, None), (10, 9, 0, 0, 3.0, 160.0),
         (10, 2, 7, 2, 20.0, None), (30, 29, 29, 0, 50.0, None), (50, 49, 10, 1, 10.0, None),
         (200, 199, 0, 0, 5.0, None)]


def eq28_poles(md, damping, r, q, F, T):
    K, C = loop_matrices(md.model, damping, r, q, F, T)
    return np.linalg.eigvals(physical_state_matrix(md.model, K, C))


@pytest.mark.parametrize("n,r,q,d,sigma,omega", CASES)
@pytest.mark.parametrize("design_on", ["undamped", "damped"])
def test_placed_pole_lands_where_asked(n, r, q, d, sigma, omega, design_on, damping):
    md = modal_analysis(build_model(n=n))
    damp = damping if design_on == "damped" else None
    des = design_pd(md, damping, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega,
                    design_on=design_on)
    cl = closed_loop(md, damp, sensor=r, actuator=q, F=des.F, T=des.T)
    mu = des.target
    assert mu == complex(-sigma, omega if omega else md.omega_rad_s[d])
    assert np.min(np.abs(cl.poles - mu)) <= 1e-8 * abs(mu)
    assert np.min(np.abs(cl.poles - np.conj(mu))) <= 1e-8 * abs(mu)
    assert cl.damped.mode_poles[d] == pytest.approx(mu, rel=1e-8)  # and it is mode d's pole
    if n <= 50:  # an independent check in physical coordinates (ill-conditioned beyond)
        assert np.min(np.abs(eq28_poles(md, damp, r, q, des.F, des.T) - mu)) <= 1e-7 * abs(mu)


SECTION5 = dict(sensor=4, actuator=0, mode=0, sigma_per_s=PAPER_SECTION5_SIGMA_PER_S)  # r = 5, q = 1, mode 1


def test_section5_T_is_the_papers_with_the_undamped_design(paper5):
    """The paper's T = 20.7 (N = 5, r = 5, q = 1, σ = 5) is the design against the undamped
    receptance, as the paper says; that design's F is not the paper's (F is sensitive to Ω)."""
    und = design_pd(paper5, **SECTION5)
    assert und.T == pytest.approx(PAPER_SECTION5_T, abs=SECTION5_T_ABS)
    assert und.F == pytest.approx(REGRESSION_SECTION5_UNDAMPED_F, rel=REGRESSION_RTOL)  # regression value
    assert und.single_mode_T == pytest.approx(2 * PAPER_SECTION5_SIGMA_PER_S / paper5.residue(4, 0)[0])


def test_section5_F_is_the_papers_with_the_damped_design(paper5, damping):
    """The paper's F = 66.8 is matched by the design against the damped receptance (66.89);
    that design's T is not the paper's."""
    dam = design_pd(paper5, damping, **SECTION5, design_on="damped")
    assert dam.F == pytest.approx(PAPER_SECTION5_F, abs=SECTION5_F_ABS)
    assert dam.T == pytest.approx(REGRESSION_SECTION5_DAMPED_T, rel=REGRESSION_RTOL)  # regression value


def test_paper_printed_sign_of_T_misses_the_target(paper5):
    """Eq. 25 as printed (T with the opposite sign) does not place μ: the correction matters."""
    mu = complex(-5.0, paper5.omega_rad_s[0])
    F, T = solve_gains(receptance(paper5, None, sensor=4, actuator=0, s=mu), mu)
    cl = closed_loop(paper5, None, sensor=4, actuator=0, F=F.real, T=-T.real)
    assert np.min(np.abs(cl.poles - mu)) > 1.0


def test_single_mode_formula_is_exact_for_one_element():
    md = modal_analysis(build_model(n=1))
    des = design_pd(md, sensor=0, actuator=0, mode=0, sigma_per_s=7.0, omega_rad_s=300.0)
    assert des.F == pytest.approx(des.single_mode_F, rel=1e-12)
    assert des.T == pytest.approx(des.single_mode_T, rel=1e-12)


def test_actuator_at_a_node_is_refused_in_words():
    """N = 68: coordinate 34 lies on a node of mode 3; the formula would drag mode 2 onto μ."""
    md = modal_analysis(build_model(n=68))
    assert abs(md.residue(33, 33)[2]) < 1e-8
    with pytest.raises(DesignError, match=r"mode 3 cannot be moved.*node of mode 3.*drag mode 2"):
        design_pd(md, sensor=33, actuator=33, mode=2, sigma_per_s=5.0)


@pytest.mark.parametrize("kwargs,match", [
    (dict(sigma_per_s=0.0), "sigma_per_s"), (dict(sigma_per_s=-5.0), "sigma_per_s"),
    (dict(sigma_per_s=float("nan")), "sigma_per_s"), (dict(omega_rad_s=0.0), "omega_rad_s"),
    (dict(omega_rad_s=-3.0), "omega_rad_s"), (dict(sensor=5), "sensor = 5 .*elements 1 to 5"),
    (dict(actuator=-1), "actuator"), (dict(mode=7), "mode"), (dict(sensor=1.5), "sensor")])
def test_bad_design_inputs(paper5, kwargs, match):
    args = dict(sensor=4, actuator=0, mode=0, sigma_per_s=5.0) | kwargs
    with pytest.raises((ParameterError, TypeError), match=match):
        design_pd(paper5, **args)


def test_design_on_other_beam_geometry():
    md = modal_analysis(build_model(Beam(length_m=1.2, height_m=0.01, youngs_modulus_pa=70e9,
                                         density_kg_m3=2700), 8))
    des = design_pd(md, sensor=7, actuator=3, mode=0, sigma_per_s=2.0)
    cl = closed_loop(md, None, sensor=7, actuator=3, F=des.F, T=des.T)
    assert np.min(np.abs(cl.poles - des.target)) <= 1e-8 * abs(des.target)
