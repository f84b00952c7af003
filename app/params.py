"""Frozen parameter sets: what the user asked for, in core units and 0-based indices."""

from __future__ import annotations

import dataclasses
import math

from beamavc_core import Beam
from beamavc_core.export import BEAM_FIELDS

SCENARIOS = {
    "Release from a held load": "release",
    "Kick (impulse)": "impulse",
    "Step force": "step",
    "Harmonic force": "harmonic",
}
METHODS = {"Newmark (as the paper)": "newmark", "Exact (closed form)": "exact"}
VIEWS = ("Static", "Mode", "Control")


def whole(value) -> int:
    """A GUI number as an integer; anything that is not a finite number becomes 0 (rejected later)."""
    x = number(value)
    return int(round(x)) if math.isfinite(x) else 0


def number(value) -> float:
    """A GUI value as a float; anything that is not a number becomes NaN (rejected later)."""
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return math.nan


def element_index(gui_number) -> int:
    """GUI element/mode number (1-based) to core index (0-based): the one conversion."""
    return whole(gui_number) - 1


def gui_number(index: int) -> int:
    """Core index (0-based) to GUI number (1-based)."""
    return index + 1


def remap_element(number: int, old_n: int, new_n: int) -> int:
    """1-based element number at the same place along the beam after N changes."""
    fraction = min(max(number, 1), old_n) / old_n
    return min(max(math.ceil(fraction * new_n - 1e-9), 1), new_n)




@dataclasses.dataclass(frozen=True)
class Params:
    """Everything that needs a recomputation. Indices are 0-based."""

    n: int = 10
    stiffness: str = "paper"
    beam: tuple[float, ...] = tuple(getattr(Beam(), name) for name in BEAM_FIELDS)
    damping_fit: bool = False
    alpha_per_s: float = 0.159
    beta_s: float = 4.11e-5
    xi1: float = 0.01
    xi2: float = 0.01
    sensor: int = 9
    actuator: int = 0
    mode: int = 0
    sigma_per_s: float = 5.0
    omega_rad_s: float | None = None
    gains: tuple[float, float] | None = None  # (F, T) chosen by hand instead of a design
    scenario: str = "release"
    load_element: int = 9
    force_n: float = 9.81
    frequency_hz: float = 10.0
    method: str = "newmark"
    newmark_dt_s: float = 1e-4
    design_on_damped: bool = False
    duration_s: float = 1.0


@dataclasses.dataclass(frozen=True)
class ViewParams:
    """Display-only settings: changing them never recomputes."""

    view: str = "Control"
    shown_mode: int = 0
    auto_exaggeration: bool = True
    log10_exaggeration: float = 2.0
    speed: float = 0.05


PRESETS = {
    "Paper Tab. 1 (N = 10)": Params(n=10, sensor=9, actuator=0),
    "Paper Fig. 7 (N = 5, r = 5, q = 1)": Params(n=5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0,
                                                 load_element=4),
    "Collocated at the tip": Params(n=10, sensor=9, actuator=9),
    "Reset": Params(),
}


def problems(p: Params) -> list[str]:
    """Human messages for values the app rejects before calling the core."""
    out = []
    floats = {"σ (target decay)": p.sigma_per_s, "α": p.alpha_per_s, "β": p.beta_s,
              "ξ₁": p.xi1, "ξ₂": p.xi2, "force": p.force_n, "harmonic frequency": p.frequency_hz,
              "duration": p.duration_s, "Newmark time step": p.newmark_dt_s}
    floats.update(zip(BEAM_FIELDS, p.beam))
    if p.omega_rad_s is not None:
        floats["Ω"] = p.omega_rad_s
    if p.gains is not None:
        floats["F"], floats["T"] = p.gains
    for name, value in floats.items():
        if not math.isfinite(value):
            out.append(f"{name} = {value} is not a finite number; enter a real value.")
    if not 1 <= p.n <= 200:
        out.append(f"N = {p.n:.6g} is outside 1…200.")
    for name, value, allowed in (("Load case", p.scenario, SCENARIOS.values()),
                                 ("Integrator", p.method, METHODS.values()),
                                 ("Joint stiffness", p.stiffness, ("paper", "consistent"))):
        if value not in allowed:
            out.append(f"{name} {str(value)[:40]!r} is not one of {', '.join(allowed)}.")
    for name, idx in (("Sensor r", p.sensor), ("Actuator q", p.actuator), ("Mode d", p.mode),
                      ("Load element", p.load_element)):
        if not 0 <= idx < p.n:
            out.append(f"{name} = {gui_number(idx):.6g} is outside 1…N = {p.n:.6g}.")
    if not 0.05 <= p.duration_s <= 10:
        out.append(f"Duration = {p.duration_s} s is outside 0.05…10 s.")
    if not 1e-6 <= p.newmark_dt_s <= 1e-3:
        out.append(f"Newmark time step = {p.newmark_dt_s} s is outside 1e-6…1e-3 s.")
    return out
