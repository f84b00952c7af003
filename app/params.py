"""Frozen parameter sets: what the user asked for, in core units and 0-based indices."""

from __future__ import annotations

import dataclasses
import math
import re

from beamavc_core import Beam, BeamAVCError, Scenario
from beamavc_core import _validate as check
from beamavc_core import defaults as D
from beamavc_core.beam import STIFFNESS_CHOICES
from beamavc_core.export import BEAM_FIELDS
from beamavc_core.state import gains

SCENARIOS = {
    "Release from a held load": "release",
    "Kick (impulse)": "impulse",
    "Step force": "step",
    "Harmonic force": "harmonic",
}
METHODS = {"Newmark (as the paper)": "newmark", "Exact (closed form)": "exact"}
VIEWS = ("Static", "Mode", "Control")
TABS = ("Beam", "Modes", "Control", "Simulate", "Real beam", "Robust", "Explore", "Lesson")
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
    "plant": "Judge on", "controller": "Controller", "dvf_gain": "DVF gain g (N s/m)",
    "ppf_gain": "PPF gain g (N/m)", "ppf_damping": "PPF filter damping ζ_f", "ppf_mode": "PPF tuned to mode",
    "delay_s": "Loop delay τ (ms)",
}
PLANT_NAMES = {"model": "the design model", "beam": "the real beam"}
CONTROLLER_NAMES = {"pd": "PD (pole placement)", "dvf": "DVF (velocity feedback)", "ppf": "PPF (resonant filter)"}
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

    n: int = D.DEFAULT_ELEMENTS
    stiffness: str = "paper"
    beam: tuple[float, ...] = tuple(getattr(Beam(), name) for name in BEAM_FIELDS)
    damping_fit: bool = False
    alpha_per_s: float = D.ALPHA_PER_S
    beta_s: float = D.BETA_S
    xi1: float = 0.01
    xi2: float = 0.01
    sensor: int = 9
    actuator: int = 0
    mode: int = 0
    sigma_per_s: float = D.PAPER_SIGMA_PER_S
    omega_rad_s: float | None = None
    gains: tuple[float, float] | None = None  # (F, T) chosen by hand instead of a design
    scenario: str = "release"
    load_element: int = 9
    force_n: float = D.LOAD_N
    frequency_hz: float = 10.0
    method: str = D.DEFAULT_METHOD
    newmark_dt_s: float = D.DT_S
    design_on: str = D.DEFAULT_DESIGN_ON  # "undamped" (as the paper) or "damped"
    duration_s: float = D.DURATION_S
    force_limit_n: float | None = None  # actuator saturation [N]; None: no limit
    # the loop shown (issue 10): defaults are the paper's (PD on the design model, no delay)
    plant: str = "model"  # judged on "model" (the N-element design model) or "beam" (the FE real beam)
    controller: str = "pd"  # "pd": u = −(F y_r + T ẏ_r); "dvf": u = −g ẏ_r; "ppf": u = g η (filter)
    dvf_gain: float | None = None  # DVF g [N s/m]; None: by the rule (controllers.tuned, on the model)
    ppf_gain: float | None = None  # PPF g [N/m]; None: by the rule (controllers.tuned, on the model)
    ppf_damping: float = D.PPF_DAMPING  # PPF filter damping ζ_f [-]
    ppf_mode: int = 0  # PPF: the mode (0-based) the filter is tuned to (ω_f = its ω) and the rule damps
    delay_s: float = 0.0  # loop delay τ [s] (PD and DVF); a placed PD compensates it exactly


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
    "Paper Fig. 7 (N = 5, r = 5, q = 1)": Params(n=D.PAPER_N, sensor=D.PAPER_SENSOR,
                                                 actuator=D.PAPER_ACTUATOR, mode=D.PAPER_MODE,
                                                 sigma_per_s=D.PAPER_SIGMA_PER_S,
                                                 load_element=D.PAPER_N - 1),
    "Collocated at the tip": Params(n=10, sensor=9, actuator=9),
    "Reset": Params(),
}


def _asker(out: list[str]):
    """ask(test): run a core check, adding its message (if it raises) to out."""
    def ask(test) -> None:
        try:
            test()
        except BeamAVCError as exc:
            out.append(f"{exc}.")
    return ask


