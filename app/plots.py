"""Pure functions: Snapshot -> markdown readouts and uPlot data (always finite)."""

from __future__ import annotations

import math

import numpy as np

from beamavc_core import euler_bernoulli_tip_deflection_m
from beamavc_core.report import PAPER_SECTION5, PAPER_TAB1_HZ

from .compute import Snapshot
from .params import LOAD_WARN_FACTOR, Params, gui_number
from .scene import finite

DISPLAY_MODE_HZ = 0.5  # an animated mode is slowed down to this apparent frequency
MAX_TRACE_POINTS = 400
DEFAULT_BEAM = Params().beam  # the paper's beam (each Params() builds every default again)


def fmt(x: float, digits: int = 4) -> str:
    """Number for display; never 'nan' or 'inf'."""
    x = float(x)
    if not math.isfinite(x):
        return "—"
    return f"{x:.{digits}g}"


def static_md(snap: Snapshot) -> str:
    eb = euler_bernoulli_tip_deflection_m(snap.modes.model.beam, self_weight=True)
    tip = float(snap.static_y[-1])
    return (f"**Tip deflection (self-weight):** {fmt(tip * 1e3)} mm  \n"
            f"Euler–Bernoulli (q L⁴ / 8EI): {fmt(eb * 1e3)} mm  \n"
            f"N = {snap.params.n}, joint stiffness: {snap.params.stiffness}")


def slow_motion(f_hz: float) -> float:
    """Factor by which an animated mode is slowed down."""
    return max(float(f_hz) / DISPLAY_MODE_HZ, 1.0)


def mode_md(snap: Snapshot, k: int) -> str:
    f, eb = float(snap.modes.f_hz[k]), float(snap.eb_hz[k])
    return (f"**Mode {gui_number(k)}:** f = {fmt(f)} Hz  \n"
            f"Euler–Bernoulli: {fmt(eb)} Hz ({fmt(100 * (f - eb) / eb, 3)} %)  \n"
            f"Nodes (excluding the clamp): {int(snap.modes.node_counts[k])}  \n"
            f"Shown in slow motion 1 : {fmt(slow_motion(f), 3)}")


def frequency_table_md(snap: Snapshot) -> str:
    """Every mode's frequency beside Euler–Bernoulli's (and the paper's printed Tab. 1 for its case)."""
    p = snap.params
    paper = p.n == len(PAPER_TAB1_HZ) and p.beam == DEFAULT_BEAM and p.stiffness == "paper"
    rows = ["| mode | f (Hz) | E–B (Hz) | nodes |" + (" paper Tab. 1 (Hz) |" if paper else ""),
            "|---:|---:|---:|---:|" + ("---:|" if paper else "")]
    for k, f in enumerate(snap.modes.f_hz):
        rows.append(f"| {gui_number(k)} | {fmt(f)} | {fmt(snap.eb_hz[k])} | {int(snap.modes.node_counts[k])} |"
                    + (f" {fmt(PAPER_TAB1_HZ[k])} |" if paper else ""))
    return "\n".join(rows)


def controller_words(snap: Snapshot) -> str:
    """The controller's gains, and (when not the paper's loop) which one, on which plant, τ."""
    p, j = snap.params, snap.judged
    c = None if j is None else j.controller
    rule = " (by the rule)" if j is not None and j.by_rule else ""
    if c is not None and c.kind == "dvf":
        text = f"DVF g = {fmt(c.gain)} N s/m{rule}"
    elif c is not None and c.kind == "ppf":
        text = f"PPF g = {fmt(c.gain)} N/m{rule}, ω_f = {fmt(c.filter_omega_rad_s)} rad/s"
    else:
        text = f"F = {fmt(snap.loop.F)} N/m, T = {fmt(snap.loop.T)} N s/m{' (by hand)' if p.gains is not None else ''}"
    if p.plant == "beam":
        text += " · on the real beam"
    if p.delay_s > 0:
        text += f" · τ = {fmt(p.delay_s * 1e3)} ms"
    return text


