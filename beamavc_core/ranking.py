"""Placements ranked as a designer would choose them.

Order: (1) the target is met (mode d decays at least at σ) with every mode stable; (2) the
least control effort, peak |u| in the load case; (3) the largest decay rate of the
second-slowest mode (the margin left once the slowest, usually the placed mode, is fixed).
Criteria are compared as they are shown, rounded to RANK_DIGITS significant digits; pairs
equal on every criterion are one entry (the lowest r, then q) that names the others.
Only stable placements are ranked.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import _validate as v
from .closed_loop import modal_poles
from .damping import Rayleigh
from .modal import ModalResult
from .placement import PlacementMap, _peak_force, feedback_rows, free_vibration, loop_stack
from .region import TARGET_RTOL
from .scenario import Scenario
from .state import Eigensystem, open_loop_matrix

RANK_DIGITS = 3
_CHUNK_SAMPLES = 2_000_000  # loops × 2N poles × time samples in one batch


@dataclass(frozen=True)
class RankedPlacement:
    """One stable (sensor, actuator) pair of a placement map; indices 0-based.

    F [N/m], T [N s/m]: the design there. meets_target: every mode stable and mode d's
    decay rate mode_decay_per_s [1/s] ≥ σ. worst_decay_per_s: −(spectral abscissa) [1/s].
    second_slowest_decay_per_s: the second-smallest per-mode decay rate [1/s] (N = 1: the
    only one). peak_control_force_n: max |u| over the load case's horizon [N], None if no
    load case was given. ties: the other (sensor, actuator) pairs equal on every criterion.
    """

    sensor: int
    actuator: int
    F: float
    T: float
    meets_target: bool
    mode_decay_per_s: float
    worst_decay_per_s: float
    second_slowest_decay_per_s: float
    peak_control_force_n: float | None
    ties: tuple[tuple[int, int], ...] = ()

    def key(self) -> tuple[float, ...]:
        """The sort key: target first, then least effort, then the widest second margin."""
        peak = 0.0 if self.peak_control_force_n is None else rounded(self.peak_control_force_n)
        return (0.0 if self.meets_target else 1.0, peak, -rounded(self.second_slowest_decay_per_s))


def rounded(x: float, digits: int = RANK_DIGITS) -> float:
    """x to `digits` significant digits (inf stays inf)."""
    return float(f"{x:.{digits}g}") if np.isfinite(x) else float(x)


def rank_placements(pmap: PlacementMap, modes: ModalResult, damping: Rayleigh | None, *,
                    scenario: Scenario | None = None, duration_s: float = 0.5, dt_s: float = 1e-3,
                    limit: int = 8) -> tuple[RankedPlacement, ...]:
    """The best `limit` distinct stable placements of `pmap`, best first.

    The peak control force is the map's own (it was made with its load case) if it has
    one, else computed here for the stable pairs in free vibration from `scenario`
    (release or impulse) on 0, dt, …, duration (exact closed form), else not a criterion.
    `damping` must be the one the map was made with.
    """
    if not isinstance(pmap, PlacementMap):
        raise v.ParameterTypeError(f"pmap must be a PlacementMap, got {type(pmap).__name__}")
    if not isinstance(modes, ModalResult) or modes.n != pmap.F.shape[0]:
        raise v.ParameterError(f"modes must be the ModalResult the map was made from (N = {pmap.F.shape[0]})")
    limit = v.integer("limit", limit, 1, 10_000)
    n, V, w = modes.n, modes.shapes, modes.omega_rad_s
    A0 = open_loop_matrix(modes, damping)
    peak_map = pmap.peak_control_force_n
    if peak_map is None and scenario is not None:
        t, z0 = free_vibration(modes, scenario, duration_s, dt_s, "ranking by peak force")
    r, q = np.nonzero(pmap.stable)
    F, T = pmap.F[r, q], pmap.T[r, q]
    decay = np.empty((r.size, n))
    peak = np.zeros(r.size) if peak_map is None else peak_map[r, q]
    chunk = max(1, _CHUNK_SAMPLES // (4 * n * n * (1 if peak_map is not None or scenario is None else t.size)))
    for start in range(0, r.size, chunk):
        sl = slice(start, start + chunk)
        kk = feedback_rows(V, w, r[sl], F[sl], T[sl])
        lam, X = np.linalg.eig(loop_stack(A0, V, q[sl], kk))
        decay[sl] = [modal_poles(Eigensystem(lv, xv)).sigma for lv, xv in zip(lam, X)]
        if peak_map is None and scenario is not None:
            peak[sl] = _peak_force(lam, X, kk, z0, t)
    d, sigma = pmap.mode, pmap.sigma_per_s
    second = np.sort(decay, axis=1)[:, min(1, n - 1)]
    entries = [RankedPlacement(
        sensor=int(r[i]), actuator=int(q[i]), F=float(F[i]), T=float(T[i]),
        meets_target=bool(decay[i, d] >= sigma * (1.0 - TARGET_RTOL)),
        mode_decay_per_s=float(decay[i, d]), worst_decay_per_s=float(-pmap.spectral_abscissa[r[i], q[i]]),
        second_slowest_decay_per_s=float(second[i]),
        peak_control_force_n=None if peak_map is None and scenario is None else float(peak[i]))
        for i in range(r.size)]
    entries.sort(key=lambda e: (e.key(), e.sensor, e.actuator))
    out: list[RankedPlacement] = []
    for e in entries:
        if out and out[-1].key() == e.key():
            out[-1] = replace(out[-1], ties=out[-1].ties + ((e.sensor, e.actuator),))
        elif len(out) < limit:
            out.append(e)
        else:
            break
    return tuple(out)
