"""What sets the beam moving: a released static load, a kick, a step or a harmonic force."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .defaults import LOAD_N, MAX_ELEMENTS, MAX_FORCE_N, MAX_FREQUENCY_HZ
from .modal import ModalResult
from .statics import point_force

SCENARIO_KINDS = ("release", "impulse", "step", "harmonic")
MAX_FORCE = MAX_FORCE_N


@dataclass(frozen=True)
class Scenario:
    """kind: release (static force_n [N] at `element` held, let go at t = 0), impulse
    (force_n is an impulse [N s] at t = 0), step (force_n [N] switched on at t = 0) or
    harmonic (force_n·sin(2π f t) [N] from t = 0). element: 0-based, None = free end.
    frequency_hz [Hz]: for harmonic only (required there, refused for the other kinds).
    """

    kind: str = "release"
    element: int | None = None
    force_n: float = LOAD_N
    frequency_hz: float | None = None

    def __post_init__(self):
        v.choice("kind", self.kind, SCENARIO_KINDS)
        if self.element is not None:  # the upper end is checked against the model's N
            object.__setattr__(self, "element", v.integer("element", self.element, 0, MAX_ELEMENTS - 1))
        object.__setattr__(self, "force_n", v.real("force_n", self.force_n, low=-MAX_FORCE, high=MAX_FORCE))
        if self.kind == "harmonic":
            if self.frequency_hz is None:
                raise v.ParameterError(f"frequency_hz is required for a harmonic force; allowed: "
                                       f"(0, {MAX_FREQUENCY_HZ:g}] Hz")
            object.__setattr__(self, "frequency_hz",
                               v.positive("frequency_hz", self.frequency_hz, high=MAX_FREQUENCY_HZ))
        elif self.frequency_hz is not None:
            raise v.ParameterError(f"frequency_hz = {self.frequency_hz!r} is only for kind 'harmonic'; "
                                   f"kind {self.kind!r} takes no frequency (None)")

    def force_vector(self, modes: ModalResult) -> np.ndarray:
        """The spatial force pattern p [N] (or [N s] for an impulse)."""
        return point_force(modes.model, self.force_n, self.element)

    def initial_state(self, modes: ModalResult) -> tuple[np.ndarray, np.ndarray]:
        """(y0 [m], v0 [m/s]) just after t = 0."""
        p = self.force_vector(modes)
        zeros = np.zeros(modes.n)
        if self.kind == "release":
            return np.linalg.solve(modes.model.K, p), zeros
        if self.kind == "impulse":
            return zeros, np.linalg.solve(modes.model.M, p)
        return zeros, zeros

    def forcing(self) -> tuple[complex, complex] | None:
        """(a, s_f) with force(t) = p · Re(a e^{s_f t}), or None for free vibration."""
        if self.kind == "step":
            return 1.0 + 0j, 0j
        if self.kind == "harmonic":
            return -1j, 2j * np.pi * self.frequency_hz
        return None

    def force_at(self, t_s: np.ndarray) -> np.ndarray:
        """The time factor of the external force at times t (0 for free vibration)."""
        f = self.forcing()
        t = np.asarray(t_s, dtype=float)
        return np.zeros_like(t) if f is None else (f[0] * np.exp(f[1] * t)).real
