"""AVC on and off over time: the traces the panels show, and the beams' positions at any time."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

PEAK_STRIDE = 10  # `Track.peaks_m`: every coordinate at every this-many-th trace sample (the tip at each)

Positions = Callable[[float], tuple[np.ndarray, float]]  # t [s] ↦ (y at the design coordinates [m], force [N])


@dataclasses.dataclass(frozen=True)
class Track:
    """One beam's response at the trace times t_s (up to where it stops): the tip and the control
    force at each, the largest |y| of any coordinate at t_s[::stride] (`peaks_m`), and its positions
    at any time (`at`: the closed form, or interpolated between the samples of a stepped run)."""

    t_s: np.ndarray
    tip_m: np.ndarray
    force_n: np.ndarray
    peaks_m: np.ndarray
    stride: int
    at: Positions
    diverged: bool = False
    message: str = ""


def exact_track(resp, step_s: float, count: int, rows: np.ndarray | None = None) -> Track:
    """A ClosedFormResponse at 0, step, …: its last coordinate and force at each sample, every
    coordinate (or `rows`, the design coordinates of a finer plant) at every PEAK_STRIDE-th."""
    res = resp.evaluate_grid(step_s, count, velocities=False, rows=[resp.n - 1])
    coarse = resp.evaluate_grid(step_s * PEAK_STRIDE, (count - 1) // PEAK_STRIDE + 1, velocities=False, rows=rows)
    return Track(res.t_s, res.y_m[:, 0], res.control_force_n, np.abs(coarse.y_m).max(axis=1, initial=0.0),
                 PEAK_STRIDE, resp.positions(rows), res.diverged, res.message)


def sampled_track(res) -> Track:
    """A SimulationResult at the trace times (design coordinates), interpolated linearly between."""
    y, u, t = res.y_m, res.control_force_n, res.t_s

    def at(t_s: float) -> tuple[np.ndarray, float]:
        if len(t) < 2:
            return (y[0], float(u[0])) if len(t) else (np.zeros(y.shape[1]), 0.0)
        step = t[1] - t[0]
        k = min(max(int(t_s / step), 0), len(t) - 2)
        w = (t_s - t[k]) / step
        return y[k] + w * (y[k + 1] - y[k]), float(u[k] + w * (u[k + 1] - u[k]))
    return Track(t, y[:, -1], u, np.abs(y).max(axis=1, initial=0.0), 1, at, res.diverged, res.message)


def _padded(a: np.ndarray, n: int, keep: int) -> np.ndarray:
    """The first n entries of a, padded to keep by holding the last (zeros if none); a itself (no
    copy: results are never changed) if nothing is padded."""
    a = np.asarray(a, dtype=float)[:n]
    if keep == n:
        return a
    return np.concatenate([a, np.full(keep - n, a[-1] if n else 0.0)])


@dataclasses.dataclass(frozen=True)
class Motion:
    """AVC on and off on a common time grid t_s up to end_s: tip displacements and the control
    force at each sample, the beams' positions at any time (`at`).

    peak_m: the largest |y| of either beam up to end_s: at the tip at every sample, at every
    coordinate at every PEAK_STRIDE-th sample of a closed form (every sample of a stepped run)
    — the exaggeration's scale."""

    t_s: np.ndarray
    tip_on: np.ndarray
    tip_off: np.ndarray
    force_on: np.ndarray
    end_s: float
    message: str
    peak_m: float
    peak_force_n: float
    on: Positions
    off: Positions

    @classmethod
    def of(cls, t: np.ndarray, on: Track, off: Track) -> Motion:
        """Both tracks up to where the first one stops (at least two samples, the last held)."""
        n = min(len(on.t_s), len(off.t_s))
        keep = max(n, 2)
        message = on.message if on.diverged else off.message if off.diverged else ""
        tips = [_padded(track.tip_m, n, keep) for track in (on, off)]
        force = _padded(on.force_n, n, keep)
        peaks = [track.peaks_m[:(n - 1) // track.stride + 1] if n else track.peaks_m[:0] for track in (on, off)]
        peak = max(float(np.abs(a).max(initial=0.0)) for a in (*tips, *peaks))
        on_at, off_at = on.at, off.at
        if n == 0:  # stopped at once: shown at rest
            rest = (np.zeros_like(on.at(0.0)[0]), 0.0)
            on_at = off_at = lambda t_s: rest  # noqa: E731
        return cls(t_s=t[:keep], tip_on=tips[0], tip_off=tips[1], force_on=force,
                   end_s=float(t[n - 1]) if n else 0.0, message=message, peak_m=peak,
                   peak_force_n=float(np.abs(force).max()), on=on_at, off=off_at)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(y_on, y_off [m], control force [N]) at time t (clamped to 0 … end_s)."""
        t = min(max(float(t), 0.0), self.end_s)
        y_on, force = self.on(t)
        return y_on, self.off(t)[0], force
