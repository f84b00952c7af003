"""`python -m beamavc_core`: modes, design, simulate, report, sweep, export, load (1-based numbers, as the paper)."""
from __future__ import annotations

import argparse
import json
import re
import sys

import numpy as np

from . import _validate as v
from . import defaults as D
from ._validate import BeamAVCError, integer
from .beam import STIFFNESS_CHOICES, Beam
from .cli_realbeam import (
    add_loop_options,
    format_report,
    loop_design,
    loop_simulate,
    realbeam_report,
    uses_loop_options,
)
from .closed_loop import closed_loop
from .damping import Rayleigh
from .design import design_pd
from .export import complex_pairs, design_to_json, load_lab_state, modal_csv, simulation_csv
from .modal import euler_bernoulli_frequencies_hz, modal_analysis
from .model import build_model
from .numbering import from_paper, to_paper
from .placement import placement_map
from .ranking import rank_placements
from .receptance import loop_margins
from .report import paper_report
from .scenario import SCENARIO_KINDS, Scenario
from .simulate import METHODS, simulate
from .statics import self_weight_deflection, tip_force_deflection


# a negative number, e-notation and -inf/-nan included, is a value, not an option
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)
MAX_LOAD_BYTES = 1_000_000  # a lab-state file larger than this is refused before it is read
# the core's argument names and the flags they come from (for the one-line messages)
FLAGS = {"length_m": "--length", "width_m": "--width", "height_m": "--height",
         "youngs_modulus_pa": "--E", "density_kg_m3": "--rho", "alpha_per_s": "--alpha",
         "beta_s": "--beta", "n": "--n", "sigma_per_s": "--sigma", "omega_rad_s": "--omega",
         "duration_s": "--duration", "dt_s": "--dt", "force_n": "--force",
         "frequency_hz": "--frequency", "force_limit_n": "--force-limit", "F": "--F", "T": "--T",
         "design_on": "--design-on", "method": "--method"}


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER  # argparse's misses -1e3

    def error(self, message):  # one line, no usage dump
        self.exit(2, f"beamavc_core: error: {message}\n")


def _flagged(message: str) -> str:
    """Put the CLI flag before a message that starts with a core argument's name."""
    m = re.match(r"(\w+) (=|must|contains)", message)
    flag = FLAGS.get(m.group(1)) if m else None
    return f"{flag}: {message}" if flag else message


def _numbers(args, n: int) -> None:
    """The 1-based element and mode numbers, checked in the paper's terms before conversion."""
    for flag, what in (("sensor", "element"), ("actuator", "element"), ("mode", "mode"),
                       ("element", "element")):
        value = getattr(args, flag, None)
        if value is not None and not 1 <= value <= n:
            raise v.ParameterError(f"--{flag} = {value} is out of range; allowed: {what}s 1 to {n} (N = {n})")


def _beam(args) -> Beam:
    return Beam(length_m=args.length, width_m=args.width, height_m=args.height,
                youngs_modulus_pa=args.E, density_kg_m3=args.rho)


def _modes(args):
    modes = modal_analysis(build_model(_beam(args), args.n, args.stiffness))
    _numbers(args, modes.n)
    return modes


def _damping(args) -> Rayleigh:
    return Rayleigh(args.alpha, args.beta)


def _design(args, modes):
    return design_pd(modes, _damping(args), sensor=from_paper(args.sensor),
                     actuator=from_paper(args.actuator), mode=from_paper(args.mode),
                     sigma_per_s=args.sigma, omega_rad_s=args.omega, design_on=args.design_on)


def cmd_modes(args) -> dict:
    modes = _modes(args)
    model = modes.model
    return {"n": model.n, "stiffness": model.stiffness,
            "frequencies_hz": modes.f_hz.tolist(),
            "euler_bernoulli_hz": euler_bernoulli_frequencies_hz(model.beam, model.n).tolist(),
            "node_counts": modes.node_counts.tolist(),
            "damping_ratio": _damping(args).xi(modes.omega_rad_s).tolist(),
            "static_tip_deflection_m": float(self_weight_deflection(model)[-1]),
            "tip_force_deflection_m": float(tip_force_deflection(model, args.force)[-1]),
            "tip_force_n": args.force}


