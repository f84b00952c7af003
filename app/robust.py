"""The "Robust" tab: will the design work on the real beam? On request, for the current inputs:
PD (the current design) beside velocity feedback and PPF (gains by the core's rule) on the design
model and on the real beam, the margins of the current design, and the N × stiffness map.

Each request is a heavy-lane job of the laboratory's queue, its numerics in the scheduler's child
process (`lane`), with its time estimate (`costs`), a progress bar and Cancel (checked between its
steps); a result stays shown, marked stale, once an input it read changes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import beamavc_core as core
from beamavc_core.compare import COMPARE_DURATION_S, compare_controllers
from beamavc_core.controllers import pd, tuned
from beamavc_core.defaults import MATERIAL_SPREAD, MAX_ELEMENTS, PLANTS
from beamavc_core.judge import beam_stability_map
from beamavc_core.robustness import robustness

from . import charts, costs, plots
from .explore import NOT_YET, load_case
from .params import LABELS, gui_number, gui_words
from .scheduler import Cancelled

WHAT = {"compare": "comparing the controllers", "map": "computing the N × stiffness map"}
BUTTONS = {"compare": "Compare controllers", "map": "Compute N × stiffness map"}
MARGINS_FOLDER = "Margins of the PD design"
PLANT_NAMES = {"model": "model", "beam": "real beam"}
KINDS = {"pd": "PD", "dvf": "DVF", "ppf": "PPF"}
_LABELS = {**LABELS, "beam": "Geometry and material", "damping_fit": "Damping", "gains": "Gains by hand",
           "design_on": "Design on damped model", "r/N": "Sensor r / N", "q/N": "Actuator q / N"}
# the inputs the controller comparison does not read (its load case is free vibration over 0.5 s)
_NOT_COMPARED = ("method", "newmark_dt_s", "duration_s", "force_limit_n", "frequency_hz")


def compare_inputs(snap) -> dict:
    """What the comparison and the margins read: every input except those in _NOT_COMPARED."""
    p = snap.params
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(p) if f.name not in _NOT_COMPARED}


def map_inputs(snap) -> dict:
    """What the map reads: the beam, α and β, r and q as fractions of N, mode d, σ, the design."""
    p, d = snap.params, snap.damping
    return {"beam": p.beam, "damping_fit": (d.alpha_per_s, d.beta_s), "r/N": gui_number(p.sensor) / p.n,
            "q/N": gui_number(p.actuator) / p.n, "mode": p.mode, "sigma_per_s": p.sigma_per_s,
            "design_on": p.design_on}


def changed(old: dict, new: dict) -> list[str]:
    """The GUI labels of the inputs whose values differ."""
    return [_LABELS[k] for k in old if old[k] != new.get(k)]


@dataclasses.dataclass(frozen=True)
class Comparison:
    """One press of "Compare controllers": the rows (compare.ControllerReadout, model then beam),
    why a controller is missing (kind → message), margins per plant (PD only), the load case."""

    pd_label: str
    inputs: dict
    sensor: int
    actuator: int
    mode: int
    n: int
    rows: tuple
    missing: dict
    margins: dict
    load_text: str


def run_comparison(snap, job) -> Comparison:
    """The three controllers, tuned on the design model, on both plants, and the PD margins
    (each core call in the job's lane; Cancel is checked between them)."""
    p, modes, damping = snap.params, snap.modes, snap.damping
    where = {"sensor": p.sensor, "actuator": p.actuator}
    scenario, load_text = load_case(p, "PPF's response")
    controllers, missing = [], {}
    if snap.loop is None:
        missing["pd"] = snap.design_error or "no controller"
    else:
        controllers.append(pd(snap.loop.F, snap.loop.T))
    steps = 6
    for k, kind in enumerate(("dvf", "ppf")):
        job.progress(k / steps)
        try:
            controllers.append(job.compute(tuned, modes, damping, kind=kind, mode=p.mode, **where))
        except core.DesignError as exc:
            missing[kind] = gui_words(str(exc))
    rows = []
    for k, plant in enumerate(PLANTS):
        job.progress((2 + k) / steps)
        rows += job.compute(compare_controllers, modes, damping, controllers=controllers, mode=p.mode,
                            plants=(plant,), scenario=scenario, count=MAX_ELEMENTS, **where)
    margins = {}
    for k, plant in enumerate(PLANTS if snap.loop is not None else ()):
        job.progress((4 + k) / steps)
        margins[plant] = job.compute(robustness, modes, damping, F=snap.loop.F, T=snap.loop.T, mode=p.mode,
                                     plant=plant, **where)
    job.progress(1.0)
    pd_label = "PD (gains by hand)" if p.gains is not None else "PD (current design)"
    return Comparison(pd_label, compare_inputs(snap), p.sensor, p.actuator, p.mode, p.n, tuple(rows), missing, margins,
                      load_text)


def _gains(c) -> str:
    if c.kind == "pd":
        return f"F = {plots.fmt(c.F)} N/m, T = {plots.fmt(c.T)} N s/m"
    if c.kind == "dvf":
        return f"g = {plots.fmt(c.gain)} N s/m"
    return (f"g = {plots.fmt(c.gain)} N/m, ω_f = {plots.fmt(c.filter_omega_rad_s)} rad/s, "
            f"ζ_f = {plots.fmt(c.filter_damping)}")


def _verdict(row) -> str:
    if row.stable:
        return "stable"
    grows = ", ".join(str(gui_number(k)) for k in row.unstable_modes) or "filter"
    return f"**unstable** ({grows})"


def _sub(k: int) -> str:
    return str(k).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def compare_md(c: Comparison) -> str:
    """The comparison table (markdown): gains, then per controller and plant the target mode's
    decay, the slowest mode's, the peak control force and the verdict (3 digits: it must fit)."""
    d = gui_number(c.mode)
    names = {"pd": c.pd_label, "dvf": "DVF (gain rule)", "ppf": "PPF (gain rule)"}
    lines = [f"**r = {gui_number(c.sensor)}, q = {gui_number(c.actuator)}, mode {d}, N = {c.n}.** σ{_sub(d)}: "
             f"mode {d}'s decay rate, slowest (k): mode k's (1/s); peak |u| (N) in {COMPARE_DURATION_S:g} s "
             f"after a {c.load_text}."]
    shown = {row.controller.kind: row.controller for row in c.rows}
    for kind, name in names.items():
        what = _gains(shown[kind]) if kind in shown else f"none — {c.missing.get(kind, '')}"
        lines.append(f"- {name}: {what}")
    lines += ["", _row("", (f"σ{_sub(d)}", "slowest", "peak \\|u\\|", "verdict")),
              _row("---", ("---:", "---:", "---:", "---"))]
    for row in c.rows:
        slow = int(np.argmin(row.sigma))
        peak = "grows" if row.diverged else plots.fmt(row.peak_force_n, 3)
        lines.append(_row(f"{KINDS[row.controller.kind]} {row.plant}",
                          (plots.fmt(row.sigma[c.mode], 3), f"{plots.fmt(row.sigma[slow], 3)} ({gui_number(slow)})",
                           peak, _verdict(row))))
    return "\n".join(lines)


def _row(label: str, cells) -> str:
    return f"| {label} | " + " | ".join(cells) + " |"


def _delay_text(dm) -> str:
    if not dm.stable_at_delay:
        return "0 (unstable)"
    if not math.isfinite(dm.critical_delay_s):
        return "none"
    return f"{plots.fmt(dm.critical_delay_s * 1e3)} ms"


def _margin_text(gm: float) -> str:
    return "∞" if not math.isfinite(gm) else f"{plots.fmt(gm)} ({plots.fmt(20 * math.log10(gm), 3)} dB)"


def _pole_text(s: complex) -> str:
    return f"{plots.fmt(s.real)} {'+' if s.imag >= 0 else '−'} {plots.fmt(abs(s.imag))}i"


def _phase_text(pm_deg: float) -> str:
    return f"{plots.fmt(pm_deg, 3)}°" if math.isfinite(pm_deg) else "∞"


def margins_md(c: Comparison) -> str:
    """The PD design's margins on both plants (markdown)."""
    if not c.margins:
        return "No PD controller: no margins (make a design or give the gains by hand)."
    rob = [c.margins[p] for p in PLANTS]
    pct, d = f"{100 * MATERIAL_SPREAD:g} %", gui_number(c.mode)
    lines = [f"E, ρ ∓{pct}: how far mode {d}'s pole moves (1/s), ⚠: the loop unstable there; critical delay: "
             "the loop delay that makes it unstable.", "",
             _row("", (PLANT_NAMES[p] for p in PLANTS)), _row("---", ("---:" for _ in PLANTS)),
             _row("gain margin", (_margin_text(r.margins.gain_margin) for r in rob)),
             _row("phase margin", (_phase_text(r.margins.phase_margin_deg) for r in rob)),
             _row("critical delay", (_delay_text(r.delay) for r in rob)),
             _row(f"mode {d}'s pole (1/s)", (_pole_text(r.nominal_pole) for r in rob))]
    for name, label in (("youngs_modulus_pa", "E"), ("density_kg_m3", "ρ")):
        cells = []
        for r in rob:
            low, high = (s for s in r.shifts if s.parameter == name)
            flag = "" if low.stable and high.stable else " ⚠"
            cells.append(f"{plots.fmt(low.shift_per_s, 3)} / {plots.fmt(high.shift_per_s, 3)}{flag}")
        lines.append(_row(f"{label} −{pct} / +{pct}", cells))
    return "\n".join(lines)


def map_md(smap, inputs: dict, n: int) -> str:
    """The map's summary: where the design holds on the beam."""
    counts = []
    for k, s in enumerate(smap.stiffness):
        feas = smap.feasible[k]
        counts.append(f"{s} {int((feas & smap.stable_beam[k]).sum())} of {int(feas.sum())} "
                      f"({int((feas & smap.stable_model[k]).sum())})")
    top = int(smap.n_values[-1])
    framed = f"framed: the current N = {n}" if n <= top else f"the current N = {n} is beyond the map"
    return (f"Mode {gui_number(inputs['mode'])} to σ = {plots.fmt(inputs['sigma_per_s'])} 1/s at Ω = ω_d, r and q "
            f"nearest {plots.fmt(inputs['r/N'], 3)} L and {plots.fmt(inputs['q/N'], 3)} L, the current α, β. "
            f"Designs stable on the real beam (○ and on the model): {', '.join(counts)}; {framed}.")


class Robust:
    """The Robust tab of one laboratory."""

    def __init__(self, gui, lab, container):
        self.lab = lab
        self.comparison: Comparison | None = None
        self.smap, self.map_for, self._framed = None, None, None
        with container:
            self.job_md = gui.add_markdown("")
            self.job_progress = gui.add_progress_bar(0.0, visible=False)
            self.cancel = gui.add_button("Cancel", visible=False, hint="Stop the computation of this tab.")
            with gui.add_folder("Controllers on the model and on the real beam"):
                self.compare_button = gui.add_button(
                    BUTTONS["compare"], hint="Tune DVF (u = −g ẏ_r) and PPF (a filter η at ω_d, ζ_f = 0.3, "
                                             "u = g η) for the current r, q and mode d: the g that maximises "
                                             "mode d's decay with the loop stable on the design model. Judge "
                                             "all three on the model and on the real (finite-element) beam; "
                                             "the PD loop's margins.")
                self.table_md = gui.add_markdown("")
            with gui.add_folder(MARGINS_FOLDER, expand_by_default=False):  # folded: the map fits below
                self.margins_md = gui.add_markdown("Press Compare controllers.")
            with gui.add_folder("Stable on the real beam? (N × stiffness)", expand_by_default=False):
                self.map_button = gui.add_button(
                    BUTTONS["map"], hint="Make the current design (r, q at the same place along the beam) on "
                                         "the model of every N = 1…40 and both joint stiffnesses; judge each "
                                         "on the real beam.")
                self.map_chart = charts.add(gui, "beam-map", visible=False)
                self.map_md = gui.add_markdown("")
        self.compare_button.on_click(lambda _: self.submit("compare"))
        self.map_button.on_click(lambda _: self.submit("map"))
        self.cancel.on_click(lambda _: self.lab.jobs.cancel(key="robust"))

    def submit(self, key: str) -> bool:
        """Queue the request in the heavy lane (a repeat of a pending or running one is ignored)."""
        try:
            snap = self.lab.snapshot
            if snap is None:
                self.job_md.content = NOT_YET
                return False
            return self.lab.run_job(f"robust:{key}", lambda job: self._guard(job, key), heavy=True,
                                    token=(key, snap.params), on_progress=self._progress)
        except Exception as exc:  # a GUI callback: never a traceback, never a dead button
            self.lab.jobs.note(f"request robust:{key}", exc)
            self.job_failed(key)
            return False

    def _progress(self, fraction: float) -> None:
        self.job_progress.value = 100.0 * fraction

    def _guard(self, job, key: str) -> None:
        """One request: progress and Cancel shown while it runs; refusals become a message."""
        snap = self.lab.snapshot
        cost_s = costs.controllers_s(snap.params.n) if key == "compare" else costs.BEAM_MAP_S
        self.job_md.content = f"{WHAT[key][0].upper()}{WHAT[key][1:]}, about {cost_s:.2g} s… (Cancel stops it)"
        self.job_progress.value, self.job_progress.visible, self.cancel.visible = 0.0, True, True
        try:
            (self._compare if key == "compare" else self._map)(job, snap)
            self.job_md.content = ""
        except core.BeamAVCError as exc:
            self.job_md.content = f"**Not done:** {gui_words(str(exc))}"
        except Cancelled:
            self.job_md.content = f"Cancelled {WHAT[key]}."
            raise
        finally:
            self.job_progress.visible = self.cancel.visible = False

    def job_failed(self, key: str) -> None:
        """A job raised something unexpected (the scheduler logged it): a plain message here."""
        what = WHAT.get(key.split(":")[-1], "working")
        self.job_md.content = (f"**Something went wrong** while {what} (noted in the server's log). Try again, "
                               "or change a value first.")

    def _compare(self, job, snap) -> None:
        self.comparison = run_comparison(snap, job)
        self.follow(self.lab.snapshot)  # the newest: inputs changed meanwhile make it stale at once

    def _map(self, job, snap) -> None:
        p, inputs = snap.params, map_inputs(snap)
        self.smap = job.compute(beam_stability_map, snap.modes.model.beam, snap.damping,
                                sensor_fraction=inputs["r/N"], actuator_fraction=inputs["q/N"], mode=p.mode,
                                sigma_per_s=p.sigma_per_s, design_on=p.design_on, progress=True)
        self.map_for, self._framed = inputs, None
        self.follow(self.lab.snapshot)

    def follow(self, snap) -> None:
        """A new snapshot: results made for other inputs are marked stale; the map's frame moves."""
        if self.comparison is not None:
            stale = self._stale(self.comparison.inputs, compare_inputs(snap), "compare")
            _show(self.table_md, stale + compare_md(self.comparison))
            _show(self.margins_md, stale + margins_md(self.comparison))
        if self.smap is not None:
            p = snap.params
            if self._framed != (p.n, p.stiffness):
                self.map_chart.figure = charts.beam_map(self.smap, self.map_for["mode"], (p.n, p.stiffness))
                self.map_chart.visible, self._framed = True, (p.n, p.stiffness)
            stale = self._stale(self.map_for, map_inputs(snap), "map")
            _show(self.map_md, stale + map_md(self.smap, self.map_for, p.n))

    @staticmethod
    def _stale(old: dict, new: dict, key: str) -> str:
        names = changed(old, new)
        if not names:
            return ""
        return f"**Stale:** computed before {', '.join(names)} changed; press {BUTTONS[key]} again.  \n"


def _show(handle, text: str) -> None:
    """Set a markdown's text only when it changes (every recomputation calls `follow`)."""
    if handle.content != text:
        handle.content = text
