"""Where in the (F, T) plane one placement (r, q) is stable, and where it meets a decay target."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _validate as v
from . import secular, stability, state
from .closed_loop import modal_poles
from .damping import Rayleigh, modal_decay
from .design import MAX_RATE, MIN_RATE, PDDesign
from .modal import ModalResult
from .placement import BATCH_ENTRIES, feedback_rows, loop_stack
from .state import Eigensystem, gains, open_loop_matrix

MAX_POINTS = 401  # per axis
TARGET_RTOL = 1e-9  # a design placed exactly at σ meets it despite rounding


@dataclass(frozen=True, eq=False)
class StabilityRegion:
    """The loop (sensor, actuator) on the grid F_values × T_values; arrays are (nF, nT).

    spectral_abscissa: max Re of all closed-loop poles [1/s]; stable: no pole grows (`stability`).
    mode_decay_per_s / meets_target (None without a target): −Re of the pole labelled mode
    `mode` by eigenvector participation (closed_loop.modal_poles), and whether it is ≥ σ
    (to TARGET_RTOL).
    """

    sensor: int
    actuator: int
    F_values: np.ndarray
    T_values: np.ndarray
    spectral_abscissa: np.ndarray
    stable: np.ndarray
    mode: int | None
    sigma_per_s: float | None
    mode_decay_per_s: np.ndarray | None
    meets_target: np.ndarray | None


def _range(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise v.ParameterTypeError(f"{name} must be a pair (low, high), got {value!r}") from None
    lo, hi = gains(lo, hi)
    if not lo < hi:
        raise v.ParameterError(f"{name} = ({lo:g}, {hi:g}): low must be below high")
    return lo, hi


def default_ranges(design: PDDesign, factor: float = 3.0) -> tuple[tuple[float, float], tuple[float, float]]:
    """(F_range, T_range) = ±factor·|F|, ±factor·|T| around 0; a zero gain takes the other's scale via Ω."""
    if not isinstance(design, PDDesign):
        raise v.ParameterTypeError(f"design must be a PDDesign, got {type(design).__name__}")
    factor = v.positive("factor", factor, high=1e6)
    f_span = factor * (abs(design.F) or abs(design.T) * design.omega_rad_s)
    t_span = factor * (abs(design.T) or abs(design.F) / design.omega_rad_s)
    if f_span == 0.0:
        raise v.ParameterError("the design has F = T = 0; give F_range and T_range explicitly")
    return (-f_span, f_span), (-t_span, t_span)


def stability_region(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                     F_range, T_range, points=(81, 81), mode: int | None = None,
                     sigma_per_s: float | None = None,
                     progress: Callable[[float], None] | None = None) -> StabilityRegion:
    """Spectral abscissa on an nF × nT grid; with mode and σ, the target too.

    The abscissa comes from `secular.AbscissaPlan` (LAPACK where its roots do not settle); the
    target needs each pole's mode label, so then every point gets all eigenvectors
    (`state.structured_eigensystem`). `progress(fraction)` after each batch; it may raise to
    cancel (the loop runs in the calling thread and stops there). state.DENSE: LAPACK only.
    """
    n = v.modal(modes).n
    v.rayleigh(damping)
    r = v.index("sensor", sensor, n)
    q = v.index("actuator", actuator, n)
    (f_lo, f_hi), (t_lo, t_hi) = _range("F_range", F_range), _range("T_range", T_range)
    if not isinstance(points, (tuple, list)) or len(points) != 2:
        raise v.ParameterTypeError(f"points must be a pair (nF, nT), got {points!r}")
    nf, nt = (v.integer(name, p, 2, MAX_POINTS) for name, p in zip(("points[0]", "points[1]"), points))
    if (mode is None) != (sigma_per_s is None):
        raise v.ParameterError("mode and sigma_per_s go together; give both or neither")
    if progress is not None and not callable(progress):
        raise v.ParameterTypeError(f"progress must be callable or None, got {progress!r}")
    F_values, T_values = np.linspace(f_lo, f_hi, nf), np.linspace(t_lo, t_hi, nt)
    FF, TT = (a.ravel() for a in np.meshgrid(F_values, T_values, indexing="ij"))
    decay = None
    if mode is not None:
        d = v.index("mode", mode, n, what="mode")
        sigma = v.real("sigma_per_s", sigma_per_s, low=MIN_RATE, high=MAX_RATE)
        decay = np.empty(FF.size)
    A0 = open_loop_matrix(modes, damping)
    V, w = modes.shapes, modes.omega_rad_s
    abscissa = np.empty(FF.size)
    stable = np.empty(FF.size, dtype=bool)
    plan = None if state.DENSE else secular.AbscissaPlan(w, modal_decay(w, damping))
    batch = max(1, BATCH_ENTRIES // (4 * n * n)) if plan is None or decay is not None else plan.batch
    for start in range(0, FF.size, batch):
        sl = slice(start, start + batch)
        m = FF[sl].size
        if decay is not None and plan is not None:  # the labels of closed_loop.modal_poles
            for i in range(start, start + m):
                eig = state.structured_eigensystem(modes, damping, r, q, FF[i], TT[i])
                abscissa[i], stable[i] = eig.lam.real.max(), stability.stable(eig.lam)
                decay[i] = modal_poles(eig).sigma[d]
        elif plan is not None:
            sa, st, ok = plan.abscissa(np.broadcast_to(V[r] * V[q], (m, n)), FF[sl], TT[sl])
            if not ok.all():
                secular.count_fallback(int(np.count_nonzero(~ok)))
                idx = np.nonzero(~ok)[0]
                kk = feedback_rows(V, w, np.full(idx.size, r), FF[sl][idx], TT[sl][idx])
                lam = np.linalg.eigvals(loop_stack(A0, V, np.full(idx.size, q), kk))
                sa[idx], st[idx] = lam.real.max(axis=1), stability.stable(lam)
            abscissa[sl], stable[sl] = sa, st
        else:
            kk = feedback_rows(V, w, np.full(m, r), FF[sl], TT[sl])
            A = loop_stack(A0, V, np.full(m, q), kk)
            if decay is None:
                lam = np.linalg.eigvals(A)
            else:  # the labels of closed_loop.modal_poles, point by point
                lam, X = np.linalg.eig(A)
                decay[sl] = [modal_poles(Eigensystem(lm, x)).sigma[d] for lm, x in zip(lam, X)]
            abscissa[sl], stable[sl] = lam.real.max(axis=1), stability.stable(lam)
        if progress is not None:
            progress(min(1.0, (start + batch) / FF.size))  # may raise to cancel
    shape = (nf, nt)
    abscissa = abscissa.reshape(shape)
    return StabilityRegion(
        sensor=r, actuator=q, F_values=F_values, T_values=T_values, spectral_abscissa=abscissa,
        stable=stable.reshape(shape), mode=None if decay is None else d,
        sigma_per_s=None if decay is None else sigma,
        mode_decay_per_s=None if decay is None else decay.reshape(shape),
        meets_target=None if decay is None else decay.reshape(shape) >= sigma * (1.0 - TARGET_RTOL))
