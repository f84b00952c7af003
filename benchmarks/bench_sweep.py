"""Benchmark of the placement map (every sensor/actuator pair's design and closed-loop poles).

    python benchmarks/bench_sweep.py [--sizes 10 20 50 100] [--json PATH] [--threads K]

Mode 1, σ = 5/s, Rayleigh damping; workers = 1 and 2. Wall-clock median of the repeats.
--threads K sets the BLAS threads before numpy is imported (default 1: faster here).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50, 100])
p.add_argument("--json", metavar="PATH")
p.add_argument("--threads", type=int, default=1)
ARGS = p.parse_args()
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = str(ARGS.threads)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from beamavc_core import Rayleigh, build_model, modal_analysis, placement_map  # noqa: E402


def main():
    rows = []
    print(f"placement map, mode 1, sigma = 5/s, BLAS threads = {ARGS.threads}, load {os.getloadavg()[0]:.2f}")
    print(f"{'N':>4} {'pairs':>6} {'workers':>7} {'seconds':>9} {'ms/pair':>8} {'feasible':>8}")
    for n in ARGS.sizes:
        modes = modal_analysis(build_model(n=n))
        for workers in (1, 2):
            times = []
            while len(times) < 3 and sum(times) < 20.0:
                t0 = time.perf_counter()
                pm = placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0, workers=workers)
                times.append(time.perf_counter() - t0)
            sec = statistics.median(times)
            row = dict(n=n, pairs=n * n, workers=workers, seconds=sec, runs=len(times),
                       feasible=int(pm.feasible.sum()))
            rows.append(row)
            print(f"{n:>4} {n * n:>6} {workers:>7} {sec:>9.3f} {1e3 * sec / (n * n):>8.3f} {row['feasible']:>8}")
    if ARGS.json:
        with open(ARGS.json, "w") as f:
            json.dump(dict(threads=ARGS.threads, rows=rows), f, indent=2)
        print(f"wrote {ARGS.json}")


if __name__ == "__main__":
    main()
