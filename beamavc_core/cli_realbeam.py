"""CLI for the real beam, the other controllers and the loop delay (hooked into `cli`).

`add_loop_options` adds --plant, --controller, --delay (and the DVF/PPF gains) to the
`design` and `simulate` subcommands; with their defaults (model, pd, 0) those commands are
unchanged. `realbeam_report` is the `realbeam` subcommand (README "The real beam").
"""
from __future__ import annotations

import numpy as np

from ._validate import BeamAVCError
from .defaults import (
    BEAM_MIN_ELEMENTS,
    CONTROLLERS,
    PAPER_ACTUATOR,
    PAPER_F_N_M,
    PAPER_MODE,
    PAPER_N,
    PAPER_SENSOR,
    PAPER_SIGMA_PER_S,
    PAPER_T_N_S_M,
    PLANTS,
    PPF_DAMPING,
)
from .numbering import from_paper, mode_list, to_paper

# The numerics (scipy.optimize, scipy.linalg) are imported where used: `import beamavc_core.cli`
# stays light (tests/test_imports.py).


CONVERGENCE_ELEMENTS = (10, 20, 40, 80, BEAM_MIN_ELEMENTS, 200)
MAP_N = tuple(range(1, 41))


def add_loop_options(p) -> None:
    """--plant, --controller, --delay and the controller's own parameters."""
    p.add_argument("--plant", choices=PLANTS, default="model",
                   help="judge on the design model or on the real (FE Euler-Bernoulli) beam")
    p.add_argument("--controller", choices=CONTROLLERS, default="pd",
                   help="pd (placed or --F/--T), dvf (u = -g dy_r/dt), ppf (filter at omega_d)")
    p.add_argument("--delay", type=float, default=0.0, help="loop delay tau [s] (PD and DVF)")
    p.add_argument("--gain", type=float, default=None,
                   help="DVF g [N s/m] or PPF g [N/m]; default: the gain rule")
    p.add_argument("--filter-omega", type=float, default=None, help="PPF omega_f [rad/s], default omega_d")
    p.add_argument("--filter-damping", type=float, default=PPF_DAMPING, help="PPF zeta_f")


def uses_loop_options(args) -> bool:
    return getattr(args, "plant", "model") != "model" or getattr(args, "controller", "pd") != "pd" \
        or getattr(args, "delay", 0.0) != 0.0


def _controller(args, modes, damping, r, q, d, design_on):
    """(Controller, design dict) from the arguments: PD placed with the delay compensated."""
    from .controllers import dvf, pd, ppf, tuned
    from .delay import design_pd_delayed
    from .design import design_pd
    if args.controller == "pd":
        if getattr(args, "F", None) is not None or getattr(args, "T", None) is not None:
            if args.F is None or args.T is None:
                raise BeamAVCError("--F and --T go together; give both, or --sigma to design them")
            c, info = pd(args.F, args.T), {}
        elif args.sigma is None:
            raise BeamAVCError("give the controller: --F and --T, or --sigma (and --mode) to design it")
        else:
            kw = {"sensor": r, "actuator": q, "mode": d, "sigma_per_s": args.sigma, "omega_rad_s": args.omega}
            if args.delay > 0:
                des = design_pd_delayed(modes, damping, delay_s=args.delay, design_on=design_on, **kw)
            else:
                des = design_pd(modes, damping, design_on=design_on, **kw)
            c = pd(des.F, des.T)
            info = {"sigma": des.sigma_per_s, "omega": des.omega_rad_s, "design_on": des.design_on,
                    "target": [des.target.real, des.target.imag]}
        return c, info
    if args.controller == "ppf" and args.delay > 0:
        raise BeamAVCError("--delay with --controller ppf is not modelled; use pd or dvf")
    if args.gain is None:
        c = tuned(modes, damping, kind=args.controller, sensor=r, actuator=q, mode=d,
                  filter_damping=args.filter_damping)
        if args.controller == "ppf" and args.filter_omega is not None:
            c = ppf(c.gain, args.filter_omega, args.filter_damping)
        return c, {"gain_rule": "max decay of the target mode, loop stable on the design model"}
    if args.controller == "dvf":
        return dvf(args.gain), {}
    wf = float(modes.omega_rad_s[d]) if args.filter_omega is None else args.filter_omega
    return ppf(args.gain, wf, args.filter_damping), {}


def _setup(args, modes_fn, damping_fn):
    from .delay import delay
    from .plant import plant_for
    args.delay = delay(args.delay)
    modes = modes_fn(args)
    damping = damping_fn(args)
    r, q, d = from_paper(args.sensor), from_paper(args.actuator), from_paper(args.mode)
    c, info = _controller(args, modes, damping, r, q, d, args.design_on)
    plant = plant_for(modes, plant=args.plant)
    return modes, damping, plant, r, q, d, c, info


