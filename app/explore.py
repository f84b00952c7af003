"""Beyond the paper: placement maps over (r, q), the stability region in (F, T), model fidelity,
export and loading of designs. Every computation is a job of the laboratory's scheduler queue:
sized before it runs (`costs`), expensive ones in the heavy lane with a progress bar and Cancel."""

from __future__ import annotations

import dataclasses

import numpy as np

import beamavc_core as core
from beamavc_core import export
from beamavc_core.controllers import controller_response, pd
from beamavc_core.delay import simulate_delayed
from beamavc_core.fidelity import fidelity_curves
from beamavc_core.placement import placement_map
from beamavc_core.plant import plant_for
from beamavc_core.ranking import RANK_DIGITS, rank_placements
from beamavc_core.region import default_ranges, stability_region

from . import charts, costs, download, plots
from .judged import judged_loop
from .params import CONTROLLER_NAMES, PLANT_NAMES, element_index, gui_number, number
from .scheduler import Cancelled

MAP_VIEWS = {"Worst decay rate (spectral abscissa)": "spectral_abscissa", "|F|": "F", "|T|": "T",
             "Residue v_rd·v_qd": "residue", "Peak control force (load case)": "peak_control_force_n"}
PEAK_FORCE_MAX_N = 30  # the peak-force map and the ranking need every loop's eigenvectors: ~2 s at N = 30
PEAK_HORIZON_S, PEAK_DT_S = 0.5, 1e-3
def region_points(n: int) -> int:
    """Grid points per axis: every point needs all 2N eigenvectors (N = 100: 25² loops, ~10 s)."""
    return 61 if n <= 10 else 41 if n <= 30 else 25
BEST = 8
FIDELITY_N = tuple(range(3, 41)) + tuple(range(45, core.defaults.MAX_ELEMENTS + 1, 5))
WHAT = {"map": "computing the placement map", "region": "computing the stability region",
        "fidelity": "computing the convergence with N", "design": "preparing the design file",
        "modes": "preparing the modes file", "sim": "preparing the simulation file",
        "load": "loading the design file", "draw-map": "drawing the map", "draw-region": "drawing the region",
        "best": "applying the placement", "pick": "applying the controller"}
HEAVY = ("map", "region", "fidelity", "sim")
DOWNLOADS = ("design", "modes", "sim")
NOT_YET = "**Not yet:** the first result is still being computed; try again in a moment."


def load_case(p, what: str) -> tuple[core.Scenario, str]:
    """The current load case for a peak force (free vibration: a forced one is replaced by the
    release of the same force, which `what` needs) and its description."""
    at = f"at element {gui_number(p.load_element)}"
    if p.scenario == "impulse":
        return core.Scenario("impulse", p.load_element, p.force_n), f"kick {plots.fmt(p.force_n)} N s {at}"
    text = f"release of {plots.fmt(p.force_n)} N {at}"
    if p.scenario != "release":
        text += f" ({what} needs free vibration: the release of the same force stands in)"
    return core.Scenario("release", p.load_element, p.force_n), text


def shown_loop(p) -> str:
    """The loop the Real beam tab chose, in words (controller, plant, delay)."""
    text = f"{CONTROLLER_NAMES[p.controller]} on {PLANT_NAMES[p.plant]}"
    return text + (f" with τ = {plots.fmt(p.delay_s * 1e3)} ms" if p.delay_s > 0 else "")


def loop_simulation(snap) -> core.SimulationResult:
    """The simulation file's response: the loop the laboratory shows (the Real beam tab's plant,
    controller and delay; the force limit) at every Newmark step of the duration, at the design
    model's coordinates (the real beam sampled there, as in the 3D view). AVC off when no controller."""
    p, j = snap.params, snap.judged
    plant = j.plant if j is not None else plant_for(snap.modes, plant=p.plant)
    scenario = plant.scenario(core.Scenario(p.scenario, p.load_element, p.force_n,
                                            p.frequency_hz if p.scenario == "harmonic" else None))
    kw = dict(sensor=plant.coordinate(p.sensor, "sensor"), actuator=plant.coordinate(p.actuator, "actuator"),
              duration_s=p.duration_s, dt_s=p.newmark_dt_s)
    controller = j.controller if j is not None else pd(snap.loop.F, snap.loop.T) if snap.loop is not None else None
    if controller is not None and controller.kind == "ppf":
        res = controller_response(plant.modes, snap.damping, scenario, controller=controller, **kw)
    elif controller is not None and p.delay_s > 0:
        F, T = controller.pd_gains
        res = simulate_delayed(plant.modes, snap.damping, scenario, F=F, T=T, delay_s=p.delay_s, **kw)
    else:
        F, T = controller.pd_gains if controller is not None else (0.0, 0.0)
        res = core.simulate(plant.modes, snap.damping, scenario, F=F, T=T, avc=controller is not None,
                            method=p.method, force_limit_n=p.force_limit_n if controller is not None else None,
                            **kw)
    if plant.stride == 1:
        return res
    v = None if res.v_m_s is None else plant.at_design_coordinates(res.v_m_s)
    return dataclasses.replace(res, y_m=plant.at_design_coordinates(res.y_m), v_m_s=v)


