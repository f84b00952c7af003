"""The GUI of one laboratory: a tab bar, one container per tab, readouts and plots.

GUI numbers are 1-based here only. The inputs mirror the Laboratory's Params (the truth):
`write` shows a Params, `read_params` turns the inputs into one; results are shown in
readouts, never written into inputs.
"""

from __future__ import annotations

import math

import numpy as np
from viser import uplot

from beamavc_core import defaults as D

from . import charts, plots
from .compute import Snapshot
from .params import LABELS, METHODS, PRESETS, SCENARIOS, TABS, Params, ViewParams
from .params import element_index, gui_number, number, whole
from .realbeam import TAB as REAL_BEAM
from .realbeam import RealBeamInputs

_DAMPING = ("Rayleigh α, β", "Fit to ξ₁ at f₁ and ξ₂ at f₂")
SAVE = ("3D view (PNG)", "Animation (GIF)")
PLAYBACK = ("▶ Play", "❚❚ Pause", "↺ Reset")
TIP_ASPECT, FORCE_ASPECT = 2.7, 3.4  # uPlot's aspect: width / height of the plot with its axes
SIMULATE_MORE = "Load, force limit, integrator"  # the Simulate tab's folded inputs
SHOWN, HIDDEN = "● ", "○ "  # the tab bar marks the shown tab (a button group has no selected state)
_NUM = dict(x={"time": False})


def _axes(y_label: str) -> tuple[uplot.Axis, uplot.Axis]:
    """Axis titles of a live trace: time below, the quantity at the left; uPlot's default room for
    the x axis (80 px with its title) would leave the plot itself a thin strip."""
    return (uplot.Axis(label="time t (s)", size=28, labelSize=18, labelGap=0),
            uplot.Axis(label=y_label, size=44, labelSize=18, labelGap=0, space=18))


L = LABELS
_INTRO = {
    "Beam": "a cantilever beam for active vibration control: N rigid elements on springs, clamped at "
            "element 1, sagging under its own weight.",
    "Modes": "free vibration, one mode at a time, in slow motion.",
    "Control": "u = −(F y_r + T ẏ_r), sensor r, actuator q.",
    "Simulate": "grey: AVC off, blue: AVC on (drag it).",
    "Real beam": "design on the model, judge on the beam: plant, controller, loop delay.",
    "Robust": "other controllers, the real beam, margins (on request).",
    "Explore": "beyond the paper: placements, stability region, convergence, files.",
    "Lesson": "beamavc, active vibration control of a cantilever beam: the paper's story in seven clicks, "
              "and past it; each sets inputs and tab.",
}


def soft_range(half: float) -> dict:
    """A uPlot y scale from −half to +half that still widens to data beyond (soft limits, mode 1)."""
    return {"range": {"min": {"soft": -half, "mode": 1, "pad": 0.05}, "max": {"soft": half, "mode": 1, "pad": 0.05}}}


def tab_labels(shown: str) -> tuple[str, ...]:
    """The tab bar's buttons: every tab with a mark of equal width, filled for the shown one."""
    return tuple((SHOWN if tab == shown else HIDDEN) + tab for tab in TABS)


def tab_of(label: str) -> str:
    """The tab a tab-bar value names: a button's label (marked) or a bare tab name."""
    return label.removeprefix(SHOWN).removeprefix(HIDDEN)


def _key(choices: dict[str, str], value: str) -> str:
    """The dropdown label of a core value."""
    return next(label for label, v in choices.items() if v == value)