def loop_design(args, modes_fn, damping_fn) -> dict:
    """`design` with --plant/--controller/--delay: the controller judged on the plant."""
    from .controllers import controller_loop
    from .delay import delayed_poles
    from .export import complex_pairs
    from .robustness import robustness
    modes, damping, plant, r, q, d, c, info = _setup(args, modes_fn, damping_fn)
    pr, pq = plant.coordinate(r, "sensor"), plant.coordinate(q, "actuator")
    out = {"n": modes.n, "plant": plant.kind, "plant_points": plant.modes.n, "controller": c.kind,
           "delay_s": args.delay, "sensor": args.sensor, "actuator": args.actuator, "mode": args.mode,
           "F": c.F, "T": c.T, "gain": c.gain if c.kind != "pd" else None}
    if c.kind == "ppf":
        out.update(filter_omega=c.filter_omega_rad_s, filter_damping=c.filter_damping)
    out.update(info)
    loop = controller_loop(plant.modes, damping, controller=c, sensor=pr, actuator=pq)
    out["modes"] = [{"mode": to_paper(i), "f_hz": float(plant.modes.f_hz[i]), "sigma_closed": float(s)}
                    for i, s in enumerate(loop.sigma[:10])]
    if c.kind != "ppf" and args.delay > 0:
        F, T = c.pd_gains
        dp = delayed_poles(plant.modes, damping, sensor=pr, actuator=pq, F=F, T=T, delay_s=args.delay)
        out.update(stable=dp.stable, spectral_abscissa=dp.spectral_abscissa,
                   rightmost_poles=complex_pairs(dp.poles), poles_converged=dp.converged,
                   pade_order=dp.pade_order, max_relative_residual=float(np.max(dp.residual)))
        shown = min(10, plant.modes.n)  # each mode: the delayed root nearest its undelayed pole
        every = delayed_poles(plant.modes, damping, sensor=pr, actuator=pq, F=F, T=T, delay_s=args.delay,
                              count=2 * plant.modes.n).poles
        for row, p0 in zip(out["modes"], loop.mode_poles[:shown]):
            row["sigma_closed"] = float(-every[np.argmin(np.abs(every - p0))].real)
    else:
        out.update(stable=loop.stable, spectral_abscissa=loop.spectral_abscissa,
                   unstable_modes=[to_paper(i) for i in loop.unstable_modes],
                   closed_loop_poles=complex_pairs(loop.poles))
        if c.kind == "ppf":
            out["filter_pole"] = [loop.filter_pole.real, loop.filter_pole.imag]
    if c.kind != "ppf":
        F, T = c.pd_gains
        rob = robustness(modes, damping, sensor=r, actuator=q, F=F, T=T, mode=d, plant=plant.kind,
                         delay_s=args.delay)
        finite = lambda x: float(x) if np.isfinite(x) else None
        out.update(critical_delay_s=finite(rob.delay.critical_delay_s), lower_delay_s=rob.delay.lower_delay_s,
                   gain_margin=finite(rob.margins.gain_margin), phase_margin_deg=finite(rob.margins.phase_margin_deg))
        out["pole_shifts"] = [{"parameter": s.parameter, "factor": s.factor, "pole": [s.pole.real, s.pole.imag],
                               "shift_per_s": s.shift_per_s, "stable": s.stable} for s in rob.shifts]
    if plant.kind == "beam":
        out.update(model_f1_hz=float(modes.f_hz[0]), beam_f1_hz=float(plant.modes.f_hz[0]),
                   f1_ratio=float(modes.f_hz[0] / plant.modes.f_hz[0]))
        if d < len(loop.mode_poles):
            out["placed_pole_on_plant"] = [loop.mode_poles[d].real, loop.mode_poles[d].imag]
    return out


