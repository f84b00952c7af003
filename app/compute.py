"""One recomputation: Params -> Snapshot (pure, no viser)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

import beamavc_core as core
from beamavc_core.controllers import controller_response, pd
from beamavc_core.delay import simulate_delayed
from beamavc_core.plant import plant_for

from .judged import Judged, judge
from .lru import LRU
from .motion import Motion, Track, exact_track, sampled_track
from .params import BEAM_FIELDS, Params, gui_words, problems

TRACE_SAMPLES = 1001  # samples of the 1 s traces
MEMO_SIZE = 8  # recent results shared by every laboratory (a class opening the first screen computes it once)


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
    judged: Judged | None = None  # the controller and plant behind `loop` (None: no controller)


def _damping(p: Params, f_hz: np.ndarray, eb_hz: np.ndarray) -> core.Rayleigh:
    if not p.damping_fit:
        return core.Rayleigh(alpha_per_s=p.alpha_per_s, beta_s=p.beta_s)
    f2 = f_hz[1] if len(f_hz) > 1 else eb_hz[1]
    return core.Rayleigh.fit(float(f_hz[0]), p.xi1, float(f2), p.xi2)


def _scenario(p: Params) -> core.Scenario:
    freq = p.frequency_hz if p.scenario == "harmonic" else None
    return core.Scenario(kind=p.scenario, element=p.load_element, force_n=p.force_n, frequency_hz=freq)


def _trace_grid(p: Params) -> tuple[float, int]:
    """(step [s], count) of the trace times: a whole number of Newmark steps apart."""
    steps = max(1, round(p.duration_s / (TRACE_SAMPLES - 1) / p.newmark_dt_s))
    return p.newmark_dt_s * steps, int(p.duration_s / (p.newmark_dt_s * steps) + 1e-9) + 1


def trace_times(p: Params) -> np.ndarray:
    """About TRACE_SAMPLES times on [0, duration], each a whole number of Newmark steps."""
    step, count = _trace_grid(p)
    return step * np.arange(count)


def _evaluate(p: Params, modes, damping, F: float, T: float, avc: bool, plant=None) -> tuple[np.ndarray, Track]:
    """The response at the trace times (Newmark: exactly its steps there), on the design model or on
    `plant`, seen at the design coordinates: the closed form's tip and force at each, its positions
    at any time.

    With an actuator force limit (AVC on) Newmark is stepped and sampled at the trace times.
    """
    t = trace_times(p)
    scenario, r, q = _scenario(p), p.sensor, p.actuator
    if plant is not None:
        modes, scenario = plant.modes, plant.scenario(scenario)
        r, q = plant.coordinate(r, "sensor"), plant.coordinate(q, "actuator")
    if avc and p.force_limit_n is not None:
        res = core.simulate(modes, damping, scenario, sensor=r, actuator=q, F=F, T=T,
                            avc=True, duration_s=float(t[-1]), dt_s=p.newmark_dt_s, method="newmark",
                            force_limit_n=p.force_limit_n)
        return t, sampled_track(_at_design(_sampled(res, t, p.newmark_dt_s), plant))
    resp = core.closed_form_response(modes, damping, scenario, sensor=r, actuator=q,
                                     F=F, T=T, avc=avc, method=p.method, dt_s=p.newmark_dt_s)
    rows = None if plant is None or plant.stride == 1 else plant.at_design_coordinates(np.arange(modes.n))
    return t, exact_track(resp, *_trace_grid(p), rows)  # at exactly t


def _sampled(res, t: np.ndarray, dt_s: float):
    """A stepped result (every dt_s) at the trace times t (whole numbers of steps)."""
    steps = round(float(t[1] - t[0]) / dt_s) if len(t) > 1 else 1
    idx = np.arange(0, len(res.t_s), steps)
    return dataclasses.replace(res, t_s=res.t_s[idx], y_m=res.y_m[idx], v_m_s=res.v_m_s[idx],
                               control_force_n=res.control_force_n[idx])


def _evaluate_judged(p: Params, damping, judged: Judged):
    """AVC on with a PPF controller (exact, e^{A dt} at the trace step) or a delay (Newmark
    with the delayed force, at the trace times), on the judged plant."""
    t, plant = trace_times(p), judged.plant
    scenario = plant.scenario(_scenario(p))
    r, q = plant.coordinate(p.sensor, "sensor"), plant.coordinate(p.actuator, "actuator")
    if judged.controller.kind == "ppf":
        res = controller_response(
            plant.modes, damping, scenario, controller=judged.controller, sensor=r, actuator=q,
            duration_s=float(t[-1]), dt_s=float(t[1] - t[0]))
        return t, res
    F, T = judged.controller.pd_gains
    res = simulate_delayed(plant.modes, damping, scenario, sensor=r, actuator=q, F=F, T=T,
                           delay_s=p.delay_s, duration_s=float(t[-1]), dt_s=p.newmark_dt_s,
                           every=round(_trace_grid(p)[0] / p.newmark_dt_s))
    return t, res


@functools.lru_cache(maxsize=16)
def _structure(beam: tuple, n: int, stiffness: str):
    """(modes, Euler–Bernoulli frequencies, self-weight sag) of one beam, N and joint stiffness:
    what damping, the load and the loop never change."""
    beam = core.Beam(**dict(zip(BEAM_FIELDS, beam)))
    model = core.build_model(beam, n, stiffness=stiffness)
    modes = core.modal_analysis(model)
    eb_hz = core.euler_bernoulli_frequencies_hz(beam, max(n, 2))
    return modes, eb_hz, np.asarray(core.self_weight_deflection(model))


@functools.lru_cache(maxsize=16)
def _uncontrolled(p: Params):
    """Everything that does not depend on r, q, d, σ or Ω (reused while those are dragged)."""
    modes, eb_hz, static_y = _structure(p.beam, p.n, p.stiffness)
    damping = _damping(p, modes.f_hz, eb_hz)
    _, off = _evaluate(p, modes, damping, 0.0, 0.0, avc=False)
    return modes, eb_hz, static_y, damping, off


@functools.lru_cache(maxsize=16)
def _uncontrolled_beam(p: Params):
    """AVC off on the real beam (p neutral as for `_uncontrolled`), at the design coordinates."""
    modes, _, _, damping, _ = _uncontrolled(p)
    plant = plant_for(modes, plant="beam")
    return _evaluate(p, modes, damping, 0.0, 0.0, avc=False, plant=plant)[1]


def _at_design(res, plant):
    """A response on the plant's coordinates (None: the model) sampled at the design model's (the 3D view's N)."""
    if plant is None or plant.stride == 1:
        return res
    v = None if res.v_m_s is None else plant.at_design_coordinates(res.v_m_s)  # the traces need no ẏ
    return dataclasses.replace(res, y_m=plant.at_design_coordinates(res.y_m), v_m_s=v)


def _motion(p: Params, modes, damping, off: Track, F: float, T: float, judged: Judged | None = None) -> Motion:
    plant = None if judged is None or judged.plant.kind == "model" else judged.plant
    if judged is not None and (judged.controller.kind == "ppf" or p.delay_s > 0):
        t, res = _evaluate_judged(p, damping, judged)
        return Motion.of(t, sampled_track(_at_design(res, judged.plant)), off)
    t, on = _evaluate(p, modes, damping, F, T, avc=True, plant=plant)
    return Motion.of(t, on, off)


_MEMO = LRU(MEMO_SIZE)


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


_LOOP_NEUTRAL = {name: getattr(Params(), name) for name in
                 ("plant", "controller", "dvf_gain", "ppf_gain", "ppf_damping", "ppf_mode", "delay_s")}


def _is_paper_loop(p: Params) -> bool:
    """PD on the design model without a delay (the paper's loop)."""
    return (p.plant, p.controller, p.delay_s) == ("model", "pd", 0.0)


def _compute(p: Params) -> Snapshot:
    neutral = dataclasses.replace(p, sensor=0, actuator=0, mode=0, sigma_per_s=1.0, omega_rad_s=None,
                                  design_on=core.defaults.DEFAULT_DESIGN_ON, gains=None, force_limit_n=None,
                                  **_LOOP_NEUTRAL)
    modes, eb_hz, static_y, damping, off = _uncontrolled(neutral)
    if not _is_paper_loop(p):
        return _compute_judged(p, neutral, modes, eb_hz, static_y, damping, off)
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


def _compute_judged(p: Params, neutral: Params, modes, eb_hz, static_y, damping, off) -> Snapshot:
    """Any other loop (`judged`): the real beam, DVF or PPF, a delay; AVC off on the same plant."""
    plant = plant_for(modes, plant=p.plant)
    if plant.kind == "beam":
        off = _uncontrolled_beam(neutral)
    judged, error = None, ""
    try:
        judged = judge(p, modes, damping, plant)
    except core.BeamAVCError as exc:  # no design, no gain by the rule: the plant still shown, uncontrolled
        error = gui_words(str(exc))
    if judged is None:
        motion = _motion(p, modes, damping, off, 0.0, 0.0, None if plant.kind == "model" else _bare(plant))
        return Snapshot(p, modes, eb_hz, static_y, damping, None, error, None, motion)
    F, T = judged.controller.pd_gains if judged.controller.kind != "ppf" else (0.0, 0.0)
    design = judged.design if p.delay_s == 0.0 else None  # a DelayedPDDesign is judged.design only
    return Snapshot(p, modes, eb_hz, static_y, damping, design, error, judged.loop,
                    _motion(p, modes, damping, off, F, T, judged), judged)


def _bare(plant) -> Judged:
    """No controller on the plant: u = 0 (AVC on is AVC off)."""
    zero = pd(0.0, 0.0)
    return Judged(plant, zero, False, None, None, None)
