"""The closed loop of eq. 28: all 2N poles, per-mode decay before and after, spillover."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .damping import Rayleigh, modal_decay
from .modal import ModalResult
from .state import Eigensystem, gains, loop_eigensystem


@dataclass(frozen=True, eq=False)
class ModalPoles:
    """Poles of one loop, and the pole (Im ≥ 0) that belongs to each mode.

    poles: all 2N, sorted by |s| [1/s]; mode_poles[n]: the pole whose eigenvector is
    mostly mode n (one-to-one assignment).
    """

    poles: np.ndarray
    mode_poles: np.ndarray

    @property
    def sigma(self) -> np.ndarray:
        """Decay rate −Re s per mode [1/s]."""
        return -self.mode_poles.real

    @property
    def xi(self) -> np.ndarray:
        """Damping ratio −Re s / |s| per mode."""
        return -self.mode_poles.real / np.abs(self.mode_poles)

    @property
    def spectral_abscissa(self) -> float:
        return float(np.max(self.poles.real))

    def unstable_modes(self) -> tuple[int, ...]:
        """Modes whose pole lies in the right half-plane (beyond rounding)."""
        tol = 1e-9 * np.abs(self.mode_poles)
        return tuple(int(i) for i in np.nonzero(self.mode_poles.real > tol)[0])


def modal_poles(eig: Eigensystem) -> ModalPoles:
    """Eigenvalues of a scaled-modal state matrix, each mode given its own pole."""
    lam, X = eig.lam, eig.X
    n = len(lam) // 2
    weight = np.abs(X[:n]) ** 2 + np.abs(X[n:]) ** 2
    weight /= weight.sum(axis=0)
    upper = np.nonzero(lam.imag >= 0)[0]
    rows, cols = linear_sum_assignment(-weight[:, upper])
    mode_poles = np.empty(n, dtype=complex)
    mode_poles[rows] = lam[upper[cols]]
    poles = lam[np.lexsort((lam.imag, np.abs(lam)))]
    return ModalPoles(poles=poles, mode_poles=mode_poles)


def open_loop_poles(modes: ModalResult, damping: Rayleigh | None) -> np.ndarray:
    """−σ_n + √(σ_n² − ω_n²) per mode (Im ≥ 0; the slower root if overdamped)."""
    sigma = modal_decay(modes.omega_rad_s, damping)
    return -sigma + np.sqrt((sigma ** 2 - modes.omega_rad_s ** 2).astype(complex))


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """Eq. 28 with and without the Rayleigh damping, mode by mode.

    sigma_* [1/s], xi_* [-], omega_closed_rad_s: per mode, 0-based mode index.
    worse_modes: decay slower than without control; unstable_modes: growing.
    """

    sensor: int
    actuator: int
    F: float
    T: float
    damped: ModalPoles
    undamped: ModalPoles
    open_loop_mode_poles: np.ndarray

    @property
    def poles(self) -> np.ndarray:
        return self.damped.poles

    @property
    def poles_undamped(self) -> np.ndarray:
        return self.undamped.poles

    @property
    def open_loop_poles(self) -> np.ndarray:
        p = self.open_loop_mode_poles
        both = np.concatenate([p, np.conj(p)])
        return both[np.lexsort((both.imag, np.abs(both)))]

    sigma_open = property(lambda self: -self.open_loop_mode_poles.real)
    xi_open = property(lambda self: -self.open_loop_mode_poles.real / np.abs(self.open_loop_mode_poles))
    sigma_closed = property(lambda self: self.damped.sigma)
    xi_closed = property(lambda self: self.damped.xi)
    omega_closed_rad_s = property(lambda self: np.abs(self.damped.mode_poles.imag))
    sigma_closed_undamped = property(lambda self: self.undamped.sigma)
    spectral_abscissa = property(lambda self: self.damped.spectral_abscissa)

    @property
    def stable(self) -> bool:
        """Every pole of the damped loop strictly in the left half-plane."""
        return bool(np.all(self.damped.poles.real < 0))

    @property
    def stable_undamped(self) -> bool:
        """No pole of the loop without Rayleigh damping in the right half-plane."""
        return not self.undamped.unstable_modes()

    @property
    def unstable_modes(self) -> tuple[int, ...]:
        return self.damped.unstable_modes()

    @property
    def unstable_modes_undamped(self) -> tuple[int, ...]:
        return self.undamped.unstable_modes()

    @property
    def worse_modes(self) -> tuple[int, ...]:
        """Modes whose decay rate the controller reduced (spillover)."""
        tol = 1e-9 * np.abs(self.open_loop_mode_poles)
        return tuple(int(i) for i in np.nonzero(self.sigma_closed < self.sigma_open - tol)[0])


def closed_loop(modes: ModalResult, damping: Rayleigh | None, sensor: int, actuator: int,
                F: float, T: float) -> ClosedLoop:
    """All poles of the PD loop u = −(F y_r + T ẏ_r) at coordinate q, damped and undamped."""
    F, T = gains(F, T)
    damped = modal_poles(loop_eigensystem(modes, damping, sensor, actuator, F, T))
    undamped = damped if damping is None else modal_poles(
        loop_eigensystem(modes, None, sensor, actuator, F, T))
    return ClosedLoop(sensor=sensor, actuator=actuator, F=float(F), T=float(T), damped=damped,
                      undamped=undamped, open_loop_mode_poles=open_loop_poles(modes, damping))
