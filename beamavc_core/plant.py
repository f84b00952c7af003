"""The plant a design is judged on: the design model itself, or the real (FE) beam.

The real beam enters the rest of the core as an ordinary ModalResult, so `closed_loop`,
`simulate`, `receptance`, `design_pd` and the margins work on it unchanged:

- the FE beam (`fe_beam`, Hermite cubics) is reduced to its lowest M modes, mass-normalised;
- they are observed at M points x_j = j·L/M, j = 1..M, with M = k·N (k ≥ 1) so that the
  design model's coordinate y_i (0-based i), the outer end of element i at x = (i+1)·L/N,
  is beam point (i+1)·k − 1. That point and no other: the lumped model's coordinates are
  the elements' meeting points (y_N the free end), and the paper's sensor r = N is the tip;
- M × M physical matrices of that reduced beam, M_red = V⁻ᵀ V⁻¹, K_red = V⁻ᵀ Ω² V⁻¹
  (V: shapes at the points), make Vᵀ M_red V = I and Vᵀ K_red V = Ω² exactly, so the
  static load cases (K_red⁻¹ p = the M-mode flexibility) and Rayleigh's C = αM + βK
  (modal ξ_n = α/(2ω_n) + βω_n/2 with the beam's own ω_n) come out right.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from . import _validate as v
from .beam import Beam
from .defaults import (
    BEAM_MIN_ELEMENTS,
    BEAM_MIN_MODES,
    MAX_ELEMENTS,
    MAX_FE_ELEMENTS,
    PLANTS,
)
from .fe_beam import fe_beam, fe_modes
from .modal import ModalResult
from .model import LumpedModel
from .scenario import Scenario

BEAM_STIFFNESS = "euler-bernoulli"


@dataclass(frozen=True, eq=False)
class ReducedBeam(LumpedModel):
    """The FE beam reduced to n modes at n equally spaced points (x_j = j·L/n).

    M [kg], K [N/m], G [N] as a LumpedModel's, in the coordinates of those points.
    fe_elements: the FE mesh behind it.
    """

    fe_elements: int = 0

    @property
    def joint_stiffness_n_m_per_rad(self) -> float:
        raise v.ParameterError("the real beam is a continuum: it has no joint stiffness")

    @property
    def element_mass_kg(self) -> float:
        raise v.ParameterError("the real beam is a continuum: it has no lumped element mass")


@dataclass(frozen=True, eq=False)
class Plant:
    """What a controller acts on. kind: "model" or "beam"; modes: its ModalResult;
    design_n: N of the design model; stride: k, beam point of design coordinate i is
    (i+1)·k − 1 (1 for the model itself)."""

    kind: str
    modes: ModalResult
    design_n: int
    stride: int

    def coordinate(self, index: int, name: str = "sensor") -> int:
        """The plant's coordinate at the design model's coordinate `index` (0-based)."""
        return (v.index(name, index, self.design_n) + 1) * self.stride - 1

    def scenario(self, scenario: Scenario) -> Scenario:
        """The same load case with its element mapped to this plant's coordinates."""
        scenario = v.instance("scenario", scenario, Scenario)
        if scenario.element is None:
            return scenario
        return replace(scenario, element=self.coordinate(scenario.element, "element"))

    def at_design_coordinates(self, values: np.ndarray) -> np.ndarray:
        """The last axis (the plant's coordinates) sampled at the design model's coordinates."""
        return np.asarray(values)[..., self.stride - 1::self.stride]


def model_plant(modes: ModalResult) -> Plant:
    """The design model as its own plant."""
    modes = v.modal(modes)
    return Plant(kind="model", modes=modes, design_n=modes.n, stride=1)


def beam_plant(beam: Beam | None = None, n: int = 10, *, min_modes: int = BEAM_MIN_MODES,
               min_elements: int = BEAM_MIN_ELEMENTS) -> Plant:
    """The real beam seen through a design model of n elements (cached)."""
    beam = Beam() if beam is None else v.instance("beam", beam, Beam)
    n = v.integer("n", n, 1, MAX_ELEMENTS)
    min_modes = v.integer("min_modes", min_modes, 1, MAX_ELEMENTS)
    min_elements = v.integer("min_elements", min_elements, 1, MAX_FE_ELEMENTS)
    return _beam_plant(beam, n, min_modes, min_elements)


@lru_cache(maxsize=16)
def _beam_plant(beam: Beam, n: int, min_modes: int, min_elements: int) -> Plant:
    stride = -(-min_modes // n)
    points = stride * n
    if points > MAX_ELEMENTS:  # n ≤ 200 and min_modes ≤ 200 keep this ≤ 2·200; cap at 200
        stride = max(MAX_ELEMENTS // n, 1)
        points = stride * n
    per_point = -(-min_elements // points)
    fe = fe_beam(beam, points * per_point)
    omega, phi = fe_modes(fe, points)
    rows = [fe.deflection_dof(j * per_point) for j in range(1, points + 1)]
    V = phi[rows]
    V = V * np.where(V[-1] < 0, -1.0, 1.0)
    phi = phi * np.where(phi[rows[-1]] < 0, -1.0, 1.0)
    Vinv = np.linalg.inv(V)
    M = Vinv.T @ Vinv
    K = Vinv.T @ (omega[:, None] ** 2 * Vinv)
    G = Vinv.T @ (phi.T @ fe.G)
    M, K = (M + M.T) / 2.0, (K + K.T) / 2.0
    for arr in (M, K, G, omega, V):
        arr.setflags(write=False)
    model = ReducedBeam(beam=beam, n=points, stiffness=BEAM_STIFFNESS, M=M, K=K, G=G,
                        fe_elements=fe.elements)
    return Plant(kind="beam", modes=ModalResult(model=model, omega_rad_s=omega, shapes=V),
                 design_n=n, stride=stride)


def plant_for(modes: ModalResult, *, plant: str, **options) -> Plant:
    """The plant ("model" or "beam") for this design model; options go to `beam_plant`."""
    kind = v.choice("plant", plant, PLANTS)
    modes = v.modal(modes)
    if kind == "model":
        return model_plant(modes)
    return beam_plant(modes.model.beam, modes.n, **options)
