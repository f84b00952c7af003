"""One recomputation: Params -> Snapshot (pure, no viser)."""

from __future__ import annotations

import dataclasses
import functools
import threading
from collections import OrderedDict

import numpy as np

import beamavc_core as core

from .params import BEAM_FIELDS, Params, gui_words, problems

TRACE_SAMPLES = 1001  # samples of the 1 s traces (the frame loop interpolates)
MEMO_SIZE = 8  # recent results shared by every laboratory (a class opening the first screen computes it once)


@dataclasses.dataclass(frozen=True)
class Motion:
    """A sampled response: AVC on and off on a common time grid."""

    t_s: np.ndarray
    y_on: np.ndarray
    y_off: np.ndarray
    force_on: np.ndarray
    end_s: float
    message: str
    peak_m: float  # the largest displacement of either beam (for the exaggeration)
    peak_force_n: float

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Linear interpolation of (y_on, y_off, control force) at time t (uniform t_s)."""
        t = min(max(t, 0.0), self.end_s)
        step = self.t_s[1] - self.t_s[0]
        k = min(max(int(t / step), 0), len(self.t_s) - 2)
        w = (t - self.t_s[k]) / step
        lerp = lambda a: a[k] + w * (a[k + 1] - a[k])  # noqa: E731
        return lerp(self.y_on), lerp(self.y_off), float(lerp(self.force_on))


@dataclasses.dataclass(frozen=True)
class Snapshot:
    params: Params
    modes: object
    eb_hz: np.ndarray
    static_y: np.ndarray
    damping: object
    design: object | None
    design_error: str
    loop: object | None
    motion: Motion


def _damping(p: Params, f_hz: np.ndarray, eb_hz: np.ndarray) -> core.Rayleigh:
    if not p.damping_fit:
        return core.Rayleigh(alpha_per_s=p.alpha_per_s, beta_s=p.beta_s)
    f2 = f_hz[1] if len(f_hz) > 1 else eb_hz[1]
    return core.Rayleigh.fit(float(f_hz[0]), p.xi1, float(f2), p.xi2)


def _scenario(p: Params) -> core.Scenario:
    freq = p.frequency_hz if p.scenario == "harmonic" else None
    return core.Scenario(kind=p.scenario, element=p.load_element, force_n=p.force_n, frequency_hz=freq)


def _padded(a, n: int, keep: int, width: int) -> np.ndarray:
    """First n rows of a, padded to keep rows by holding the last one (zeros if none)."""
    a = np.asarray(a, dtype=float)[:n].reshape(n, width)
    hold = a[-1:] if n else np.zeros((1, width))
    return np.concatenate([a, np.repeat(hold, keep - n, axis=0)]).reshape(keep, width)


def trace_times(p: Params) -> np.ndarray:
    """About TRACE_SAMPLES times on [0, duration], each a whole number of Newmark steps."""
    steps = max(1, round(p.duration_s / (TRACE_SAMPLES - 1) / p.newmark_dt_s))
    return p.newmark_dt_s * steps * np.arange(int(p.duration_s / (p.newmark_dt_s * steps) + 1e-9) + 1)


def _evaluate(p: Params, modes, damping, F: float, T: float, avc: bool):
    """The closed-form response at the trace times (Newmark: exactly its steps there).

    With an actuator force limit (AVC on) Newmark is stepped and sampled at the trace times.
    """
    t = trace_times(p)
    if avc and p.force_limit_n is not None:
        res = core.simulate(modes, damping, _scenario(p), sensor=p.sensor, actuator=p.actuator, F=F, T=T,
                            avc=True, duration_s=float(t[-1]), dt_s=p.newmark_dt_s, method="newmark",
                            force_limit_n=p.force_limit_n)
        steps = round(float(t[1] - t[0]) / p.newmark_dt_s) if len(t) > 1 else 1
        idx = np.arange(0, len(res.t_s), steps)
        return t, dataclasses.replace(res, t_s=res.t_s[idx], y_m=res.y_m[idx], v_m_s=res.v_m_s[idx],
                                      control_force_n=res.control_force_n[idx])
    resp = core.closed_form_response(modes, damping, _scenario(p), sensor=p.sensor, actuator=p.actuator,
                                     F=F, T=T, avc=avc, method=p.method, dt_s=p.newmark_dt_s)
    return t, resp.evaluate(t)


@functools.lru_cache(maxsize=16)
def _uncontrolled(p: Params):
    """Everything that does not depend on r, q, d, σ or Ω (reused while those are dragged)."""
    beam = core.Beam(**dict(zip(BEAM_FIELDS, p.beam)))
    model = core.build_model(beam, p.n, stiffness=p.stiffness)
    modes = core.modal_analysis(model)
    eb_hz = core.euler_bernoulli_frequencies_hz(beam, max(p.n, 2))
    damping = _damping(p, modes.f_hz, eb_hz)
    _, off = _evaluate(p, modes, damping, 0.0, 0.0, avc=False)
    return modes, eb_hz, np.asarray(core.self_weight_deflection(model)), damping, off


def _motion(p: Params, modes, damping, off, F: float, T: float) -> Motion:
    t, on = _evaluate(p, modes, damping, F, T, avc=True)
    n = min(len(on.t_s), len(off.t_s))
    keep = max(n, 2)
    message = on.message if on.diverged else off.message if off.diverged else ""
    y_on, y_off = _padded(on.y_m, n, keep, p.n), _padded(off.y_m, n, keep, p.n)
    force = _padded(on.control_force_n, n, keep, 1)[:, 0]
    return Motion(t_s=t[:keep], y_on=y_on, y_off=y_off, force_on=force,
                  end_s=float(t[n - 1]) if n else 0.0, message=message,
                  peak_m=float(max(np.abs(y_on).max(), np.abs(y_off).max())),
                  peak_force_n=float(np.abs(force).max()))


class _Memo:
    """The last MEMO_SIZE results by their frozen Params; a request equal to one being computed
    waits for it instead of computing it again. Errors are not kept (the next request retries)."""

    def __init__(self, size: int):
        self.size = size
        self._lock = threading.Lock()
        self._done: OrderedDict[Params, Snapshot] = OrderedDict()
        self._running: dict[Params, threading.Event] = {}

    def get(self, p: Params, fresh) -> Snapshot:
        try:
            hash(p)
        except TypeError:  # not a well-formed Params: nothing to share
            return fresh(p)
        while True:
            with self._lock:
                snap = self._done.get(p)
                if snap is not None:
                    self._done.move_to_end(p)
                    return snap
                running = self._running.get(p)
                if running is None:
                    running = self._running[p] = threading.Event()
                    break
            running.wait()  # computed (then found above) or failed (then computed here)
        try:
            snap = fresh(p)
            with self._lock:
                self._done[p] = snap
                while len(self._done) > self.size:
                    self._done.popitem(last=False)
            return snap
        finally:
            with self._lock:
                del self._running[p]
            running.set()


_MEMO = _Memo(MEMO_SIZE)


def compute(p: Params) -> Snapshot:
    """Everything the panels and the scene show (shared, immutable: equal Params give the same
    Snapshot). Raises BeamAVCError, in the GUI's words, on bad input."""
    return _MEMO.get(p, compute_fresh)