def _loop_summary(modes, damping, r, q, F, T) -> dict:
    cl = closed_loop(modes, damping, sensor=r, actuator=q, F=F, T=T)
    m = loop_margins(modes, damping, sensor=r, actuator=q, F=F, T=T)
    mode_rows = [{"mode": to_paper(i), "sigma_open": float(cl.sigma_open[i]),
                  "sigma_closed": float(cl.sigma_closed[i]), "xi_open": float(cl.xi_open[i]),
                  "xi_closed": float(cl.xi_closed[i]),
                  "sigma_closed_undamped": float(cl.sigma_closed_undamped[i])}
                 for i in range(modes.n)]
    finite = lambda x: x if np.isfinite(x) else None
    return {"closed_loop_poles": complex_pairs(cl.poles),
            "closed_loop_poles_undamped": complex_pairs(cl.poles_undamped),
            "open_loop_poles": complex_pairs(cl.open_loop_poles), "stable": cl.stable,
            "stable_undamped": cl.stable_undamped,
            "unstable_modes": [to_paper(i) for i in cl.unstable_modes],
            "unstable_modes_undamped": [to_paper(i) for i in cl.unstable_modes_undamped],
            "marginal_modes": [to_paper(i) for i in cl.marginal_modes],
            "static_divergence_modes": [to_paper(i) for i in cl.static_divergence_modes],
            "marginal_modes_undamped": [to_paper(i) for i in cl.marginal_modes_undamped],
            "worse_modes": [to_paper(i) for i in cl.worse_modes],
            "spectral_abscissa": cl.spectral_abscissa, "modes": mode_rows,
            "gain_margin": finite(m.gain_margin), "phase_margin_deg": finite(m.phase_margin_deg),
            "stability_margin": finite(m.stability_margin)}


def cmd_design(args) -> dict:
    if uses_loop_options(args):
        return loop_design(args, _modes, _damping)
    if args.sigma is None:
        raise BeamAVCError("--sigma is required: the target decay rate of the PD design [1/s]")
    modes = _modes(args)
    d = _design(args, modes)
    out = {"n": modes.n, "sensor": args.sensor, "actuator": args.actuator, "mode": args.mode,
           "sigma": d.sigma_per_s, "omega": d.omega_rad_s, "design_on": d.design_on,
           "F": d.F, "T": d.T, "target": [d.target.real, d.target.imag], "residue": d.residue,
           "single_mode_F": d.single_mode_F, "single_mode_T": d.single_mode_T}
    out.update(_loop_summary(modes, _damping(args), d.sensor, d.actuator, d.F, d.T))
    return out


def cmd_simulate(args) -> dict:
    if uses_loop_options(args):
        res, out = loop_simulate(args, _modes, _damping)
        if args.csv:
            _write(args.csv, simulation_csv(res))
        return {**out, "method": res.method, "csv": args.csv}
    modes = _modes(args)
    r, q = from_paper(args.sensor), from_paper(args.actuator)
    if args.F is not None or args.T is not None:
        if args.F is None or args.T is None:
            raise BeamAVCError("--F and --T go together; give both, or --sigma to design them")
        F, T = args.F, args.T
    elif args.sigma is not None:
        d = _design(args, modes)
        F, T = d.F, d.T
    else:
        raise BeamAVCError("give the controller: --F and --T, or --sigma (and --mode) to design it")
    element = None if args.element is None else from_paper(args.element)
    scenario = Scenario(args.scenario, element, args.force, args.frequency)
    res = simulate(modes, _damping(args), scenario, sensor=r, actuator=q, F=F, T=T,
                   avc=args.avc == "on", duration_s=args.duration, dt_s=args.dt, method=args.method,
                   force_limit_n=args.force_limit)
    if args.csv:
        _write(args.csv, simulation_csv(res))
    tip = res.y_m[:, -1]
    return {"n": modes.n, "F": F, "T": T, "avc": args.avc, "method": res.method,
            "samples": int(res.t_s.size), "duration_s": float(res.t_s[-1]) if res.t_s.size else 0.0,
            "diverged": res.diverged, "message": res.message,
            "peak_tip_displacement_m": float(np.max(np.abs(tip))) if tip.size else 0.0,
            "final_tip_displacement_m": float(tip[-1]) if tip.size else 0.0,
            "peak_control_force_n": float(np.max(np.abs(res.control_force_n))) if tip.size else 0.0,
            "csv": args.csv}


def _write(path: str, text: str) -> None:
    with open(path, "w", newline="") as fh:
        fh.write(text)


