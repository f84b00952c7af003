"""The "Real beam" tab: which plant the loop is judged on, which controller, the loop delay.

The inputs are Params fields (`RealBeamInputs`, part of the Panels); the verdict and the
controller actually used are readouts of the Snapshot; the per-mode table (the model beside
the beam, `judge.compare_plants`) and the critical delay (`delay.delay_margin`) are one
scheduler job, run while the tab is shown (`RealBeam`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from beamavc_core import defaults as D
from beamavc_core.controllers import controller_loop, pd
from beamavc_core.delay import delay_margin
from beamavc_core.judge import SHOWN_MODES, compare_plants
from beamavc_core.numbering import mode_list
from beamavc_core.plant import plant_for

from .compute import Snapshot
from .params import CONTROLLER_NAMES, LABELS, PLANT_NAMES, Params, element_index, gui_number, number

TAB = "Real beam"
JOB = "realbeam"
_PLANTS = {"The design model (N elements)": "model", "The real beam (FE Euler–Bernoulli)": "beam"}
_CONTROLLERS = {label: kind for kind, label in CONTROLLER_NAMES.items()}
WAITING = "*computing the table and the critical delay…*"


def _label(choices: dict[str, str], value: str) -> str:
    return next(label for label, v in choices.items() if v == value)


class RealBeamInputs:
    """The tab's inputs and readouts (built inside the tab's container by the Panels)."""

    def __init__(self, gui):
        self.plant = gui.add_dropdown(
            LABELS["plant"], tuple(_PLANTS),
            hint="Where the controller is judged and simulated: on the N-element model it was designed on, or "
                 "on the real steel beam (Euler–Bernoulli finite elements, modes 1–10 converged). The design "
                 "is always made on the model.")
        self.controller = gui.add_dropdown(
            LABELS["controller"], tuple(_CONTROLLERS),
            hint="PD: u = −(F y_r + T ẏ_r), placed in the Control tab (or by hand). DVF: u = −g ẏ_r. "
                 "PPF: a resonant filter η̈ + 2ζ_f ω_f η̇ + ω_f² η = ω_f² y_r and u = g η.")
        self.dvf_rule = gui.add_checkbox(
            "DVF gain by the rule", True,
            hint="The gain g that maximises mode d's decay with the loop stable on the design model "
                 "(README: The real beam). Untick to set g yourself, starting from the rule's value.")
        self.dvf_gain = gui.add_number(LABELS["dvf_gain"], 10.0, min=0.0, step=0.1, visible=False,
                                       hint="DVF gain g: force per m/s of sensor velocity (N s/m).")
        self.ppf_rule = gui.add_checkbox(
            "PPF gain by the rule", True,
            hint="The gain g that maximises the tuned mode's (and the filter's) decay with the loop stable "
                 "on the design model, below half the static limit 1/H_rq(0). Untick to set g yourself "
                 "(from its value).")
        self.ppf_gain = gui.add_number(LABELS["ppf_gain"], 1000.0, min=0.0, step=1.0, visible=False,
                                       hint="PPF gain g: force per metre of filter output η (N/m).")
        self.ppf_damping = gui.add_number(LABELS["ppf_damping"], D.PPF_DAMPING, min=0.0, max=10.0, step=0.01,
                                          hint="Damping ratio ζ_f of the PPF filter (0.3 by default).")
        self.ppf_mode = gui.add_slider(LABELS["ppf_mode"], 1, 10, 1, 1,
                                       hint="The mode whose frequency ω_f the PPF filter is tuned to "
                                            "(1 = the slowest); the rule damps this mode.")
        self.delay = gui.add_slider(
            LABELS["delay_s"], D.DASHBOARD_DELAY_RANGE_S[0] * 1e3, D.DASHBOARD_DELAY_RANGE_S[1] * 1e3, 0.05, 0.0,
            hint="Sensor, DSP and actuator latency τ (0–5 ms), PD and DVF: u(t) uses y_r(t − τ). A placed "
                 "PD compensates it exactly; the AVC-on simulation is Newmark stepped with the delayed force.")
        self.delay_md = gui.add_markdown("")
        self.verdict_md = gui.add_markdown("")
        self.controller_md = gui.add_markdown("")
        self.gap_md = gui.add_markdown("")
        self.table_md = gui.add_markdown("")
        self.inputs = (self.plant, self.controller, self.dvf_rule, self.dvf_gain, self.ppf_rule, self.ppf_gain,
                       self.ppf_damping, self.ppf_mode, self.delay)

    def read(self) -> dict:
        """This tab's Params fields from the inputs (by name)."""
        return dict(
            plant=_PLANTS.get(self.plant.value, str(self.plant.value)),
            controller=_CONTROLLERS.get(self.controller.value, str(self.controller.value)),
            dvf_gain=None if self.dvf_rule.value else number(self.dvf_gain.value),
            ppf_gain=None if self.ppf_rule.value else number(self.ppf_gain.value),
            ppf_damping=number(self.ppf_damping.value), ppf_mode=element_index(self.ppf_mode.value),
            delay_s=number(self.delay.value) / 1e3)

    def write(self, p: Params) -> None:
        """Show p's fields in the inputs (the caller silences their callbacks)."""
        self.plant.value = _label(_PLANTS, p.plant)
        self.controller.value = CONTROLLER_NAMES[p.controller]
        self.dvf_rule.value, self.ppf_rule.value = p.dvf_gain is None, p.ppf_gain is None
        if p.dvf_gain is not None:
            self.dvf_gain.value = p.dvf_gain
        if p.ppf_gain is not None:
            self.ppf_gain.value = p.ppf_gain
        self.ppf_damping.value, self.ppf_mode.value = p.ppf_damping, gui_number(p.ppf_mode)
        self.delay.value = p.delay_s * 1e3
        self.follow_switches()

    def follow_switches(self) -> None:
        kind = _CONTROLLERS.get(self.controller.value)
        self.dvf_rule.visible = kind == "dvf"
        self.dvf_gain.visible = kind == "dvf" and not self.dvf_rule.value
        self.ppf_rule.visible = self.ppf_damping.visible = self.ppf_mode.visible = kind == "ppf"
        self.ppf_gain.visible = kind == "ppf" and not self.ppf_rule.value

    def set_n(self, n: int) -> None:
        self.ppf_mode.max = n

    def show(self, snap: Snapshot) -> None:
        """The readouts that come with the snapshot (the job's wait for the job)."""
        self.verdict_md.content = verdict_md(snap)
        self.controller_md.content = controller_md(snap)
        self.table_md.content, self.gap_md.content, self.delay_md.content = WAITING, "", ""


