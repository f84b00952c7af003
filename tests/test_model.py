"""M, K, G of eqs. 7–8 and the statics, against the paper and hand-derived references."""
import numpy as np
import pytest

from beamavc_core import (build_model, euler_bernoulli_tip_deflection_m, self_weight_deflection,
                          tip_force_deflection)


@pytest.mark.parametrize("n", [1, 2, 5, 10, 50, 200])
@pytest.mark.parametrize("stiffness", ["paper", "consistent"])
def test_mass_and_stiffness_symmetric_positive_definite(n, stiffness):
    m = build_model(n=n, stiffness=stiffness)
    for A in (m.M, m.K):
        np.testing.assert_array_equal(A, A.T)
        assert np.linalg.eigvalsh(A).min() > 0


def test_stiffness_band_matches_eq7(beam):
    m = build_model(beam, 10)
    k = m.joint_stiffness_n_m_per_rad / m.element_length_m ** 2
    assert k == pytest.approx(3 * beam.bending_stiffness_n_m2 / m.element_length_m ** 3)
    K = m.K / k
    assert K[0, 0] == pytest.approx(6) and K[-1, -1] == pytest.approx(1)
    np.testing.assert_allclose(K[4, 2:7], [1, -4, 6, -4, 1], atol=1e-12)
    assert np.count_nonzero(np.abs(K[0]) > 1e-12) == 3  # banded: 6, -4, 1


def test_mass_matrix_is_the_kinetic_energy_of_eq4(beam):
    """½ẏᵀMẏ equals eq. 4's T summed element by element for random velocities."""
    n = 7
    m = build_model(beam, n)
    dl, dm = m.element_length_m, m.element_mass_kg
    J = dm * (dl ** 2 + beam.height_m ** 2) / 12
    rng = np.random.default_rng(1)
    for _ in range(5):
        yd = rng.normal(size=n)
        ext = np.concatenate([[0.0], yd])
        Yd = (ext[1:] + ext[:-1]) / 2
        dd = (ext[1:] - ext[:-1]) / dl
        T = np.sum(0.5 * dm * Yd ** 2 + 0.5 * J * dd ** 2)
        assert 0.5 * yd @ m.M @ yd == pytest.approx(T, rel=1e-12)


def test_gravity_vector_carries_the_weight_not_held_by_the_clamp(beam):
    m = build_model(beam, 10)
    dm_g = m.element_mass_kg * beam.gravity_m_s2
    assert m.G.sum() == pytest.approx((10 - 0.5) * dm_g)
    assert m.G[-1] == pytest.approx(dm_g / 2)


def unit_load_tip_deflection(model, nodal_loads):
    """Tip deflection by the unit-load method on the chain of rigid links (independent)."""
    n, dl = model.n, model.element_length_m
    kd = model.joint_stiffness_n_m_per_rad
    y = 0.0
    for j in range(n):  # joint j sits at j·ΔL (j = 0 is the clamp)
        moment = sum(nodal_loads[i] * (i + 1 - j) * dl for i in range(j, n))
        y += moment / kd * (n - j) * dl
    return y


@pytest.mark.parametrize("n", [1, 3, 10, 40])
@pytest.mark.parametrize("stiffness", ["paper", "consistent"])
def test_tip_force_deflection_equals_unit_load_method(n, stiffness):
    m = build_model(n=n, stiffness=stiffness)
    loads = np.zeros(n)
    loads[-1] = 9.81
    assert tip_force_deflection(m, 9.81)[-1] == pytest.approx(unit_load_tip_deflection(m, loads), rel=1e-10)


@pytest.mark.parametrize("n", [1, 3, 10, 40])
def test_self_weight_deflection_equals_unit_load_method(n):
    m = build_model(n=n)
    assert self_weight_deflection(m)[-1] == pytest.approx(unit_load_tip_deflection(m, -m.G), rel=1e-10)
    assert np.all(np.diff(self_weight_deflection(m)) < 0)  # sags monotonically


def test_consistent_statics_converge_to_euler_bernoulli(beam):
    """Consistent K_δ = EI/ΔL: tip deflection = PL³/3EI·(1 + 1/N)(1 + 1/2N) → PL³/3EI."""
    eb = 9.81 * beam.length_m ** 3 / (3 * beam.bending_stiffness_n_m2)
    assert euler_bernoulli_tip_deflection_m(beam, 9.81) == pytest.approx(eb, rel=1e-14)
    errors = []
    for n in (10, 50, 200):
        y = tip_force_deflection(build_model(beam, n, "consistent"), 9.81)[-1]
        assert y == pytest.approx(eb * (1 + 1 / n) * (1 + 0.5 / n), rel=1e-7)
        errors.append(abs(y / eb - 1))
    assert errors[0] > errors[1] > errors[2] and errors[2] < 0.008
    q = beam.density_kg_m3 * beam.area_m2 * beam.gravity_m_s2
    sw = self_weight_deflection(build_model(beam, 200, "consistent"))[-1]
    assert sw == pytest.approx(-q * beam.length_m ** 4 / (8 * beam.bending_stiffness_n_m2), rel=0.011)
    assert euler_bernoulli_tip_deflection_m(beam, self_weight=True) == pytest.approx(
        -q * beam.length_m ** 4 / (8 * beam.bending_stiffness_n_m2), rel=1e-14)


def test_beam_derived_values(beam):
    assert beam.second_moment_m4 == pytest.approx(0.04 * 0.005 ** 3 / 12)
    assert beam.mass_kg == pytest.approx(7800 * 0.04 * 0.005 * 0.5)
    assert beam.element_length_m(10) == pytest.approx(0.05)
    assert beam.element_mass_kg(10) == pytest.approx(beam.mass_kg / 10)
    assert beam.joint_stiffness_n_m_per_rad(10, "consistent") * 3 == pytest.approx(
        beam.joint_stiffness_n_m_per_rad(10, "paper"))
