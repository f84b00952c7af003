"""First-order form in scaled modal coordinates z = [ω∘η, η̇] (y = V η).

The physical 2N×2N state matrix has ill-conditioned eigenvectors; in these coordinates
the open loop is a set of 2×2 blocks [[0, ω], [−ω, −2σ]] and the PD loop is one rank-one
update, so eigen-decompositions stay accurate up to N = 200.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import scipy.linalg as sla

from . import _validate as v
from . import secular
from .defaults import GAIN_LIMIT
from .damping import Rayleigh, modal_decay
from .modal import ModalResult


def open_loop_matrix(modes: ModalResult, damping: Rayleigh | None) -> np.ndarray:
    """A0 with ż = A0 z for the free (uncontrolled) beam."""
    w = modes.omega_rad_s
    n = modes.n
    A = np.zeros((2 * n, 2 * n))
    idx = np.arange(n)
    A[idx, n + idx] = w
    A[n + idx, idx] = -w
    A[n + idx, n + idx] = -2.0 * modal_decay(w, damping)
    return A


def gains(F, T) -> tuple[float, float]:
    """Validated PD gains F [N/m], T [N s/m]."""
    return v.real("F", F, low=-GAIN_LIMIT, high=GAIN_LIMIT), v.real("T", T, low=-GAIN_LIMIT, high=GAIN_LIMIT)


def loop_inputs(modes, damping, sensor, actuator, F, T) -> tuple[int, int, float, float]:
    """Every loop's arguments validated: (r, q, F, T) with modes a ModalResult, damping a
    Rayleigh or None, r and q 0-based coordinates, F and T finite gains."""
    n = v.modal(modes).n
    v.rayleigh(damping)
    return (v.index("sensor", sensor, n), v.index("actuator", actuator, n)) + gains(F, T)


def feedback_vectors(modes: ModalResult, sensor: int, actuator: int, F: float, T: float):
    """(b, k): the loop u = −(F y_r + T ẏ_r) at coordinate q adds outer(b, k) to A0."""
    r = v.index("sensor", sensor, modes.n)
    q = v.index("actuator", actuator, modes.n)
    F, T = gains(F, T)
    V, w = modes.shapes, modes.omega_rad_s
    b = np.concatenate([np.zeros(modes.n), V[q]])
    k = -np.concatenate([F * V[r] / w, T * V[r]])
    return b, k


def closed_loop_matrix(modes, damping, sensor, actuator, F, T) -> np.ndarray:
    """A_cl = A0 + b kᵀ (eq. 28 in scaled modal coordinates)."""
    b, k = feedback_vectors(modes, sensor, actuator, F, T)
    return open_loop_matrix(modes, damping) + np.outer(b, k)


@lru_cache(maxsize=16)
def output_maps(modes: ModalResult) -> tuple[np.ndarray, np.ndarray]:
    """(Y, W): y = Y z [m], ẏ = W z [m/s] (cached, read-only: every loop on these modes shares them)."""
    n, V = modes.n, modes.shapes
    Y = np.hstack([V / modes.omega_rad_s, np.zeros((n, n))])
    W = np.hstack([np.zeros((n, n)), V])
    for a in (Y, W):
        a.setflags(write=False)
    return Y, W


def force_input(modes: ModalResult, force_n: np.ndarray) -> np.ndarray:
    """The ż contribution of a force vector p [N] at the coordinates."""
    return np.concatenate([np.zeros(modes.n), modes.shapes.T @ force_n])


def state_from_physical(modes: ModalResult, y_m: np.ndarray, v_m_s: np.ndarray) -> np.ndarray:
    """z for given displacements and velocities (η = Vᵀ M y)."""
    VtM = modes.shapes.T @ modes.model.M
    return np.concatenate([modes.omega_rad_s * (VtM @ y_m), VtM @ v_m_s])


@lru_cache(maxsize=16)
def initial_state(modes: ModalResult, scenario) -> np.ndarray:
    """z just after t = 0 of a Scenario (its initial_state), cached and read-only: the static
    solve and Vᵀ M (O(N³)) are the same for every loop on these modes."""
    z = state_from_physical(modes, *scenario.initial_state(modes))
    z.setflags(write=False)
    return z


@dataclass(frozen=True, eq=False)
class Eigensystem:
    """A = X diag(lam) X⁻¹ of a scaled-modal state matrix (read-only arrays)."""

    lam: np.ndarray
    X: np.ndarray

    @cached_property
    def magnitude(self) -> np.ndarray:
        """|X| (the scale `simulate.coordinates` checks its answer against)."""
        return np.abs(self.X)

    @cached_property
    def _lu(self):
        return sla.lu_factor(self.X, check_finite=False)

    def coordinates(self, z: np.ndarray) -> np.ndarray:
        """X⁻¹ z: a state in eigen-coordinates (safe from many threads at once).

        scipy 1.17's lu_solve writes into the pivot array while it runs: threads sharing one
        factorisation corrupted the heap (glibc abort within seconds, 4 threads, n = 400), so
        each call gets its own copy of the pivots (n integers).
        """
        lu, piv = self._lu
        return sla.lu_solve((lu, piv.copy()), z, check_finite=False)


def _open_loop_eigensystem(modes: ModalResult, damping: Rayleigh | None) -> Eigensystem:
    """Analytic: each mode's block [[0, ω], [−ω, −2σ]] has λ = −σ ± √(σ² − ω²), x = [ω, λ]."""
    n, w = modes.n, modes.omega_rad_s
    sigma = modal_decay(w, damping)
    root = np.sqrt((sigma ** 2 - w ** 2).astype(complex))
    if np.any(np.abs(root) <= 1e-9 * w):  # critically damped: a defective block
        return Eigensystem(*sla.eig(open_loop_matrix(modes, damping)))
    lam = np.concatenate([-sigma + root, -sigma - root])
    idx = np.arange(n)
    X = np.zeros((2 * n, 2 * n), dtype=complex)
    for half in (0, n):
        col = np.hypot(w, np.abs(lam[half + idx]))
        X[idx, half + idx] = w / col
        X[n + idx, half + idx] = lam[half + idx] / col
    return Eigensystem(lam, X)


