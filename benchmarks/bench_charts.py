"""Benchmark of the Plotly charts: build + JSON time and JSON size per chart, and the ranking.

    python benchmarks/bench_charts.py [--sizes 10 30 60 200] [--json PATH]

Paper beam, mode 1, σ = 5/s, Rayleigh damping, r = N, q = 1; one BLAS thread. The JSON is
what viser sends to every browser on each update. Wall-clock median of up to 5 repeats.
Placement maps and regions only for N ≤ 60, the ranking for N ≤ 30.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--sizes", type=int, nargs="+", default=[10, 30, 60, 200])
p.add_argument("--json", metavar="PATH")
ARGS = p.parse_args()
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import beamavc_core as core  # noqa: E402
from app import charts  # noqa: E402
from beamavc_core.fidelity import fidelity_curves  # noqa: E402
from beamavc_core.placement import placement_map  # noqa: E402
from beamavc_core.ranking import rank_placements  # noqa: E402
from beamavc_core.region import default_ranges, stability_region  # noqa: E402


def timed(build):
    """(median seconds, result) of build() over up to 5 runs within ~5 s."""
    times, out = [], None
    while len(times) < 5 and sum(times) < 5.0:
        t0 = time.perf_counter()
        out = build()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main():
    rows = []
    print(f"Plotly charts, load {os.getloadavg()[0]:.2f}")
    print(f"{'N':>4} {'what':<24} {'ms':>9} {'JSON kB':>8}")

    def row(n, what, build, to_json=True):
        sec, out = timed((lambda: build().to_json()) if to_json else build)
        size = len(out) / 1024 if to_json else 0.0
        rows.append(dict(n=n, what=what, seconds=sec, json_kb=size))
        print(f"{n:>4} {what:<24} {1e3 * sec:>9.2f} {size:>8.1f}")

    for n in ARGS.sizes:
        modes = core.modal_analysis(core.build_model(n=n))
        damping = core.Rayleigh()
        design = core.design_pd(modes, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
        cl = core.closed_loop(modes, damping, sensor=n - 1, actuator=0, F=design.F, T=design.T)
        row(n, "pole map", lambda: charts.pole_map(cl.open_loop_mode_poles, cl.damped.mode_poles,
                                                   cl.undamped.mode_poles, design.target))
        row(n, "decay per mode", lambda: charts.decay(cl.sigma_open, cl.sigma_closed, cl.sigma_closed_undamped, 5.0))
        if n <= 60:
            scenario = core.Scenario() if n <= 30 else None
            pm = placement_map(modes, damping, mode=0, sigma_per_s=5.0, scenario=scenario)
            row(n, "placement map (worst)", lambda: charts.placement_map(pm, "spectral_abscissa", (n - 1, 0)))
            if n <= 30:
                row(n, "rank_placements", lambda: rank_placements(pm, modes, damping), to_json=False)
            points = 61 if n <= 10 else 41 if n <= 30 else 25
            F_range, T_range = default_ranges(design)
            reg = stability_region(modes, damping, sensor=n - 1, actuator=0, F_range=F_range, T_range=T_range,
                                   points=(points, points), mode=0,
                                   sigma_per_s=5.0)
            row(n, f"stability region {points}²", lambda: charts.stability_region(reg, (design.F, design.T),
                                                                                  (0.0, 0.0)))
    curves = fidelity_curves(core.Beam(), tuple(range(3, 41)) + tuple(range(45, 201, 5)), modes=3)
    row(0, "fidelity (71 N)", lambda: charts.fidelity(curves))
    if ARGS.json:
        with open(ARGS.json, "w") as f:
            json.dump(dict(rows=rows), f, indent=2)
        print(f"wrote {ARGS.json}")


if __name__ == "__main__":
    main()