def design_md(snap: Snapshot) -> str:
    """The gains in large type (a heading), then the target pole and how it was designed."""
    p, d = snap.params, snap.design
    if snap.loop is not None and (p.controller != "pd" or p.delay_s > 0):
        return (f"#### {controller_words(snap)}\nThe controller is chosen in the Real beam tab"
                + ("." if p.controller != "pd" else " (PD placed with the delay compensated)."))
    if p.gains is not None:
        return (f"#### Gains by hand: F = {fmt(p.gains[0])} N/m, T = {fmt(p.gains[1])} N s/m\n"
                "No pole placed; untick *Gains by hand* (Design options) to design.")
    if d is None:
        return f"#### No controller\n{snap.design_error}"
    model = "damped" if p.design_on == "damped" else "undamped (as the paper)"
    text = (f"#### F = {fmt(d.F)} N/m, T = {fmt(d.T)} N s/m\n"
            f"pole s = −{fmt(d.sigma_per_s)} ± {fmt(d.omega_rad_s)} i 1/s, "
            f"Ω = {fmt(d.omega_rad_s)} rad/s{' = ω_d' if p.omega_rad_s is None else ''}; design {model}.")
    if _is_paper_case(p):
        text += f"  \nPrinted: F = {PAPER_SECTION5['F']}, T = {PAPER_SECTION5['T']} (Lesson step 3)."
    return text


def estimate_md(snap: Snapshot) -> str:
    """The one-mode approximation of the design (empty without a pole-placement design)."""
    d = snap.design
    if d is None or snap.params.gains is not None:
        return ""
    return f"Single-mode estimate of the gains: F = {fmt(d.single_mode_F)} N/m, T = {fmt(d.single_mode_T)} N s/m."


def _is_paper_case(p) -> bool:
    """The paper's Section 5 case: N = 5, r = 5, q = 1, mode 1, σ = 5 at Ω = ω₁, default beam."""
    case = PAPER_SECTION5
    return (p.n, p.sensor, p.actuator, p.mode, p.sigma_per_s, p.omega_rad_s, p.beam, p.stiffness) == (
        case["n"], case["sensor"], case["actuator"], case["mode"], 5.0, None, DEFAULT_BEAM, "paper")


def summary_md(snap: Snapshot) -> str:
    """One line on the controller the simulation uses (its design is in the Control tab)."""
    p, cl = snap.params, snap.loop
    head = f"r = {gui_number(p.sensor)}, q = {gui_number(p.actuator)}"
    if cl is None:
        return f"{head}: **no controller** (see the Control tab) — the blue beam is uncontrolled."
    verdict = "stable" if cl.stable else "**UNSTABLE**"
    return f"{head}, {controller_words(snap)}: closed loop {verdict}."


def force_md(snap: Snapshot) -> str:
    """Peak control force against the applied load and the actuator limit, with warnings."""
    p, m = snap.params, snap.motion
    if snap.loop is None:
        return ""
    peak = m.peak_force_n
    load = abs(p.force_n) if p.scenario != "impulse" else 0.0
    unit = "N s" if p.scenario == "impulse" else "N"
    limit = p.force_limit_n
    text = (f"**Peak control force {fmt(peak)} N**" + ("" if limit is None else f" (limit {fmt(limit)} N)")
            + f" · {p.scenario} of {fmt(p.force_n)} {unit} at element {gui_number(p.load_element)}")
    if limit is not None:
        saturated = float(np.mean(np.abs(m.force_on[: max(len(m.t_s), 1)]) >= limit * (1 - 1e-9)))
        if saturated > 0:
            text += f"  \n⚠ The actuator is saturated {fmt(100 * saturated, 3)} % of the time."
    if load > 0 and peak > LOAD_WARN_FACTOR * load:
        text += (f"  \n⚠ {fmt(peak / load, 3)}× the applied load: a real actuator may not give it "
                 "(Simulate › force limit).")
    return text


def verdict_md(snap: Snapshot) -> str:
    cl = snap.loop
    if cl is None:
        return "### No closed loop\nThe design is impossible: the beam is shown without control."
    names = lambda ks: ", ".join(str(gui_number(k)) for k in ks)  # noqa: E731
    head = f"### Closed loop {'STABLE' if cl.stable else 'UNSTABLE'}\nmax Re s = {fmt(cl.spectral_abscissa)} 1/s"
    spill = f": spillover destabilises mode(s) {names(cl.unstable_modes)}" if cl.unstable_modes else ""
    text = head + spill + "."
    if cl.worse_modes:
        text += f" Worse decay: mode(s) {names(cl.worse_modes)}."
    bare = cl.unstable_modes_undamped
    text += (" Without the Rayleigh damping: " +
             (f"mode(s) {names(bare)} would grow." if bare else "no mode would grow."))
    return text


def short(x: float, digits: int = 3) -> str:
    """A compact table number: `digits` significant digits, no exponent from 0.001 to 10⁶
    (≥ 10^digits as a whole number), a real minus sign; never 'nan'."""
    x = float(x)
    if not math.isfinite(x):
        return "—"
    a = abs(x)
    if a >= 10 ** digits and a < 1e6:
        text = f"{x:.0f}"
    elif a == 0 or 1e-3 <= a:
        text = f"{x:.{digits}g}"
    else:
        mantissa, exponent = f"{x:.{max(digits - 1, 1)}e}".split("e")
        text = f"{float(mantissa):g}e{int(exponent)}"
    return text.replace("-", "−")


