"""PD controller R(s) = F + T s by partial pole placement (eqs. 23–25, sign of T corrected)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .damping import Rayleigh
from .defaults import DEFAULT_DESIGN_ON, DESIGN_ON, RATE_RANGE_PER_S
from .modal import ModalResult
from .numbering import element_label, mode_label
from .receptance import receptance
from .tracking import track_pole

MIN_RATE, MAX_RATE = RATE_RANGE_PER_S  # [1/s]: σ and Ω outside are not physical for any beam here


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


def lands_at(pole, mu: complex):
    """The followed pole ends at μ (to 1e-6 relative): the design moved the mode it meant to."""
    return np.abs(pole - mu) <= 1e-6 * abs(mu)


def _dragged(modes, damping, r, q, F, T, d, mu, tries=6) -> str:
    """Which mode's pole the gains actually bring to μ (nearest candidates first)."""
    order = [m for m in np.argsort(np.abs(modes.omega_rad_s - mu.imag)) if m != d][:tries]
    for m in order:
        if lands_at(track_pole(modes, damping, r, q, F, T, int(m)), mu):
            return mode_label(int(m))
    return "another mode"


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
    if not (np.isfinite(F) and np.isfinite(T)):
        raise v.DesignError(f"the design for {mode_label(d)} ({where}) has no finite gains")
    end = track_pole(modes, damping, r, q, F, T, d)
    if not lands_at(end, mu):
        share = abs(kd) / np.max(np.abs(res))
        raise v.DesignError(
            f"{mode_label(d)} cannot be moved to μ = {mu:.4g} with the {where}: its residue "
            f"v_r·v_q = {kd:.3g} is {share:.2g} of the largest (r or q is near a node of "
            f"{mode_label(d)}); the formula's gains F = {F:.4g}, T = {T:.4g} would drag "
            f"{_dragged(modes, damping, r, q, F, T, d, mu)} onto μ while {mode_label(d)}'s "
            f"pole ends at {end:.4g}")
    single_T = 2.0 * sigma / kd if kd != 0 else float("inf")
    single_F = (omega ** 2 + sigma ** 2 - wd ** 2) / kd if kd != 0 else float("inf")
    return PDDesign(sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega, F=F, T=T,
                    residue=kd, single_mode_F=float(single_F), single_mode_T=float(single_T),
                    design_on="undamped" if damping is None else "damped")
