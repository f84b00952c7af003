"""One laboratory (GUI + scene + simulation) per browser, or one shared by all."""

from __future__ import annotations

import dataclasses
import itertools
import math
import threading
import time

import numpy as np

import beamavc_core as core

from . import captions, plots
from .compute import Snapshot, compute
from .explore import Explore
from .panels import Panels
from .params import PRESETS, SCENARIOS, Params, ViewParams
from .scene import Frame, LabScene, Layout, control_layouts
from .scheduler import HEAVY, QUICK, Job, Scheduler

RECOMPUTE = "recompute"
FAILED = ("**Something went wrong** while {what} (noted in the server's log). The laboratory "
          "is ready: change a value or press the button again.")

TRACE_S = 0.25
_PHASES = itertools.count()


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
        self.panels = Panels(gui)
        self.explore = Explore(gui, self, send_file)
        self.scene = LabScene(scene, on_drag=self._on_drag)
        self._atomic = atomic
        self._gui_lock = threading.RLock()
        self.view: ViewParams = self.panels.read_view()
        self.t_s, self.playing, self._dirty = 0.0, False, True
        self._held: np.ndarray | None = None  # static shape while the beam is dragged [m]
        self._play_when: Params | None = None  # start playing once this is computed
        self._factor = 1.0  # the exaggeration last drawn
        self._display_text = ""
        self.computations = 0
        self._last_tick, self._last_trace = time.monotonic(), 0
        self._trace_phase = next(_PHASES) * 0.618034 % 1.0  # golden-ratio spread of trace frames
        self._wire()
        self.request()

    def _wire(self) -> None:
        p = self.panels
        for handle in p.params_inputs:
            handle.on_update(lambda _: self._on_params())
        for handle in p.view_inputs:
            handle.on_update(lambda _: self._on_view())
        for name, button in p.presets.items():
            button.on_click(lambda _, preset=PRESETS[name]: p.apply(preset))
        p.play.on_click(lambda _: self.start())
        p.pause.on_click(lambda _: self._set_playing(False))
        p.reset.on_click(lambda _: self.rewind())

    # -- inputs -------------------------------------------------------------
    def _on_params(self) -> None:
        with self._gui_lock:
            self.panels.follow_n()
            self.panels.follow_switches()
        self.request()

    def _on_view(self) -> None:
        self.view = self.panels.read_view()
        snap = self.snapshot
        if snap is not None:
            self.panels.show_mode(snap, self.view)
        self._dirty = True

    async def _on_drag(self, event) -> None:
        """Bend the controlled beam by dragging one element; let go to release it.

        async: viser awaits these in order, so "end" always comes after the last "update".
        """
        snap, e = self.snapshot, event.instance_index
        if snap is None or e is None or e >= snap.params.n or self.view.view != "Control":
            return
        model, lay = snap.modes.model, control_layouts(snap.modes.model.beam.length_m)[0]
        w = (np.dot(event.end_position, lay.lateral) - np.dot(lay.origin, lay.lateral)) / self._factor
        w = float(np.clip(np.nan_to_num(w), -0.2 * model.beam.length_m, 0.2 * model.beam.length_m))
        unit = core.tip_force_deflection(model, 1.0, element=int(e))
        if event.phase != "end":
            self.playing, self._held, self._dirty = False, unit * (w / unit[e]), True
            return
        self._held = None
        with self._gui_lock:
            p = self.panels
            p.scenario.value = next(k for k, v in SCENARIOS.items() if v == "release")
            p.load_element.value = e + 1
            p.force.value = round(w / unit[e], 6)
        self.t_s, self._play_when = 0.0, self.panels.read_params()

    def request(self) -> None:
        """Record the newest GUI state; one pending recomputation reads it (older ones coalesce)."""
        params = self.panels.read_params()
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
            self.panels.view.value = "Control"
        self._set_playing(True)

    def rewind(self) -> None:
        self.t_s, self.playing, self._dirty = 0.0, False, True

    def _set_playing(self, playing: bool) -> None:
        self.playing, self._dirty = playing, True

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
        else:
            self.explore.job_failed(key)

    def _publish(self, snap: Snapshot | None, error: str) -> None:
        if snap is None:
            self.panels.status.content = f"**Not applied:** {error} Showing the last valid result."
            return
        self.computations += 1
        self.panels.status.content = ""
        self.panels.show(snap, self.view)
        if snap.motion.end_s < self.t_s:
            self.t_s = 0.0
        self.snapshot, self._dirty = snap, True
        self.explore.follow(snap)
        if snap.params == self._play_when:
            self._play_when, self.t_s, self.playing = None, 0.0, True

    # -- frames -------------------------------------------------------------
    def tick(self, now: float) -> None:
        """One frame: advance the simulation clock and redraw what changed."""
        last, self._last_tick = self._last_tick, now
        snap, view = self.snapshot, self.view
        if snap is None or self.closed:
            return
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
                self.scene.caption(dataclasses.asdict(texts))
                how = "auto" if view.auto_exaggeration else "manual"
                text = f"Exaggeration ×{plots.fmt(factor, 3)} ({how}, {note})"
                if text != self._display_text:
                    self.panels.display_md.content = self._display_text = text
                self._show_time(snap, view)

    @staticmethod
    def _exaggeration(view: ViewParams, peak_m: float, length_m: float) -> float:
        if view.auto_exaggeration:
            return plots.auto_exaggeration(peak_m, length_m)
        return 10 ** view.log10_exaggeration

    def _show_time(self, snap: Snapshot, view: ViewParams) -> None:
        tip, force = plots.trace_data(snap, self.t_s)
        self.panels.tip_plot.data = tip
        self.panels.force_plot.data = force
        state = "playing" if self.playing else "paused"
        self.panels.time_md.content = (f"t = {self.t_s:.3f} s of {snap.motion.end_s:.3f} s ({state}); "
                                       f"playback ×{plots.fmt(view.speed, 2)}: one simulated second takes "
                                       f"{plots.fmt(1 / view.speed, 3)} s")

    def close(self) -> None:
        """Stop drawing and computing (browser closed): pending jobs dropped, running ones cancelled."""
        with self._lock:
            self.closed = True
        self.jobs.close()
