"""One laboratory (GUI + scene + simulation) per browser, or one shared by all."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import math
import threading
import time

import numpy as np

import beamavc_core as core

from . import captions, lesson, plots, viserfix
from .compute import Snapshot, compute
from .explore import Explore
from .panels import PLAYBACK, SAVE, Panels
from .params import BEAM_FIELDS, PRESETS, Params, ViewParams
from .params import element_at, gui_number, number, position_of, whole
from .realbeam import JOB as REAL_BEAM_JOB
from .realbeam import RealBeam
from .robust import Robust
from .scene import Frame, LabScene, Layout, control_layouts, same_arrays
from .scheduler import HEAVY, QUICK, Job, Scheduler

RECOMPUTE = "recompute"
LOOP_CHARTS = "loop charts"  # the Control tab's charts, due since it was shown again
FAILED = ("**Something went wrong** while {what} (noted in the server's log). The laboratory "
          "is ready: change a value or press the button again.")

TRACE_S = 0.25
_PHASES = itertools.count()
MAX_N = 200
_PLACES = ("sensor", "actuator", "load_element")  # Params fields, and Panels inputs of the same name
GIF_FRAMES = 20  # an animated GIF: this many browser renders, one after the other (each shows its own
# scene state: viser's client holds later messages until a render is taken) ...
GIF_WIDTH_PX = 480  # ... at most this wide after cropping ...
GIF_CROP = (0.2, 0.12, 0.8, 0.8)  # ... to this part of the canvas (left, top, right, bottom): the two beams
GIF_SECONDS = 6.0  # playing this long
RENDER_TIMEOUT_S = 30.0  # the browser's answer to one render request (PNG, one GIF frame)


class Laboratory:
    """GUI callbacks only record the newest Params; a scheduler job recomputes; `tick` draws.

    The server (`Labs`) owns the scheduler and the one frame loop that ticks every
    laboratory, so a laboratory owns no thread and a closed one leaves nothing running.
    """

    def __init__(self, gui, scene, atomic, scheduler: Scheduler, send_file=lambda name, content: None,
                 name: str = "shared"):
        self.jobs = scheduler.queue(name, self._job_failed)
        self.snapshot: Snapshot | None = None  # before any control exists: a click may come at once
        self._lock = threading.Lock()
        self._generation = 0  # counts requests: a result of an older one is not shown
        self._requested: Params | None = None
        self.closed = False
        self._atomic = atomic
        with atomic():  # the browser gets the whole first screen as one window (one wake of viser's loop)
            self._build(gui, scene, send_file)

    def _build(self, gui, scene, send_file) -> None:
        self.panels = Panels(gui, lesson.TITLES)
        self.explore = Explore(gui, self, send_file, self.panels.tabs["Explore"])
        self.real_beam = RealBeam(self, self.panels.real)
        self.robust = Robust(gui, self, self.panels.tabs["Robust"])
        self.scene = LabScene(scene, on_drag=self._on_drag)
        self._gui_lock = threading.RLock()  # input callbacks, presets and lesson steps, one at a time
        self.params = Params()  # the truth: the GUI's inputs only mirror it
        self.view = ViewParams()
        self._positions: dict[str, float] = {}  # sensor/actuator/load: fraction of L, kept across N
        self._shown_gains = (number(self.panels.manual_F.value), number(self.panels.manual_T.value))
        self._quiet = False  # True while the Laboratory itself writes inputs (their callbacks are ignored)
        self.lesson_step: int | None = None
        self.t_s, self.playing, self._dirty = 0.0, False, True
        self._held: np.ndarray | None = None  # static shape while the beam is dragged [m]
        self._drag: tuple | None = None  # the newest drag not yet drawn: (phase, element, position)
        self._unit: tuple | None = None  # (model, element, deflection under 1 N there) of the last grab
        self._play_when: Params | None = None  # start playing once this is computed
        self._factor = 1.0  # the exaggeration last drawn
        self._display_text = ""
        self.computations = 0
        self.callbacks = 0  # input callbacks received (the ones the Laboratory caused included)
        self._last_tick, self._last_trace = time.monotonic(), 0
        self._trace_phase = next(_PHASES) * 0.618034 % 1.0  # golden-ratio spread of trace frames
        self._wire()
        lesson.apply_step(self, 0)  # the first screen: lesson step 1, a stable design

    def _wire(self) -> None:
        p = self.panels
        for handle in p.params_inputs:
            handle.on_update(self._on_params)
        for handle in p.view_inputs:
            (handle.on_click if handle is p.tab else handle.on_update)(lambda _: self._on_view())
        for name, button in p.presets.items():
            button.on_click(lambda _, preset=PRESETS[name]: self.apply(preset, tab="Control"))
        for k, button in enumerate(p.lesson_steps):
            button.on_click(lambda _, k=k: lesson.apply_step(self, k))
        p.lesson_nav.on_click(lambda event: self._on_lesson_nav(event.target.value))
        p.on_state = self.load_state
        p.playback.on_click(lambda event: self._on_playback(event.target.value))
        p.save.on_click(lambda event: self._export(
            event.client, self._send_gif if event.target.value == SAVE[1] else self._send_png))

    # -- inputs: one user change -> one new Params -> one request ------------
    def _on_params(self, event) -> None:
        with self._gui_lock:
            self.callbacks += 1
            if self._quiet:
                return
            p, panels, target = self.panels.read_params(), self.panels, event.target
            if p.n != self.params.n and 1 <= p.n <= MAX_N:
                p = self._follow_n(p)
            elif target is panels.sensor or target is panels.actuator or target is panels.load_element:
                self._remember(p)  # `is`: `in` compares handles as dataclasses, field by field
            if target is panels.manual and p.gains is not None:
                p = self._start_gains(p)
            elif target is panels.real.dvf_rule or target is panels.real.ppf_rule:
                p = self._start_rule_gain(p)
            elif target is panels.omega_auto and p.omega_rad_s is not None and self.snapshot is not None:
                with self._silenced():  # start from the mode's own frequency
                    omega = float(self.snapshot.modes.omega_rad_s[min(p.mode, self.snapshot.params.n - 1)])
                    panels.omega.value = omega  # unrounded: F is sensitive to Ω
                p = dataclasses.replace(p, omega_rad_s=omega)
            panels.follow_switches()
            self.params = p
        self.request()

    def _follow_n(self, p: Params) -> Params:
        """N changed: r, q and the load stay at their place along the beam; d and the shown mode ≤ N."""
        n = p.n
        at = {name: element_at(self._positions[name], n) - 1 for name in _PLACES}
        p = dataclasses.replace(p, mode=min(max(p.mode, 0), n - 1), **at)
        with self._silenced():
            self.panels.set_n(n)
            for name in _PLACES:
                getattr(self.panels, name).value = gui_number(getattr(p, name))
            self.panels.mode.value = gui_number(p.mode)
            p = dataclasses.replace(p, ppf_mode=min(max(p.ppf_mode, 0), n - 1))
            self.panels.real.ppf_mode.value = gui_number(p.ppf_mode)
            self.panels.shown_mode.value = min(max(whole(self.panels.shown_mode.value), 1), n)
        self.view = self.panels.read_view(self.view)
        return p

    def _remember(self, p: Params) -> None:
        """Record where r, q and the load are along the beam (fractions of L)."""
        for name in _PLACES:
            idx = getattr(p, name)
            if 0 <= idx < p.n:
                self._positions[name] = position_of(gui_number(idx), p.n)

    def _start_gains(self, p: Params) -> Params:
        """"Gains by hand" just ticked: start from the current design unless F, T were set meanwhile."""
        snap = self.snapshot
        if snap is None or snap.design is None or p.gains != self._shown_gains:
            return p
        gains = (round(snap.design.F, 6), round(snap.design.T, 6))
        with self._silenced():
            self.panels.manual_F.value, self.panels.manual_T.value = gains
        self._shown_gains = gains
        return dataclasses.replace(p, gains=gains)

    def _start_rule_gain(self, p: Params) -> Params:
        """"By the rule" just unticked: the gain input starts from the rule's value now used."""
        snap, real = self.snapshot, self.panels.real
        j = None if snap is None else snap.judged
        if j is None or not j.by_rule or j.controller.kind != p.controller:
            return p
        name, handle = ("dvf_gain", real.dvf_gain) if p.controller == "dvf" else ("ppf_gain", real.ppf_gain)
        if getattr(p, name) is None:
            return p
        gain = float(f"{j.controller.gain:.6g}")
        with self._silenced():
            handle.value = gain
        return dataclasses.replace(p, **{name: gain})

    @contextlib.contextmanager
    def _silenced(self):
        """Write inputs without their callbacks asking for recomputations (same thread, under the lock)."""
        with self._gui_lock:
            quiet, self._quiet = self._quiet, True
            try:
                yield
            finally:
                self._quiet = quiet

    def apply(self, params: Params, tab: str | None = None, shown_mode: int | None = None,
              play: bool = False) -> None:
        """Many inputs at once (a preset, a lesson step, a loaded file, a drag): one recomputation."""
        with self._gui_lock:
            with self._silenced():
                self.panels.write(params)
                if shown_mode is not None:
                    self.panels.shown_mode.value = gui_number(shown_mode)
                if tab is not None:
                    self.panels.tab.value = tab
            self.params = params
            self._remember(params)
            if params.gains is not None:
                self._shown_gains = params.gains
            self._on_view()
        if play:
            self.playing, self.t_s = False, 0.0
            snap = self.snapshot
            if snap is not None and snap.params == params:
                self.start()
            else:
                self._play_when = params
        self.request()

    def load_state(self, state: dict) -> None:
        """A loaded lab state (beamavc_core.export.load_lab_state) as one change."""
        beam, damping, sc = state["beam"], state["damping"], state["scenario"]
        p = dataclasses.replace(
            self.params, n=state["n"], stiffness=state["stiffness"], damping_fit=False,
            alpha_per_s=0.0 if damping is None else damping.alpha_per_s,
            beta_s=0.0 if damping is None else damping.beta_s,
            beam=tuple(getattr(beam, name) for name in BEAM_FIELDS),
            sensor=state["sensor"], actuator=state["actuator"], mode=state["mode"],
            sigma_per_s=state["sigma_per_s"], omega_rad_s=state["omega_rad_s"],
            design_on=state["design_on"], gains=None,
            load_element=min(self.params.load_element, state["n"] - 1))
        if sc is not None:
            p = dataclasses.replace(p, scenario=sc.kind, force_n=sc.force_n,
                                    load_element=state["n"] - 1 if sc.element is None else sc.element,
                                    frequency_hz=p.frequency_hz if sc.frequency_hz is None else sc.frequency_hz)
        self.apply(p)

    def _on_view(self) -> None:
        with self._gui_lock:
            if self._quiet:
                return
            self.view = self.panels.read_view(self.view)
            if self.view.tab in self.panels.tabs:
                viserfix.before_showing(self.panels.gui, self.panels.tabs[self.view.tab])
            self.panels.show_tab(self.view.tab)
            if self.panels.loop_charts.follow_tab(self.view.tab):  # drawn by the worker, not here
                self.run_job(LOOP_CHARTS, lambda job: self.panels.loop_charts.draw_due())
            self.real_beam.tab_shown(self.view.tab)
            snap = self.snapshot
            if snap is not None:
                self.panels.show_mode(snap, self.view)
        self._dirty = True

    def set_tab(self, tab: str) -> None:
        with self._gui_lock:
            with self._silenced():
                self.panels.tab.value = tab
            self._on_view()

    def show_lesson(self, k: int, text: str) -> None:
        """The lesson box above the tabs: step k's text, Back / Next."""
        self.lesson_step = k
        self.panels.show_lesson(k, len(lesson.STEPS), text, lesson.STEPS[k].tab)

    def _on_lesson_nav(self, choice: str) -> None:
        if choice.startswith("Close") or self.lesson_step is None:
            self.lesson_step = None
            self.panels.close_lesson()
            return
        step = self.lesson_step + (1 if choice.startswith("Next") else -1)
        if 0 <= step < len(lesson.STEPS):
            lesson.apply_step(self, step)

    async def _on_drag(self, event) -> None:
        """Record the newest drag of one element (viser's event loop does nothing more); the
        frame loop bends the beam (`_bend`). An update never replaces a pending "end".

        async: viser awaits these in order, so "end" always comes after the last "update".
        """
        e = event.instance_index
        if e is None:
            return
        drag = (event.phase, int(e), tuple(float(x) for x in event.end_position))
        with self._lock:
            if not (drag[0] == "update" and self._drag is not None and self._drag[0] == "end"):
                self._drag = drag

    def _bend(self, snap: Snapshot) -> None:
        """The newest recorded drag: hold the static shape of a point force there, or release it."""
        with self._lock:
            drag, self._drag = self._drag, None
        if drag is None:
            return
        phase, e, position = drag
        if e >= snap.params.n or self.view.view != "Control":
            return
        model, lay = snap.modes.model, control_layouts(snap.modes.model.beam.length_m)[0]
        w = (np.dot(position, lay.lateral) - np.dot(lay.origin, lay.lateral)) / self._factor
        w = float(np.clip(np.nan_to_num(w), -0.2 * model.beam.length_m, 0.2 * model.beam.length_m))
        if self._unit is None or self._unit[0] is not model or self._unit[1] != e:  # once per grab
            self._unit = (model, e, core.tip_force_deflection(model, 1.0, element=e))
        unit = self._unit[2]
        force = round(w / unit[e], 6)
        if phase != "end":
            self.playing, self._held, self._dirty = False, unit * (w / unit[e]), True
            self.panels.force_md.content = (f"Held by the pointer: {plots.fmt(force)} N at element "
                                            f"{gui_number(e)} — let go to release.")
            return
        self._held = None
        self.apply(dataclasses.replace(snap.params, scenario="release", load_element=e, force_n=force), play=True)

    def request(self) -> None:
        """Record the newest Params; one pending recomputation reads it (older ones coalesce)."""
        params = self.params
        with self._lock:
            if self.closed or params == self._requested:
                return
            self._requested = params
            self._generation += 1
        self.jobs.submit(RECOMPUTE, self._work)

    def start(self) -> None:
        snap = self.snapshot
        if snap is not None and self.t_s >= snap.motion.end_s:
            self.t_s = 0.0
        if self.view.view != "Control":
            self.set_tab("Simulate")
        self._set_playing(True)

    def _on_playback(self, choice: str) -> None:
        """▶ Play, ❚❚ Pause or ↺ Reset (anything else, from a hostile client, is ignored)."""
        if choice == PLAYBACK[0]:
            self.start()
        elif choice == PLAYBACK[1]:
            self._set_playing(False)
        elif choice == PLAYBACK[2]:
            self.rewind()

    def rewind(self) -> None:
        self.t_s, self.playing, self._dirty = 0.0, False, True

    def _set_playing(self, playing: bool) -> None:
        self.playing, self._dirty = playing, True

    # -- export for slides: renders by the clicking browser, sent to it only ----
    def _export(self, client, make) -> None:
        if client is not None and self.snapshot is not None:
            self.panels.export_md.content = "Rendering in this browser…"
            self.run_job("export", lambda job: self._guard_export(client, make), heavy=True)

    def _guard_export(self, client, make) -> None:
        start = time.monotonic()
        try:
            name, data = make(client)
        except Exception as exc:  # a browser that leaves or never answers
            self.panels.export_md.content = f"**Not saved:** the browser did not render ({type(exc).__name__})."
            return
        client.send_file_download(name, data, save_immediately=True)
        self.panels.export_md.content = (f"Sent {name} ({len(data) / 1024:.0f} kB, rendered in "
                                         f"{time.monotonic() - start:.1f} s) to this browser.")

    @staticmethod
    def _render_size(client, width_px: int | None = None) -> tuple[int, int]:
        """(height, width) of a render: the browser's canvas, at most width_px wide."""
        cam = client.camera
        h, w = int(cam.image_height or 720), int(cam.image_width or 1280)
        if width_px is not None and w > width_px:
            h, w = max(round(h * width_px / w), 1), width_px
        return h, w

    def _send_png(self, client) -> tuple[str, bytes]:
        from PIL import Image

        rgba = client.get_render(*self._render_size(client), transport_format="png", timeout=RENDER_TIMEOUT_S)
        img = Image.new("RGB", (rgba.shape[1], rgba.shape[0]), (255, 255, 255))
        img.paste(Image.fromarray(rgba), mask=Image.fromarray(rgba[..., 3]))
        out = io.BytesIO()
        img.save(out, format="PNG")
        return "beamavc-3d-view.png", out.getvalue()

    def _send_gif(self, client) -> tuple[str, bytes]:
        """The current simulation, AVC off beside on, as GIF_FRAMES browser renders."""
        from PIL import Image, ImageDraw, ImageFont

        snap = self.snapshot
        if self.view.view != "Control":
            self.set_tab("Simulate")
        self.playing = False
        size = self._render_size(client, round(GIF_WIDTH_PX / (GIF_CROP[2] - GIF_CROP[0])))
        h, w = size
        left, top, right, bottom = (round(f * d) for f, d in zip(GIF_CROP, (w, h, w, h)))
        box = (left, top, min(right, left + GIF_WIDTH_PX), bottom)
        font = ImageFont.load_default(size=max((box[3] - box[1]) // 16, 12))
        frames = []
        for k in range(GIF_FRAMES):
            self.panels.export_md.content = f"Rendering frame {k + 1} of {GIF_FRAMES} in this browser…"
            self.t_s = snap.motion.end_s * k / (GIF_FRAMES - 1)
            self.draw(snap, self.view, time.monotonic())
            img = Image.fromarray(client.get_render(*size, transport_format="jpeg", timeout=RENDER_TIMEOUT_S)).crop(box)
            ImageDraw.Draw(img).text((10, 8), f"t = {self.t_s:.3f} s   grey: AVC off   blue: AVC on",
                                     fill=(20, 20, 20), font=font)
            frames.append(img.convert("P", palette=Image.Palette.ADAPTIVE, colors=128))
        out = io.BytesIO()
        frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:], loop=0,
                       duration=round(1000 * GIF_SECONDS / GIF_FRAMES))
        self._dirty = True
        return "beamavc-simulation.gif", out.getvalue()

    # -- worker -------------------------------------------------------------
    def run_job(self, key: str, fn, *, heavy: bool = False, token=None, on_progress=None) -> bool:
        """Queue fn(job) for this laboratory (newest per key wins); False if closed or a repeat."""
        return self.jobs.submit(key, fn, lane=HEAVY if heavy else QUICK, token=token, on_progress=on_progress)

    def wait_idle(self, timeout_s: float = 30.0) -> bool:
        """Block until every requested recomputation and job has finished (tests, benchmarks)."""
        return self.jobs.wait_idle(timeout_s)

    def _work(self, job: Job) -> None:
        """One recomputation of the newest Params; not shown if a newer request came meanwhile."""
        with self._lock:
            params, generation = self._requested, self._generation
        snap, error = None, ""
        try:
            snap = compute(params)
        except core.BeamAVCError as exc:
            error = str(exc)
        with self._lock:
            stale = generation != self._generation or self.closed
        if not stale:
            self._publish(snap, error)

    def _job_failed(self, key: str, exc: Exception) -> None:
        """A job raised (the scheduler logged it): say so in this browser; the next request runs."""
        if key == RECOMPUTE:
            with self._lock:
                self._requested = None  # the same values may be computed again
            self.panels.status.content = FAILED.format(what="recomputing")
        elif key == LOOP_CHARTS:
            self.panels.status.content = FAILED.format(what="drawing the pole map")
        elif key == REAL_BEAM_JOB:
            self.real_beam.job_failed()
        elif key.startswith("robust:"):
            self.robust.job_failed(key)
        else:
            self.explore.job_failed(key)

    def _publish(self, snap: Snapshot | None, error: str) -> None:
        if snap is None:
            self.panels.status.content = f"**Not applied:** {error} Showing the last valid result."
            return
        self.computations += 1
        with self._atomic():  # one wake-up of viser's sender for all readouts and charts (was one each)
            self.panels.status.content = ""
            self.panels.show(snap, self.view)
            if snap.motion.end_s < self.t_s:
                self.t_s = 0.0
            self.snapshot, self._dirty = snap, True
            self.explore.follow(snap)
            self.real_beam.follow(snap)
            self.robust.follow(snap)
        if snap.params == self._play_when:
            self._play_when, self.t_s, self.playing = None, 0.0, True

    # -- frames -------------------------------------------------------------
    @property
    def moving(self) -> bool:
        """Ticked every frame: the simulation plays, a mode swings or a drag waits to be drawn."""
        return self.playing or self.view.view == "Mode" or self._drag is not None

    def tick(self, now: float) -> None:
        """One frame: advance the simulation clock and redraw what changed."""
        last, self._last_tick = self._last_tick, now
        snap, view = self.snapshot, self.view
        if snap is None or self.closed:
            return
        self._bend(snap)
        if self.playing:
            self._advance(snap, (now - last) * view.speed)
        if not (self._dirty or self.playing or view.view == "Mode"):
            return
        # traces and captions at 4 Hz, each laboratory in its own phase: not all in one frame
        slot = math.floor(now / TRACE_S + self._trace_phase)
        traces = self._dirty or slot != self._last_trace
        self._dirty = False
        try:
            self.draw(snap, view, now, traces)
        except Exception as exc:  # a closing browser can drop mid-frame
            if not self.closed:
                self.jobs.note("drawing a frame", exc)
        if traces:
            self._last_trace = slot

    def _advance(self, snap: Snapshot, dt_s: float) -> None:
        motion = snap.motion
        self.t_s = min(self.t_s + dt_s, motion.end_s)
        if self.t_s >= motion.end_s:
            self.playing, self._dirty = False, True  # the last frame's captions say "paused"
            if motion.message:
                self.panels.status.content = (f"**Simulation stopped itself at t = {plots.fmt(motion.end_s)} s:** "
                                              f"{motion.message}")

    def draw(self, snap: Snapshot, view: ViewParams, wall_s: float, traces: bool = True) -> None:
        """Hand this frame to the scene: one update message; labels and traces only when `traces`."""
        p = snap.params
        beam = snap.modes.model.beam
        length = beam.length_m
        size = (length, beam.width_m, beam.height_m)
        if view.view == "Static":
            factor, note = self._exaggeration(view, float(np.max(np.abs(snap.static_y))), length), "self-weight"
            frame = Frame(Layout((-length / 2, 0.0, 0.3), False), None, size, factor * snap.static_y, None, None, None)
            texts = captions.static(snap, factor) if traces else None
        elif view.view == "Mode":
            k = min(view.shown_mode, p.n - 1)
            shape = snap.modes.shapes[:, k] / max(float(np.max(np.abs(snap.modes.shapes[:, k]))), 1e-300)
            factor = self._exaggeration(view, 1e-3, length)
            w = factor * 1e-3 * shape * math.sin(2 * math.pi * plots.DISPLAY_MODE_HZ * wall_s)
            note = f"mode {k + 1} (1 mm peak), slow motion 1 : {plots.fmt(plots.slow_motion(snap.modes.f_hz[k]), 3)}"
            frame = Frame(Layout((0.0, 0.0, 0.04), True), None, size, w, None, None, None)
            texts = captions.mode(snap, k, factor) if traces else None
        else:
            m, held = snap.motion, self._held
            y_on, y_off, u = m.at(self.t_s) if held is None else (held, held, 0.0)
            factor = self._factor if held is not None else self._exaggeration(view, m.peak_m, length)
            note = "simulation" if held is None else "held — let go to release"
            u_ref = m.peak_force_n
            lay_on, lay_off = control_layouts(length)
            controlled = captions.has_controller(snap)
            frame = Frame(lay_on, lay_off, size, factor * y_on, factor * y_off, p.sensor,
                          p.actuator if controlled else None, u / u_ref if u_ref > 0 else 0.0)
            texts = captions.control(snap, view, t_s=self.t_s, playing=self.playing, factor=factor,
                                     force_n=u, held=held is not None) if traces else None
        self._factor = factor
        with self._atomic():
            self.scene.show(frame)
            if texts is not None:
                self.scene.caption(vars(texts))  # its fields (plain strings) in order, not deep-copied
                how = "auto" if view.auto_exaggeration else "manual"
                text = f"Exaggeration ×{plots.fmt(factor, 3)} ({how}, {note})"
                if text != self._display_text:
                    self.panels.display_md.content = self._display_text = text
                self._show_time(snap)

    @staticmethod
    def _exaggeration(view: ViewParams, peak_m: float, length_m: float) -> float:
        if view.auto_exaggeration:
            return plots.auto_exaggeration(peak_m, length_m)
        return 10 ** view.log10_exaggeration

    def _show_time(self, snap: Snapshot) -> None:
        tip, force = plots.trace_data(snap, self.t_s)
        for handle, data in ((self.panels.tip_plot, tip), (self.panels.force_plot, force)):
            if not same_arrays(handle.data, data):  # viser sends every assignment of a tuple
                handle.data = data
        state = "playing" if self.playing else "paused"
        self.panels.time_md.content = f"#### t = {self.t_s:.3f} s of {snap.motion.end_s:.3f} s ({state})"

    def close(self) -> None:
        """Stop drawing and computing (browser closed): pending jobs dropped, running ones cancelled."""
        with self._lock:
            self.closed = True
        self.jobs.close()
