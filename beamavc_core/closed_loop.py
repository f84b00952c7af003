"""The closed loop of eq. 28: all 2N poles, each attributed to a mode, decay before and after.

Stability follows `stability` (stable: no pole grows; marginal poles listed apart).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import stability
from .damping import Rayleigh, modal_decay
from .modal import ModalResult
from .state import Eigensystem, loop_eigensystem, loop_inputs

_ENUMERATE_REAL_PAIRS = 4  # up to this many modes with real poles, every pairing is tried


@dataclass(frozen=True, eq=False)
class ModalPoles:
    """Poles of one loop, every one attributed to the mode it belongs to.

    poles: all 2N, sorted by |s| [1/s]. Each mode owns two poles: a complex pair s, s*, or
    two real poles (a pair split on the real axis, e.g. a static divergence). mode_poles[n]:
    mode n's representative — the upper pole of its pair, or the rightmost (worst) of its
    real poles; mode_partner_poles[n]: its other pole (s* or the other real pole). The
    attribution maximises the eigenvectors' participation (one-to-one).
    """

    poles: np.ndarray
    mode_poles: np.ndarray
    mode_partner_poles: np.ndarray

    @property
    def sigma(self) -> np.ndarray:
        """Decay rate −Re s per mode [1/s] (of the worst pole)."""
        return -self.mode_poles.real

    @property
    def xi(self) -> np.ndarray:
        """Damping ratio −Re s / |s| per mode (0 for a pole at s = 0)."""
        size = np.abs(self.mode_poles)
        return np.divide(-self.mode_poles.real, size, out=np.zeros(size.shape), where=size > 0)

    @property
    def spectral_abscissa(self) -> float:
        return float(np.max(self.poles.real))

    @property
    def stable(self) -> bool:
        """No pole grows (`stability`): equivalent to unstable_modes() being empty."""
        return bool(stability.stable(self.poles))

    def unstable_modes(self) -> tuple[int, ...]:
        """Modes with a pole in the right half-plane (beyond rounding), real poles included."""
        return tuple(int(i) for i in np.nonzero(stability.growing(self.mode_poles))[0])

    def marginal_modes(self) -> tuple[int, ...]:
        """Modes whose worst pole is on the jω axis (neither decays nor grows)."""
        return tuple(int(i) for i in np.nonzero(stability.marginal(self.mode_poles))[0])


def _pairings(items: list[int]):
    """Every way of splitting an even list into unordered pairs."""
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for i, other in enumerate(rest):
        for tail in _pairings(rest[:i] + rest[i + 1:]):
            yield [(first, other)] + tail


def _assign(weight: np.ndarray, units: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(total weight, mode rows, unit columns) of the best one-to-one assignment of the units
    (rows of pole indices, two each)."""
    w = weight[:, units[:, 0]]
    w += weight[:, units[:, 1]]
    rows, cols = _dominant(w)
    if rows is None:
        from scipy.optimize import linear_sum_assignment  # 0.2 s to import: not for `modes`

        rows, cols = linear_sum_assignment(-w)
    return float(w[rows, cols].sum()), rows, cols


