"""The guided lesson: steps as data, one function applies a step.

Every number a step states is computed here from `beamavc_core` when the step is shown, or
is one of the paper's printed values (named as such, from `beamavc_core.report`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Callable

import numpy as np

import beamavc_core as core
from beamavc_core import defaults as D
from beamavc_core.placement import placement_map

from .panels import SIMULATE_MORE
from .params import Params, gui_number
from .plots import fmt

PAPER = Params(n=D.PAPER_N, sensor=D.PAPER_SENSOR, actuator=D.PAPER_ACTUATOR, mode=D.PAPER_MODE,
               sigma_per_s=D.PAPER_SIGMA_PER_S, load_element=D.PAPER_N - 1)
PAPER_GAINS = (D.PAPER_F_N_M, D.PAPER_T_N_S_M)  # as printed
COLLOCATED = Params(n=10, sensor=9, actuator=9, load_element=9)
LIMIT_N = 0.5  # the actuator force limit of step 7 [N]


@dataclasses.dataclass(frozen=True)
class Step:
    """One click of the lesson: the inputs, the tab, and what to look at (computed lines)."""

    title: str
    tab: str
    params: Params
    lines: Callable[[], list[str]]
    shown_mode: int = 0  # 0-based mode the Modes tab animates
    play: bool = False  # start the simulation once computed


def _modes(p: Params, stiffness: str = "paper"):
    return core.modal_analysis(core.build_model(core.Beam(), p.n, stiffness=stiffness))


def _beam() -> list[str]:
    model = core.build_model(core.Beam(), COLLOCATED.n)
    tip = float(core.self_weight_deflection(model)[-1])
    eb = core.euler_bernoulli_tip_deflection_m(core.Beam(), self_weight=True)
    beam = core.Beam()
    return [f"A steel strip {fmt(beam.length_m * 1e3)} × {fmt(beam.width_m * 1e3)} × "
            f"{fmt(beam.height_m * 1e3)} mm as N = {COLLOCATED.n} rigid elements on springs; element 1 at the clamp.",
            f"Its own weight sags the tip {fmt(-tip * 1e3)} mm; beam theory (q L⁴ / 8EI) says "
            f"{fmt(-eb * 1e3)} mm: the paper's chain is {fmt(eb / tip, 3)}× stiffer (step 2 says why).",
            "Grey: the straight beam; the sag is drawn exaggerated (factor above the beam)."]


def _modes_lines() -> list[str]:
    n = COLLOCATED.n
    ours = _modes(COLLOCATED).f_hz
    eb = core.euler_bernoulli_frequencies_hz(core.Beam(), n)
    consistent = _modes(COLLOCATED, "consistent").f_hz
    rows = ["| mode | paper Tab. 1 (Hz) | ours (Hz) | Euler–Bernoulli (Hz) |", "|---:|---:|---:|---:|"]
    rows += [f"| {k + 1} | {fmt(D.PAPER_TAB1_HZ[k])} | {fmt(ours[k])} | {fmt(eb[k])} |" for k in range(4)]
    return [f"Our N = {n} chain beside the paper's printed Tab. 1 (all {n} modes under *All frequencies*):",
            "\n".join(rows),
            f"Mode 1 is {fmt(ours[0] / eb[0], 3)}× beam theory (paper {fmt(D.PAPER_TAB1_HZ[0] / eb[0], 3)}×): "
            f"K_δ = 3EI/ΔL is 3× too stiff, frequencies tend to √3 = {fmt(math.sqrt(3), 4)}×. "
            f"*Consistent* K_δ = EI/ΔL (Beam tab): mode 1 = {fmt(consistent[0], 4)} Hz.",
            "Move *Show mode*: mode n has n − 1 nodes."]


def _designs():
    modes = _modes(PAPER)
    kw = dict(sensor=PAPER.sensor, actuator=PAPER.actuator, mode=PAPER.mode, sigma_per_s=PAPER.sigma_per_s)
    return (modes, core.design_pd(modes, **kw),
            core.design_pd(modes, core.Rayleigh(), design_on="damped", **kw))


def _paper_design() -> list[str]:
    modes, und, dam = _designs()
    sigma1 = float(core.Rayleigh().sigma(modes.omega_rad_s)[0])
    pf, pt = PAPER_GAINS
    return [f"Section 5: N = {PAPER.n}, r = {gui_number(PAPER.sensor)} (tip), q = {gui_number(PAPER.actuator)} "
            f"(clamp); mode 1's decay to σ = {fmt(PAPER.sigma_per_s)} 1/s ({fmt(PAPER.sigma_per_s / sigma1, 3)}× "
            "its own), Ω = ω₁.",
            f"As the paper (undamped receptance): F = {fmt(und.F)} N/m, T = {fmt(und.T)} N s/m; "
            f"printed F = {pf}, T = {pt}.",
            f"Damped receptance: F = {fmt(dam.F)}, T = {fmt(dam.T)}: the paper's F, not its T; no design "
            "gives both. The verdict says what became of the other modes."]


def _loop(p: Params, F: float, T: float, damping=core.Rayleigh()):
    return core.closed_loop(_modes(p), damping, sensor=p.sensor, actuator=p.actuator, F=F, T=T)


def _names(ks) -> str:
    return ", ".join(str(gui_number(k)) for k in ks) or "none"


def _spillover() -> list[str]:
    F, T = PAPER_GAINS
    cl, bare = _loop(PAPER, F, T), _loop(PAPER, F, T, None)
    grow = "; ".join(f"mode {gui_number(k)}, σ = {fmt(cl.sigma_closed[k], 3)} 1/s (×e every "
                     f"{fmt(-1 / cl.sigma_closed[k], 3)} s)" for k in cl.unstable_modes) or "none"
    return [f"The paper's printed F = {F}, T = {T} over {fmt(SPILL.duration_s)} s; grey AVC off, blue on.",
            f"Mode 1 decays (σ = {fmt(cl.sigma_closed[0], 3)} 1/s) but spillover drives other modes: "
            f"growing with damping {grow}; without it, modes {_names(bare.unstable_modes)}.",
            "The blue tip calms, then mode 2 builds up: a 1 s run would hide it."]


def _collocated() -> list[str]:
    modes = _modes(FIX)
    d = core.design_pd(modes, sensor=FIX.sensor, actuator=FIX.actuator, mode=FIX.mode, sigma_per_s=FIX.sigma_per_s)
    cl = _loop(FIX, d.F, d.T)
    faster = bool(np.all(cl.sigma_closed >= cl.sigma_open - 1e-12))
    return [f"Actuator at the sensor (r = q = {gui_number(FIX.sensor)}, the tip): F = {fmt(d.F)} N/m, "
            f"T = {fmt(d.T)} N s/m for the same target.",
            "Collocated, each mode's residue v_r·v_q = v_r² ≥ 0: velocity feedback takes energy from every "
            "mode, so spillover cannot destabilise one.",
            f"Closed loop {'stable' if cl.stable else 'UNSTABLE'}, max Re s = {fmt(cl.spectral_abscissa, 3)} 1/s; "
            f"every mode decays at least as fast as uncontrolled: {'yes' if faster else 'no'}."]


def _placement() -> list[str]:
    p = COLLOCATED
    m = placement_map(_modes(p), core.Rayleigh(), mode=p.mode, sigma_per_s=p.sigma_per_s, workers=1)
    stable = m.feasible & m.stable
    return [f"Press *Compute placement map*: the same target (mode 1, σ = {fmt(p.sigma_per_s)} 1/s) designed "
            f"for every sensor r and actuator q of N = {p.n}.",
            f"Of {m.feasible.size} pairs {int(m.feasible.sum())} have a design, {int(stable.sum())} a stable loop; "
            f"collocated (the diagonal): {int(np.diag(stable).sum())} of {p.n}.",
            "*Map shows* |F|, |T| or the peak force: a stable placement can still need a huge force.",
            "Pick from *Best placements*, press *Use this placement*, then simulate it."]


def _settling_s(res) -> float | None:
    """The time after which the tip stays within 10 % of its starting deflection (None: not within the run)."""
    y = np.abs(res.y_m[:, -1])
    late = np.nonzero(y > 0.1 * y[0])[0]
    if not late.size:
        return 0.0
    return float(res.t_s[late[-1] + 1]) if late[-1] + 1 < len(res.t_s) else None


def _saturation() -> list[str]:
    p = LIMITED
    modes = _modes(p)
    d = core.design_pd(modes, sensor=p.sensor, actuator=p.actuator, mode=p.mode, sigma_per_s=p.sigma_per_s)
    kw = dict(sensor=p.sensor, actuator=p.actuator, F=d.F, T=d.T, duration_s=p.duration_s, dt_s=p.newmark_dt_s)
    runs = {"unlimited": core.simulate(modes, core.Rayleigh(), core.Scenario(), **kw),
            "saturated": core.simulate(modes, core.Rayleigh(), core.Scenario(), force_limit_n=LIMIT_N, **kw),
            "without control": core.simulate(modes, core.Rayleigh(), core.Scenario(), avc=False, **kw)}
    settle = ", ".join(f"{name} {fmt(t, 3) + ' s' if t is not None else f'not within {fmt(p.duration_s)} s'}"
                       for name, t in ((name, _settling_s(res)) for name, res in runs.items()))
    peak = float(np.abs(runs["unlimited"].control_force_n).max())
    return [f"Beyond the paper: σ = {fmt(p.sigma_per_s)} 1/s at the collocated tip (F = {fmt(d.F)}, "
            f"T = {fmt(d.T)}) asks for up to {fmt(peak, 3)} N against the {fmt(p.force_n)} N load.",
            f"A real actuator has a limit: here ±{fmt(LIMIT_N)} N (folded under *{SIMULATE_MORE}*).",
            f"The tip is within 10 % of its start after: {settle}.",
            "The force trace flattens at the limit: saturated, the beam still calms, more slowly."]


SPILL = dataclasses.replace(PAPER, gains=PAPER_GAINS, duration_s=3.0)
FIX = dataclasses.replace(PAPER, actuator=PAPER.sensor, duration_s=3.0)
LIMITED = dataclasses.replace(COLLOCATED, sigma_per_s=50.0, duration_s=1.0, force_limit_n=LIMIT_N)

STEPS = (
    Step("1 · The beam and its weight", "Beam", COLLOCATED, _beam),
    Step("2 · Its modes, beside the paper's Tab. 1", "Modes", COLLOCATED, _modes_lines),
    Step("3 · The paper's design", "Control", PAPER, _paper_design),
    Step("4 · Spillover: the paper's gains over 3 s", "Simulate", SPILL, _spillover, play=True),
    Step("5 · The collocated fix", "Simulate", FIX, _collocated, play=True),
    Step("6 · Find a placement on the map", "Explore", COLLOCATED, _placement),
    Step("7 · A real actuator saturates", "Simulate", LIMITED, _saturation, play=True),
)
TITLES = tuple(step.title for step in STEPS)


@functools.lru_cache(maxsize=None)
def text(k: int) -> str:
    """The lesson box of step k (0-based): title and what to look at."""
    step = STEPS[k]
    lines = step.lines()
    body = "\n".join(f"\n{line}\n" if line.startswith("|") else f"- {line}" for line in lines)
    return f"**Lesson {k + 1} of {len(STEPS)} — {step.title.split(' · ', 1)[1]}**\n\n{body}"


def apply_step(lab, k: int) -> None:
    """One click: the step's inputs and tab (one recomputation), its text in the lesson box."""
    k = min(max(k, 0), len(STEPS) - 1)
    step = STEPS[k]
    lab.apply(step.params, tab=step.tab, shown_mode=step.shown_mode, play=step.play)
    lab.show_lesson(k, text(k))
