"""Modal analysis: natural frequencies, mass-normalised shapes (eq. 14), residues."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla

from . import _validate as v
from .beam import Beam
from .model import LumpedModel


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Modes of a lumped model, ascending in frequency (mode index 0 = lowest).

    omega_rad_s: ω_n [rad/s]; shapes: V with Vᵀ M V = I, column k is mode k, scaled so
    its free-end entry is ≥ 0.
    """

    model: LumpedModel
    omega_rad_s: np.ndarray
    shapes: np.ndarray

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def f_hz(self) -> np.ndarray:
        return self.omega_rad_s / (2.0 * np.pi)

    def residue(self, sensor: int, actuator: int) -> np.ndarray:
        """K_n = v_rn v_qn for every mode n (eq. 20's residuum) [1/kg]."""
        r = v.index("sensor", sensor, self.n)
        q = v.index("actuator", actuator, self.n)
        return self.shapes[r] * self.shapes[q]

    @cached_property
    def node_counts(self) -> np.ndarray:
        """Number of nodes (sign changes along the beam, clamp excluded) of each shape."""
        tol = 1e-9 * np.abs(self.shapes).max(axis=0)
        signs = np.where(np.abs(self.shapes) > tol, np.sign(self.shapes), 0.0)
        counts = []
        for col in signs.T:
            nz = col[col != 0]
            counts.append(int(np.count_nonzero(nz[1:] != nz[:-1])))
        counts = np.array(counts, dtype=int)
        counts.setflags(write=False)
        return counts


def modal_analysis(model: LumpedModel) -> ModalResult:
    """Solve (K − ω² M) u = 0 and normalise the shapes so that Vᵀ M V = I."""
    v.instance("model", model, LumpedModel)
    lam, shapes = sla.eigh(model.K, model.M)
    signs = np.where(shapes[-1] < 0, -1.0, 1.0)
    shapes = shapes * signs
    omega = np.sqrt(lam)
    for arr in (omega, shapes):
        arr.setflags(write=False)
    return ModalResult(model=model, omega_rad_s=omega, shapes=shapes)


def cantilever_roots(count: int) -> np.ndarray:
    """β_n L, the roots of cos x cosh x = −1 (Euler–Bernoulli clamped–free).

    Newton's method on f(x) = cos x + 1/cosh x (same roots, no overflow) from (n − ½)π,
    all roots at once; each lies within 0.31 of its start, where f' = −sin x − tanh x/cosh x
    keeps its sign, so the iteration converges to machine precision in a few steps.
    """
    count = v.integer("count", count, 1, 10_000)
    x = (np.arange(count) + 0.5) * np.pi
    for _ in range(50):
        sech = 2.0 * np.exp(-x) / (1.0 + np.exp(-2.0 * x))  # 1/cosh x without overflow
        step = (np.cos(x) + sech) / (-np.sin(x) - np.tanh(x) * sech)
        x = x - step
        if np.all(np.abs(step) <= 4 * np.finfo(float).eps * x):
            break
    return x


def euler_bernoulli_frequencies_hz(beam: Beam, count: int) -> np.ndarray:
    """Natural frequencies of the continuous cantilever of the same beam [Hz]."""
    if not isinstance(beam, Beam):
        raise v.ParameterTypeError(f"beam must be a Beam, got {type(beam).__name__}")
    bl = cantilever_roots(count)
    mass_per_length = beam.density_kg_m3 * beam.area_m2
    omega = bl ** 2 * np.sqrt(beam.bending_stiffness_n_m2 / (mass_per_length * beam.length_m ** 4))
    return omega / (2.0 * np.pi)
