"""PD controller R(s) = F + T s by partial pole placement (eqs. 23–25, sign of T corrected)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .damping import Rayleigh
from .damping import modal_decay
from .defaults import DEFAULT_DESIGN_ON, DESIGN_ON, GAIN_LIMIT, RATE_RANGE_PER_S
from .modal import ModalResult
from .numbering import element_label, mode_label
from .receptance import receptance
from .tracking import STRICT_MAX_STEP, landing, lands_at, track_poles

MIN_RATE, MAX_RATE = RATE_RANGE_PER_S  # [1/s]: σ and Ω outside are not physical for any beam here
NODE_SHARE = 0.05  # a residue below this share of the largest: r or q is near a node of mode d


@dataclass(frozen=True)
class PDDesign:
    """A placed pole pair μ, μ* = −σ ± jΩ for one mode.

    F: proportional gain [N/m]; T: derivative gain ("time constant") [N s/m];
    u = −(F y_r + T ẏ_r) acts at coordinate `actuator`. single_mode_F/T: eq. 22's
    one-mode approximation for comparison. residue: K_d = v_rd v_qd [1/kg].
    design_on: "undamped" (against the undamped receptance, as the paper) or "damped".
    """

    sensor: int
    actuator: int
    mode: int
    sigma_per_s: float
    omega_rad_s: float
    F: float
    T: float
    residue: float
    single_mode_F: float
    single_mode_T: float
    design_on: str

    @property
    def target(self) -> complex:
        return complex(-self.sigma_per_s, self.omega_rad_s)


def solve_gains(h_mu: complex, mu: complex) -> tuple[complex, complex]:
    """Cramer's rule on eq. 24 for H(μ*) = conj H(μ): returns (F, T)."""
    h_conj, mu_conj = np.conj(h_mu), np.conj(mu)
    delta = h_mu * h_conj * (mu_conj - mu)
    F = -(h_conj * mu_conj - h_mu * mu) / delta
    T = (h_conj - h_mu) / delta
    return F, T


def is_zero_of_h(h_mu, max_residue, mu: complex, omega_d: float):
    """|H_rq(μ)| negligible against the size of its terms: μ is a zero, no gains place it."""
    return np.abs(h_mu) < 1e-14 * max_residue / (abs(mu) ** 2 + omega_d ** 2)


def gains_allowed(F, T):
    """Finite gains within ±GAIN_LIMIT (what closed_loop and simulate accept)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(F) & np.isfinite(T) & (np.abs(F) <= GAIN_LIMIT) & (np.abs(T) <= GAIN_LIMIT)


def _dragged(modes, damping, r, q, F, T, d, mu, tries=6) -> str:
    """Which mode's pole the gains actually bring to μ (nearest candidates first, in lockstep)."""
    order = np.array([m for m in np.argsort(np.abs(modes.omega_rad_s - mu.imag)) if m != d][:tries], dtype=int)
    w = modes.omega_rad_s
    res = np.repeat(modes.residue(r, q)[None, :], order.size, axis=0)
    ends = track_poles(res, 2.0 * modal_decay(w, damping), w ** 2, np.full(order.size, F),
                       np.full(order.size, T), order)
    hit = np.nonzero(lands_at(ends, mu))[0]
    return mode_label(int(order[hit[0]])) if hit.size else "another mode"


def design_target(modes, damping, mode, sigma_per_s, omega_rad_s, design_on):
    """(d, σ, Ω, damping the design is made against) validated; Ω defaults to ω_d."""
    n = v.modal(modes).n
    v.rayleigh(damping)
    d = v.index("mode", mode, n, what="mode")
    sigma = v.real("sigma_per_s", sigma_per_s, low=MIN_RATE, high=MAX_RATE)
    omega = float(modes.omega_rad_s[d]) if omega_rad_s is None else v.real(
        "omega_rad_s", omega_rad_s, low=MIN_RATE, high=MAX_RATE)
    design_on = v.choice("design_on", design_on, DESIGN_ON)
    if design_on == "damped" and damping is None:
        raise v.ParameterError("design_on = 'damped' needs a damping (Rayleigh); got damping = None")
    return d, sigma, omega, damping if design_on == "damped" else None


