"""Static deflections of the lumped model."""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from . import _validate as v
from .beam import Beam
from .defaults import LOAD_N, MAX_FORCE_N
from .model import LumpedModel


def static_deflection(model: LumpedModel, force_n: np.ndarray) -> np.ndarray:
    """y with K y = p [m] for a force vector p [N] at the coordinates."""
    v.instance("model", model, LumpedModel)
    p = v.finite_array("force_n", force_n)
    return sla.solve(model.K, p, assume_a="pos")


def self_weight_deflection(model: LumpedModel) -> np.ndarray:
    """Deflection of the horizontal beam under its own weight, K y + G = 0 [m] (down < 0)."""
    v.instance("model", model, LumpedModel)
    return static_deflection(model, -model.G)


def point_force(model: LumpedModel, force_n: float, element: int | None = None) -> np.ndarray:
    """The force vector of a point force [N] at one coordinate (default: the free end)."""
    v.instance("model", model, LumpedModel)
    force_n = v.real("force_n", force_n, low=-MAX_FORCE_N, high=MAX_FORCE_N)
    element = model.n - 1 if element is None else v.index("element", element, model.n)
    p = np.zeros(model.n)
    p[element] = force_n
    return p


def tip_force_deflection(model: LumpedModel, force_n: float = LOAD_N,
                         element: int | None = None) -> np.ndarray:
    """Deflection under a point force at one coordinate, default the free end [m]."""
    return static_deflection(model, point_force(model, force_n, element))


def euler_bernoulli_tip_deflection_m(beam, force_n: float = 0.0, self_weight: bool = False) -> float:
    """Tip deflection of the continuous cantilever: P L³/3EI (+ down q L⁴/8EI for self-weight)."""
    v.instance("beam", beam, Beam)
    force_n = v.real("force_n", force_n, low=-MAX_FORCE_N, high=MAX_FORCE_N)
    ei, length = beam.bending_stiffness_n_m2, beam.length_m
    y = force_n * length ** 3 / (3.0 * ei)
    if self_weight:
        q = beam.density_kg_m3 * beam.area_m2 * beam.gravity_m_s2
        y -= q * length ** 4 / (8.0 * ei)
    return y