def loop_simulate(args, modes_fn, damping_fn):
    """`simulate` with --plant/--controller/--delay: (SimulationResult, summary dict); the
    tip is the plant's last point, y columns are the plant's points (the beam: x_j = j L/M)."""
    from .controllers import controller_response
    from .delay import simulate_delayed
    from .scenario import Scenario
    from .simulate import simulate
    modes, damping, plant, r, q, _d, c, _ = _setup(args, modes_fn, damping_fn)
    pr, pq = plant.coordinate(r, "sensor"), plant.coordinate(q, "actuator")
    element = None if args.element is None else from_paper(args.element)
    sc = plant.scenario(Scenario(args.scenario, element, args.force, args.frequency))
    avc = args.avc == "on"
    if args.force_limit is not None and (c.kind == "ppf" or args.delay > 0):
        raise BeamAVCError("--force-limit works with pd and dvf without --delay only")
    if c.kind == "ppf" and avc:  # free vibration, exact
        res = controller_response(plant.modes, damping, sc, controller=c, sensor=pr, actuator=pq,
                                  duration_s=args.duration, dt_s=args.dt)
    elif args.delay > 0 and avc:  # Newmark with the delayed force
        F, T = c.pd_gains
        res = simulate_delayed(plant.modes, damping, sc, sensor=pr, actuator=pq, F=F, T=T,
                               delay_s=args.delay, duration_s=args.duration, dt_s=args.dt)
    else:  # PD or DVF without delay, or AVC off: the lumped core's simulate, on this plant
        F, T = c.pd_gains if c.kind != "ppf" else (0.0, 0.0)
        res = simulate(plant.modes, damping, sc, sensor=pr, actuator=pq, F=F, T=T, avc=avc,
                       duration_s=args.duration, dt_s=args.dt, method=args.method,
                       force_limit_n=args.force_limit)
    tip = res.y_m[:, -1]
    peak = lambda x: float(np.max(np.abs(x))) if x.size else 0.0
    return res, {"n": modes.n, "plant": plant.kind, "plant_points": plant.modes.n, "controller": c.kind,
                 "delay_s": args.delay, "F": c.F, "T": c.T, "gain": c.gain if c.kind != "pd" else None,
                 "avc": args.avc, "samples": int(res.t_s.size), "diverged": res.diverged,
                 "message": res.message, "duration_s": float(res.t_s[-1]) if res.t_s.size else 0.0,
                 "peak_tip_displacement_m": peak(tip), "final_tip_displacement_m": float(tip[-1]) if tip.size else 0.0,
                 "peak_control_force_n": peak(res.control_force_n)}


def realbeam_report(beam, damping) -> dict:
    """The README's "The real beam" numbers, computed."""
    from .compare import compare_controllers, default_controllers
    from .delay import delay_margin
    from .design import design_pd
    from .fe_beam import fe_convergence
    from .judge import beam_stability_map, compare_plants
    from .modal import modal_analysis
    from .model import build_model
    from .plant import plant_for
    out = {}
    err = fe_convergence(beam, CONVERGENCE_ELEMENTS, 10)
    out["fe_convergence"] = {"elements": list(CONVERGENCE_ELEMENTS),
                             "relative_error_modes_1_to_10": err.tolist()}
    m5 = modal_analysis(build_model(beam, PAPER_N))
    beam_plant5 = plant_for(m5, plant="beam")
    r, q, tip, d = PAPER_SENSOR, PAPER_ACTUATOR, PAPER_N - 1, PAPER_MODE
    target = {"mode": d, "sigma_per_s": PAPER_SIGMA_PER_S}

    def critical(modes, sensor, actuator, F, T):  # [s]; None: no delay destabilises it
        tau = delay_margin(modes, damping, sensor=sensor, actuator=actuator, F=F, T=T).critical_delay_s
        return float(tau) if np.isfinite(tau) else None
    cases = {}
    for label, design_on in (("section5_undamped_design", "undamped"), ("section5_damped_design", "damped")):
        des = design_pd(m5, damping, sensor=r, actuator=q, design_on=design_on, **target)
        cases[label] = (des.F, des.T)
    cases["section5_printed_gains"] = (PAPER_F_N_M, PAPER_T_N_S_M)
    br, bq = beam_plant5.coordinate(r), beam_plant5.coordinate(q)
    for label, (F, T) in cases.items():
        cmp = compare_plants(m5, damping, sensor=r, actuator=q, F=F, T=T, mode=d, beam=beam_plant5)
        out[label] = {
            "F": F, "T": T, "model_stable": cmp.model_loop.stable, "beam_stable": cmp.beam_loop.stable,
            "model_unstable": mode_list(cmp.model_loop.unstable_modes),
            "beam_unstable": mode_list(cmp.beam_loop.unstable_modes),
            "placed_pole_model": [cmp.placed_pole_model.real, cmp.placed_pole_model.imag],
            "placed_pole_beam": [cmp.placed_pole_beam.real, cmp.placed_pole_beam.imag],
            "model_f1_hz": float(cmp.model_f_hz[0]), "beam_f1_hz": float(cmp.beam_f_hz[0]),
            "f1_ratio": cmp.f1_ratio, "critical_delay_model_s": critical(m5, r, q, F, T),
            "critical_delay_beam_s": critical(beam_plant5.modes, br, bq, F, T)}
    col = design_pd(m5, sensor=tip, actuator=tip, **target)
    bt = beam_plant5.coordinate(tip)
    out["collocated_tip_design"] = {
        "F": col.F, "T": col.T, "critical_delay_model_s": critical(m5, tip, tip, col.F, col.T),
        "critical_delay_beam_s": critical(beam_plant5.modes, bt, bt, col.F, col.T)}
    cs = default_controllers(m5, damping, sensor=tip, actuator=tip, **target)
    rows = compare_controllers(m5, damping, controllers=cs, sensor=tip, actuator=tip, mode=d)
    out["controllers_collocated_tip"] = [
        {"plant": r.plant, "controller": r.controller.kind, "F": r.controller.F, "T": r.controller.T,
         "gain": r.controller.gain, "mode1_sigma": float(r.sigma[0]), "target_sigma": r.target_sigma,
         "peak_force_n": r.peak_force_n, "stable": r.stable, "unstable": mode_list(r.unstable_modes)}
        for r in rows]
    for label, frac in (("map_tip_sensor_actuator_0.2L", 0.2), ("map_collocated_tip", 1.0)):
        smap = beam_stability_map(beam, damping, n_values=MAP_N, actuator_fraction=frac)
        out[label] = {"n_values": smap.n_values.tolist(), "stiffness": list(smap.stiffness),
                      "feasible": smap.feasible.tolist(), "stable_on_model": smap.stable_model.tolist(),
                      "stable_on_beam": smap.stable_beam.tolist(),
                      "placed_sigma_on_beam": [[x if np.isfinite(x) else None for x in row]
                                               for row in smap.placed_sigma_beam.tolist()]}
    return out