def _fmt(x: float, digits: int = 4) -> str:
    from .plots import fmt
    return fmt(x, digits)


def _pole(s: complex) -> str:
    return f"{_fmt(s.real)} {'+' if s.imag >= 0 else '−'} {_fmt(abs(s.imag))} i s⁻¹"


def verdict_md(snap: Snapshot) -> str:
    """One line: the loop shown, on which plant, and its verdict."""
    p, cl = snap.params, snap.loop
    where = f"{CONTROLLER_NAMES[p.controller]} on **{PLANT_NAMES[p.plant]}**"
    if p.delay_s > 0:
        where += f" with τ = {_fmt(p.delay_s * 1e3)} ms"
    if cl is None:
        return f"{where}: **no controller** — {snap.design_error}"
    if cl.stable:
        return f"{where}: closed loop **STABLE**, slowest decay σ = {_fmt(-cl.spectral_abscissa)} s⁻¹"
    grow = mode_list(cl.unstable_modes) if cl.unstable_modes else "a root of the delayed loop"
    return f"{where}: closed loop **UNSTABLE** ({grow} grows; abscissa {_fmt(cl.spectral_abscissa)} s⁻¹)"


def controller_md(snap: Snapshot) -> str:
    """The controller actually used (a rule's gain is a readout, never written into an input)."""
    j = snap.judged
    if j is None:  # the paper's loop (or none)
        cl = snap.loop
        by_hand = " (by hand)" if snap.params.gains is not None else ""
        return "" if cl is None else f"Used: **F = {_fmt(cl.F)} N/m, T = {_fmt(cl.T)} N s/m**{by_hand}"
    c, how = j.controller, " (by the rule)" if j.by_rule else ""
    if c.kind == "dvf":
        return f"Used: u = −g ẏ_r, **g = {_fmt(c.gain)} N s/m**{how}"
    if c.kind == "ppf":
        return (f"Used: **g = {_fmt(c.gain)} N/m**{how}, ω_f = {_fmt(c.filter_omega_rad_s)} rad/s, "
                f"ζ_f = {_fmt(c.filter_damping, 3)}; filter pole {_pole(j.filter_pole)}")
    d = j.design
    if d is not None and snap.params.delay_s > 0:
        return (f"Used: **F = {_fmt(c.F)} N/m, T = {_fmt(c.T)} N s/m**, placing −{_fmt(d.sigma_per_s)} ± "
                f"{_fmt(d.omega_rad_s)} i with τ = {_fmt(d.delay_s * 1e3)} ms compensated exactly "
                f"(residual {d.residual:.1e})")
    return f"Used: **F = {_fmt(c.F)} N/m, T = {_fmt(c.T)} N s/m**{' (by hand)' if d is None else ''}"