DENSE = os.environ.get("BEAMAVC_DENSE_EIG", "") == "1"  # LAPACK only (benchmarks compare both)


def structured_eigensystem(modes: ModalResult, damping: Rayleigh | None, sensor: int,
                           actuator: int, F: float, T: float) -> Eigensystem:
    """A0 + b kᵀ by the checked O(N²) solver (`secular`); LAPACK where a check fails (counted),
    below secular.DENSE_BELOW_N modes (where it is faster) or with DENSE."""
    r, q = v.index("sensor", sensor, modes.n), v.index("actuator", actuator, modes.n)
    F, T = gains(F, T)
    if not DENSE and modes.n >= secular.DENSE_BELOW_N:
        w, V = modes.omega_rad_s, modes.shapes
        lam, X, _ = secular.loop_spectrum(w, modal_decay(w, damping), V[r], V[q], F, T)
        if lam is not None:
            return Eigensystem(lam, X)
        secular.count_fallback()
    return Eigensystem(*sla.eig(closed_loop_matrix(modes, damping, sensor, actuator, F, T),
                                check_finite=False))


@lru_cache(maxsize=8)
def loop_eigensystem(modes: ModalResult, damping: Rayleigh | None, sensor: int, actuator: int,
                     F: float, T: float) -> Eigensystem:
    """Eigen-decomposition of A0 + b kᵀ (cached: the dashboard asks for poles and responses)."""
    if F == 0.0 and T == 0.0:
        return _open_loop_eigensystem(modes, damping)
    return structured_eigensystem(modes, damping, sensor, actuator, F, T)
