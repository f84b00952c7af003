"""Benchmarks of beamavc_core: the design pipeline and the time-response methods.

    python benchmarks/bench_core.py [--quick] [--json PATH] [--threads K]

1. Design pipeline (build_model, modal_analysis, design_pd, closed_loop) for several N.
2. Simulation of 1 s of the Section-5 release (9.81 N tip force let go, Rayleigh damping,
   AVC on with the PD design of part 1) at dt = 1e-4 s, every coordinate at every step:
   simulate("exact"), simulate("newmark"), newmark_stepping, control.forced_response and
   scipy.signal.lsim on the same physical state space; errors against simulate("exact").

Times are wall-clock (time.perf_counter), setup included, and the MEDIAN of the repeats.
--threads K sets OPENBLAS/OMP/MKL_NUM_THREADS before numpy is imported (default: untouched).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

AIM_DESIGN_MS = 10.0                      # design + all closed-loop poles at N = 50
AIM_SPEEDUP = {10: 30.0, 50: 5.0, 200: 3.0}  # × python-control, simulate("exact")
SLOW_LIMIT_S = 60.0                       # estimated longer than this: measure short, scale
SENSOR_FROM_END, ACTUATOR, MODE, SIGMA = 1, 0, 0, 5.0
DURATION_S, DT_S = 1.0, 1e-4


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer sizes and repeats (smoke run)")
    p.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    p.add_argument("--threads", type=int, metavar="K", help="BLAS threads (set before import)")
    return p.parse_args(argv)


ARGS = parse_args() if __name__ == "__main__" else parse_args([])
if ARGS.threads:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(ARGS.threads)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import control  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import scipy.signal as ss  # noqa: E402

from beamavc_core.state import loop_eigensystem  # noqa: E402
from beamavc_core import (Rayleigh, build_model, closed_loop, closed_loop_ss, design_pd,  # noqa: E402
                          modal_analysis)
from beamavc_core.scenario import Scenario  # noqa: E402
from beamavc_core.simulate import newmark_stepping, simulate  # noqa: E402


def timed(fn, repeat, budget_s=10.0):
    """(median seconds, runs, last result): up to `repeat` runs, fewer once over budget."""
    times, out = [], None
    while len(times) < repeat and sum(times) < budget_s:
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), len(times), out


def problem(n):
    """The model, modes, damping and PD design used everywhere (sensor tip, actuator 0)."""
    modes = modal_analysis(build_model(n=n))
    sensor = n - SENSOR_FROM_END
    return modes, Rayleigh(), sensor, design_pd(modes, sensor=sensor, actuator=ACTUATOR, mode=MODE, sigma_per_s=SIGMA)


# ---------------------------------------------------------------- 1. design pipeline
def bench_design(n, repeat):
    modes, damping, r, d = problem(n)
    model = modes.model

    def pipeline():
        md = modal_analysis(build_model(n=n))
        dd = design_pd(md, sensor=r, actuator=ACTUATOR, mode=MODE, sigma_per_s=SIGMA)
        return closed_loop(md, damping, sensor=r, actuator=ACTUATOR, F=dd.F, T=dd.T)

    parts = {
        "build_model": lambda: build_model(n=n),
        "modal_analysis": lambda: modal_analysis(model),
        "design_pd": lambda: design_pd(modes, sensor=r, actuator=ACTUATOR, mode=MODE, sigma_per_s=SIGMA),
        "closed_loop": lambda: (loop_eigensystem.cache_clear(),
                                closed_loop(modes, damping, sensor=r, actuator=ACTUATOR, F=d.F, T=d.T))[1],
    }
    row = {"n": n, **{k: 1e3 * timed(f, repeat, 2.0)[0] for k, f in parts.items()}}
    t, _, cl = timed(pipeline, repeat, 2.0)
    row.update(total=1e3 * t, stable=cl.stable, abscissa=cl.spectral_abscissa)
    return row


# ---------------------------------------------------------------- 2. simulation
def release_setup(n):
    """Everything the methods share: design, physical system, x0, time grid, AVC flag."""
    modes, damping, r, d = problem(n)
    sc = Scenario()
    y0, v0 = sc.initial_state(modes)
    t = DT_S * np.arange(int(round(DURATION_S / DT_S)) + 1)
    avc = not simulate(modes, damping, sc, sensor=r, actuator=ACTUATOR, F=d.F, T=d.T, avc=True,
                       duration_s=DURATION_S, dt_s=DT_S, method="exact").diverged
    F, T = (d.F, d.T) if avc else (0.0, 0.0)
    return dict(modes=modes, damping=damping, sc=sc, r=r, F=F, T=T, avc=avc, t=t,
                x0=np.concatenate([y0, v0]))


def method_runners(s):
    """name -> fn(duration) returning displacements (n_t, N); setup inside fn."""
    m, dmp, sc, r, F, T = s["modes"], s["damping"], s["sc"], s["r"], s["F"], s["T"]
    grid = lambda dur: s["t"][: int(round(dur / DT_S)) + 1]

    def ours(method):
        return lambda dur: (loop_eigensystem.cache_clear(),  # setup included: no cached eigensystem
                            simulate(m, dmp, sc, sensor=r, actuator=ACTUATOR, F=F, T=T,
                                     duration_s=dur, dt_s=DT_S, method=method))[1].y_m

    def pyctrl(dur):
        sys_ = closed_loop_ss(m, dmp, sensor=r, actuator=ACTUATOR, F=F, T=T)
        return control.forced_response(sys_, grid(dur), 0.0, s["x0"]).outputs.T

    def lsim(dur):
        g = closed_loop_ss(m, dmp, sensor=r, actuator=ACTUATOR, F=F, T=T)
        tt = grid(dur)
        lti = ss.StateSpace(g.A, g.B, g.C, g.D)
        return ss.lsim(lti, np.zeros(tt.size), tt, X0=s["x0"])[1]

    return {
        "simulate exact": ours("exact"),
        "simulate newmark": ours("newmark"),
        "newmark_stepping": lambda dur: newmark_stepping(m, dmp, sc, sensor=r, actuator=ACTUATOR, F=F, T=T,
                                                         duration_s=dur, dt_s=DT_S).y_m,
        "control.forced_response": pyctrl,
        "scipy.signal.lsim": lsim,
    }


def time_method(fn, repeat):
    """(seconds for DURATION_S, runs, displacements, note); slow ones measured short, scaled."""
    d1, d2 = 0.05 * DURATION_S, 0.2 * DURATION_S
    probe, _, _ = timed(lambda: fn(d2), 1)
    if probe * DURATION_S / d2 <= SLOW_LIMIT_S:
        sec, runs, y = timed(lambda: fn(DURATION_S), repeat, 20.0)
        return sec, runs, y, ""
    t1, _, _ = timed(lambda: fn(d1), 3, 30.0)
    t2, runs, y = timed(lambda: fn(d2), 3, 30.0)
    if t2 > t1:  # setup + per-step cost, fitted through the two runs
        sec = t1 + (t2 - t1) * (DURATION_S - d1) / (d2 - d1)
        return sec, runs, y, f"extrapolated from {d1:g} s and {d2:g} s runs"
    return t2 * DURATION_S / d2, runs, y, f"{d2:g} s run scaled ×{DURATION_S / d2:g}"


def expm_check(s, ref, points=(0.0, 0.1234, 0.5, 1.0)):
    """max |y_exact(t) - [expm(A t) x0]_y| over a few grid times, A the physical matrix."""
    A = closed_loop_ss(s["modes"], s["damping"], sensor=s["r"], actuator=ACTUATOR, F=s["F"], T=s["T"]).A
    n = s["modes"].n
    errs = [np.max(np.abs((sla.expm(A * s["t"][k]) @ s["x0"])[:n] - ref[k]))
            for k in (int(round(p / DT_S)) for p in points)]
    return float(max(errs))


def bench_simulation(n, repeat):
    s = release_setup(n)
    rows, ref = {}, None
    for name, fn in method_runners(s).items():
        sec, runs, y, note = time_method(fn, repeat)
        if ref is None:
            ref = y
        err = float(np.max(np.abs(y - ref[: len(y)])))
        rows[name] = dict(seconds=sec, runs=runs, steps_per_s=s["t"].size / sec,
                          max_err_m=err, note=note)
    base = rows["control.forced_response"]["seconds"]
    for row in rows.values():
        row["speedup_vs_control"] = base / row["seconds"]
    out = dict(n=n, avc=s["avc"], steps=int(s["t"].size), methods=rows,
               ref_peak_m=float(np.max(np.abs(ref))))
    if n <= 10:
        out["expm_check_m"] = expm_check(s, ref)
    return out


# ---------------------------------------------------------------- report
def print_design(rows):
    print("\n1. Design pipeline [ms, median]  (sensor = tip, actuator = 0, mode 0, σ = 5/s)")
    cols = ["build_model", "modal_analysis", "design_pd", "closed_loop", "total"]
    print(f"{'N':>4} " + " ".join(f"{c:>14}" for c in cols) + "  stable  max Re(s) [1/s]")
    for r in rows:
        print(f"{r['n']:>4} " + " ".join(f"{r[c]:14.3f}" for c in cols)
              + f"  {str(r['stable']):>6}  {r['abscissa']:+.3f}")
    hit = [r for r in rows if r["n"] == 50]
    if hit:
        t = hit[0]["total"]
        print(f"   aim: total (model + modes + design + all closed-loop poles, damped and "
              f"undamped) ≤ {AIM_DESIGN_MS:g} ms at N = 50: {t:.2f} ms -> "
              f"{'PASS' if t <= AIM_DESIGN_MS else 'FAIL'}")


def print_simulation(sims):
    print(f"\n2. Simulation: {DURATION_S:g} s release at dt = {DT_S:g} s, all coordinates, "
          "setup included [median]; error = max |y - y_exact| over all times and coordinates")
    for s in sims:
        avc = "AVC on" if s["avc"] else "AVC OFF (AVC-on response diverges at this N)"
        print(f"\n  N = {s['n']}, {s['steps']} steps, {avc}, peak |y| = {s['ref_peak_m']:.4g} m")
        if "expm_check_m" in s:
            print(f"  reference check: max |exact - expm(A t) x0| at t = 0, 0.1234, 0.5, 1 s "
                  f"= {s['expm_check_m']:.3e} m")
        print(f"  {'method':<24}{'time [s]':>10}{'runs':>5}{'steps/s':>12}{'× control':>11}"
              f"{'max err [m]':>13}")
        for name, r in s["methods"].items():
            err = "reference" if name == "simulate exact" else f"{r['max_err_m']:.3e}"
            print(f"  {name:<24}{r['seconds']:10.4f}{r['runs']:5d}{r['steps_per_s']:12.4g}"
                  f"{r['speedup_vs_control']:11.2f}{err:>13}" + (f"  ({r['note']})" if r["note"] else ""))
    print("\n  aims: simulate('exact') vs control.forced_response (python-control and lsim use "
          "a ZOH/interpolated matrix-exponential step; errors listed side by side above)")
    for s in sims:
        if s["n"] in AIM_SPEEDUP:
            x = s["methods"]["simulate exact"]["speedup_vs_control"]
            aim = AIM_SPEEDUP[s["n"]]
            print(f"   N = {s['n']:>3}: ≥ {aim:g}×  measured {x:.1f}×  -> "
                  f"{'PASS' if x >= aim else 'FAIL'}")


def environment():
    return dict(python=platform.python_version(), numpy=np.__version__, scipy=scipy.__version__,
                control=control.__version__, cpus=os.cpu_count(), machine=platform.machine(),
                blas_threads=os.environ.get("OPENBLAS_NUM_THREADS", "default"),
                statistic="median", clock="time.perf_counter")


def main():
    design_ns = [5, 10, 50] if ARGS.quick else [5, 10, 20, 50, 100, 200]
    sim_ns = [5, 10] if ARGS.quick else [5, 10, 50, 200]
    rep_design, rep_sim = (5, 1) if ARGS.quick else (31, 5)
    env = environment()
    print("beamavc_core benchmarks — " + ", ".join(f"{k} {v}" for k, v in env.items()))
    design = [bench_design(n, rep_design) for n in design_ns]
    print_design(design)
    sims = [bench_simulation(n, rep_sim) for n in sim_ns]
    print_simulation(sims)
    if ARGS.json:
        with open(ARGS.json, "w") as f:
            json.dump(dict(environment=env, design_ms=design, simulation=sims), f, indent=2)
        print(f"\nwrote {ARGS.json}")


if __name__ == "__main__":
    main()