def design_pd(modes: ModalResult, damping: Rayleigh | None = None, *, sensor: int, actuator: int,
              mode: int, sigma_per_s: float, omega_rad_s: float | None = None,
              design_on: str = DEFAULT_DESIGN_ON) -> PDDesign:
    """Place mode `mode`'s poles at −σ ± jΩ (Ω defaults to ω_d).

    design_on = "undamped": against the undamped receptance (as the paper; the pole lands
    exactly only without damping); "damped": against the receptance with `damping`, so the
    pole lands exactly in the damped loop. Raises DesignError when the pole that reaches μ
    is not the one that comes from mode d, or when μ is a zero of H_rq.
    """
    d, sigma, omega, damping = design_target(modes, damping, mode, sigma_per_s, omega_rad_s, design_on)
    n = modes.n
    r = v.index("sensor", sensor, n)
    q = v.index("actuator", actuator, n)
    wd = float(modes.omega_rad_s[d])
    mu = complex(-sigma, omega)
    h_mu = complex(receptance(modes, damping, sensor=r, actuator=q, s=mu))
    res = modes.residue(r, q)
    kd = float(res[d])
    where = f"sensor at {element_label(r)}, actuator at {element_label(q)}"
    if is_zero_of_h(h_mu, np.max(np.abs(res)), mu, wd):
        raise v.DesignError(f"the target μ = {mu:.4g} is a zero of H_rq ({where}); "
                            "no finite PD gains place a pole there — change σ or Ω")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        F, T = solve_gains(h_mu, mu)
    F, T = float(F.real), float(T.real)
    if not gains_allowed(F, T):
        raise v.DesignError(
            f"the design for {mode_label(d)} ({where}) has no finite gains within ±{GAIN_LIMIT:g} "
            f"(F = {F:.4g} N/m, T = {T:.4g} N s/m): lower σ or bring Ω nearer ω_d = {wd:.4g} rad/s")
    w = modes.omega_rad_s
    c = 2.0 * modal_decay(w, damping)
    got = landing(res[None, :], c, w ** 2, np.array([F]), np.array([T]), d, mu, w)
    end = complex(got.end[0])
    refused = f"{mode_label(d)} cannot be moved to μ = {mu:.4g} with the {where}"
    gains = f"the formula's gains F = {F:.4g}, T = {T:.4g}"
    if got.ambiguous[0]:
        raise v.DesignError(
            f"{refused} unambiguously: with {gains} the poles of both {mode_label(d)} and "
            f"{mode_label(int(got.rival[0]))} seem to end at μ even in steps of {STRICT_MAX_STEP:g} "
            "of the gain; change σ or Ω slightly")
    if not np.isfinite(end):
        raise v.DesignError(f"{refused}: following its pole as the gains grow from 0 to {gains} "
                            "failed (the pole runs off to infinity or its path is singular)")
    if not got.lands[0]:
        other = (mode_label(int(got.rival[0])) if got.rival[0] >= 0
                 else _dragged(modes, damping, r, q, F, T, d, mu))
        share = abs(kd) / np.max(np.abs(res))
        why = (f"its residue v_r·v_q = {kd:.3g} is only {100 * share:.3g} % of the largest: r or "
               f"q is near a node of {mode_label(d)}" if share < NODE_SHARE else
               f"μ lies on {other}'s path, not on {mode_label(d)}'s (its residue v_r·v_q = "
               f"{kd:.3g} is {100 * share:.3g} % of the largest, so no node is to blame): bring Ω "
               f"nearer ω_d = {wd:.4g} rad/s or lower σ")
        raise v.DesignError(f"{refused}: {why}; {gains} would drag {other} onto μ while "
                            f"{mode_label(d)}'s pole ends at {end:.4g}")
    single_T = 2.0 * sigma / kd if kd != 0 else float("inf")
    single_F = (omega ** 2 + sigma ** 2 - wd ** 2) / kd if kd != 0 else float("inf")
    return PDDesign(sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega, F=F, T=T,
                    residue=kd, single_mode_F=float(single_F), single_mode_T=float(single_T),
                    design_on="undamped" if damping is None else "damped")
