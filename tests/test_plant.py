"""The real beam (FE, Hermite cubics) against Euler–Bernoulli theory and a dense FE solve."""
import numpy as np
import pytest

from beamavc_core import (
    Beam,
    ParameterError,
    ParameterTypeError,
    Rayleigh,
    Scenario,
    build_model,
    closed_loop,
    modal_analysis,
)
from beamavc_core.design import design_pd
from beamavc_core.fe_beam import fe_beam, fe_convergence, fe_modes
from beamavc_core.judge import beam_stability_map, compare_plants
from beamavc_core.modal import euler_bernoulli_frequencies_hz
from beamavc_core.plant import BEAM_MIN_ELEMENTS, beam_plant, model_plant, plant_for
from beamavc_core.receptance import receptance
from beamavc_core.simulate import simulate
from beamavc_core.statics import euler_bernoulli_tip_deflection_m

from .conftest import dense_fe_poles


@pytest.mark.parametrize("n", [1, 5, 50, 200])
def test_beam_frequencies_match_euler_bernoulli(n):
    plant = beam_plant(Beam(), n)
    eb = euler_bernoulli_frequencies_hz(Beam(), 10)
    rel = plant.modes.f_hz[:10] / eb - 1.0
    assert plant.modes.model.fe_elements >= BEAM_MIN_ELEMENTS
    assert np.max(np.abs(rel[:5])) < 1e-6
    assert np.max(np.abs(rel)) < 5e-6


def test_convergence_is_fourth_order():
    """Hermite cubics: the frequency error falls like h⁴ (ratio 16 per halving)."""
    err = fe_convergence(Beam(), (20, 40, 80), 10)
    assert np.all(err[:, 1:] > 0)  # consistent mass, conforming elements: from above
    ratio = err[:-1, 2:] / err[1:, 2:]
    assert np.all((ratio > 14) & (ratio < 17))


def test_fe_shapes_orthonormal_and_static_tip():
    fe = fe_beam(Beam(), 40)
    omega, phi = fe_modes(fe, 10)
    assert np.allclose(phi.T @ fe.M @ phi, np.eye(10), atol=1e-10)
    assert np.allclose(phi.T @ fe.K @ phi, np.diag(omega ** 2), rtol=1e-9, atol=1e-6 * omega[-1] ** 2)
    # Hermite cubics are exact for a tip load: w = P L³ / 3EI
    p = np.zeros(fe.M.shape[0])
    p[fe.deflection_dof(40)] = 9.81
    tip = np.linalg.solve(fe.K, p)[fe.deflection_dof(40)]
    assert tip == pytest.approx(euler_bernoulli_tip_deflection_m(Beam(), 9.81), rel=1e-10)


def test_plant_points_are_the_models_coordinates():
    modes = modal_analysis(build_model(Beam(), 7))
    plant = beam_plant(Beam(), 7)
    x_beam = plant.modes.model.positions_m
    for i in range(7):
        assert x_beam[plant.coordinate(i)] == pytest.approx(modes.model.positions_m[i], rel=1e-12)
    V = plant.modes.shapes
    assert np.allclose(V.T @ plant.modes.model.M @ V, np.eye(plant.modes.n), atol=1e-10)
    assert model_plant(modes).coordinate(3) == 3
    assert plant_for(modes, plant="beam").modes is plant.modes
    with pytest.raises(ParameterError, match="sensor"):
        plant.coordinate(7)


def test_release_from_tip_load_matches_euler_bernoulli():
    plant = beam_plant(Beam(), 5)
    y0, _ = plant.scenario(Scenario("release")).initial_state(plant.modes)
    assert y0[-1] == pytest.approx(euler_bernoulli_tip_deflection_m(Beam(), 9.81), rel=1e-5)


@pytest.mark.parametrize("F, T", [(66.8, 20.7), (0.0, 0.0), (-300.0, 5.0)])
def test_closed_loop_poles_match_dense_fe_solve(F, T):
    """The reduced plant's PD loop (modes 1–10) against the full 240-DOF FE system."""
    plant = beam_plant(Beam(), 5)
    model = plant.modes.model
    per = model.fe_elements // model.n
    r, q = plant.coordinate(4), plant.coordinate(0)
    cl = closed_loop(plant.modes, Rayleigh(), sensor=r, actuator=q, F=F, T=T)
    ref = dense_fe_poles(fe_beam(Beam(), model.fe_elements), Rayleigh(), (r + 1) * per, (q + 1) * per, F, T)
    for pole in cl.damped.mode_poles[:10]:
        assert np.min(np.abs(ref - pole)) < 1e-6 * abs(pole)


def test_retained_modes_converged():
    """Doubling the retained modes moves no closed-loop decay of modes 1–10 by 1e-5 1/s."""
    coarse, fine = beam_plant(Beam(), 5), beam_plant(Beam(), 5, min_modes=40)
    a = closed_loop(coarse.modes, Rayleigh(), sensor=coarse.coordinate(4), actuator=coarse.coordinate(0),
                    F=66.8, T=20.7)
    b = closed_loop(fine.modes, Rayleigh(), sensor=fine.coordinate(4), actuator=fine.coordinate(0), F=66.8, T=20.7)
    assert np.max(np.abs(a.sigma_closed[:10] - b.sigma_closed[:10])) < 1e-5