def compute_fresh(p: Params) -> Snapshot:
    """`compute` without the memo."""
    bad = problems(p)
    if bad:
        raise core.BeamAVCError(" ".join(bad))
    try:
        return _compute(p)
    except core.BeamAVCError as exc:
        raise core.BeamAVCError(gui_words(str(exc))) from exc


def _compute(p: Params) -> Snapshot:
    neutral = dataclasses.replace(p, sensor=0, actuator=0, mode=0, sigma_per_s=1.0, omega_rad_s=None,
                                  design_on=core.defaults.DEFAULT_DESIGN_ON, gains=None, force_limit_n=None)
    modes, eb_hz, static_y, damping, off = _uncontrolled(neutral)
    design, error, loop = None, "", None
    try:  # designed on the undamped model as in the paper (or on the damped); judged with damping
        if p.gains is None:
            design = core.design_pd(modes, damping, sensor=p.sensor, actuator=p.actuator, mode=p.mode,
                                    sigma_per_s=p.sigma_per_s, omega_rad_s=p.omega_rad_s,
                                    design_on=p.design_on)
        F, T = p.gains if p.gains is not None else (design.F, design.T)
        loop = core.closed_loop(modes, damping, sensor=p.sensor, actuator=p.actuator, F=F, T=T)
    except core.BeamAVCError as exc:  # DesignError or an out-of-range σ/Ω: model still shown
        design, error, loop = None, gui_words(str(exc)), None
    F, T = (loop.F, loop.T) if loop is not None else (0.0, 0.0)
    return Snapshot(p, modes, eb_hz, static_y, damping, design, error, loop,
                    _motion(p, modes, damping, off, F, T))
