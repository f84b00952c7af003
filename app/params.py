"""Frozen parameter sets: what the user asked for, in core units and 0-based indices."""

from __future__ import annotations

import dataclasses
import math
import re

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
TABS = ("Beam", "Modes", "Control", "Simulate", "Explore", "Lesson")
VIEW_OF_TAB = {"Beam": "Static", "Modes": "Mode"}  # every other tab shows AVC on beside off
LOAD_WARN_FACTOR = 5.0  # a peak control force above this many times the applied load is flagged

# The GUI's label of every Params field (and of the core's argument names), used by the panels
# and by every message the user reads: errors never show internal names.
LABELS = {
    "n": "N elements", "stiffness": "Joint stiffness", "alpha_per_s": "α (1/s)", "beta_s": "β (s)",
    "xi1": "ξ₁", "xi2": "ξ₂", "sensor": "Sensor r", "actuator": "Actuator q", "mode": "Control mode d",
    "sigma_per_s": "Target σ (1/s)", "omega_rad_s": "Ω (rad/s)", "F": "F (N/m)", "T": "T (N s/m)",
    "scenario": "Load case", "load_element": "Load at element", "force_n": "Force (N) / impulse (N s)",
    "frequency_hz": "Harmonic frequency (Hz)", "method": "Integrator", "newmark_dt_s": "Newmark step (s)",
    "dt_s": "Newmark step (s)", "duration_s": "Duration (s)", "force_limit_n": "Actuator force limit (N)",
    "length_m": "Length L (m)", "width_m": "Width b (m)", "height_m": "Thickness h (m)",
    "youngs_modulus_pa": "Young's modulus E (in Pa)", "density_kg_m3": "Density ρ (kg/m³)",
    "gravity_m_s2": "Gravity g (m/s²)", "element": "Load at element", "f2_hz": "f₂ (Hz)",
}
_CORE_NAMES = sorted((name for name in LABELS if len(name) > 1), key=len, reverse=True)  # F, T stay F, T
_INTERNAL = re.compile(r"\b(" + "|".join(_CORE_NAMES) + r")\b(?=\s*(=|must|needs))")


def gui_words(message: str) -> str:
    """A core message with its argument names replaced by the GUI's labels."""
    return _INTERNAL.sub(lambda m: LABELS[m.group(1)], message)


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


def position_of(number: int, n: int) -> float:
    """Where 1-based element `number` of n ends, as a fraction of the length (its coordinate y)."""
    return min(max(number, 1), n) / n


def element_at(position: float, n: int) -> int:
    """The 1-based element of n whose end is nearest at or beyond `position` (fraction of L)."""
    return min(max(math.ceil(position * n - 1e-9), 1), n)


def remap_element(number: int, old_n: int, new_n: int) -> int:
    """1-based element number at the same place along the beam after N changes."""
    return element_at(position_of(number, old_n), new_n)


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
    force_limit_n: float | None = None  # actuator saturation [N]; None: no limit


@dataclasses.dataclass(frozen=True)
class ViewParams:
    """Display-only settings: changing them never recomputes."""

    tab: str = "Control"
    shown_mode: int = 0
    auto_exaggeration: bool = True
    log10_exaggeration: float = 2.0
    speed: float = 0.05

    @property
    def view(self) -> str:
        """What the 3D view shows: "Static", "Mode" or "Control" (AVC on beside off)."""
        return VIEW_OF_TAB.get(self.tab, "Control")


PRESETS = {
    "Paper Tab. 1 (N = 10)": Params(n=10, sensor=9, actuator=0),
    "Paper Fig. 7 (N = 5, r = 5, q = 1)": Params(n=5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0,
                                                 load_element=4),
    "Collocated at the tip": Params(n=10, sensor=9, actuator=9),
    "Reset": Params(),
}


def problems(p: Params) -> list[str]:
    """Human messages, in the GUI's words, for values the app rejects before calling the core."""
    L = LABELS
    out = []
    floats = {L[name]: getattr(p, name) for name in ("sigma_per_s", "alpha_per_s", "beta_s", "xi1", "xi2",
                                                     "force_n", "frequency_hz", "duration_s", "newmark_dt_s")}
    floats.update((L[name], value) for name, value in zip(BEAM_FIELDS, p.beam))
    if p.omega_rad_s is not None:
        floats[L["omega_rad_s"]] = p.omega_rad_s
    if p.gains is not None:
        floats[L["F"]], floats[L["T"]] = p.gains
    if p.force_limit_n is not None:
        floats[L["force_limit_n"]] = p.force_limit_n
    for name, value in floats.items():
        if not math.isfinite(value):
            out.append(f"{name} = {value} is not a finite number; enter a real value.")
    if not 1 <= p.n <= 200:
        out.append(f"{L['n']} = {p.n:.6g} is outside 1…200.")
    for name, value, allowed in ((L["scenario"], p.scenario, SCENARIOS.values()),
                                 (L["method"], p.method, METHODS.values()),
                                 (L["stiffness"], p.stiffness, ("paper", "consistent"))):
        if value not in allowed:
            out.append(f"{name} {str(value)[:40]!r} is not one of {', '.join(allowed)}.")
    for name in ("sensor", "actuator", "mode", "load_element"):
        idx = getattr(p, name)
        if not 0 <= idx < p.n:
            out.append(f"{L[name]} = {gui_number(idx):.6g} is outside 1…N = {p.n:.6g}.")
    if not 0.05 <= p.duration_s <= 10:
        out.append(f"{L['duration_s']} = {p.duration_s} s is outside 0.05…10 s.")
    if not 1e-6 <= p.newmark_dt_s <= 1e-3:
        out.append(f"{L['newmark_dt_s']} = {p.newmark_dt_s} s is outside 1e-6…1e-3 s.")
    if p.force_limit_n is not None and p.force_limit_n < 0:
        out.append(f"{L['force_limit_n']} = {p.force_limit_n} N is negative; enter 0 for no limit or a force > 0.")
    if p.force_limit_n is not None and p.method != "newmark":
        out.append(f"{L['force_limit_n']} needs {L['method']} = Newmark: a saturating actuator makes the "
                   "loop nonlinear, so there is no closed form.")
    return out