@dataclasses.dataclass(frozen=True)
class Analysis:
    """The job's result: markdown of the table, the gap line and the critical delay; and the
    numbers behind them (critical_delay_s [s], inf: none; nan: not for this controller)."""

    table: str
    gap: str
    delay: str
    critical_delay_s: float


def analysis(snap: Snapshot) -> Analysis:
    """Per-mode table (model beside beam), the ω₁ gap and the critical delay (pure; ~10–100 ms)."""
    p, j, modes, damping = snap.params, snap.judged, snap.modes, snap.damping
    if snap.loop is None:
        return Analysis("No controller: nothing to compare.", "", "", float("nan"))
    c = j.controller if j is not None else pd(snap.loop.F, snap.loop.T)  # None: the paper's loop
    plant, design = (j.plant, j.design) if j is not None else (plant_for(modes, plant="model"), snap.design)
    beam = plant_for(modes, plant="beam")
    d = p.mode if c.kind != "ppf" else p.ppf_mode
    if c.kind == "ppf":  # the shown plant's loop is the snapshot's; the other one computed here
        other = beam if plant.kind == "model" else plant_for(modes, plant="model")
        lp = controller_loop(other.modes, damping, controller=c, sensor=other.coordinate(p.sensor),
                             actuator=other.coordinate(p.actuator))
        pairs = [(snap.loop.sigma_closed, complex(snap.loop.damped.mode_poles[d])),
                 (lp.sigma, complex(lp.mode_poles[d]))]
        sig, poles = zip(*(pairs if plant.kind == "model" else pairs[::-1]))
    else:
        cmp = compare_plants(modes, damping, sensor=p.sensor, actuator=p.actuator, F=c.pd_gains[0],
                             T=c.pd_gains[1], mode=d, beam=beam)
        sig, poles = [cmp.model_sigma_closed, cmp.beam_sigma_closed], [cmp.placed_pole_model, cmp.placed_pole_beam]
    table = _table(modes.f_hz, beam.modes.f_hz, sig[0], sig[1], p.delay_s)
    w_model, w_beam = float(modes.omega_rad_s[0]), float(beam.modes.omega_rad_s[0])
    gap = (f"The model's ω₁ = {_fmt(w_model)} rad/s is {_fmt(w_model / w_beam)} × the beam's "
           f"{_fmt(w_beam)} rad/s ({_fmt(100 * (w_model / w_beam - 1), 3)} %). Mode {gui_number(d)}'s pole: "
           f"{_pole(poles[0])} on the model, {_pole(poles[1])} on the beam")
    if design is not None:
        gap += f" (placed at {_pole(design.target)})"
    if c.kind == "ppf":
        return Analysis(table, gap + ".", "Critical delay: not modelled for PPF (PD and DVF only).", float("nan"))
    r, q = plant.coordinate(p.sensor), plant.coordinate(p.actuator)
    m = delay_margin(plant.modes, damping, sensor=r, actuator=q, F=c.pd_gains[0], T=c.pd_gains[1],
                     delay_s=p.delay_s)
    return Analysis(table, gap + ".", _delay_text(m, plant.kind), m.critical_delay_s)