def cmd_sweep(args) -> dict:
    modes = _modes(args)
    count = integer("--rank", args.rank, 0, 10_000)
    scenario = Scenario() if count else None  # ranked by peak |u| after releasing 9.81 N at the tip
    pm = placement_map(modes, _damping(args), mode=from_paper(args.mode), sigma_per_s=args.sigma,
                       omega_rad_s=args.omega, design_on=args.design_on, scenario=scenario)
    cells = lambda a: [[float(x) if ok else None for x, ok in zip(row, oks)]
                       for row, oks in zip(a, pm.feasible)]
    numbers = [to_paper(i) for i in range(modes.n)]
    return {"n": modes.n, "mode": args.mode, "sigma": pm.sigma_per_s, "omega": pm.omega_rad_s,
            "design_on": pm.design_on, "sensor": numbers, "actuator": numbers,
            "F": cells(pm.F), "T": cells(pm.T), "spectral_abscissa": cells(pm.spectral_abscissa),
            "feasible": pm.feasible.tolist(),
            **({"ranked": _ranked(pm, modes, _damping(args), count)} if count else {})}


def _ranked(pm, modes, damping, count: int) -> list[dict]:
    """rank_placements' entries with the paper's 1-based numbers."""
    pair = lambda r, q: {"sensor": to_paper(r), "actuator": to_paper(q)}  # noqa: E731
    return [{**pair(e.sensor, e.actuator), "F": e.F, "T": e.T, "meets_target": e.meets_target,
             "peak_control_force_n": e.peak_control_force_n, "mode_decay_per_s": e.mode_decay_per_s,
             "second_slowest_decay_per_s": e.second_slowest_decay_per_s,
             "worst_decay_per_s": e.worst_decay_per_s, "ties": [pair(r, q) for r, q in e.ties]}
            for e in rank_placements(pm, modes, damping, limit=count)]


def cmd_export_modes(args) -> dict:
    _write(args.out, modal_csv(_modes(args)))
    return {"out": args.out, "what": "modes"}


def cmd_export_design(args) -> dict:
    modes = _modes(args)
    _write(args.out, design_to_json(modes, _damping(args), _design(args, modes)))
    return {"out": args.out, "what": "design"}


def cmd_load(args) -> dict:
    with open(args.path, "rb") as fh:  # at most the cap + 1 bytes: /dev/zero cannot hang it
        data = fh.read(MAX_LOAD_BYTES + 1)
    if len(data) > MAX_LOAD_BYTES:
        raise v.ParameterError(f"{args.path} is larger than {MAX_LOAD_BYTES} bytes; a lab state is "
                               "far smaller (allowed: at most that)")
    state = load_lab_state(data)
    return {"n": state["n"], "stiffness": state["stiffness"], "sensor": to_paper(state["sensor"]),
            "actuator": to_paper(state["actuator"]), "mode": to_paper(state["mode"]),
            "sigma": state["sigma_per_s"], "omega": state["omega_rad_s"],
            "design_on": state["design_on"], "F": state["F"], "T": state["T"]}


def cmd_report(args) -> str:
    return paper_report(_beam(args), _damping(args))


def cmd_realbeam(args):
    rep = realbeam_report(_beam(args), _damping(args))
    return rep if args.json else format_report(rep)


def _beam_and_damping(p):
    p.add_argument("--length", type=float, default=D.LENGTH_M, help="beam length L [m]")
    p.add_argument("--width", type=float, default=D.WIDTH_M, help="width b [m]")
    p.add_argument("--height", type=float, default=D.HEIGHT_M, help="height h [m]")
    p.add_argument("--E", type=float, default=D.YOUNGS_MODULUS_PA, help="Young's modulus [Pa]")
    p.add_argument("--rho", type=float, default=D.DENSITY_KG_M3, help="density [kg/m3]")
    p.add_argument("--alpha", type=float, default=D.ALPHA_PER_S, help="Rayleigh alpha [1/s]")
    p.add_argument("--beta", type=float, default=D.BETA_S, help="Rayleigh beta [s]")
    p.add_argument("--json", action="store_true", help="print JSON")