def _strict_best(w: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray | None:
    """Each column's row of largest weight (of the columns `cols`, default all), or None if some
    such column's largest is not strictly so (no other entry as large; a NaN never is)."""
    best = np.argmax(w, axis=0)
    strict = np.count_nonzero(w >= w[best, np.arange(w.shape[1])], axis=0) == 1
    if cols is not None:
        best, strict = best[cols], strict[cols]
    return best if np.all(strict) else None


def _dominant(w: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """linear_sum_assignment(−w)'s answer when every column's largest weight is strictly its
    largest and in a row of its own (then no other assignment weighs as much); else (None, None)."""
    m = w.shape[1]
    best = _strict_best(w) if 0 < m <= w.shape[0] else None
    if best is None or np.bincount(best).max() > 1:
        return None, None
    order = np.argsort(best)
    return best[order], order


def _owners(w: np.ndarray, cols: np.ndarray | None = None) -> np.ndarray | None:
    """The row owning each column (of `cols`, default all) when every row takes at most two columns
    (linear_sum_assignment of w[:, cols]'s rows each repeated twice, up to which copy): each column's
    strictly largest weight, if no row is then the largest of more than two; else None."""
    m = w.shape[1] if cols is None else len(cols)
    best = _strict_best(w, cols) if 0 < m <= 2 * w.shape[0] else None
    if best is None or np.bincount(best).max() > 2:
        return None
    return best


def _conjugates(lam: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """Each upper pole's conjugate: the lower pole nearest its mirror image (the first of equals).
    Both solvers give exact conjugates, found by a sorted search in O(N log N); else all distances."""
    order = np.argsort(lam[lower], kind="stable")  # complex: by Re, then Im; equals by position
    ranked = lam[lower][order]
    at = np.minimum(np.searchsorted(ranked, np.conj(lam[upper])), lower.size - 1)
    if np.all(ranked[at] == np.conj(lam[upper])):
        return lower[order[at]]
    return lower[np.argmin(np.abs(lam[lower][None, :] - np.conj(lam[upper])[:, None]), axis=1)]


def _attribute(eig: Eigensystem) -> tuple[np.ndarray, np.ndarray]:
    """(mode_poles, mode_partner_poles) of ModalPoles: each mode's two poles, by participation."""
    lam = eig.lam
    n = len(lam) // 2
    mag = eig.magnitude  # |X| shared with simulate.coordinates
    weight = np.square(mag[:n])
    weight += np.square(mag[n:])
    weight /= weight.sum(axis=0)
    tol = 1e-12 * np.abs(lam)
    upper = np.flatnonzero(lam.imag > tol)
    lower = np.flatnonzero(lam.imag < -tol)
    real = np.flatnonzero(np.abs(lam.imag) <= tol)
    real = real[np.argsort(-lam[real].real, kind="stable")]  # the rightmost first
    partner = _conjugates(lam, upper, lower) if lower.size and upper.size else upper
    pairs = np.column_stack([upper, partner])
    real = real[:real.size // 2 * 2]  # rounding put one pole of a pair off the axis: keep the count even
    if real.size // 2 <= _ENUMERATE_REAL_PAIRS:
        tried = (np.concatenate([pairs, np.array(split, dtype=int).reshape(-1, 2)])
                 for split in _pairings(real.tolist()))
        _, rows, cols, units = max((_assign(weight, units) + (units,) for units in tried), key=lambda t: t[0])
    else:  # many real pairs: the complex pairs first, then the real poles two per free mode
        rows_c, cols_c = _assign(weight, pairs)[1:] if pairs.size else (np.zeros(0, int), np.zeros(0, int))
        taken = np.zeros(n, dtype=bool)
        taken[rows_c] = True
        free = np.flatnonzero(~taken)
        weight[taken] = -np.inf  # only the free modes can own a real pole
        owner = _owners(weight, real)
        if owner is None:
            from scipy.optimize import linear_sum_assignment

            r2, c2 = linear_sum_assignment(-np.repeat(weight[free][:, real], 2, axis=0))
            owner = np.empty(real.size, dtype=int)
            owner[c2] = free[r2 // 2]
        split = real[np.argsort(owner, kind="stable")].reshape(-1, 2)  # by mode, each in `real`'s order
        units = np.concatenate([pairs, split])
        rows = np.concatenate([rows_c, free])
        cols = np.concatenate([cols_c, len(pairs) + np.arange(len(free))])
    a, b = units[cols].T
    swap = ~(lam[a].real >= lam[b].real) & (cols >= len(pairs))  # a real pair: its worst pole first
    mode_poles = np.empty(n, dtype=complex)
    partners = np.empty(n, dtype=complex)
    mode_poles[rows], partners[rows] = lam[np.where(swap, b, a)], lam[np.where(swap, a, b)]
    return mode_poles, partners


def _by_size(poles: np.ndarray) -> np.ndarray:
    """The poles sorted by |s|, then Im s."""
    return poles[np.lexsort((poles.imag, np.abs(poles)))]


def modal_poles(eig: Eigensystem) -> ModalPoles:
    """Eigenvalues of a scaled-modal state matrix, each mode given its own two poles."""
    return ModalPoles(_by_size(eig.lam), *_attribute(eig))


class _Deferred(ModalPoles):
    """modal_poles(eig), each part computed when first read (holding eig until then): a stable
    loop's unstable_modes need no attribution."""

    def __init__(self, eig: Eigensystem):
        object.__setattr__(self, "_eig", eig)

    poles = cached_property(lambda self: _by_size(self._eig.lam))
    _modes = cached_property(lambda self: _attribute(self._eig))
    mode_poles = property(lambda self: self._modes[0])
    mode_partner_poles = property(lambda self: self._modes[1])

    def unstable_modes(self) -> tuple[int, ...]:
        return () if self.stable else super().unstable_modes()


def open_loop_poles(modes: ModalResult, damping: Rayleigh | None) -> np.ndarray:
    """−σ_n + √(σ_n² − ω_n²) per mode (Im ≥ 0; the slower root if overdamped)."""
    sigma = modal_decay(modes.omega_rad_s, damping)
    return -sigma + np.sqrt((sigma ** 2 - modes.omega_rad_s ** 2).astype(complex))


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """Eq. 28 with and without the Rayleigh damping, mode by mode.

    sigma_* [1/s], xi_* [-], omega_closed_rad_s: per mode (its worst pole), 0-based mode
    index. stable: no pole grows (`stability`; poles on the jω axis are marginal, listed in
    marginal_modes); unstable_modes: the modes with a growing pole, non-empty exactly when
    not stable; worse_modes: decay slower than without control (spillover).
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
        return _by_size(np.concatenate([p, np.conj(p)]))

    sigma_open = property(lambda self: -self.open_loop_mode_poles.real)
    xi_open = property(lambda self: -self.open_loop_mode_poles.real / np.abs(self.open_loop_mode_poles))
    sigma_closed = property(lambda self: self.damped.sigma)
    xi_closed = property(lambda self: self.damped.xi)
    omega_closed_rad_s = property(lambda self: np.abs(self.damped.mode_poles.imag))
    sigma_closed_undamped = property(lambda self: self.undamped.sigma)
    spectral_abscissa = property(lambda self: self.damped.spectral_abscissa)
    stable = property(lambda self: self.damped.stable, doc="No pole of the damped loop grows.")
    stable_undamped = property(lambda self: self.undamped.stable,
                               doc="No pole of the loop without Rayleigh damping grows.")
    # computed once, when first read (captions, verdicts and reports read them several times)
    unstable_modes = cached_property(lambda self: self.damped.unstable_modes())
    unstable_modes_undamped = cached_property(lambda self: self.undamped.unstable_modes())
    marginal_modes = property(lambda self: self.damped.marginal_modes())
    marginal_modes_undamped = property(lambda self: self.undamped.marginal_modes())

    @property
    def static_divergence_modes(self) -> tuple[int, ...]:
        """Unstable modes whose growing pole is real: they creep away without oscillating."""
        p = self.damped.mode_poles
        return tuple(m for m in self.unstable_modes if abs(p[m].imag) <= 1e-12 * abs(p[m]))

    @cached_property
    def worse_modes(self) -> tuple[int, ...]:
        """Modes whose decay rate the controller reduced (spillover)."""
        tol = 1e-9 * np.abs(self.open_loop_mode_poles)
        return tuple(int(i) for i in np.nonzero(self.sigma_closed < self.sigma_open - tol)[0])


def closed_loop(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                F: float, T: float) -> ClosedLoop:
    """All poles of the PD loop u = −(F y_r + T ẏ_r) at coordinate q, damped and undamped (its modes
    attributed when first read: the app's verdict on it reads only whether it is stable)."""
    r, q, F, T = loop_inputs(modes, damping, sensor, actuator, F, T)
    damped = modal_poles(loop_eigensystem(modes, damping, r, q, F, T))
    undamped = damped  # zero damping (None, or α = β = 0: every σ_n exactly 0) is the same solve
    if np.any(modal_decay(modes.omega_rad_s, damping)):
        undamped = _Deferred(loop_eigensystem(modes, None, r, q, F, T))
    return ClosedLoop(sensor=r, actuator=q, F=F, T=T, damped=damped,
                      undamped=undamped, open_loop_mode_poles=open_loop_poles(modes, damping))