class Explore:
    """The "5 · Explore" folder of one laboratory."""

    def __init__(self, gui, lab, send_file, container):
        self.lab, self._send_file = lab, send_file
        self.map = self.region = self.curves = None
        self.ranked, self.load_text = (), ""
        with container:  # the Explore tab
            self.job_md = gui.add_markdown("")
            self.job_progress = gui.add_progress_bar(0.0, visible=False)
            self.cancel = gui.add_button("Cancel", visible=False)
            with gui.add_folder("Placement map (every r, q)"):
                gui.add_markdown("The current design (mode d, σ, Ω, damping) made at every sensor r "
                                 "(rows, 1 at the top) and actuator q (columns, 1 at the left); "
                                 "element 1 is at the clamp. Empty: no design (r or q at a node of "
                                 "mode d). Framed: the current r, q; star: ranked first. Hover a "
                                 "cell for its numbers.")
                self.map_view = gui.add_dropdown("Map shows", tuple(MAP_VIEWS))
                self.map_button = gui.add_button("Compute placement map")
                self.map_chart = charts.add(gui, "placement-map", visible=False)
                self.map_md = gui.add_markdown("")
                self.ranking_note = gui.add_markdown("")
                self.best = gui.add_dropdown("Best placements", ("—",), visible=False)
                self.use_best = gui.add_button("Use this placement", visible=False)
                with gui.add_folder("The ranking, entry by entry", expand_by_default=False):
                    self.ranking_md = gui.add_markdown("")
            with gui.add_folder("Stability region in (F, T)", expand_by_default=False):
                gui.add_markdown("Every PD loop u = −(F y_r + T ẏ_r) for this r, q around the design, on "
                                 "the design model (N elements) without a delay. Your pick is judged, and "
                                 "simulated, as PD on the Real beam tab's plant with its delay. "
                                 "Blue: every mode decays (darker: faster); red: a mode grows; green "
                                 "shade: stable and the target met. Square: the design; diamond: "
                                 f"the paper's F = {core.defaults.PAPER_F_N_M:g}, T = "
                                 f"{core.defaults.PAPER_T_N_S_M:g}; pink ×: your pick.")
                self.region_button = gui.add_button("Compute stability region")
                self.region_chart = charts.add(gui, "stability-region", visible=False)
                self.region_md = gui.add_markdown("")
                self.pick_F = gui.add_slider("Pick F (fraction of range)", -1.0, 1.0, 0.01, 0.0, visible=False)
                self.pick_T = gui.add_slider("Pick T (fraction of range)", -1.0, 1.0, 0.01, 0.0, visible=False)
                self.pick_md = gui.add_markdown("")
                self.use_pick = gui.add_button("Simulate this controller", visible=False)
            with gui.add_folder("Model fidelity", expand_by_default=False):
                gui.add_markdown("f_n(N) / f_n Euler–Bernoulli for modes 1–3: the paper's joint "
                                 "stiffness 3EI/ΔL tends to √3, the consistent EI/ΔL to 1.")
                self.fidelity_button = gui.add_button("Show convergence with N")
                self.fidelity_chart = charts.add(gui, "fidelity", visible=False)
            with gui.add_folder("Export and load", expand_by_default=False):
                gui.add_markdown("Simulation: the loop shown (the Real beam tab's controller, plant and "
                                 "delay), every Newmark step, at the N coordinates of the 3D view. Design: "
                                 "the PD design made on the design model, with its poles there. Modes: "
                                 "the design model's.")
                self.get_design = gui.add_button("Download design (JSON)")
                self.get_modes = gui.add_button("Download modes (CSV)")
                self.get_sim = gui.add_button("Download simulation (CSV)")
                self.upload = gui.add_upload_button("Load a design file", mime_type="application/json")
                self.io_md = gui.add_markdown("")
        self._wire()

    def follow(self, snap) -> None:
        """A new snapshot: move the map's frame to the current r, q (maps are not recomputed)."""
        if self.map is not None and self.map.F.shape[0] == snap.params.n:
            self._draw_map()
        elif self.map is not None and self.best.visible:  # the ranking was for another N
            self.best.visible = self.use_best.visible = False
            self.ranking_md.content = self.ranking_note.content = (
                f"The ranking was made for N = {self.map.F.shape[0]}; compute the placement map again for this N.")

    def _wire(self) -> None:
        for button, key in ((self.map_button, "map"), (self.region_button, "region"),
                            (self.fidelity_button, "fidelity"), (self.get_design, "design"),
                            (self.get_modes, "modes"), (self.get_sim, "sim"), (self.use_best, "best"),
                            (self.use_pick, "pick")):
            button.on_click(lambda event, key=key: self.submit(key, event))
        self.map_view.on_update(lambda event: self.submit("draw-map", event))
        for handle in (self.pick_F, self.pick_T):
            handle.on_update(lambda event: self.submit("draw-region", event))
        self.upload.on_upload(lambda event: self.submit("load", event))
        self.cancel.on_click(lambda _: self.lab.jobs.cancel())

    def submit(self, key: str, event=None) -> bool:
        """Size the request, then queue it (the newest per key wins); refusals are said at once.

        A download goes to the browser whose click it was (`event.client`), never to everyone.
        """
        try:
            return self._submit(key, event)
        except Exception as exc:  # a GUI callback: never a traceback, never a dead button
            self.lab.jobs.note(f"request {key!r}", exc)
            self.job_failed(key)
            return False

    def _submit(self, key: str, event) -> bool:
        snap = self.lab.snapshot
        if snap is None and key != "load":
            self.say(NOT_YET)
            return False
        refusal = self._refusal(key, snap)
        if refusal:
            self.say(f"**Not done:** {refusal}")
            return False
        client = getattr(event, "client", None)
        heavy = key in HEAVY
        fn = getattr(self, {"map": "_compute_map", "region": "_compute_region", "fidelity": "_compute_fidelity",
                            "design": "_export_design", "modes": "_export_modes", "sim": "_export_sim",
                            "load": "_load", "draw-map": "_draw_map", "draw-region": "_draw_region",
                            "best": "_apply_best", "pick": "_apply_pick"}[key])
        job_key = f"download:{getattr(client, 'client_id', '-')}:{key}" if key in DOWNLOADS else f"explore:{key}"
        return self.lab.run_job(job_key, lambda job: self._guard(job, key, fn, client), heavy=heavy,
                                token=(key, snap.params) if heavy else None,
                                on_progress=self._progress if heavy else None)

    def _refusal(self, key: str, snap) -> str:
        """Why this request is too expensive (sized before anything is computed), or ""."""
        if snap is None:
            return ""
        p = snap.params
        cost_s = (costs.map_s(p.n, p.n <= PEAK_FORCE_MAX_N) if key == "map" else
                  costs.region_s(p.n, region_points(p.n)) if key == "region" else 0.0)
        if key == "sim":
            size, cost_s = costs.simulation_csv(p.n, p.duration_s, p.newmark_dt_s)
            if size > costs.DOWNLOAD_MAX_BYTES:
                dt = costs.smallest_csv_dt_s(p.n, p.duration_s)
                return (f"this simulation file would be about {size / 2**20:.0f} MB (the limit is "
                        f"{costs.DOWNLOAD_MAX_BYTES / 2**20:.0f} MB); use a Newmark time step of at least "
                        f"{dt:.2g} s or a shorter duration")
        if cost_s > costs.HEAVY_BUDGET_S:
            return (f"this would take about {cost_s:.0f} s (the limit is {costs.HEAVY_BUDGET_S:.0f} s: "
                    "one worker serves every browser); reduce N")
        return ""

    def _progress(self, fraction: float) -> None:
        self.job_progress.value = 100.0 * fraction

    def _guard(self, job, key: str, fn, client) -> None:
        """Run one request: expected refusals become a message, Cancel says so, progress is shown."""
        heavy = key in HEAVY
        if heavy:
            self.job_md.content = f"{WHAT[key][0].upper()}{WHAT[key][1:]}… (Cancel stops it)"
            self.job_progress.value, self.job_progress.visible, self.cancel.visible = 0.0, True, True
        try:
            if key in DOWNLOADS:
                fn(job, client)
            elif heavy:
                fn(job)
            else:
                fn()
            if heavy:
                self.job_md.content = ""
        except core.BeamAVCError as exc:
            self.say(f"**Not done:** {exc}")
        except Cancelled:
            self.job_md.content = f"Cancelled {WHAT[key]}."
            raise
        finally:
            if heavy:
                self.job_progress.visible = self.cancel.visible = False

    def job_failed(self, key: str) -> None:
        """A job raised something unexpected (the scheduler logged it): a plain message here."""
        what = WHAT.get(key.split(":")[-1], "working")
        self.say(f"**Something went wrong** while {what} (noted in the server's log). Try again, "
                  "or change a value first.")

    def say(self, text: str) -> None:
        """A message at the top of the panel and beside the export buttons."""
        self.lab.panels.status.content = self.io_md.content = text

    # -- placement map ------------------------------------------------------
    def _compute_map(self, job) -> None:
        snap = self.lab.snapshot
        p = snap.params
        self.map_md.content = f"Computing {p.n * (p.n + 1) // 2} designs, each with all closed-loop poles…"
        scenario, self.load_text = load_case(p, "the map")
        self.map = job.compute(placement_map, snap.modes, snap.damping, mode=p.mode, sigma_per_s=p.sigma_per_s,
                               omega_rad_s=p.omega_rad_s, design_on=p.design_on,
                               scenario=scenario if p.n <= PEAK_FORCE_MAX_N else None,
                               duration_s=PEAK_HORIZON_S, dt_s=PEAK_DT_S, progress=True, workers=1)
        self.ranked = (job.compute(rank_placements, self.map, snap.modes, snap.damping, limit=BEST)
                       if p.n <= PEAK_FORCE_MAX_N else ())
        options = tuple(f"{i + 1} · r = {gui_number(e.sensor)}, q = {gui_number(e.actuator)}"
                        for i, e in enumerate(self.ranked))
        self.best.options = options or ("no ranked placement",)
        self.best.visible = self.use_best.visible = bool(options)
        self.ranking_md.content = self._ranking_text(p)
        self.ranking_note.content = self._ranking_note(p)
        self._draw_map()

    def _ranking_note(self, p) -> str:
        """What stays in view: the first ranked placement, or why there is none."""
        if p.n > PEAK_FORCE_MAX_N or not self.ranked:
            return self._ranking_text(p)
        e = self.ranked[0]
        return (f"Ranked first: **r = {gui_number(e.sensor)}, q = {gui_number(e.actuator)}**, peak |u| "
                f"{plots.fmt(e.peak_control_force_n, RANK_DIGITS)} N (the rules and all {len(self.ranked)} "
                "entries: below).")

    def _ranking_text(self, p) -> str:
        """The ranked list with each entry's numbers (markdown)."""
        if p.n > PEAK_FORCE_MAX_N:
            return (f"Placements are ranked for N ≤ {PEAK_FORCE_MAX_N}: each candidate needs its peak "
                    "control force, which is slow beyond.")
        if not self.ranked:
            return "**No placement is stable** with this design: nothing to recommend."
        m = self.map
        lines = [f"**Best placements** — ranked by (1) mode {gui_number(m.mode)} decays at least at "
                 f"σ = {plots.fmt(m.sigma_per_s)} 1/s with every mode stable, (2) the least peak control "
                 f"force |u| over {PEAK_HORIZON_S:g} s after a {self.load_text}, (3) the largest decay rate "
                 f"σ₂ of the second-slowest mode; compared at {RANK_DIGITS} significant digits. Every "
                 f"entry here meets the target unless it says so."]
        for i, e in enumerate(self.ranked):
            ties = ""
            if e.ties:
                pairs = ", ".join(f"({gui_number(r)}, {gui_number(q)})" for r, q in e.ties[:4])
                more = f" and {len(e.ties) - 4} more" if len(e.ties) > 4 else ""
                ties = f"; ties on every criterion with (r, q) = {pairs}{more}"
            miss = "" if e.meets_target else (f" — **misses the target** (mode {gui_number(m.mode)} "
                                               f"σ = {plots.fmt(e.mode_decay_per_s)} 1/s)")
            lines.append(f"{i + 1}. **r = {gui_number(e.sensor)}, q = {gui_number(e.actuator)}**{miss}: "
                         f"peak |u| {plots.fmt(e.peak_control_force_n, RANK_DIGITS)} N · σ₂ "
                         f"{plots.fmt(e.second_slowest_decay_per_s, RANK_DIGITS)} 1/s · F = {plots.fmt(e.F)} N/m, "
                         f"T = {plots.fmt(e.T)} N s/m{ties}")
        return "\n".join(lines)

    def _draw_map(self) -> None:
        m, snap = self.map, self.lab.snapshot
        if m is None or snap is None:
            return
        key = MAP_VIEWS.get(self.map_view.value, "spectral_abscissa")
        if getattr(m, key) is None:
            self.map_md.content = f"The peak-force map is computed for N ≤ {PEAK_FORCE_MAX_N} only (it is slow)."
            return
        p = snap.params
        best = (self.ranked[0].sensor, self.ranked[0].actuator) if self.ranked else None
        self.map_chart.figure = charts.placement_map(m, key, current=(p.sensor, p.actuator), best=best)
        self.map_chart.visible = True
        stable = m.stable
        self.map_md.content = (
            f"Mode {gui_number(m.mode)}, σ = {plots.fmt(m.sigma_per_s)} 1/s, Ω = {plots.fmt(m.omega_rad_s)} rad/s "
            f"({m.design_on} design): {int(m.feasible.sum())} of {m.feasible.size} placements have a "
            f"design, {int(stable.sum())} are stable with damping; collocated (diagonal) stable: "
            f"{int(np.diag(stable).sum())} of {m.F.shape[0]}. Current r = {gui_number(p.sensor)}, "
            f"q = {gui_number(p.actuator)}: {self._cell_text(p.sensor, p.actuator)}")

    def _cell_text(self, r: int, q: int) -> str:
        m = self.map
        if not (r < m.F.shape[0] and q < m.F.shape[0]):
            return "outside this map (N changed)."
        if not m.feasible[r, q]:
            return "no design."
        force = "" if m.peak_control_force_n is None else f", peak force {plots.fmt(m.peak_control_force_n[r, q])} N"
        return (f"F = {plots.fmt(m.F[r, q])}, T = {plots.fmt(m.T[r, q])}, worst decay "
                f"{plots.fmt(-m.spectral_abscissa[r, q])} 1/s{force}.")

    def _apply_best(self) -> None:
        text = str(self.best.value)
        if " · r = " not in text:
            return
        r, q = (element_index(part.split("=")[1]) for part in text.split(" · ")[1].split(","))
        self.lab.apply(dataclasses.replace(self.lab.params, sensor=r, actuator=q, gains=None))

    # -- stability region ---------------------------------------------------
    def _compute_region(self, job) -> None:
        snap = self.lab.snapshot
        p = snap.params
        if p.controller != "pd":
            raise core.BeamAVCError(f"the region is a map of PD gains (F, T) and the loop shown is "
                                    f"{shown_loop(p)}: choose PD in the Real beam tab first")
        delayed = snap.judged.design if snap.judged is not None else None  # PD placed with the delay
        if snap.design is None and p.gains is None and delayed is None:
            raise core.BeamAVCError("no controller to centre the region on: make a design first")
        if snap.design is not None:
            F_range, T_range = default_ranges(snap.design)
        else:
            F, T = p.gains if p.gains is not None else (delayed.F, delayed.T)
            F_range = (-3 * abs(F) - 1.0, 3 * abs(F) + 1.0)
            T_range = (-3 * abs(T) - 0.01, 3 * abs(T) + 0.01)
        self.region = job.compute(stability_region, snap.modes, snap.damping, sensor=p.sensor, actuator=p.actuator,
                                  F_range=F_range, T_range=T_range, points=(region_points(p.n),) * 2,
                                  mode=p.mode, sigma_per_s=p.sigma_per_s, progress=True)
        self.pick_F.visible = self.pick_T.visible = self.use_pick.visible = True
        self._draw_region()

    def _pick(self) -> tuple[float, float]:
        reg = self.region
        fF, fT = (min(max(np.nan_to_num(number(h.value)), -1.0), 1.0) for h in (self.pick_F, self.pick_T))
        F = reg.F_values[0] + (fF + 1) / 2 * (reg.F_values[-1] - reg.F_values[0])
        T = reg.T_values[0] + (fT + 1) / 2 * (reg.T_values[-1] - reg.T_values[0])
        return float(F), float(T)

    def _draw_region(self) -> None:
        reg, snap = self.region, self.lab.snapshot
        if reg is None or snap is None:
            return
        F, T = self._pick()
        design = None if snap.design is None else (snap.design.F, snap.design.T)
        self.region_chart.figure = charts.stability_region(reg, design, (F, T))
        self.region_chart.visible = True
        fv, tv = reg.F_values, reg.T_values
        share = float(reg.stable.mean())
        self.region_md.content = (f"F from {plots.fmt(fv[0])} to {plots.fmt(fv[-1])} N/m (→), T from "
                                  f"{plots.fmt(tv[0])} to {plots.fmt(tv[-1])} N s/m (↑); stable in "
                                  f"{plots.fmt(100 * share, 3)} % of the grid; green: stable and mode "
                                  f"{gui_number(reg.mode)} decays at least at σ = {plots.fmt(reg.sigma_per_s)} 1/s.")
        cl = self.pick_loop(F, T)
        verdict = "stable" if cl.stable else "UNSTABLE"
        self.pick_md.content = (f"Your pick: F = {plots.fmt(F)}, T = {plots.fmt(T)} → {verdict}, "
                                f"spectral abscissa {plots.fmt(cl.spectral_abscissa)} 1/s as "
                                f"{shown_loop(dataclasses.replace(snap.params, controller='pd'))}")

    def pick_loop(self, F: float, T: float):
        """The loop "Simulate this controller" makes: PD (F, T) on the shown plant with the shown delay."""
        snap, reg = self.lab.snapshot, self.region
        plant = snap.judged.plant if snap.judged is not None else plant_for(snap.modes, plant=snap.params.plant)
        return judged_loop(plant, snap.damping, pd(F, T), sensor=reg.sensor, actuator=reg.actuator,
                           delay_s=snap.params.delay_s)[0]

    def _apply_pick(self) -> None:
        if self.region is None:
            return
        F, T = self._pick()  # PD by hand (the region's controller), plant and delay as the user chose
        self.lab.apply(dataclasses.replace(self.lab.params, controller="pd", gains=(round(F, 6), round(T, 6))),
                       play=True)

    # -- fidelity -----------------------------------------------------------
    def _compute_fidelity(self, job) -> None:
        beam = self.lab.snapshot.modes.model.beam
        self.curves = job.compute(fidelity_curves, beam, FIDELITY_N, modes=3)
        self.fidelity_chart.figure = charts.fidelity(self.curves)
        self.fidelity_chart.visible = True

    # -- export / load ------------------------------------------------------
    def _export_design(self, job, client) -> None:
        snap = self.lab.snapshot
        p = snap.params
        if snap.design is None:
            why = ("gains by hand or no feasible design" if (p.controller, p.delay_s) == ("pd", 0.0) else
                   f"the loop shown is {shown_loop(p)}: the file holds a PD pole placement without a delay")
            raise core.BeamAVCError(f"there is no design to export ({why})")
        scenario = core.Scenario(p.scenario, p.load_element, p.force_n,
                                 p.frequency_hz if p.scenario == "harmonic" else None)
        text = export.design_to_json(snap.modes, snap.damping, snap.design, scenario)
        self._send(job, client, "beamavc-design.json", lambda: (text,),
                   "" if p.plant == "model" else " (the design and its poles on the design model)")

    def _export_modes(self, job, client) -> None:
        text = export.modal_csv(self.lab.snapshot.modes)
        self._send(job, client, "beamavc-modes.csv", lambda: (text,))

    def _export_sim(self, job, client) -> None:
        snap = self.lab.snapshot
        res = loop_simulation(snap)
        job.check()  # the browser may have left while it was simulated
        loop = shown_loop(snap.params) if snap.loop is not None else "no controller, AVC off"
        self._send(job, client, "beamavc-simulation.csv", lambda: export.simulation_csv_pieces(res), f": {loop}")

    def _send(self, job, client, name: str, make, note: str = "") -> None:
        """Stream the file `make()` produces to the one browser that asked (`download.stream`);
        with no browser behind the request (in-process use) it is handed whole to `send_file`."""
        if client is None:
            data = b"".join(download.parts(make()))
            job.check()
            self._send_file(name, data)
            size = len(data)
        else:
            size = download.stream(client, name, make, job.check)
        self.io_md.content = f"Sent {name} ({size / 1024:.1f} kB) to this browser{note}."

    def _load(self) -> None:
        state = export.load_lab_state(self.upload.value.content)
        self.lab.panels.apply_state(state)
        self.io_md.content = (f"Loaded N = {state['n']}, r = {gui_number(state['sensor'])}, "
                              f"q = {gui_number(state['actuator'])}, mode {gui_number(state['mode'])}.")
