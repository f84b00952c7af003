"""Robustness at a glance: gain and phase margins, the delay margin, and where the placed pole
goes when Young's modulus or the density is off by a few per cent."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import _validate as v
from .closed_loop import closed_loop
from .damping import Rayleigh
from .defaults import MATERIAL_SPREAD, PLANTS
from .delay import DelayMargin, delay, delay_margin, delayed_poles
from .modal import ModalResult, modal_analysis
from .model import build_model
from .plant import plant_for
from .receptance import Margins, loop_margins

VARIED = ("youngs_modulus_pa", "density_kg_m3")


@dataclass(frozen=True)
class PoleShift:
    """The placed mode's pole when one material value is scaled by `factor`.

    pole [1/s]; shift_per_s: |pole − nominal| [1/s]; stable: the whole loop's verdict."""

    parameter: str
    factor: float
    pole: complex
    shift_per_s: float
    stable: bool


@dataclass(frozen=True, eq=False)
class Robustness:
    """margins: gain/phase/stability margins; delay: the critical delay; nominal_pole:
    mode `mode`'s pole [1/s]; shifts: E and ρ at 1 − spread and 1 + spread."""

    plant: str
    mode: int
    margins: Margins
    delay: DelayMargin
    nominal_pole: complex
    shifts: tuple[PoleShift, ...]


def _plant_modes(modes: ModalResult, kind: str, beam):
    if kind == "model":
        return modal_analysis(build_model(beam, modes.n, modes.model.stiffness))
    return plant_for(modal_analysis(build_model(beam, modes.n, modes.model.stiffness)), plant="beam").modes


def _placed(modes, damping, kw, d, tau, near):
    """(mode d's pole, stable): the eigenvalue without delay; with one, the delayed loop's
    pole nearest `near` (default: the undelayed pole)."""
    cl = closed_loop(modes, damping, **kw)
    pole = complex(cl.damped.mode_poles[d])
    if tau == 0.0:
        return pole, cl.stable
    dp = delayed_poles(modes, damping, delay_s=tau, count=2 * modes.n, **kw)
    ref = pole if near is None else near
    return complex(dp.poles[np.argmin(np.abs(dp.poles - ref))]), dp.stable


def robustness(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
               F: float, T: float, mode: int = 0, plant: str = "model",
               spread: float = MATERIAL_SPREAD, delay_s: float = 0.0) -> Robustness:
    """All of it for the PD loop on one plant (sensor, actuator in the model's coordinates),
    running with loop delay τ = delay_s. The gain and phase margins are those of the loop
    without the delay (the delay's own margin is `delay`)."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    kind = v.choice("plant", plant, PLANTS)
    d = v.index("mode", mode, modes.n, what="mode")
    spread = v.real("spread", spread, low=0.0, high=0.5, low_open=True)
    tau = delay(delay_s)
    p = plant_for(modes, plant=kind)
    r, q = p.coordinate(sensor, "sensor"), p.coordinate(actuator, "actuator")
    kw = {"sensor": r, "actuator": q, "F": F, "T": T}
    nominal, _ = _placed(p.modes, damping, kw, d, tau, None)
    shifts = []
    beam = modes.model.beam
    for name in VARIED:
        for factor in (1.0 - spread, 1.0 + spread):
            varied = _plant_modes(modes, kind, replace(beam, **{name: getattr(beam, name) * factor}))
            pole, stable = _placed(varied, damping, kw, d, tau, nominal)
            shifts.append(PoleShift(name, factor, pole, abs(pole - nominal), stable))
    return Robustness(plant=kind, mode=d, margins=loop_margins(p.modes, damping, **kw),
                      delay=delay_margin(p.modes, damping, delay_s=tau, **kw), nominal_pole=nominal,
                      shifts=tuple(shifts))
