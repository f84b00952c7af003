"""simulate.coordinates: a state in the loop's eigen-coordinates in O(N²), against a dense solve."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
import scipy.linalg as sla

import beamavc_core as core
from beamavc_core.state import closed_loop_matrix, feedback_vectors, loop_eigensystem

simulate = importlib.import_module("beamavc_core.simulate")  # the package exports a function of that name


@pytest.mark.parametrize("n", [6, 40, 200])
@pytest.mark.parametrize("damped", [True, False])
def test_coordinates_equal_a_dense_solve_without_lapack_fallback(n, damped, monkeypatch):
    """Random placements and gains, the open loop and the collocated tip (whose overdamped high modes
    cluster at −1/β): X ξ = z solved by np.linalg.solve; no case needs the LU fallback."""
    rng = np.random.default_rng(n)
    modes = core.modal_analysis(core.build_model(core.Beam(), n))
    damping = core.Rayleigh() if damped else None
    cases = [(n - 1, n - 1, 0.0, 0.0), (n - 1, n - 1, 30.0, 2.0)] + [
        (int(rng.integers(n)), int(rng.integers(n)), float(rng.normal() * 10 ** rng.uniform(-1, 3)),
         float(rng.normal() * 10 ** rng.uniform(-2, 2))) for _ in range(6)]
    for r, q, F, T in cases:
        eig = loop_eigensystem(modes, damping, r, q, F, T)
        _, k = feedback_vectors(modes, r, q, F, T)
        z = rng.normal(size=2 * n)
        reference = np.linalg.solve(eig.X, z.astype(complex))
        with monkeypatch.context() as m:
            m.setattr(type(eig), "coordinates", lambda self, z: pytest.fail("LU fallback used"))
            xi = simulate.coordinates(eig, modes, damping, k, z)
        np.testing.assert_allclose(xi, reference, rtol=0, atol=1e-10 * np.abs(reference).max())


def test_coordinates_fall_back_to_lu_when_the_check_fails(monkeypatch):
    """No result fits a tolerance of 0: LU takes over (and gives the dense solve's answer)."""
    modes = core.modal_analysis(core.build_model(core.Beam(), 8))
    eig = loop_eigensystem(modes, core.Rayleigh(), 7, 7, 30.0, 2.0)
    _, k = feedback_vectors(modes, 7, 7, 30.0, 2.0)
    z = np.arange(16.0)
    calls, lu = [], type(eig).coordinates
    monkeypatch.setattr(type(eig), "coordinates", lambda self, z: calls.append(z) or lu(self, z))
    monkeypatch.setattr(simulate, "COORDINATE_TOL", 0.0)
    np.testing.assert_allclose(simulate.coordinates(eig, modes, core.Rayleigh(), k, z),
                               np.linalg.solve(eig.X, z.astype(complex)), rtol=1e-12, atol=1e-12)
    assert len(calls) == 1


@pytest.mark.parametrize("damped", [True, False])
def test_coordinates_of_a_lapack_eigensystem_and_a_complex_state(damped, monkeypatch):
    """LAPACK's layout (conjugate pairs side by side, real roots between them, not in runs) and a
    complex z: the same answer as a dense solve, without the LU fallback."""
    n = 60
    rng = np.random.default_rng(7)
    modes = core.modal_analysis(core.build_model(core.Beam(), n))
    damping = core.Rayleigh() if damped else None
    for r, q, F, T in [(n - 1, n - 1, 30.0, 2.0), (10, 45, -20.0, 0.5), (3, 3, 200.0, 8.0)]:
        eig = core.state.Eigensystem(*sla.eig(closed_loop_matrix(modes, damping, r, q, F, T)))
        _, k = feedback_vectors(modes, r, q, F, T)
        z = rng.normal(size=2 * n) + 1j * rng.normal(size=2 * n)
        reference = np.linalg.solve(eig.X, z)
        with monkeypatch.context() as m:
            m.setattr(type(eig), "coordinates", lambda self, z: pytest.fail("LU fallback used"))
            xi = simulate.coordinates(eig, modes, damping, k, z)
        np.testing.assert_allclose(xi, reference, rtol=0, atol=1e-10 * np.abs(reference).max())
