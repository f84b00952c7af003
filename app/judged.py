"""The loop the laboratory shows: a controller (PD, DVF, PPF) with the loop delay, on a plant (pure).

Every result is an ordinary core `ClosedLoop` (per-mode poles with and without the Rayleigh
damping), so the verdict, the pole map, the decay chart and the pole table read it as ever:

- PD and DVF (u = −g ẏ_r is PD with F = 0, T = g) without a delay: `closed_loop` on the plant;
- PPF: `controller_loop`'s mode poles (the filter's pole counts in `poles`, so in the verdict);
- a delay τ > 0: the roots of the exact characteristic equation (`delayed_poles`, all it
  finds, the rightmost included); each mode's pole is the root nearest its undelayed pole.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

import beamavc_core as core
from beamavc_core.defaults import PPF_DAMPING
from beamavc_core.closed_loop import ClosedLoop, ModalPoles, open_loop_poles
from beamavc_core.controllers import Controller, controller_loop, dvf, pd, ppf, tuned
from beamavc_core.delay import DelayedPoles, delayed_poles, design_pd_delayed
from beamavc_core.plant import Plant


@dataclasses.dataclass(frozen=True, eq=False)
class Judged:
    """controller: the one used (a rule's gain resolved); by_rule: its gain came from the rule;
    design: PD placement (PDDesign, or DelayedPDDesign with τ > 0; None otherwise);
    loop: its poles on `plant`; delayed: the delayed loop's roots (τ > 0, else None);
    filter_pole: PPF's filter pole (Im ≥ 0) [1/s], else None."""

    plant: Plant
    controller: Controller
    by_rule: bool
    design: object | None
    loop: ClosedLoop
    delayed: DelayedPoles | None
    filter_pole: complex | None = None


@functools.lru_cache(maxsize=32)
def rule_gain(modes, damping, kind: str, sensor: int, actuator: int, mode: int, filter_damping: float) -> float:
    """The gain rule (`controllers.tuned`) on the design model: ~0.2–0.5 s at N = 50, so cached."""
    return tuned(modes, damping, kind=kind, sensor=sensor, actuator=actuator, mode=mode,
                 filter_damping=filter_damping).gain


def controller_for(p, modes, damping) -> tuple[Controller, bool, object | None]:
    """(controller, by_rule, PD design) for Params p on the design model `modes`."""
    if p.controller == "dvf":
        g = p.dvf_gain
        return dvf(g if g is not None else rule_gain(modes, damping, "dvf", p.sensor, p.actuator, p.mode,
                                                     PPF_DAMPING)), g is None, None
    if p.controller == "ppf":
        g = p.ppf_gain
        if g is None:
            g = rule_gain(modes, damping, "ppf", p.sensor, p.actuator, p.ppf_mode, p.ppf_damping)
        return ppf(g, float(modes.omega_rad_s[p.ppf_mode]), p.ppf_damping), p.ppf_gain is None, None
    if p.gains is not None:
        return pd(*p.gains), False, None
    kw = dict(sensor=p.sensor, actuator=p.actuator, mode=p.mode, sigma_per_s=p.sigma_per_s,
              omega_rad_s=p.omega_rad_s, design_on=p.design_on)
    design = (design_pd_delayed(modes, damping, delay_s=p.delay_s, **kw) if p.delay_s > 0
              else core.design_pd(modes, damping, **kw))
    return pd(design.F, design.T), False, design


def _as_modal(mode_poles: np.ndarray, poles: np.ndarray) -> ModalPoles:
    poles = np.asarray(poles, dtype=complex)
    return ModalPoles(poles=poles[np.lexsort((poles.imag, np.abs(poles)))], mode_poles=mode_poles,
                      mode_partner_poles=np.conj(mode_poles))


def _delayed(plant: Plant, damping, undelayed: ModalPoles, r: int, q: int, F: float, T: float,
             delay_s: float) -> tuple[ModalPoles, DelayedPoles]:
    dp = delayed_poles(plant.modes, damping, sensor=r, actuator=q, F=F, T=T, delay_s=delay_s,
                       count=2 * plant.modes.n)
    nearest = dp.poles[np.argmin(np.abs(dp.poles[None, :] - undelayed.mode_poles[:, None]), axis=1)]
    return _as_modal(nearest, np.concatenate([dp.poles, np.conj(dp.poles)])), dp


def judged_loop(plant: Plant, damping, controller: Controller, *, sensor: int, actuator: int,
                delay_s: float) -> tuple[ClosedLoop, DelayedPoles | None, complex | None]:
    """The controller's loop on the plant (sensor, actuator: design-model coordinates)."""
    r, q = plant.coordinate(sensor, "sensor"), plant.coordinate(actuator, "actuator")
    modes = plant.modes
    if controller.kind == "ppf":
        parts = [controller_loop(modes, d, controller=controller, sensor=r, actuator=q)
                 for d in ((damping, None) if damping is not None else (None,))]
        damped, undamped = (_as_modal(c.mode_poles, c.poles) for c in (parts[0], parts[-1]))
        return ClosedLoop(sensor=r, actuator=q, F=0.0, T=0.0, damped=damped, undamped=undamped,
                          open_loop_mode_poles=open_loop_poles(modes, damping)), None, parts[0].filter_pole
    F, T = controller.pd_gains
    loop = core.closed_loop(modes, damping, sensor=r, actuator=q, F=F, T=T)
    if delay_s == 0.0:
        return loop, None, None
    damped, dp = _delayed(plant, damping, loop.damped, r, q, F, T, delay_s)
    undamped = damped if damping is None else _delayed(plant, None, loop.undamped, r, q, F, T, delay_s)[0]
    return dataclasses.replace(loop, damped=damped, undamped=undamped), dp, None


def judge(p, modes, damping, plant: Plant) -> Judged:
    """Params p's controller, designed on `modes`, judged on `plant`. Raises BeamAVCError
    (DesignError: no design or no gain by the rule)."""
    controller, by_rule, design = controller_for(p, modes, damping)
    loop, delayed, filter_pole = judged_loop(plant, damping, controller, sensor=p.sensor, actuator=p.actuator,
                                             delay_s=p.delay_s)
    return Judged(plant, controller, by_rule, design, loop, delayed, filter_pole)
