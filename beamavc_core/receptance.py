"""Receptance H_rq(s) by modal sum (eq. 16), loop margins, python-control systems.

python-control's polynomial transfer functions lose accuracy past N ≈ 10, so the
frequency-domain numbers here are modal sums; the StateSpace objects are for users who
want python-control's own tools (they are built in physical coordinates, eq. 26–28).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .damping import Rayleigh, modal_decay
from .modal import ModalResult
from .state import loop_inputs


def receptance(modes: ModalResult, damping: Rayleigh | None = None, *, sensor: int, actuator: int, s):
    """H_rq(s) = Σ v_rn v_qn / (s² + 2σ_n s + ω_n²) [m/N]; σ_n = 0 without damping."""
    v.rayleigh(damping)
    res = v.modal(modes).residue(sensor, actuator)
    try:
        s = np.asarray(s, dtype=complex)
    except (TypeError, ValueError):
        raise v.ParameterTypeError(f"s must be a complex number or an array of them, got {s!r}") from None
    if not np.all(np.isfinite(s)):
        raise v.ParameterError("s contains NaN or inf; all entries must be finite")
    w2 = modes.omega_rad_s ** 2
    two_sigma = 2.0 * modal_decay(modes.omega_rad_s, damping)
    den = s[..., None] ** 2 + two_sigma * s[..., None] + w2
    return np.sum(res / den, axis=-1)


def frequency_response(modes: ModalResult, damping: Rayleigh | None = None, *, sensor: int,
                       actuator: int, omega_rad_s):
    """H_rq(jω) on an array of angular frequencies [rad/s]."""
    w = v.finite_array("omega_rad_s", omega_rad_s)
    return receptance(modes, damping, sensor=sensor, actuator=actuator, s=1j * w)


@dataclass(frozen=True)
class Margins:
    """Classical margins of the loop L(s) = (F + T s) H_rq(s) (python-control's definitions).

    gain_margin: 1/|L| at the phase crossover nearest unity gain (inf if none);
    phase_margin_deg: at the gain crossover with the smallest |PM| (inf if none);
    stability_margin: min |1 + L(jω)|; frequencies in rad/s (nan where absent).
    """

    gain_margin: float
    phase_margin_deg: float
    stability_margin: float
    phase_crossover_rad_s: float
    gain_crossover_rad_s: float


def frequency_grid(modes: ModalResult, points: int = 4000) -> np.ndarray:
    """A log grid from ω_1/100 to 100 ω_N, refined around every resonance [rad/s]."""
    w = modes.omega_rad_s
    base = np.geomspace(w[0] / 100.0, w[-1] * 100.0, points)
    near = (w[:, None] * (1.0 + np.linspace(-0.05, 0.05, 41))[None, :]).ravel()
    return np.unique(np.concatenate([base, near]))


def loop_margins(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                 F: float, T: float) -> Margins:
    """Gain, phase and stability margins of the PD loop, evaluated in modal form.

    Without damping (every ξ_n below 1e-12) the loop has poles on the jω axis and the
    margins are undefined: NaN.
    """
    import scipy.optimize as so  # 0.2 s to import: only where margins are asked for

    sensor, actuator, F, T = loop_inputs(modes, damping, sensor, actuator, F, T)
    if np.all(modal_decay(modes.omega_rad_s, damping) <= 1e-12 * modes.omega_rad_s):
        nan = float("nan")
        return Margins(nan, nan, nan, nan, nan)
    loop = lambda w: (F + 1j * T * w) * frequency_response(modes, damping, sensor=sensor,
                                                           actuator=actuator, omega_rad_s=w)
    grid = frequency_grid(modes)
    L = loop(grid)

    def roots(fun):
        vals = fun(grid)
        idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
        return np.array([so.brentq(fun, grid[i], grid[i + 1], xtol=1e-12 * grid[i]) for i in idx])

    w180 = roots(lambda w: loop(w).imag)
    w180 = w180[loop(w180).real < 0] if w180.size else w180
    wc = roots(lambda w: np.abs(loop(w)) - 1.0)
    gm = 1.0 / np.abs(loop(w180)) if w180.size else np.array([])
    pm = np.remainder(np.angle(loop(wc), deg=True), 360.0) - 180.0 if wc.size else np.array([])
    i_gm = int(np.argmin(np.abs(np.log(gm)))) if gm.size else None
    i_pm = int(np.argmin(np.abs(pm))) if pm.size else None
    return Margins(
        gain_margin=float(gm[i_gm]) if i_gm is not None else float("inf"),
        phase_margin_deg=float(pm[i_pm]) if i_pm is not None else float("inf"),
        stability_margin=float(np.min(np.abs(1.0 + L))),
        phase_crossover_rad_s=float(w180[i_gm]) if i_gm is not None else float("nan"),
        gain_crossover_rad_s=float(wc[i_pm]) if i_pm is not None else float("nan"),
    )


def _coordinates(name: str, value, n: int) -> list[int]:
    items = list(range(n)) if value is None else [value] if np.isscalar(value) else list(value)
    if not items:
        raise v.ParameterError(f"{name} must name at least one coordinate")
    return [v.index(name, i, n) for i in items]


def _physical_ss(modes, K, C, inputs, outputs):
    import control  # 2 s to import: only for the users of these systems

    model, n = modes.model, modes.n
    Minv = np.linalg.inv(model.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    cols = _coordinates("inputs", inputs, n)
    rows = _coordinates("outputs", outputs, n)
    B = np.vstack([np.zeros((n, len(cols))), Minv[:, cols]])
    Cy = np.zeros((len(rows), 2 * n))
    Cy[np.arange(len(rows)), rows] = 1.0
    return control.ss(A, B, Cy, np.zeros((len(rows), len(cols))))


def open_loop_ss(modes: ModalResult, damping: Rayleigh | None = None, *, inputs=None, outputs=None):
    """python-control StateSpace from forces at `inputs` to displacements at `outputs` (eq. 13).

    inputs/outputs: a 0-based coordinate, a list of them, or None for all.
    """
    v.modal(modes)
    v.rayleigh(damping)
    C = np.zeros((modes.n, modes.n)) if damping is None else damping.matrix(modes.model)
    return _physical_ss(modes, modes.model.K, C, inputs, outputs)


def closed_loop_ss(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                   F: float, T: float, inputs=None, outputs=None):
    """StateSpace of eq. 28: M ÿ + (C + b Tᵀ) ẏ + (K + b Fᵀ) y = p."""
    r, q, F, T = loop_inputs(modes, damping, sensor, actuator, F, T)
    K = np.array(modes.model.K)
    C = np.zeros_like(K) if damping is None else damping.matrix(modes.model)
    K[q, r] += F
    C[q, r] += T
    return _physical_ss(modes, K, C, inputs, outputs)