class Panels:
    """Builds every control; `read_*` turn them into frozen parameter sets, `write` shows one."""

    def __init__(self, gui, lesson_titles: tuple[str, ...] = ()):
        self.gui = gui
        self.status = gui.add_markdown("")
        # no hint: its tooltip would cover the buttons; the options carry the ○/● marks (tab_labels)
        self.tab = gui.add_button_group("Show", tab_labels(""))
        self.lesson_md = gui.add_markdown("", visible=False)
        self.lesson_nav = gui.add_button_group("Lesson", ("◀ Back", "Next ▶", "Close"), visible=False)
        self.lesson_tab: str | None = None  # the tab of the lesson step shown (None: the lesson box is closed)
        self.tabs: dict[str, object] = {}
        self._beam_tab(gui)
        self._modes_tab(gui)
        self._control_tab(gui)
        self._simulate_tab(gui)
        with self._tab(REAL_BEAM):
            self.real = RealBeamInputs(gui)
        self._tab("Robust")  # filled by Robust
        self._tab("Explore")  # filled by Explore
        self._lesson_tab(gui, lesson_titles)
        self._common(gui)
        self.params_inputs = (self.n, self.stiffness, self.damping, self.alpha, self.beta, self.xi1,
                              self.xi2, self.sensor, self.actuator, self.mode, self.sigma, self.omega_auto,
                              self.omega, self.design_damped, self.manual, self.manual_F, self.manual_T,
                              self.scenario, self.load_element, self.force, self.frequency, self.method,
                              self.newmark_dt, self.duration, self.force_limit, self.length, self.width,
                              self.height, self.youngs, self.density, self.gravity) + self.real.inputs
        self.view_inputs = (self.tab, self.shown_mode, self.auto_exaggeration, self.exaggeration, self.speed)
        self.shown_tab = ""
        self._structure_shown: tuple | None = None  # (N, beam, joints) of the sag and frequency readouts
        self.on_state = lambda state: None  # set by the Laboratory: apply a loaded lab state

    def _beam_tab(self, gui) -> None:
        with self._tab("Beam"):
            self.n = gui.add_slider(L["n"], D.MIN_ELEMENTS, D.MAX_ELEMENTS, 1, D.DEFAULT_ELEMENTS,
                                    hint="How many rigid elements the beam is cut into (1…200). Element 1 "
                                         "is at the clamp, element N at the free end.")
            self.stiffness = gui.add_dropdown(
                L["stiffness"], ("paper", "consistent"),
                hint="paper: K_δ = 3EI/ΔL (eq. 1; reproduces Tab. 1, √3 too stiff against beam theory). "
                     "consistent: K_δ = EI/ΔL, which converges to Euler–Bernoulli as N grows.")
            self.damping = gui.add_dropdown(
                "Damping", _DAMPING, hint="Rayleigh damping C = αM + βK, given directly (the paper's α, β) "
                                          "or fitted to damping ratios ξ₁, ξ₂ of modes 1 and 2.")
            self.alpha = gui.add_number(L["alpha_per_s"], D.ALPHA_PER_S, min=0.0, step=0.001,
                                        hint="Mass-proportional damping α (1/s); the paper's 0.159.")
            self.beta = gui.add_number(L["beta_s"], D.BETA_S, min=0.0, step=1e-6,
                                       hint="Stiffness-proportional damping β (s); the paper's 4.11e-5.")
            self.xi1 = gui.add_number(L["xi1"], 0.01, min=0.0, step=0.001, visible=False,
                                      hint="Damping ratio of mode 1 (0.01 = 1 % of critical).")
            self.xi2 = gui.add_number(L["xi2"], 0.01, min=0.0, step=0.001, visible=False,
                                      hint="Damping ratio of mode 2 (0.01 = 1 % of critical).")
            self.static_md = gui.add_markdown("")
            with gui.add_folder("Geometry and material", expand_by_default=False):
                self.length = gui.add_number(L["length_m"], 0.5, min=0.01, step=0.01, hint="Beam length.")
                self.width = gui.add_number(L["width_m"], 0.04, min=0.001, step=0.001, hint="Beam width.")
                self.height = gui.add_number(L["height_m"], 0.005, min=0.0001, step=0.0001,
                                             hint="Beam thickness (in the direction it bends).")
                self.youngs = gui.add_number("Young's modulus E (GPa)", 210.0, min=0.001, step=1.0,
                                             hint="Steel: 210 GPa (the paper gives no material).")
                self.density = gui.add_number(L["density_kg_m3"], 7800.0, min=1.0, step=10.0,
                                              hint="Steel: 7800 kg/m³.")
                self.gravity = gui.add_number(L["gravity_m_s2"], 9.81, min=0.0, step=0.01,
                                              hint="Gravity for the self-weight sag (Beam tab only).")

    def _modes_tab(self, gui) -> None:
        with self._tab("Modes"):
            self.shown_mode = gui.add_slider("Show mode", 1, 10, 1, 1,
                                             hint="Which mode the 3D view animates (1 = the slowest).")
            self.mode_md = gui.add_markdown("")
            with gui.add_folder("All frequencies", expand_by_default=False):
                self.freq_md = gui.add_markdown("")

    def _control_tab(self, gui) -> None:
        """Placement and target, the verdict and gains in large type, the pole map; details folded."""
        with self._tab("Control"):
            self.sensor = gui.add_slider(L["sensor"], 1, 10, 1, 10,
                                         hint="Element r whose displacement y_r is measured (1 = at the clamp, "
                                              "N = free end).")
            self.actuator = gui.add_slider(L["actuator"], 1, 10, 1, 1,
                                           hint="Element q where the control force u acts (1 = at the clamp, "
                                                "N = free end).")
            self.mode = gui.add_slider(L["mode"], 1, 10, 1, 1,
                                       hint="Mode d whose pole the design moves (1 = the slowest mode).")
            self.sigma = gui.add_slider(
                L["sigma_per_s"], 0.1, 50.0, 0.1, 5.0,
                hint="Target decay rate σ of mode d: its vibration should die away like e^(−σt). The "
                     "beam's own damping gives mode 1 about 0.55 1/s.")
            self.verdict_md = gui.add_markdown("")
            self.design_md = gui.add_markdown("")
            self.pole_map = charts.add_pole_map(gui)
            with gui.add_folder("Design options", expand_by_default=False):
                self.omega_auto = gui.add_checkbox(
                    "Ω = ω_d", True, hint="Place the pole at the mode's own frequency ω_d (as the paper). "
                                          "Untick to choose Ω yourself.")
                self.omega = gui.add_number(L["omega_rad_s"], 100.0, min=0.0, step=0.1, visible=False,
                                            hint="Target damped frequency Ω of mode d: the pole goes to "
                                                 "s = −σ ± iΩ.")
                self.design_damped = gui.add_checkbox(
                    "Damped design", False,
                    hint="Off: designed on the undamped receptance, as the paper (the pole lands exactly "
                         "only without damping). On: on the damped model, the pole lands exactly in the "
                         "damped loop.")
                self.manual = gui.add_checkbox("Gains by hand", False,
                                               hint="Use F and T below instead of the pole-placement design "
                                                    "(they start from the current design).")
                self.manual_F = gui.add_number(L["F"], D.PAPER_F_N_M, step=0.01, visible=False,
                                               hint="Proportional gain F: force per metre of sensor displacement.")
                self.manual_T = gui.add_number(L["T"], D.PAPER_T_N_S_M, step=0.01, visible=False,
                                               hint="Derivative gain T: force per m/s of sensor velocity.")
            with gui.add_folder("Decay per mode", expand_by_default=False):
                self.decay_plot = charts.add_decay_plot(gui)
                self.pole_md = gui.add_markdown("")
                self.loop_charts = charts.LoopCharts(self.pole_map, self.decay_plot, self.pole_md)
                self.estimate_md = gui.add_markdown("")

    def _simulate_tab(self, gui) -> None:
        """The load case, Play, the clock in large type and the two traces; the rest folded."""
        with self._tab("Simulate"):
            self.summary_md = gui.add_markdown("")
            self.scenario = gui.add_dropdown(L["scenario"], tuple(SCENARIOS),
                                             hint="How the beam is set moving: released from a held force "
                                                  "(the paper's 9.81 N at the tip), a kick, a step or a "
                                                  "harmonic force; its size and place are folded below. Or "
                                                  "drag the blue beam sideways and let go.")
            self.duration = gui.add_slider(L["duration_s"], *D.DASHBOARD_DURATION_RANGE_S, 0.1, D.DURATION_S,
                                           hint="Simulated time. 3 s shows the paper's design's spillover.")
            self.playback = gui.add_button_group(
                "Playback", PLAYBACK, hint="Play the simulation (AVC off beside on), hold the beams where "
                                           "they are, or go back to t = 0.")
            self.speed = gui.add_slider("Playback speed (log₁₀)", -3.0, 0.0, 0.1, -1.3,
                                        hint="Slow motion: −1.3 plays one simulated second in 20 s, 0 in real time.")
            self.time_md = gui.add_markdown("")
            self.tip_plot = gui.add_uplot(
                (np.zeros(2), np.zeros(2), np.zeros(2)),
                (uplot.Series(label="t (s)"), uplot.Series(label="tip, AVC on (mm)", stroke="#1f6fc0", width=2),
                 uplot.Series(label="tip, AVC off (mm)", stroke="#999999", width=1.5)),
                scales=_NUM, axes=_axes("tip (mm)"), aspect=TIP_ASPECT)
            self.force_md = gui.add_markdown("")
            self.force_plot = gui.add_uplot(
                (np.zeros(2), np.zeros(2)),
                (uplot.Series(label="t (s)"), uplot.Series(label="control force (N)", stroke="#d0501e", width=2)),
                scales=_NUM, axes=_axes("u (N)"), aspect=FORCE_ASPECT)
            with gui.add_folder(SIMULATE_MORE, expand_by_default=False):
                self.load_element = gui.add_slider(L["load_element"], 1, 10, 1, 10,
                                                   hint="Element where the load acts (1 = at the clamp, N = tip).")
                self.force = gui.add_number(L["force_n"], 9.81, step=0.01,
                                            hint="Size of the load: a force in N (an impulse in N s for a kick).")
                self.frequency = gui.add_number(L["frequency_hz"], 10.0, min=0.0, step=0.1, visible=False,
                                                hint="Frequency of the harmonic force.")
                self.force_limit = gui.add_number(
                    L["force_limit_n"], 0.0, min=0.0, step=0.5,
                    hint="The largest force the actuator can give (N); 0 = no limit. A limit saturates the "
                         "controller: the loop becomes nonlinear and Newmark is stepped (slower).")
                self.method = gui.add_dropdown(L["method"], tuple(METHODS),
                                               hint="Newmark's average acceleration (as the paper) or the exact "
                                                    "solution of the linear equations.")
                self.newmark_dt = gui.add_number(L["newmark_dt_s"], D.DT_S, min=D.DASHBOARD_DT_RANGE_S[0],
                                                 max=D.DASHBOARD_DT_RANGE_S[1], step=1e-5,
                                                 hint="Newmark time step (1e-6…1e-3 s); the paper's 1e-4 s.")

    def _lesson_tab(self, gui, lesson_titles: tuple[str, ...]) -> None:
        with self._tab("Lesson"):
            self.lesson_steps = tuple(gui.add_button(title) for title in lesson_titles)
            with gui.add_folder("Presets", expand_by_default=False):
                self.presets = {name: gui.add_button(name, hint="Set every input to this case.")
                                for name in PRESETS}

    def _common(self, gui) -> None:
        """Below every tab: export for slides, and the 3D view's settings (folded)."""
        self.save = gui.add_button_group(
            "Save for slides", SAVE, hint="The 3D view (PNG), or the current simulation, AVC off beside on, as "
                                          "an animated GIF (a few seconds): rendered by this browser, sent to it only.")
        self.export_md = gui.add_markdown("")
        with gui.add_folder("3D view", expand_by_default=False):
            self.display_md = gui.add_markdown("")
            self.auto_exaggeration = gui.add_checkbox("Automatic exaggeration", True,
                                                      hint="Scale displacements so the largest is 15 % of L.")
            self.exaggeration = gui.add_slider("Exaggeration (log₁₀)", 0.0, 6.0, 0.1, 2.0,
                                               hint="Displacements drawn 10^x times larger (when not automatic).")

    def apply_state(self, state: dict) -> None:
        """Apply a loaded lab state (beamavc_core.export.load_lab_state) as one change."""
        self.on_state(state)

    def _tab(self, name: str):
        """An unframed container, shown only while its tab is selected, opened by a one-line intro."""
        container = self.gui.add_folder(None, visible=False)
        self.tabs[name] = container
        with container:
            self.gui.add_markdown(f"**{name}** — {_INTRO[name]}")
        return container

    def show_tab(self, name: str) -> None:
        """Show only the container of tab `name`."""
        if name == self.shown_tab:
            return
        for tab, container in self.tabs.items():
            container.visible = tab == name
        self.tab.options = tab_labels(name)
        self.shown_tab = name
        self._follow_lesson()

    def show_lesson(self, k: int, count: int, text: str, tab: str) -> None:
        """The lesson box: step k (0-based) of `count`, about tab `tab`."""
        self.lesson_md.content = text
        self.lesson_nav.label = f"Lesson {k + 1}/{count}"
        self.lesson_tab = tab
        self.lesson_nav.visible = True
        self._follow_lesson()

    def close_lesson(self) -> None:
        self.lesson_tab = None
        self.lesson_md.visible = self.lesson_nav.visible = False

    def _follow_lesson(self) -> None:
        """The step's text is shown in its own tab and the Lesson tab; elsewhere only Back / Next /
        Close (the text is about what that tab shows, and would push every other tab's results down)."""
        if self.lesson_tab is not None:
            self.lesson_md.visible = self.shown_tab in (self.lesson_tab, "Lesson")

    def read_params(self) -> Params:
        v = lambda handle: number(handle.value)  # noqa: E731
        beam = (v(self.length), v(self.width), v(self.height), v(self.youngs) * 1e9, v(self.density),
                v(self.gravity))
        limit = v(self.force_limit)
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
            design_on="damped" if self.design_damped.value else "undamped", duration_s=v(self.duration),
            force_limit_n=None if limit == 0 else limit, **self.real.read())

    def read_view(self, current: ViewParams) -> ViewParams:
        """The display settings; an unknown tab name (a hostile client) keeps the current tab."""
        tab = tab_of(self.tab.value) if tab_of(self.tab.value) in TABS else current.tab
        speed = number(self.speed.value)
        exaggeration = number(self.exaggeration.value)
        return ViewParams(tab=tab, shown_mode=element_index(self.shown_mode.value),
                          auto_exaggeration=bool(self.auto_exaggeration.value),
                          log10_exaggeration=min(max(exaggeration, 0.0), 6.0) if math.isfinite(exaggeration) else 2.0,
                          speed=10 ** min(max(speed, -3.0), 0.0) if math.isfinite(speed) else 0.05)

    def set_n(self, n: int) -> None:
        """Every element/mode slider ends at N."""
        for handle in (self.sensor, self.actuator, self.load_element, self.mode, self.shown_mode):
            handle.max = n
        self.real.set_n(n)

    def follow_switches(self) -> None:
        fit = self.damping.value == _DAMPING[1]
        self.alpha.visible = self.beta.visible = not fit
        self.xi1.visible = self.xi2.visible = fit
        self.omega.visible = not self.omega_auto.value
        self.manual_F.visible = self.manual_T.visible = bool(self.manual.value)
        self.frequency.visible = SCENARIOS.get(self.scenario.value) == "harmonic"
        self.newmark_dt.visible = METHODS.get(self.method.value) == "newmark"
        self.real.follow_switches()

    def write(self, p: Params) -> None:
        """Show Params p in the inputs (the caller silences their callbacks)."""
        self.set_n(p.n)
        self.n.value = p.n
        self.stiffness.value = p.stiffness
        self.damping.value = _DAMPING[1] if p.damping_fit else _DAMPING[0]
        self.alpha.value, self.beta.value = p.alpha_per_s, p.beta_s
        self.xi1.value, self.xi2.value = p.xi1, p.xi2
        self.sensor.value, self.actuator.value = gui_number(p.sensor), gui_number(p.actuator)
        self.load_element.value = gui_number(p.load_element)
        self.mode.value, self.sigma.value = gui_number(p.mode), p.sigma_per_s
        self.omega_auto.value = p.omega_rad_s is None
        if p.omega_rad_s is not None:
            self.omega.value = p.omega_rad_s
        self.design_damped.value = p.design_on == "damped"
        self.manual.value = p.gains is not None
        if p.gains is not None:
            self.manual_F.value, self.manual_T.value = p.gains
        self.scenario.value = _key(SCENARIOS, p.scenario)
        self.method.value = _key(METHODS, p.method)
        self.force.value, self.frequency.value = p.force_n, p.frequency_hz
        self.newmark_dt.value, self.duration.value = p.newmark_dt_s, p.duration_s
        self.force_limit.value = 0.0 if p.force_limit_n is None else p.force_limit_n
        length, width, height, youngs, density, gravity = p.beam
        for handle, value in ((self.length, length), (self.width, width), (self.height, height),
                              (self.youngs, youngs / 1e9), (self.density, density), (self.gravity, gravity)):
            handle.value = value
        self.real.write(p)
        self.follow_switches()

    def show(self, snap: Snapshot, view: ViewParams) -> None:
        """All readouts that depend only on the snapshot (no input is written)."""
        p = snap.params
        if (p.n, p.beam, p.stiffness) != self._structure_shown:  # not when σ, r, q, … change
            self.static_md.content = plots.static_md(snap)
            self.freq_md.content = plots.frequency_table_md(snap)
            self._structure_shown = (p.n, p.beam, p.stiffness)
        self.show_mode(snap, view)
        self.design_md.content = plots.design_md(snap)
        force = plots.force_md(snap)
        self.verdict_md.content = plots.verdict_md(snap) + (f"  \n{force}" if "⚠" in force else "")
        self.summary_md.content = plots.summary_md(snap)
        self.force_md.content = force
        self.estimate_md.content = plots.estimate_md(snap)
        self.loop_charts.show(snap)  # the pole map, decay chart and pole table: while shown only
        # the axes span the whole run before Play: time 0 … end, y ± the run's largest value
        x = {"time": False, "range": (0.0, float(snap.motion.end_s) or 1.0)}
        for handle, half in zip((self.tip_plot, self.force_plot), plots.trace_limits(snap)):
            scales = {"x": x, "y": soft_range(half)}
            if handle.scales != scales:
                handle.scales = scales

    def show_mode(self, snap: Snapshot, view: ViewParams) -> None:
        self.mode_md.content = plots.mode_md(snap, min(view.shown_mode, snap.params.n - 1))
