"""The lumped-parameter model: M, K, G of eqs. 1–8."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .beam import STIFFNESS_CHOICES, Beam
from .defaults import DEFAULT_ELEMENTS, MAX_ELEMENTS, MIN_ELEMENTS


@dataclass(frozen=True, eq=False)
class LumpedModel:
    """N rigid elements joined by torsion springs; coordinates y_1..y_N (0-based inside).

    M [kg], K [N/m], G [N] (gravity force vector, horizontal beam), all in the
    coordinates of the elements' meeting points; index 0 is next to the clamp.
    """

    beam: Beam
    n: int
    stiffness: str
    M: np.ndarray
    K: np.ndarray
    G: np.ndarray

    @property
    def element_length_m(self) -> float:
        return self.beam.element_length_m(self.n)

    @property
    def element_mass_kg(self) -> float:
        return self.beam.element_mass_kg(self.n)

    @property
    def joint_stiffness_n_m_per_rad(self) -> float:
        return self.beam.joint_stiffness_n_m_per_rad(self.n, self.stiffness)

    @property
    def positions_m(self) -> np.ndarray:
        """Distance of each coordinate from the clamp, ΔL·(1..N) [m]."""
        return self.element_length_m * np.arange(1, self.n + 1)


def second_difference(n: int) -> np.ndarray:
    """D with Δδ = D y / ΔL: rows [1], [-2, 1], [1, -2, 1], … (y_0 = 0, δ_0 = 0)."""
    return np.eye(n) - 2.0 * np.eye(n, k=-1) + np.eye(n, k=-2)


def build_model(beam: Beam | None = None, n: int = DEFAULT_ELEMENTS, stiffness: str = "paper") -> LumpedModel:
    """Assemble M, K, G (eqs. 7–8) for N elements."""
    beam = Beam() if beam is None else v.instance("beam", beam, Beam)
    n = v.integer("n", n, MIN_ELEMENTS, MAX_ELEMENTS)
    stiffness = v.choice("stiffness", stiffness, STIFFNESS_CHOICES)
    dl, dm = beam.element_length_m(n), beam.element_mass_kg(n)
    rot = (1.0 + (beam.height_m / dl) ** 2) / 3.0
    a, b = dm / 4.0 * (1.0 - rot), dm / 2.0 * (1.0 + rot)
    M = np.diag(np.full(n, b)) + a * (np.eye(n, k=1) + np.eye(n, k=-1))
    M[-1, -1] = b / 2.0
    D = second_difference(n)
    K = beam.joint_stiffness_n_m_per_rad(n, stiffness) / dl ** 2 * (D.T @ D)
    G = np.full(n, dm * beam.gravity_m_s2)
    G[-1] /= 2.0
    for arr in (M, K, G):
        arr.setflags(write=False)
    return LumpedModel(beam=beam, n=n, stiffness=stiffness, M=M, K=K, G=G)
