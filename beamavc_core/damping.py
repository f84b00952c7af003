"""Rayleigh damping C = αM + βK and its modal decay rates."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from . import defaults as D
from .model import LumpedModel


@dataclass(frozen=True)
class Rayleigh:
    """Proportional damping. alpha_per_s: α [1/s]; beta_s: β [s]. Defaults: the paper's."""

    alpha_per_s: float = D.ALPHA_PER_S
    beta_s: float = D.BETA_S

    def __post_init__(self):
        (a_lo, a_hi), (b_lo, b_hi) = D.ALPHA_RANGE_PER_S, D.BETA_RANGE_S
        object.__setattr__(self, "alpha_per_s", v.real("alpha_per_s", self.alpha_per_s, low=a_lo, high=a_hi))
        object.__setattr__(self, "beta_s", v.real("beta_s", self.beta_s, low=b_lo, high=b_hi))

    def matrix(self, model: LumpedModel) -> np.ndarray:
        """C = αM + βK [N s/m]."""
        return self.alpha_per_s * model.M + self.beta_s * model.K

    def xi(self, omega_rad_s) -> np.ndarray:
        """Modal damping ratio ξ = α/(2ω) + βω/2."""
        w = np.asarray(omega_rad_s, dtype=float)
        return self.alpha_per_s / (2.0 * w) + self.beta_s * w / 2.0

    def sigma(self, omega_rad_s) -> np.ndarray:
        """Modal decay rate σ = ξω = α/2 + βω²/2 [1/s]."""
        w = np.asarray(omega_rad_s, dtype=float)
        return 0.5 * (self.alpha_per_s + self.beta_s * w ** 2)

    def xi_at_hz(self, f_hz) -> np.ndarray:
        """The ξ(f) curve of the paper's Fig. 6."""
        return self.xi(2.0 * np.pi * np.asarray(f_hz, dtype=float))

    @classmethod
    def fit(cls, f1_hz: float, xi1: float, f2_hz: float, xi2: float) -> "Rayleigh":
        """α, β that give damping ratio ξ1 at f1 and ξ2 at f2."""
        f1, f2 = v.positive("f1_hz", f1_hz, high=1e7), v.positive("f2_hz", f2_hz, high=1e7)
        xi1 = v.real("xi1", xi1, low=D.XI_RANGE[0], high=D.XI_RANGE[1])
        xi2 = v.real("xi2", xi2, low=D.XI_RANGE[0], high=D.XI_RANGE[1])
        if abs(f1 - f2) <= 1e-9 * max(f1, f2):
            raise v.ParameterError(f"f1_hz = f2_hz = {f1:g}: two different frequencies are needed")
        w1, w2 = 2.0 * np.pi * f1, 2.0 * np.pi * f2
        alpha, beta = np.linalg.solve([[0.5 / w1, 0.5 * w1], [0.5 / w2, 0.5 * w2]], [xi1, xi2])
        if alpha < 0 or beta < 0:
            raise v.ParameterError(
                f"xi1 = {xi1:g} at {f1:g} Hz and xi2 = {xi2:g} at {f2:g} Hz need "
                f"alpha = {alpha:.3g}, beta = {beta:.3g}; both must be >= 0 (ξ cannot fall "
                "faster than 1/f or rise faster than f)")
        return cls(alpha_per_s=float(alpha), beta_s=float(beta))


def modal_decay(omega_rad_s: np.ndarray, damping: Rayleigh | None) -> np.ndarray:
    """σ_n per mode for optional damping (None = undamped) [1/s]."""
    if v.rayleigh(damping) is None:
        return np.zeros_like(np.asarray(omega_rad_s, dtype=float))
    return damping.sigma(omega_rad_s)
