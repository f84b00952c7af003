"""PD placement, velocity feedback and PPF side by side, designed on the model, judged on both plants."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .controllers import (
    PPF_DAMPING,
    Controller,
    controller_loop,
    controller_response,
    pd,
    tuned,
)
from .damping import Rayleigh
from .defaults import DEFAULT_DESIGN_ON, DT_S, PLANTS
from .design import design_pd
from .judge import SHOWN_MODES
from .modal import ModalResult
from .plant import plant_for
from .scenario import Scenario

COMPARE_DURATION_S = 0.5  # the load case's length for the peak force [s]


@dataclass(frozen=True, eq=False)
class ControllerReadout:
    """One controller on one plant. sigma: decay per mode (first `count`) [1/s];
    target_sigma [1/s]: the target mode's (PPF: min with its filter's); peak_force_n [N]:
    the largest |u| in the load case (until it diverged, if it did); the verdict."""

    controller: Controller
    plant: str
    sigma: np.ndarray
    target_sigma: float
    peak_force_n: float
    stable: bool
    unstable_modes: tuple[int, ...]
    spectral_abscissa: float
    diverged: bool


def default_controllers(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                        mode: int, sigma_per_s: float, design_on: str = DEFAULT_DESIGN_ON,
                        ppf_damping: float = PPF_DAMPING) -> tuple[Controller, ...]:
    """PD placed at σ (the paper's rule), DVF and PPF by their gain rule, all on the model."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    d = design_pd(modes, damping, sensor=sensor, actuator=actuator, mode=mode, sigma_per_s=sigma_per_s,
                  design_on=design_on)
    kw = {"sensor": sensor, "actuator": actuator, "mode": mode}
    return (pd(d.F, d.T), tuned(modes, damping, kind="dvf", **kw),
            tuned(modes, damping, kind="ppf", filter_damping=ppf_damping, **kw))


def compare_controllers(modes: ModalResult, damping: Rayleigh | None, *, controllers, sensor: int,
                        actuator: int, mode: int = 0, plants=PLANTS, scenario: Scenario | None = None,
                        duration_s: float = COMPARE_DURATION_S, dt_s: float = DT_S,
                        count: int = SHOWN_MODES) -> tuple[ControllerReadout, ...]:
    """Every controller on every plant (sensor, actuator: the design model's coordinates)."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    scenario = Scenario("release") if scenario is None else v.instance("scenario", scenario, Scenario)
    d = v.index("mode", mode, modes.n, what="mode")
    rows = []
    for kind in plants:
        plant = plant_for(modes, plant=kind)
        r, q = plant.coordinate(sensor, "sensor"), plant.coordinate(actuator, "actuator")
        sc = plant.scenario(scenario)
        for c in controllers:
            loop = controller_loop(plant.modes, damping, controller=c, sensor=r, actuator=q)
            sim = controller_response(plant.modes, damping, sc, controller=c, sensor=r, actuator=q,
                                      duration_s=duration_s, dt_s=dt_s)
            u = sim.control_force_n
            rows.append(ControllerReadout(
                controller=c, plant=kind, sigma=loop.sigma[:count], target_sigma=loop.target_sigma(d),
                peak_force_n=float(np.max(np.abs(u))) if u.size else 0.0, stable=loop.stable,
                unstable_modes=loop.unstable_modes, spectral_abscissa=loop.spectral_abscissa,
                diverged=sim.diverged))
    return tuple(rows)
