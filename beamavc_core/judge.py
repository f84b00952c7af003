"""Design on the model, judge on the beam: per-mode comparison and the N × stiffness map."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _validate as v
from .beam import STIFFNESS_CHOICES, Beam
from .closed_loop import ClosedLoop, closed_loop
from .damping import Rayleigh
from .defaults import DEFAULT_DESIGN_ON, MAX_ELEMENTS, PAPER_SIGMA_PER_S
from .design import design_pd
from .modal import ModalResult, modal_analysis
from .model import build_model
from .plant import Plant, beam_plant

SHOWN_MODES = 10


@dataclass(frozen=True, eq=False)
class PlantComparison:
    """One PD loop (F [N/m], T [N s/m], model coordinates sensor/actuator) on both plants.

    Per mode (index 0.. count−1): *_f_hz [Hz], *_sigma_open / *_sigma_closed [1/s] (with the
    Rayleigh damping). f1_ratio: model f₁ / beam f₁. placed_pole_*: mode `mode`'s pole [1/s].
    model_loop / beam_loop: the full ClosedLoop results (all poles, verdicts).
    """

    mode: int
    model_f_hz: np.ndarray
    beam_f_hz: np.ndarray
    model_sigma_open: np.ndarray
    model_sigma_closed: np.ndarray
    beam_sigma_open: np.ndarray
    beam_sigma_closed: np.ndarray
    model_loop: ClosedLoop
    beam_loop: ClosedLoop

    @property
    def f1_ratio(self) -> float:
        return float(self.model_f_hz[0] / self.beam_f_hz[0])

    @property
    def placed_pole_model(self) -> complex:
        return complex(self.model_loop.damped.mode_poles[self.mode])

    @property
    def placed_pole_beam(self) -> complex:
        return complex(self.beam_loop.damped.mode_poles[self.mode])


def plant_loop(plant: Plant, damping: Rayleigh | None, *, sensor: int, actuator: int,
               F: float, T: float) -> ClosedLoop:
    """closed_loop on a plant, sensor and actuator given in the design model's coordinates."""
    return closed_loop(plant.modes, damping, sensor=plant.coordinate(sensor, "sensor"),
                       actuator=plant.coordinate(actuator, "actuator"), F=F, T=T)


def compare_plants(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                   F: float, T: float, mode: int = 0, count: int = SHOWN_MODES,
                   beam: Plant | None = None) -> PlantComparison:
    """The PD loop on the design model beside the same loop on the real beam."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    beam = beam_plant(modes.model.beam, modes.n) if beam is None else beam
    mode = v.index("mode", mode, modes.n, what="mode")
    count = v.integer("count", count, 1, MAX_ELEMENTS)
    m_loop = closed_loop(modes, damping, sensor=sensor, actuator=actuator, F=F, T=T)
    b_loop = plant_loop(beam, damping, sensor=sensor, actuator=actuator, F=F, T=T)
    km, kb = min(count, modes.n), min(count, beam.modes.n)
    return PlantComparison(
        mode=mode, model_f_hz=modes.f_hz[:km], beam_f_hz=beam.modes.f_hz[:kb],
        model_sigma_open=m_loop.sigma_open[:km], model_sigma_closed=m_loop.sigma_closed[:km],
        beam_sigma_open=b_loop.sigma_open[:kb], beam_sigma_closed=b_loop.sigma_closed[:kb],
        model_loop=m_loop, beam_loop=b_loop)


def position_index(name: str, fraction: float, n: int) -> int:
    """The design coordinate nearest x = fraction·L (0-based; at least element 1)."""
    f = v.real(name, fraction, low=0.0, high=1.0, low_open=True)
    return max(round(f * n), 1) - 1


@dataclass(frozen=True, eq=False)
class BeamStabilityMap:
    """Is a design made on the N-element model stable on the real beam?

    Arrays (len(stiffness), len(n_values)): feasible (the design exists), stable_model,
    stable_beam, beam_abscissa [1/s] (the beam loop's rightmost Re s), placed_sigma_beam
    [1/s] (the designed mode's decay on the beam), f1_ratio (model f₁ / beam f₁); NaN and
    False where infeasible. message: why a cell is infeasible ("" where feasible).
    """

    n_values: np.ndarray
    stiffness: tuple[str, ...]
    feasible: np.ndarray
    stable_model: np.ndarray
    stable_beam: np.ndarray
    beam_abscissa: np.ndarray
    placed_sigma_beam: np.ndarray
    f1_ratio: np.ndarray
    message: tuple[tuple[str, ...], ...]


def beam_stability_map(beam: Beam | None = None, damping: Rayleigh | None = None, *,
                       n_values=range(1, 41), stiffness=STIFFNESS_CHOICES,
                       sensor_fraction: float = 1.0, actuator_fraction: float = 0.2,
                       mode: int = 0, sigma_per_s: float = PAPER_SIGMA_PER_S,
                       design_on: str = DEFAULT_DESIGN_ON,
                       progress: Callable[[float], None] | None = None) -> BeamStabilityMap:
    """Design on the model of every N (sensor and actuator nearest the given fractions of L,
    as the paper's r = N, q = 1 at N = 5), judge on the beam (with `damping`).
    `progress(fraction)` after each N; it may raise to cancel."""
    beam = Beam() if beam is None else v.instance("beam", beam, Beam)
    damping = v.rayleigh(damping)
    ns = [v.integer("n_values", n, 1, MAX_ELEMENTS) for n in np.atleast_1d(np.asarray(n_values, dtype=object))]
    stiffs = tuple(v.choice("stiffness", s, STIFFNESS_CHOICES) for s in stiffness)
    mode = v.integer("mode", mode, 0, MAX_ELEMENTS - 1)
    if progress is not None and not callable(progress):
        raise v.ParameterTypeError(f"progress must be callable or None, got {progress!r}")
    shape = (len(stiffs), len(ns))
    feasible, st_m, st_b = (np.zeros(shape, dtype=bool) for _ in range(3))
    absc, placed, ratio = (np.full(shape, np.nan) for _ in range(3))
    msgs = [["" for _ in ns] for _ in stiffs]
    for j, n in enumerate(ns):
        plant = beam_plant(beam, n)
        r, q = (position_index("sensor_fraction", sensor_fraction, n),
                position_index("actuator_fraction", actuator_fraction, n))
        for i, s in enumerate(stiffs):
            if mode >= n:
                msgs[i][j] = f"N = {n} has no mode {mode + 1}"
                continue
            modes = modal_analysis(build_model(beam, n, s))
            try:
                d = design_pd(modes, damping, sensor=r, actuator=q, mode=mode, sigma_per_s=sigma_per_s,
                              design_on=design_on)
            except v.DesignError as exc:
                msgs[i][j] = str(exc)
                continue
            cmp = compare_plants(modes, damping, sensor=r, actuator=q, F=d.F, T=d.T, mode=mode,
                                 beam=plant)
            feasible[i, j] = True
            st_m[i, j], st_b[i, j] = cmp.model_loop.stable, cmp.beam_loop.stable
            absc[i, j] = cmp.beam_loop.spectral_abscissa
            placed[i, j] = -cmp.placed_pole_beam.real
            ratio[i, j] = cmp.f1_ratio
        if progress is not None:
            progress((j + 1) / len(ns))
    return BeamStabilityMap(n_values=np.array(ns), stiffness=stiffs, feasible=feasible,
                            stable_model=st_m, stable_beam=st_b, beam_abscissa=absc,
                            placed_sigma_beam=placed, f1_ratio=ratio,
                            message=tuple(tuple(row) for row in msgs))
