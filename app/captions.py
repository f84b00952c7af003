"""The texts of the 3D view's projector layer, from a Snapshot, the view and the clock (pure)."""

from __future__ import annotations

import dataclasses

from beamavc_core import euler_bernoulli_tip_deflection_m
from beamavc_core.numbering import mode_list, to_paper

from .compute import Snapshot
from .params import ViewParams
from .plots import controller_words, fmt, slow_motion

NO_CONTROLLER = "no controller — AVC off"


@dataclasses.dataclass(frozen=True)
class Captions:
    """Label texts; None means the label (and, for the actuator, its arrow) is hidden."""

    headline: str
    on: str | None
    off: str | None
    sensor: str | None
    actuator: str | None


def has_controller(snap: Snapshot) -> bool:
    """True when the controlled beam is really controlled (a design or gains by hand exist)."""
    return snap.loop is not None


def verdict(snap: Snapshot) -> str:
    """One line: stable, or which modes grow; or why there is no controller."""
    cl = snap.loop
    if cl is None:
        return "no controller: design impossible (see the panel)"
    if cl.stable:
        return f"STABLE: all modes decay, slowest σ = {fmt(-cl.spectral_abscissa)} 1/s"
    if not cl.unstable_modes:  # a root of the delay (or PPF's filter) grows, no mode's
        return "UNSTABLE: a root of the loop grows"
    return f"UNSTABLE: {mode_list(cl.unstable_modes)} grow{'s' if len(cl.unstable_modes) == 1 else ''}"


FORCE_FLOOR_N = 1e-6  # a µN against loads of newtons; a decayed run's force is ~1e-12 N of round-off


def gains_line(snap: Snapshot) -> str:
    p = snap.params
    place = f"r = {to_paper(p.sensor)}, q = {to_paper(p.actuator)}"
    if snap.loop is None:
        return place
    return f"{controller_words(snap)} · {place}"


def control(snap: Snapshot, view: ViewParams, *, t_s: float, playing: bool, factor: float,
            force_n: float, held: bool = False) -> Captions:
    """Time, playback factor, F and T, the verdict; the two beams and the markers."""
    p, end = snap.params, snap.motion.end_s
    state = "held — let go to release" if held else "playing" if playing else "paused"
    controlled = has_controller(snap)
    where = " · real beam" if p.plant == "beam" else ""
    return Captions(
        headline="\n".join((f"t = {t_s:.3f} s of {fmt(end, 3)} s ({state}) · playback ×{fmt(view.speed, 2)}",
                            gains_line(snap), verdict(snap), f"displacements ×{fmt(factor, 3)}")),
        on=("AVC on" if controlled else NO_CONTROLLER) + where, off="AVC off" + where,
        sensor=f"← sensor r = {to_paper(p.sensor)}",
        actuator=f"← actuator q = {to_paper(p.actuator)}\n    u = {force_words(force_n)} N" if controlled else None)


def force_words(force_n: float) -> str:
    """The actuator's force for the canvas: below FORCE_FLOOR_N it reads 0, not solver round-off."""
    return fmt(0.0 if abs(force_n) < FORCE_FLOOR_N else force_n, 3)


def mode(snap: Snapshot, k: int, factor: float) -> Captions:
    """Mode number, its frequency and the Euler–Bernoulli beam's."""
    f, eb = float(snap.modes.f_hz[k]), float(snap.eb_hz[k])
    return Captions(
        headline=(f"Mode {to_paper(k)}: f = {fmt(f)} Hz (Euler–Bernoulli {fmt(eb)} Hz)\n"
                  f"slow motion 1 : {fmt(slow_motion(f), 3)} · displacements ×{fmt(factor, 3)}"),
        on=None, off=None, sensor=None, actuator=None)


def static(snap: Snapshot, factor: float) -> Captions:
    """Tip deflection under self-weight beside Euler–Bernoulli's."""
    eb = euler_bernoulli_tip_deflection_m(snap.modes.model.beam, self_weight=True)
    return Captions(
        headline=(f"Self-weight, N = {snap.params.n} elements · displacements ×{fmt(factor, 3)}\n"
                  f"tip deflection {fmt(float(snap.static_y[-1]) * 1e3)} mm\n"
                  f"Euler–Bernoulli beam: {fmt(eb * 1e3)} mm"),
        on=None, off=None, sensor=None, actuator=None)