def _common(p, model_only=False):
    p.add_argument("--n", type=int, default=D.DEFAULT_ELEMENTS,
                   help=f"number of elements, {D.MIN_ELEMENTS}..{D.MAX_ELEMENTS}")
    p.add_argument("--stiffness", choices=STIFFNESS_CHOICES, default="paper")
    _beam_and_damping(p)
    if model_only:
        return
    p.add_argument("--sensor", type=int, required=True, help="sensor element r, 1..N")
    p.add_argument("--actuator", type=int, required=True, help="actuator element q, 1..N")
    p.add_argument("--mode", type=int, default=1, help="mode d to place, 1..N")
    p.add_argument("--omega", type=float, default=None, help="target Omega [rad/s], default omega_d")
    p.add_argument("--design-on", choices=D.DESIGN_ON, default=D.DEFAULT_DESIGN_ON)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m beamavc_core", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("modes", help="natural frequencies and statics")
    _common(p, model_only=True)
    p.add_argument("--force", type=float, default=D.LOAD_N, help="tip force for the static deflection [N]")
    p = sub.add_parser("design", help="PD design by partial pole placement")
    _common(p)
    p.add_argument("--sigma", type=float, default=None, help="target decay rate [1/s] (PD)")
    add_loop_options(p)
    p = sub.add_parser("simulate", help="time response, CSV")
    _common(p)
    add_loop_options(p)
    p.add_argument("--sigma", type=float, default=None)
    p.add_argument("--F", type=float, default=None, help="proportional gain [N/m]")
    p.add_argument("--T", type=float, default=None, help="derivative gain [N s/m]")
    p.add_argument("--duration", type=float, default=D.DURATION_S, help="[s]")
    p.add_argument("--dt", type=float, default=D.DT_S, help="[s]")
    p.add_argument("--method", choices=METHODS, default=D.DEFAULT_METHOD)
    p.add_argument("--avc", choices=("on", "off"), default="on")
    p.add_argument("--scenario", choices=SCENARIO_KINDS, default="release")
    p.add_argument("--force", type=float, default=D.LOAD_N, help="[N] (impulse: [N s])")
    p.add_argument("--element", type=int, default=None, help="where the force acts, 1..N (default tip)")
    p.add_argument("--frequency", type=float, default=None, help="harmonic force frequency [Hz]")
    p.add_argument("--force-limit", type=float, default=None, help="actuator saturation [N]")
    p.add_argument("--csv", default=None, help="write the time histories here")
    p = sub.add_parser("report", help="the paper's tables beside ours (N = 10 and N = 5, as the paper)")
    _beam_and_damping(p)
    p = sub.add_parser("realbeam", help="the real (FE) beam: the paper's design judged on it, delays, controllers")
    _beam_and_damping(p)
    p = sub.add_parser("sweep", help="placement map: the design at every (sensor, actuator) pair")
    _common(p, model_only=True)
    p.add_argument("--mode", type=int, default=1, help="mode d to place, 1..N")
    p.add_argument("--sigma", type=float, required=True, help="target decay rate [1/s]")
    p.add_argument("--omega", type=float, default=None, help="target Omega [rad/s], default omega_d")
    p.add_argument("--design-on", choices=D.DESIGN_ON, default=D.DEFAULT_DESIGN_ON)
    p.add_argument("--rank", type=int, default=0, help="also list the best K placements (target met, least "
                   "peak |u| over 0.5 s after releasing 9.81 N at the tip, widest second-slowest decay)")
    p = sub.add_parser("export-modes", help="modal CSV: frequencies, nodes, shapes")
    _common(p, model_only=True)
    p.add_argument("--out", required=True, help="CSV file to write")
    p = sub.add_parser("export-design", help="lab-state JSON of a design (loadable)")
    _common(p)
    p.add_argument("--sigma", type=float, required=True, help="target decay rate [1/s]")
    p.add_argument("--out", required=True, help="JSON file to write")
    p = sub.add_parser("load", help="validate a lab-state JSON file and show its parameters")
    p.add_argument("path")
    p.add_argument("--json", action="store_true", help="print JSON")
    return parser


COMMANDS = {"modes": cmd_modes, "design": cmd_design, "simulate": cmd_simulate, "report": cmd_report,
            "realbeam": cmd_realbeam, "sweep": cmd_sweep, "export-modes": cmd_export_modes,
            "export-design": cmd_export_design, "load": cmd_load}


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        out = COMMANDS[args.command](args)
        text = (json.dumps({"report": out}) if args.json else out) if isinstance(out, str) else (
            json.dumps(out, allow_nan=False) if args.json else
            "\n".join(f"{key}: {value}" for key, value in out.items()))
    except (BeamAVCError, OSError) as exc:
        print(f"beamavc_core {args.command}: error: {_flagged(str(exc))}", file=sys.stderr)
        return 2
    except ValueError as exc:  # json refusing NaN or inf: a result beyond the model
        print(f"beamavc_core {args.command}: error: the result is not finite ({exc}); "
              "the parameters lie beyond what the model can compute", file=sys.stderr)
        return 2
    print(text)
    return 0
