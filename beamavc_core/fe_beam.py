"""The real beam: a clamped–free Euler–Bernoulli finite-element model.

Hermite cubic elements with the consistent mass matrix; degrees of freedom
[w_1, θ_1, …, w_E, θ_E] (deflection [m] and slope [rad]) at the nodes x_j = j·L/E,
node 0 being the clamp (w_0 = θ_0 = 0). No rotary inertia and no shear: Euler–Bernoulli
theory, which the model converges to like h⁴ in frequency.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from . import _validate as v
from .beam import Beam
from .defaults import BEAM_MIN_ELEMENTS, MAX_FE_ELEMENTS
from .modal import euler_bernoulli_frequencies_hz


@dataclass(frozen=True, eq=False)
class FEBeam:
    """M [kg, kg m, kg m²], K [N/m, N, N m] and the gravity load G [N, N m] of the
    horizontal beam (consistent nodal loads), 2E × 2E, read-only."""

    beam: Beam
    elements: int
    M: np.ndarray
    K: np.ndarray
    G: np.ndarray

    @property
    def positions_m(self) -> np.ndarray:
        """x of nodes 1..E [m]."""
        return self.beam.length_m / self.elements * np.arange(1, self.elements + 1)

    def deflection_dof(self, node: int) -> int:
        """The DOF index of the deflection w at node 1..E."""
        return 2 * (v.integer("node", node, 1, self.elements) - 1)


def element_matrices(beam: Beam, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(K_e, M_e) of one Hermite cubic element of the given length."""
    h = length_m
    ei, m = beam.bending_stiffness_n_m2, beam.density_kg_m3 * beam.area_m2
    Ke = ei / h ** 3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                                 [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    Me = m * h / 420.0 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                   [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    return Ke, Me


def fe_beam(beam: Beam | None = None, elements: int = BEAM_MIN_ELEMENTS) -> FEBeam:
    """Assemble the clamped FE beam of `elements` equal elements."""
    beam = Beam() if beam is None else beam
    if not isinstance(beam, Beam):
        raise v.ParameterTypeError(f"beam must be a Beam, got {type(beam).__name__}")
    e = v.integer("elements", elements, 1, MAX_FE_ELEMENTS)
    h = beam.length_m / e
    Ke, Me = element_matrices(beam, h)
    size = 2 * (e + 1)
    K, M = np.zeros((size, size)), np.zeros((size, size))
    q = beam.density_kg_m3 * beam.area_m2 * beam.gravity_m_s2
    ge = q * np.array([h / 2, h * h / 12, h / 2, -h * h / 12])
    G = np.zeros(size)
    for i in range(e):
        sl = slice(2 * i, 2 * i + 4)
        K[sl, sl] += Ke
        M[sl, sl] += Me
        G[sl] += ge
    K, M, G = K[2:, 2:], M[2:, 2:], G[2:]
    for arr in (K, M, G):
        arr.setflags(write=False)
    return FEBeam(beam=beam, elements=e, M=M, K=K, G=G)


def fe_modes(fe: FEBeam, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(ω [rad/s], Φ): the lowest `count` modes, Φᵀ M Φ = I, columns are modes.

    Solved as the flexibility problem L⁻¹ M L⁻ᵀ u = ω⁻² u (K = L Lᵀ): the low modes are its
    largest eigenvalues, accurate to rounding relative to themselves (the generalised solver
    on (K, M) loses up to 1e-5 on mode 1 at 400 elements, cond K ∝ E⁴).
    """
    size = fe.M.shape[0]
    count = v.integer("count", count, 1, size)
    L = sla.cholesky(fe.K, lower=True)
    A = sla.solve_triangular(L, sla.solve_triangular(L, fe.M, lower=True).T, lower=True)
    mu, u = sla.eigh((A + A.T) / 2.0, subset_by_index=[size - count, size - 1])
    mu, u = mu[::-1], u[:, ::-1]
    phi = sla.solve_triangular(L, u, lower=True, trans="T")
    phi /= np.sqrt(np.einsum("ik,ij,jk->k", phi, fe.M, phi))
    return 1.0 / np.sqrt(mu), phi


def fe_convergence(beam: Beam | None = None, element_counts=(10, 20, 40, 80, 120, 200),
                   count: int = 10) -> np.ndarray:
    """f_n(E) / f_EB,n − 1 for the lowest `count` modes: rows are element counts."""
    beam = Beam() if beam is None else beam
    eb = euler_bernoulli_frequencies_hz(beam, count)
    rows = []
    for e in element_counts:
        fe = fe_beam(beam, e)
        omega, _ = fe_modes(fe, min(count, fe.M.shape[0]))
        rows.append(np.pad(omega / (2.0 * np.pi) / eb[:omega.size] - 1.0, (0, count - omega.size),
                           constant_values=np.nan))
    return np.array(rows)