def _ms(tau_s) -> str:
    return "none" if tau_s is None else f"{tau_s * 1e3:.4g} ms"


def format_report(rep: dict) -> str:
    """The report as plain text."""
    lines = ["FE beam against Euler-Bernoulli, relative frequency error (modes 1-10)"]
    conv = rep["fe_convergence"]
    for e, row in zip(conv["elements"], conv["relative_error_modes_1_to_10"]):
        lines.append(f"  {e:>4} elements: " + " ".join(f"{x:+.1e}" for x in row))
    for key in ("section5_undamped_design", "section5_damped_design", "section5_printed_gains"):
        c = rep[key]
        lines.append(f"{key}: F = {c['F']:.2f}, T = {c['T']:.2f}; f1 model {c['model_f1_hz']:.2f} Hz, "
                     f"beam {c['beam_f1_hz']:.2f} Hz (ratio {c['f1_ratio']:.4f})")
        lines.append(f"  model: {'stable' if c['model_stable'] else 'UNSTABLE (' + c['model_unstable'] + ')'}; "
                     f"beam: {'stable' if c['beam_stable'] else 'UNSTABLE (' + c['beam_unstable'] + ')'}; "
                     f"mode 1 pole: model {complex(*c['placed_pole_model']):.4g}, "
                     f"beam {complex(*c['placed_pole_beam']):.4g}")
        lines.append(f"  critical delay: model {_ms(c['critical_delay_model_s'])}, "
                     f"beam {_ms(c['critical_delay_beam_s'])}")
    c = rep["collocated_tip_design"]
    lines.append(f"collocated tip (r = q = 5) PD design F = {c['F']:.3f}, T = {c['T']:.3f}: critical delay "
                 f"model {_ms(c['critical_delay_model_s'])}, beam {_ms(c['critical_delay_beam_s'])}")
    lines.append("controllers on the collocated tip pair (N = 5, tuned on the model; release 9.81 N, 0.5 s):")
    lines.append(f"  {'plant':<6}{'ctrl':<5}{'F':>9}{'T':>9}{'g':>10}{'sigma1':>9}{'target':>9}{'peak N':>9}  verdict")
    for r in rep["controllers_collocated_tip"]:
        verdict = "stable" if r["stable"] else f"UNSTABLE ({r['unstable']})"
        lines.append(f"  {r['plant']:<6}{r['controller']:<5}{r['F']:>9.3f}{r['T']:>9.3f}{r['gain']:>10.4g}"
                     f"{r['mode1_sigma']:>9.2f}{r['target_sigma']:>9.2f}{r['peak_force_n']:>9.3g}  {verdict}")
    for label in ("map_tip_sensor_actuator_0.2L", "map_collocated_tip"):
        smap = rep[label]
        lines.append(f"{label}: PD placing mode 1 at sigma = 5 on the N-element model, N = 1..{MAP_N[-1]} "
                     "(S stable, x unstable, . no design)")
        for s, feas, on_model, on_beam in zip(smap["stiffness"], smap["feasible"], smap["stable_on_model"],
                                              smap["stable_on_beam"]):
            for where, row in (("model", on_model), ("beam", on_beam)):
                cells = "".join("." if not f else ("S" if b else "x") for b, f in zip(row, feas))
                lines.append(f"  {s:<10} on the {where:<5}: {cells}")
    return "\n".join(lines)