def shorts(values, digits: int = 3) -> list[str]:
    """`short` of each value, its two common cases inline (a table formats hundreds)."""
    spec, top = f".{digits}g", 10 ** digits
    return [(format(x, spec) if 1e-3 <= (a := abs(x)) < top else format(x, ".0f") if top <= a < 1e6
             else short(x, digits)).replace("-", "\u2212") for x in np.asarray(values, dtype=float).tolist()]


UNSTABLE_MARK = "\u00a0⚠"  # no break before it: the mode column stays narrow


def pole_table_md(snap: Snapshot) -> str:
    """Per mode: decay σ open and closed (4 digits), closed-loop ξ and frequency, σ without damping.
    Narrow enough for the panel (no horizontal scroll); units in the header."""
    cl = snap.loop
    if cl is None:
        return ""
    unstable = set(cl.unstable_modes)  # each property computes its array: once, not per row
    columns = zip(shorts(cl.sigma_open, 4), shorts(cl.sigma_closed, 4), shorts(cl.xi_closed, 2),
                  shorts(np.asarray(cl.omega_closed_rad_s) / (2 * math.pi)), shorts(cl.sigma_closed_undamped, 4))
    rows = [f"| {gui_number(k)}{UNSTABLE_MARK if k in unstable else ''} | {s_open} | {s_closed} | {x_closed} | "
            f"{f_closed} | {s_bare} |"
            for k, (s_open, s_closed, x_closed, f_closed, s_bare) in enumerate(columns)]
    return "\n".join(["| d | σ open (1/s) | σ closed (1/s) | ξ closed | f closed (Hz) | σ, no damping |",
                      "|---:|---:|---:|---:|---:|---:|", *rows]) + (
        "\n\nσ < 0: the mode grows (⚠). ξ: damping ratio. *No damping*: this loop without α, β.")


def trace_data(snap: Snapshot, t_now: float) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Tip displacement (mm, AVC on/off) and control force (N) up to t_now, decimated."""
    m = snap.motion
    k = max(int(np.searchsorted(m.t_s, t_now, side="right")), 2)
    step = max(1, math.ceil(k / MAX_TRACE_POINTS))
    idx = np.arange(0, k, step)
    t = m.t_s[idx]
    tip = (t, finite(m.tip_on[idx] * 1e3), finite(m.tip_off[idx] * 1e3))
    return tip, (t, finite(m.force_on[idx]))


TRACE_STEPS = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0)  # a trace's axis ends at one of these times a power of ten


def nice_up(x: float) -> float:
    """The smallest of 1, 1.5, 2, 3, 5, 7 times a power of ten that is ≥ x (1 for x ≤ 0 or non-finite)."""
    if not math.isfinite(x) or x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (*TRACE_STEPS, 10.0):
        if m * 10.0 ** e >= x * (1 - 1e-12):
            return float(f"{m}e{e}")  # exactly the decimal, not m × 10.0 ** e
    return float(f"1e{e + 1}")


def trace_limits(snap: Snapshot) -> tuple[float, float]:
    """The live traces' y-axis half-ranges, known before Play: the whole run's largest tip
    displacement (mm, AVC on or off) and control force (N), rounded up by `nice_up`."""
    m = snap.motion
    return nice_up(max(peak_abs(m.tip_on), peak_abs(m.tip_off)) * 1e3), nice_up(peak_abs(m.force_on))


def peak_abs(a) -> float:
    """The largest |a| (0 for an empty a), NaN and ±inf counted as 0 (`finite`)."""
    top = float(np.abs(a).max(initial=0.0))  # one pass when every value is finite (NaN, inf: not finite)
    return top if math.isfinite(top) else float(np.abs(finite(a)).max(initial=0.0))


def nice(x: float) -> float:
    """Round down to 1, 2 or 5 times a power of ten."""
    if not math.isfinite(x) or x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    m = x / 10 ** e
    return (5 if m >= 5 else 2 if m >= 2 else 1) * 10.0 ** e


def auto_exaggeration(max_abs_m: float, length_m: float) -> float:
    """Factor that makes the largest displacement about 15 % of the beam length."""
    if not math.isfinite(max_abs_m) or max_abs_m <= 0:
        return 1.0
    return max(nice(0.15 * length_m / max_abs_m), 1.0)
