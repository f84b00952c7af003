"""Switching the plant, the controller or the delay: the core work behind one refresh.

    python benchmarks/bench_realbeam.py [--n 50] [--repeat 5] [--json PATH]

Each row is what the dashboard would recompute after the switch, at N elements, sensor and
actuator at the tip (collocated, so every controller is stable on both plants): the loop's
poles and a 1 s release (AVC on and off) at the trace's 1001 samples (PD, DVF: closed form;
PPF: e^{A dt} stepping; with a delay: Newmark stepped at dt = 1e-4 s, the only way that is
exact for a delay). Wall-clock median of the repeats (time.perf_counter), one BLAS thread.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np

from beamavc_core import (
    Beam,
    Rayleigh,
    Scenario,
    build_model,
    closed_loop,
    modal_analysis,
)
from beamavc_core.controllers import (
    controller_loop,
    controller_response,
    dvf,
    ppf,
    tuned,
)
from beamavc_core.delay import (
    delay_margin,
    delayed_poles,
    design_pd_delayed,
    simulate_delayed,
)
from beamavc_core.design import design_pd
from beamavc_core.plant import _beam_plant, beam_plant, model_plant
from beamavc_core.simulate import closed_form_response

DURATION_S, SAMPLES, DELAY_S, DT_STEPPED_S = 1.0, 1001, 1e-3, 1e-4


def median_s(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def pd_refresh(plant, damping, F, T, r):
    p, q = plant.coordinate(r), plant.coordinate(r)
    closed_loop(plant.modes, damping, sensor=p, actuator=q, F=F, T=T)
    t = np.linspace(0.0, DURATION_S, SAMPLES)
    for avc in (True, False):
        closed_form_response(plant.modes, damping, plant.scenario(Scenario("release")), sensor=p, actuator=q,
                             F=F, T=T, avc=avc, method="exact").evaluate(t)


def other_refresh(plant, damping, c, r):
    p = plant.coordinate(r)
    controller_loop(plant.modes, damping, controller=c, sensor=p, actuator=p)
    controller_response(plant.modes, damping, plant.scenario(Scenario("release")), controller=c, sensor=p, actuator=p,
                        duration_s=DURATION_S, dt_s=DURATION_S / (SAMPLES - 1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args(argv)
    damping, n, rep = Rayleigh(), args.n, args.repeat
    modes = modal_analysis(build_model(Beam(), n))
    r = n - 1
    d = design_pd(modes, sensor=r, actuator=r, mode=0, sigma_per_s=5.0)
    model = model_plant(modes)

    def cold_beam():
        _beam_plant.cache_clear()
        pd_refresh(beam_plant(Beam(), n), damping, d.F, d.T, r)
    beam = beam_plant(Beam(), n)
    g_dvf = tuned(modes, damping, kind="dvf", sensor=r, actuator=r, mode=0).gain
    g_ppf = tuned(modes, damping, kind="ppf", sensor=r, actuator=r, mode=0).gain
    w1 = float(modes.omega_rad_s[0])

    def delayed():
        dd = design_pd_delayed(modes, sensor=r, actuator=r, mode=0, sigma_per_s=5.0, delay_s=DELAY_S)
        delayed_poles(modes, damping, sensor=r, actuator=r, F=dd.F, T=dd.T, delay_s=DELAY_S)
        delay_margin(modes, damping, sensor=r, actuator=r, F=dd.F, T=dd.T)
        simulate_delayed(modes, damping, Scenario("release"), sensor=r, actuator=r, F=dd.F, T=dd.T,
                         delay_s=DELAY_S, duration_s=DURATION_S, dt_s=DT_STEPPED_S)
    rows = [
        ("PD on the model (poles + 1 s on/off)", lambda: pd_refresh(model, damping, d.F, d.T, r)),
        ("PD on the beam, plant cached", lambda: pd_refresh(beam, damping, d.F, d.T, r)),
        ("PD on the beam, plant built (FE + reduction)", cold_beam),
        ("DVF on the beam, gain given", lambda: other_refresh(beam, damping, dvf(g_dvf), r)),
        ("DVF gain by the rule (on the model)",
         lambda: tuned(modes, damping, kind="dvf", sensor=r, actuator=r, mode=0)),
        ("PPF on the beam, gain given", lambda: other_refresh(beam, damping, ppf(g_ppf, w1), r)),
        ("PPF gain by the rule (on the model)",
         lambda: tuned(modes, damping, kind="ppf", sensor=r, actuator=r, mode=0)),
        (f"PD with {DELAY_S * 1e3:g} ms delay: design, poles, margin, 1 s stepped", delayed),
    ]
    results = []
    print(f"N = {n}, beam plant {beam.modes.n} modes / {beam.modes.model.fe_elements} FE elements; "
          f"median of {rep}")
    print(f"| {'switch':<62} | {'ms':>8} |")
    print(f"| {'-' * 62} | {'-' * 8}:|")
    for label, fn in rows:
        s = median_s(fn, rep)
        results.append({"switch": label, "ms": 1e3 * s})
        print(f"| {label:<62} | {1e3 * s:>8.1f} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"n": n, "repeat": rep, "rows": results}, fh, indent=1)


if __name__ == "__main__":
    main()
