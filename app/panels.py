"""The GUI of one laboratory: inputs, readouts and plots. GUI numbers are 1-based here only."""

from __future__ import annotations

import math

import numpy as np
from viser import uplot

from beamavc_core import defaults as D

from . import charts, plots
from .compute import Snapshot
from .params import METHODS, PRESETS, SCENARIOS, VIEWS, Params, ViewParams
from .params import element_index, gui_number, number, remap_element, whole

_DAMPING = ("Rayleigh α, β", "Fit to ξ₁ at f₁ and ξ₂ at f₂")
_NUM = dict(x={"time": False})


def _key(choices: dict[str, str], value: str) -> str:
    """The dropdown label of a core value."""
    return next(label for label, v in choices.items() if v == value)


class Panels:
    """Builds every control; `read_*` turn them into frozen parameter sets."""

    def __init__(self, gui):
        self.gui = gui
        gui.add_markdown("**beamavc** — active vibration control of a cantilever beam "
                         "(N rigid elements, PD control u = −(F y_r + T ẏ_r))")
        self.status = gui.add_markdown("")
        self.view = gui.add_dropdown("Show", VIEWS, initial_value="Control",
                                     hint="Static: self-weight (horizontal). Mode: free vibration. "
                                          "Control: AVC on vs off (vertical).")
        with gui.add_folder("Presets"):
            self.presets = {name: gui.add_button(name) for name in PRESETS}
        with gui.add_folder("Beam model"):
            self.n = gui.add_slider("N elements", D.MIN_ELEMENTS, D.MAX_ELEMENTS, 1, D.DEFAULT_ELEMENTS)
            self.stiffness = gui.add_dropdown("Joint stiffness", ("paper", "consistent"))
            self.damping = gui.add_dropdown("Damping", _DAMPING)
            self.alpha = gui.add_number("α (1/s)", D.ALPHA_PER_S, min=0.0, step=0.001)
            self.beta = gui.add_number("β (s)", D.BETA_S, min=0.0, step=1e-6)
            self.xi1 = gui.add_number("ξ₁", 0.01, min=0.0, step=0.001, visible=False)
            self.xi2 = gui.add_number("ξ₂", 0.01, min=0.0, step=0.001, visible=False)
        with gui.add_folder("1 · Static"):
            self.static_md = gui.add_markdown("")
        with gui.add_folder("2 · Modes"):
            self.shown_mode = gui.add_slider("Show mode", 1, 10, 1, 1)
            self.mode_md = gui.add_markdown("")
            with gui.add_folder("All frequencies", expand_by_default=False):
                self.freq_md = gui.add_markdown("")
        with gui.add_folder("3 · Control"):
            self.sensor = gui.add_slider("Sensor r", 1, 10, 1, 10)
            self.actuator = gui.add_slider("Actuator q", 1, 10, 1, 1)
            self.mode = gui.add_slider("Control mode d", 1, 10, 1, 1)
            self.sigma = gui.add_slider("Target σ (1/s)", 0.1, 50.0, 0.1, 5.0)
            self.omega_auto = gui.add_checkbox("Ω = ω_d", True)
            self.omega = gui.add_number("Ω (rad/s)", 100.0, min=0.0, step=0.1, disabled=True)
            self.design_damped = gui.add_checkbox(
                "Design on damped model", False,
                hint="Off: against the undamped receptance, as the paper (the pole lands exactly "
                     "only without damping). On: the pole lands exactly in the damped loop.")
            self.manual = gui.add_checkbox("Gains by hand", False,
                                           hint="Use F and T below instead of the pole-placement design.")
            self.manual_F = gui.add_number("F (N/m)", D.PAPER_F_N_M, step=0.01, visible=False)
            self.manual_T = gui.add_number("T (N s/m)", D.PAPER_T_N_S_M, step=0.01, visible=False)
            self.design_md = gui.add_markdown("")
            self.verdict_md = gui.add_markdown("")
            self.pole_map = charts.add_pole_map(gui)
            self.decay_plot = charts.add_decay_plot(gui)
            with gui.add_folder("Poles per mode", expand_by_default=False):
                self.pole_md = gui.add_markdown("")
        with gui.add_folder("4 · Simulation"):
            self.scenario = gui.add_dropdown("Load case", tuple(SCENARIOS),
                                             hint="Or drag the blue beam sideways and let go.")
            self.load_element = gui.add_slider("Load at element", 1, 10, 1, 10)
            self.force = gui.add_number("Force (N) / impulse (N s)", 9.81, step=0.01)
            self.frequency = gui.add_number("Harmonic frequency (Hz)", 10.0, min=0.0, step=0.1, visible=False)
            self.method = gui.add_dropdown("Integrator", tuple(METHODS))
            self.newmark_dt = gui.add_number("Newmark step (s)", D.DT_S, min=D.DASHBOARD_DT_RANGE_S[0],
                                             max=D.DASHBOARD_DT_RANGE_S[1], step=1e-5)
            self.duration = gui.add_slider("Duration (s)", *D.DASHBOARD_DURATION_RANGE_S, 0.1, D.DURATION_S)
            self.play = gui.add_button("▶ Play")
            self.pause = gui.add_button("❚❚ Pause")
            self.reset = gui.add_button("↺ Reset")
            self.speed = gui.add_slider("Playback speed (log₁₀)", -3.0, 0.0, 0.1, -1.3)
            self.time_md = gui.add_markdown("")
            self.tip_plot = gui.add_uplot(
                (np.zeros(2), np.zeros(2), np.zeros(2)),
                (uplot.Series(label="t (s)"), uplot.Series(label="tip, AVC on (mm)", stroke="#1f6fc0", width=2),
                 uplot.Series(label="tip, AVC off (mm)", stroke="#999999", width=1.5)),
                title="Tip displacement", scales=_NUM, aspect=1.6)
            self.force_plot = gui.add_uplot(
                (np.zeros(2), np.zeros(2)),
                (uplot.Series(label="t (s)"), uplot.Series(label="control force (N)", stroke="#d0501e", width=2)),
                title="Control force u(t)", scales=_NUM, aspect=2.0)
        with gui.add_folder("Display"):
            self.auto_exaggeration = gui.add_checkbox("Automatic exaggeration", True)
            self.exaggeration = gui.add_slider("Exaggeration (log₁₀)", 0.0, 6.0, 0.1, 2.0)
            self.display_md = gui.add_markdown("")
        with gui.add_folder("Advanced: geometry and material", expand_by_default=False):
            self.length = gui.add_number("Length L (m)", 0.5, min=0.01, step=0.01)
            self.width = gui.add_number("Width b (m)", 0.04, min=0.001, step=0.001)
            self.height = gui.add_number("Thickness h (m)", 0.005, min=0.0001, step=0.0001)
            self.youngs = gui.add_number("Young's modulus E (GPa)", 210.0, min=0.001, step=1.0)
            self.density = gui.add_number("Density ρ (kg/m³)", 7800.0, min=1.0, step=10.0)
            self.gravity = gui.add_number("Gravity g (m/s²)", 9.81, min=0.0, step=0.01)
        self.params_inputs = (self.n, self.stiffness, self.damping, self.alpha, self.beta, self.xi1,
                              self.xi2, self.sensor, self.actuator, self.mode, self.sigma, self.omega_auto,
                              self.omega, self.design_damped, self.manual, self.manual_F, self.manual_T,
                              self.scenario, self.load_element, self.force, self.frequency,
                              self.method, self.newmark_dt,
                              self.duration, self.length, self.width, self.height, self.youngs,
                              self.density, self.gravity)
        self.view_inputs = (self.view, self.shown_mode, self.auto_exaggeration, self.exaggeration, self.speed)
        self._n_shown = 10

    def read_params(self) -> Params:
        v = lambda handle: number(handle.value)  # noqa: E731
        beam = (v(self.length), v(self.width), v(self.height), v(self.youngs) * 1e9, v(self.density),
                v(self.gravity))
        return Params(
            n=whole(self.n.value), stiffness=str(self.stiffness.value), beam=beam,
            damping_fit=self.damping.value == _DAMPING[1], alpha_per_s=v(self.alpha),
            beta_s=v(self.beta), xi1=v(self.xi1), xi2=v(self.xi2),
            sensor=element_index(self.sensor.value), actuator=element_index(self.actuator.value),
            mode=element_index(self.mode.value), sigma_per_s=v(self.sigma),
            omega_rad_s=None if self.omega_auto.value else v(self.omega),
            gains=(v(self.manual_F), v(self.manual_T)) if self.manual.value else None,
            scenario=SCENARIOS.get(self.scenario.value, str(self.scenario.value)), force_n=v(self.force),
            load_element=element_index(self.load_element.value), frequency_hz=v(self.frequency),
            method=METHODS.get(self.method.value, str(self.method.value)), newmark_dt_s=v(self.newmark_dt),
            design_on="damped" if self.design_damped.value else "undamped", duration_s=v(self.duration))

    def read_view(self) -> ViewParams:
        view = self.view.value if self.view.value in VIEWS else "Control"
        speed = number(self.speed.value)
        exaggeration = number(self.exaggeration.value)
        return ViewParams(view=view, shown_mode=element_index(self.shown_mode.value),
                          auto_exaggeration=bool(self.auto_exaggeration.value),
                          log10_exaggeration=min(max(exaggeration, 0.0), 6.0) if math.isfinite(exaggeration) else 2.0,
                          speed=10 ** min(max(speed, -3.0), 0.0) if math.isfinite(speed) else 0.05)

    def follow_n(self) -> None:
        """Keep r, q, d and the shown mode at the same place along the beam when N changes."""
        new_n, old_n = whole(self.n.value), self._n_shown
        if not D.MIN_ELEMENTS <= new_n <= D.MAX_ELEMENTS or new_n == old_n:
            return
        self._n_shown = new_n
        for handle in (self.sensor, self.actuator, self.load_element, self.mode, self.shown_mode):
            handle.max = new_n
            is_place = handle in (self.sensor, self.actuator, self.load_element)
            k = whole(handle.value)
            handle.value = remap_element(k, old_n, new_n) if is_place else min(max(k, 1), new_n)

    def follow_switches(self) -> None:
        fit = self.damping.value == _DAMPING[1]
        self.alpha.visible = self.beta.visible = not fit
        self.xi1.visible = self.xi2.visible = fit
        self.omega.disabled = bool(self.omega_auto.value)
        self.manual_F.visible = self.manual_T.visible = bool(self.manual.value)
        self.frequency.visible = SCENARIOS.get(self.scenario.value) == "harmonic"
        self.newmark_dt.visible = METHODS.get(self.method.value) == "newmark"

    def apply(self, p: Params) -> None:
        """Set the inputs to a preset (each assignment fires its callbacks)."""
        self.n.value = p.n
        self.stiffness.value = p.stiffness
        self.damping.value = _DAMPING[1] if p.damping_fit else _DAMPING[0]
        self.alpha.value, self.beta.value = p.alpha_per_s, p.beta_s
        self.sensor.value, self.actuator.value = gui_number(p.sensor), gui_number(p.actuator)
        self.load_element.value = gui_number(p.load_element)
        self.mode.value, self.sigma.value = gui_number(p.mode), p.sigma_per_s
        self.omega_auto.value = p.omega_rad_s is None
        self.design_damped.value = p.design_on == "damped"
        self.manual.value = p.gains is not None
        if p.gains is not None:
            self.manual_F.value, self.manual_T.value = p.gains
        self.xi1.value, self.xi2.value = p.xi1, p.xi2
        self.scenario.value = _key(SCENARIOS, p.scenario)
        self.method.value = _key(METHODS, p.method)
        self.force.value, self.frequency.value = p.force_n, p.frequency_hz
        self.newmark_dt.value, self.duration.value = p.newmark_dt_s, p.duration_s
        length, width, height, youngs, density, gravity = p.beam
        for handle, value in ((self.length, length), (self.width, width), (self.height, height),
                              (self.youngs, youngs / 1e9), (self.density, density), (self.gravity, gravity)):
            handle.value = value

    def apply_state(self, state: dict) -> None:
        """Set the inputs to a loaded lab state (beamavc_core.export.load_lab_state)."""
        beam, damping = state["beam"], state["damping"]
        self.n.value = state["n"]
        self.stiffness.value = state["stiffness"]
        self.damping.value = _DAMPING[0]
        self.alpha.value = 0.0 if damping is None else damping.alpha_per_s
        self.beta.value = 0.0 if damping is None else damping.beta_s
        for handle, value in ((self.length, beam.length_m), (self.width, beam.width_m),
                              (self.height, beam.height_m), (self.youngs, beam.youngs_modulus_pa / 1e9),
                              (self.density, beam.density_kg_m3), (self.gravity, beam.gravity_m_s2)):
            handle.value = value
        self.sensor.value, self.actuator.value = gui_number(state["sensor"]), gui_number(state["actuator"])
        self.mode.value, self.sigma.value = gui_number(state["mode"]), state["sigma_per_s"]
        self.omega_auto.value = False
        self.omega.value = state["omega_rad_s"]
        self.design_damped.value = state["design_on"] == "damped"
        self.manual.value = False
        sc = state["scenario"]
        if sc is not None:
            self.scenario.value = _key(SCENARIOS, sc.kind)
            self.load_element.value = gui_number(state["n"] - 1 if sc.element is None else sc.element)
            self.force.value = sc.force_n
            if sc.frequency_hz is not None:
                self.frequency.value = sc.frequency_hz

    def show(self, snap: Snapshot, view: ViewParams) -> None:
        """All readouts that depend only on the snapshot."""
        self.static_md.content = plots.static_md(snap)
        self.show_mode(snap, view)
        self.freq_md.content = plots.frequency_table_md(snap)
        self.design_md.content = plots.design_md(snap)
        self.verdict_md.content = plots.verdict_md(snap)
        self.pole_md.content = plots.pole_table_md(snap)
        charts.show_loop(self.pole_map, self.decay_plot, snap)
        if self.omega_auto.value:
            self.omega.value = round(float(snap.modes.omega_rad_s[snap.params.mode]), 3)
        if snap.design is not None and not self.manual.value:  # start hand-tuning from the design
            self.manual_F.value, self.manual_T.value = round(snap.design.F, 6), round(snap.design.T, 6)

    def show_mode(self, snap: Snapshot, view: ViewParams) -> None:
        self.mode_md.content = plots.mode_md(snap, min(view.shown_mode, snap.params.n - 1))