def problems(p: Params) -> list[str]:
    """Human messages for values the app rejects before calling the core: the core's own
    checks (beamavc_core._validate) with the sliders' ranges from beamavc_core.defaults."""
    out: list[str] = []
    ask = _asker(out)

    rate, duration, dt = D.RATE_RANGE_PER_S, D.DASHBOARD_DURATION_RANGE_S, D.DASHBOARD_DT_RANGE_S
    ask(lambda: check.integer("N elements", p.n, D.MIN_ELEMENTS, D.MAX_ELEMENTS))
    ask(lambda: check.choice("Joint stiffness", p.stiffness, STIFFNESS_CHOICES))
    ask(lambda: Beam(**dict(zip(BEAM_FIELDS, p.beam))))
    if p.damping_fit:
        for name, xi in (("ξ₁", p.xi1), ("ξ₂", p.xi2)):
            ask(lambda name=name, xi=xi: check.real(name, xi, low=D.XI_RANGE[0], high=D.XI_RANGE[1]))
    else:
        ask(lambda: check.real(LABELS["alpha_per_s"], p.alpha_per_s, low=D.ALPHA_RANGE_PER_S[0],
                               high=D.ALPHA_RANGE_PER_S[1]))
        ask(lambda: check.real(LABELS["beta_s"], p.beta_s, low=D.BETA_RANGE_S[0], high=D.BETA_RANGE_S[1]))
    for label, idx in (("Sensor r", p.sensor), ("Actuator q", p.actuator), (LABELS["mode"], p.mode),
                       (LABELS["load_element"], p.load_element)):  # 1-based, as the sliders show them
        ask(lambda label=label, idx=idx: check.integer(label, gui_number(idx), 1, max(p.n, 1)))
    ask(lambda: check.real(LABELS["sigma_per_s"], p.sigma_per_s, low=rate[0], high=rate[1]))
    if p.omega_rad_s is not None:
        ask(lambda: check.real(LABELS["omega_rad_s"], p.omega_rad_s, low=rate[0], high=rate[1]))
    if p.gains is not None:
        ask(lambda: gains(*p.gains))
    ask(lambda: check.choice("Design on", p.design_on, D.DESIGN_ON))
    ask(lambda: check.choice("Load case", p.scenario, tuple(SCENARIOS.values())))
    ask(lambda: Scenario(kind=p.scenario if p.scenario in SCENARIOS.values() else "release",
                         force_n=p.force_n,
                         frequency_hz=p.frequency_hz if p.scenario == "harmonic" else None))
    ask(lambda: check.choice("Integrator", p.method, tuple(METHODS.values())))
    ask(lambda: check.real("Duration (s)", p.duration_s, low=duration[0], high=duration[1]))
    ask(lambda: check.real(LABELS["newmark_dt_s"], p.newmark_dt_s, low=dt[0], high=dt[1]))
    if p.force_limit_n is not None:
        ask(lambda: check.positive(LABELS["force_limit_n"], p.force_limit_n))
        if p.method != "newmark":
            out.append(f"{LABELS['force_limit_n']} needs {LABELS['method']} = Newmark: a saturating actuator "
                       "makes the loop nonlinear, so there is no closed form.")
    out += loop_problems(p)
    return [gui_words(message) for message in out]


def loop_problems(p: Params) -> list[str]:
    """Messages for the plant, controller and delay inputs (the Real beam tab)."""
    out: list[str] = []
    ask = _asker(out)

    ask(lambda: check.choice(LABELS["plant"], p.plant, D.PLANTS))
    ask(lambda: check.choice(LABELS["controller"], p.controller, D.CONTROLLERS))
    for name in ("dvf_gain", "ppf_gain"):
        if getattr(p, name) is not None:
            ask(lambda name=name: check.positive(LABELS[name], getattr(p, name), high=D.GAIN_LIMIT))
    ask(lambda: check.real(LABELS["ppf_damping"], p.ppf_damping, low=0.0, high=10.0))
    ask(lambda: check.integer(LABELS["ppf_mode"], gui_number(p.ppf_mode), 1, max(p.n, 1)))
    low, high = D.DASHBOARD_DELAY_RANGE_S
    ask(lambda: check.real(LABELS["delay_s"], p.delay_s * 1e3, low=low * 1e3, high=high * 1e3))
    if p.delay_s > 0 and p.controller == "ppf":
        out.append(f"{LABELS['delay_s']} works with PD and DVF; the delayed PPF loop is not modelled: set τ = 0.")
    if p.delay_s > 0 and p.newmark_dt_s > p.delay_s:
        out.append(f"{LABELS['delay_s']} = {p.delay_s * 1e3:g} ms is shorter than the {LABELS['newmark_dt_s']} "
                   f"{p.newmark_dt_s:g} s the delayed loop is stepped with: use a step ≤ τ.")
    if p.controller == "ppf" and p.scenario not in ("release", "impulse"):
        out.append("The PPF loop is simulated in free vibration only: choose the load case "
                   "Release or Kick.")
    if p.force_limit_n is not None and (p.controller == "ppf" or p.delay_s > 0):
        out.append(f"{LABELS['force_limit_n']} works with PD and DVF without a delay only: set it to 0.")
    return out