def test_paper_design_on_the_beam():
    """Section 5's design: mode 1 placed at σ = 5 on the model; on the beam mode 2 grows."""
    modes = modal_analysis(build_model(Beam(), 5))
    d = design_pd(modes, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    cmp = compare_plants(modes, Rayleigh(), sensor=4, actuator=0, F=d.F, T=d.T)
    # independent reference for the frequency gap: Euler–Bernoulli's f₁
    eb1 = euler_bernoulli_frequencies_hz(Beam(), 1)[0]
    assert cmp.f1_ratio == pytest.approx(modes.f_hz[0] / eb1, rel=1e-6)
    assert not cmp.beam_loop.stable and 1 in cmp.beam_loop.unstable_modes
    # regression values (this code, 2026-12-14): the placed pole lands at σ ≈ 3.70 on the beam
    assert -cmp.placed_pole_beam.real == pytest.approx(3.699, abs=2e-3)
    # and the beam loop's poles are the closed loop's eigenvalues: χ(s) = 1 + R(s) H_rq(s) = 0
    plant = beam_plant(Beam(), 5)
    s = cmp.placed_pole_beam
    h = receptance(plant.modes, damping=Rayleigh(), sensor=plant.coordinate(4), actuator=plant.coordinate(0), s=s)
    assert abs(1.0 + (d.F + d.T * s) * h) < 1e-8


def test_beam_simulation_avc_on_and_off():
    plant = beam_plant(Beam(), 5)
    sc = plant.scenario(Scenario("release"))
    kw = {"sensor": plant.coordinate(4), "actuator": plant.coordinate(4), "F": 0.0, "T": 2.0,
              "duration_s": 0.5, "dt_s": 1e-4}
    on = simulate(plant.modes, Rayleigh(), sc, avc=True, **kw)
    off = simulate(plant.modes, Rayleigh(), sc, avc=False, **kw)
    tip_on, tip_off = plant.at_design_coordinates(on.y_m)[:, -1], plant.at_design_coordinates(off.y_m)[:, -1]
    assert tip_on[0] == pytest.approx(tip_off[0])
    assert np.max(np.abs(tip_on[-500:])) < 0.5 * np.max(np.abs(tip_off[-500:]))


def test_stability_map_shape_and_paper_cell():
    m = beam_stability_map(Beam(), Rayleigh(), n_values=[1, 5], stiffness=("paper",))
    assert m.feasible.shape == (1, 2) and m.feasible.all()
    assert m.stable_beam[0, 0] and not m.stable_beam[0, 1]
    assert m.f1_ratio[0, 1] == pytest.approx(
        modal_analysis(build_model(Beam(), 5)).f_hz[0] / euler_bernoulli_frequencies_hz(Beam(), 1)[0], rel=1e-6)


def test_paper_stiffness_gap_at_n200():
    """The paper's chain at N = 200 against the beam (whose f₁ is Euler–Bernoulli's)."""
    modes = modal_analysis(build_model(Beam(), 200))
    plant = beam_plant(Beam(), 200)
    eb1 = euler_bernoulli_frequencies_hz(Beam(), 1)[0]
    assert plant.modes.f_hz[0] == pytest.approx(eb1, rel=1e-7)
    assert modes.f_hz[0] / plant.modes.f_hz[0] == pytest.approx(1.7234, abs=5e-5)  # regression value (issue 10)


def test_bad_input_is_named():
    with pytest.raises(ParameterError, match="n = 0"):
        beam_plant(Beam(), 0)
    with pytest.raises(ParameterTypeError, match="beam"):
        beam_plant("steel", 5)
    with pytest.raises(ParameterTypeError, match="modes"):
        compare_plants("modes", Rayleigh(), sensor=0, actuator=0, F=1.0, T=1.0)
    with pytest.raises(ParameterError, match="actuator_fraction"):
        beam_stability_map(Beam(), Rayleigh(), n_values=[5], actuator_fraction=0.0)
    with pytest.raises(ParameterError, match="elements"):
        fe_beam(Beam(), 401)
    with pytest.raises(ParameterError, match="joint stiffness"):
        _ = beam_plant(Beam(), 5).modes.model.joint_stiffness_n_m_per_rad


def test_mesh_converged_for_the_closed_loop():
    """Doubling the FE elements (120 → 240) moves the closed-loop decay of modes 1–10 by less
    than 1e-5 of itself (modes 1–2: 1e-5 1/s) and their frequencies by less than 1e-5."""
    coarse, fine = beam_plant(Beam(), 5), beam_plant(Beam(), 5, min_elements=240)
    assert fine.modes.model.fe_elements == 240
    kw = {"sensor": coarse.coordinate(4), "actuator": coarse.coordinate(0), "F": 66.8, "T": 20.7}
    a = closed_loop(coarse.modes, Rayleigh(), **kw)
    b = closed_loop(fine.modes, Rayleigh(), **kw)
    assert np.all(np.abs(a.sigma_closed[:10] - b.sigma_closed[:10]) < 1e-5 * (np.abs(b.sigma_closed[:10]) + 1))
    assert np.max(np.abs(a.omega_closed_rad_s[:10] / b.omega_closed_rad_s[:10] - 1)) < 1e-5
