"""Controllers beside PD placement, judged with the same readouts on any plant.

- PD: u = −(F y_r + T ẏ_r) (the paper's; gains placed or by hand).
- Direct velocity feedback (DVF): u = −g ẏ_r, g [N s/m] — PD with F = 0, T = g.
  Collocated (r = q) it only takes energy out: stable on the undamped beam for any g > 0.
- Positive position feedback (PPF, Fanson & Caughey 1990): a filter
  η̈ + 2ζ_f ω_f η̇ + ω_f² η = ω_f² y_r (η [m]: y_r through a resonant low-pass of DC gain 1),
  force u = +g η, g [N/m]: u = +g y_r at DC, so g must stay below 1/H_rq(0) (collocated:
  the static stiffness the actuator sees).
  The loop's state is the plant's scaled modal state z plus [η, η̇].

Gains by rule: DVF's g and PPF's g maximise the target mode's decay rate among the gains
that keep the loop (on the plant the rule is applied to) stable — a coarse log grid, then a
bounded 1-D search (scipy's minimize_scalar) around the best; PPF's objective is the
smaller decay of the target mode and the filter (their poles pair up near ω_f).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
from scipy.optimize import linear_sum_assignment

from . import _validate as v
from . import stability
from .closed_loop import modal_poles
from .damping import Rayleigh
from .defaults import CONTROLLERS, GAIN_LIMIT, PPF_DAMPING, PPF_STATIC_SHARE
from .modal import ModalResult
from .scenario import Scenario
from .simulate import SimulationResult, _truncate, simulate, time_grid
from .state import (
    feedback_vectors,
    loop_eigensystem,
    open_loop_matrix,
    output_maps,
    state_from_physical,
)

GRID_POINTS = 25  # the gain rule's coarse log grid (4 per decade over six)


@dataclass(frozen=True)
class Controller:
    """kind: "pd" | "dvf" | "ppf". PD: F [N/m], T [N s/m]; DVF: gain [N s/m];
    PPF: gain [N/m], filter_omega_rad_s ω_f [rad/s], filter_damping ζ_f [-]."""

    kind: str
    F: float = 0.0
    T: float = 0.0
    gain: float = 0.0
    filter_omega_rad_s: float = 1.0
    filter_damping: float = PPF_DAMPING

    def __post_init__(self):
        v.choice("controller", self.kind, CONTROLLERS)
        for name in ("F", "T", "gain"):
            object.__setattr__(self, name, v.real(name, getattr(self, name), low=-GAIN_LIMIT, high=GAIN_LIMIT))
        object.__setattr__(self, "filter_omega_rad_s",
                           v.positive("filter_omega_rad_s", self.filter_omega_rad_s, high=1e8))
        object.__setattr__(self, "filter_damping",
                           v.real("filter_damping", self.filter_damping, low=0.0, high=10.0))

    @property
    def pd_gains(self) -> tuple[float, float]:
        """(F, T) of the equivalent PD law (DVF: (0, g)); PPF has none."""
        if self.kind == "ppf":
            raise v.ParameterError("a PPF controller is not a PD law")
        return (self.F, self.T) if self.kind == "pd" else (0.0, self.gain)


def pd(F: float, T: float) -> Controller:
    return Controller("pd", F=F, T=T)


def dvf(gain: float) -> Controller:
    return Controller("dvf", gain=gain)


def ppf(gain: float, omega_rad_s: float, damping: float = PPF_DAMPING) -> Controller:
    return Controller("ppf", gain=gain, filter_omega_rad_s=omega_rad_s, filter_damping=damping)


def ppf_matrix(modes: ModalResult, damping: Rayleigh | None, *, controller: Controller, sensor: int,
               actuator: int):
    """The PPF loop's state matrix on [z, η, η̇] (z: the plant's scaled modal state)."""
    b, _ = feedback_vectors(modes, sensor, actuator, 0.0, 0.0)
    Y, _W = output_maps(modes)
    m2 = b.size
    wf, zf, g = controller.filter_omega_rad_s, controller.filter_damping, controller.gain
    A = np.zeros((m2 + 2, m2 + 2))
    A[:m2, :m2] = open_loop_matrix(modes, damping)
    A[:m2, m2] = g * b  # u = g η at q
    A[m2, m2 + 1] = 1.0
    A[m2 + 1, :m2] = wf ** 2 * Y[sensor]
    A[m2 + 1, m2] = -wf ** 2
    A[m2 + 1, m2 + 1] = -2.0 * zf * wf
    return A


@dataclass(frozen=True, eq=False)
class ControllerLoop(stability.Verdict):
    """One controller on one plant: mode_poles (Im ≥ 0, one per mode) [1/s], filter_pole
    (PPF's, else None), poles (all), sigma per mode [1/s], the verdict."""

    controller: Controller
    mode_poles: np.ndarray
    filter_pole: complex | None
    poles: np.ndarray

    @property
    def sigma(self) -> np.ndarray:
        return -self.mode_poles.real

    @cached_property
    def unstable_modes(self) -> tuple[int, ...]:
        return tuple(int(i) for i in np.nonzero(stability.growing(self.mode_poles))[0])

    def target_sigma(self, mode: int) -> float:
        """The decay the gain rule maximises: mode's, or min with the PPF filter's."""
        s = float(self.sigma[mode])
        return s if self.filter_pole is None else min(s, -self.filter_pole.real)


def _ppf_poles(modes, A, sensor):
    lam, X = sla.eig(A, check_finite=False)
    n = modes.n
    scale = 1.0 / max(float(np.max(np.abs(modes.shapes[sensor]))), 1e-300)
    wf = np.sqrt(-A[-1, -2])
    weight = np.vstack([np.abs(X[:n]) ** 2 + np.abs(X[n:2 * n]) ** 2,
                        (np.abs(X[2 * n] * wf) ** 2 + np.abs(X[2 * n + 1]) ** 2) * scale ** 2])
    weight /= weight.sum(axis=0)
    upper = np.nonzero(lam.imag >= 0)[0]
    rows, cols = linear_sum_assignment(-weight[:, upper])
    assigned = np.full(n + 1, complex("nan"))
    assigned[rows] = lam[upper[cols]]
    return assigned[:n], complex(assigned[n]), lam


def controller_loop(modes: ModalResult, damping: Rayleigh | None, *, controller: Controller,
                    sensor: int, actuator: int) -> ControllerLoop:
    """All poles of the loop with this controller, one per mode, and the verdict."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    controller = v.instance("controller", controller, Controller)
    r = v.index("sensor", sensor, modes.n)
    q = v.index("actuator", actuator, modes.n)
    if controller.kind != "ppf":  # the damped loop of closed_loop, without its undamped twin
        F, T = controller.pd_gains
        poles = modal_poles(loop_eigensystem(modes, damping, r, q, F, T))
        return ControllerLoop(controller, poles.mode_poles, None, poles.poles)
    mp, fp, lam = _ppf_poles(modes, ppf_matrix(modes, damping, controller=controller, sensor=r, actuator=q), r)
    return ControllerLoop(controller, mp, fp, lam[np.lexsort((lam.imag, np.abs(lam)))])


def _with_gain(c: Controller, g: float) -> Controller:
    return Controller(c.kind, gain=g, filter_omega_rad_s=c.filter_omega_rad_s, filter_damping=c.filter_damping)


def best_gain(modes: ModalResult, damping: Rayleigh | None, *, template: Controller, sensor: int,
              actuator: int, mode: int, low: float, high: float) -> float:
    """The gain in [low, high] maximising the target mode's decay with the loop stable."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    template = v.instance("template", template, Controller)
    d = v.index("mode", mode, modes.n, what="mode")
    lo, hi = np.log10(v.positive("low", low)), np.log10(v.positive("high", high))
    if not lo < hi:
        raise v.ParameterError(f"low = {low:g} must be below high = {high:g}")

    def score(log_g):
        loop = controller_loop(modes, damping, controller=_with_gain(template, 10.0 ** log_g), sensor=sensor,
                               actuator=actuator)
        return loop.target_sigma(d) if loop.stable else -np.inf
    grid = np.linspace(lo, hi, GRID_POINTS)
    vals = np.array([score(x) for x in grid])
    if not np.any(np.isfinite(vals)):
        raise v.DesignError(f"no {template.kind.upper()} gain in [{low:g}, {high:g}] keeps the loop stable")
    i = int(np.argmax(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    worse = 1.0 - float(np.min(vals[np.isfinite(vals)]))  # an unstable gain: worse than any stable one
    opt = so.minimize_scalar(lambda x: min(-score(x), worse), bounds=(a, b), method="bounded",
                             options={"xatol": 1e-4})  # log10 g: 0.02 %; Brent needs finite values
    x = opt.x if -opt.fun >= vals[i] else grid[i]
    return float(np.clip(10.0 ** x, low, high))


def gain_bounds(modes: ModalResult, *, kind: str, sensor: int, actuator: int, mode: int) -> tuple[float, float]:
    """The search range of the gain rule: DVF around 2ω_d/|K_d| (single-mode critical damping)
    over six decades; PPF from 1e-4 to PPF_STATIC_SHARE = 0.5 of 1/|H_rq(0)| (at 1 the
    collocated loop loses its static stiffness: the rule would ride that edge, where a
    plant only slightly softer than the design model is statically unstable)."""
    kd = abs(float(modes.residue(sensor, actuator)[mode]))
    if kd == 0.0:
        raise v.DesignError("the sensor or actuator sits on a node of the target mode: no gain damps it")
    if kind == "dvf":
        scale = 2.0 * modes.omega_rad_s[mode] / kd
        return 1e-3 * scale, 1e3 * scale
    h0 = abs(float(np.sum(modes.residue(sensor, actuator) / modes.omega_rad_s ** 2)))
    return 1e-4 / h0, PPF_STATIC_SHARE / h0


def tuned(modes: ModalResult, damping: Rayleigh | None, *, kind: str, sensor: int, actuator: int,
          mode: int, filter_damping: float = PPF_DAMPING) -> Controller:
    """DVF or PPF (filter at ω_mode) with the gain by the rule."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    kind = v.choice("controller", kind, ("dvf", "ppf"))
    d = v.index("mode", mode, modes.n, what="mode")
    template = dvf(1.0) if kind == "dvf" else ppf(1.0, float(modes.omega_rad_s[d]), filter_damping)
    low, high = gain_bounds(modes, kind=kind, sensor=sensor, actuator=actuator, mode=d)
    g = best_gain(modes, damping, template=template, sensor=sensor, actuator=actuator, mode=d, low=low, high=high)
    return _with_gain(template, g)


def controller_response(modes: ModalResult, damping: Rayleigh | None, scenario: Scenario, *,
                        controller: Controller, sensor: int, actuator: int, duration_s: float,
                        dt_s: float) -> SimulationResult:
    """The exact time response of the loop (a SimulationResult, stopped if it diverges).

    PD and DVF: `simulate` (any scenario). PPF: the state-transition matrix e^{A dt} on
    [z, η, η̇], free vibration only (release, impulse); the filter starts settled on the
    held y_r (η = y_r, η̇ = 0), as the PD loop sees the held beam.
    """
    modes, damping = v.modal(modes), v.rayleigh(damping)
    controller = v.instance("controller", controller, Controller)
    scenario = v.instance("scenario", scenario, Scenario)
    r = v.index("sensor", sensor, modes.n)
    q = v.index("actuator", actuator, modes.n)
    if controller.kind != "ppf":
        F, T = controller.pd_gains
        return simulate(modes, damping, scenario, sensor=r, actuator=q, F=F, T=T,
                        duration_s=duration_s, dt_s=dt_s, method="exact")
    if scenario.forcing() is not None:
        raise v.ParameterError(f"scenario kind = {scenario.kind!r} with PPF: only release and impulse "
                               "(free vibration) are simulated")
    t = time_grid(duration_s, dt_s, modes.n)
    A = ppf_matrix(modes, damping, controller=controller, sensor=r, actuator=q)
    phi = sla.expm(A * (t[1] - t[0]))
    y0, v0 = scenario.initial_state(modes)
    z = np.concatenate([state_from_physical(modes, y0, v0), [y0[r], 0.0]])
    Y, W = output_maps(modes)
    out = np.full((t.size, z.size), np.nan)
    limit = modes.model.beam.length_m
    for i in range(t.size):
        out[i] = z
        if not np.abs(Y @ z[:-2]).max() <= limit:
            break
        z = phi @ z
    m2 = Y.shape[1]
    growth = float(np.max(sla.eigvals(A).real))
    return _truncate(t, out[:, :m2] @ Y.T, out[:, :m2] @ W.T, controller.gain * out[:, -2], limit,
                     "exact", True, growth)