def _delay_text(m, kind: str) -> str:
    on = f"on {PLANT_NAMES[kind]}"
    if not m.stable_at_delay:
        return f"**Critical delay:** the loop is already unstable {on} at τ = {_fmt(m.delay_s * 1e3)} ms."
    if not np.isfinite(m.critical_delay_s):
        return f"**Critical delay:** none — no delay destabilises this loop {on}."
    return (f"**Critical delay: {_fmt(m.critical_delay_s * 1e3)} ms** {on} (a pole reaches the jω axis at "
            f"ω = {_fmt(m.crossing_rad_s)} rad/s); stable for τ in [{_fmt(m.lower_delay_s * 1e3)}, "
            f"{_fmt(m.critical_delay_s * 1e3)}) ms.")


def _table(f_model, f_beam, s_model, s_beam, delay_s: float) -> str:
    rows = ["| mode | model f (Hz) | beam f (Hz) | model σ closed (s⁻¹) | beam σ closed (s⁻¹) |",
            "|---:|---:|---:|---:|---:|"]
    for k in range(min(SHOWN_MODES, len(f_model), len(f_beam))):
        grow = lambda s: " ⚠" if s < 0 else ""  # noqa: E731
        rows.append(f"| {gui_number(k)} | {_fmt(f_model[k])} | {_fmt(f_beam[k])} | {_fmt(s_model[k])}{grow(s_model[k])}"
                    f" | {_fmt(s_beam[k])}{grow(s_beam[k])} |")
    note = " (without the delay; the verdict above includes it)" if delay_s > 0 else ""
    return f"**Per mode, the same controller on both plants**{note}  \n" + "\n".join(rows)


class RealBeam:
    """Runs the tab's job for the newest snapshot while the tab is shown."""

    def __init__(self, lab, inputs: RealBeamInputs):
        self.lab, self.ui = lab, inputs
        self.result: Analysis | None = None
        self._pending: Snapshot | None = None  # a snapshot whose analysis is not shown yet

    def follow(self, snap: Snapshot) -> None:
        """A new snapshot: its readouts now, its analysis when the tab is (or becomes) shown."""
        self.ui.show(snap)
        self._pending, self.result = snap, None
        self.tab_shown(self.lab.view.tab)

    def tab_shown(self, tab: str) -> None:
        snap = self._pending
        if tab == TAB and snap is not None:
            self._pending = None
            self.lab.run_job(JOB, lambda job: self._run(snap))

    def _run(self, snap: Snapshot) -> None:
        result = analysis(snap)
        if self.lab.snapshot is not snap:  # a newer snapshot came: its own job follows
            return
        self.result = result
        self.ui.table_md.content, self.ui.gap_md.content, self.ui.delay_md.content = (
            result.table, result.gap, result.delay)

    def job_failed(self) -> None:
        self.ui.table_md.content = ("**Something went wrong** while comparing the plants (noted in the "
                                    "server's log). Change a value to try again.")
