"""Benchmark of the placement map (every sensor/actuator pair's design and closed-loop poles).

    python benchmarks/bench_sweep.py [--sizes 10 20 50 100] [--json PATH] [--threads K]
                                     [--baseline REV | --no-baseline]

Mode 1, σ = 5/s, Rayleigh damping; workers = 1 and 2, after one untimed map. Wall-clock and CPU
(all threads) medians of the repeats, and the dense LAPACK solves (`secular.FALLBACKS`) per map. On a loaded machine
compare the CPU columns. --threads K sets the BLAS threads before numpy
is imported (default 1: faster here). Each size is also measured, right after, for the core of
git revision REV (default: the merge base with main) in a subprocess, so old and new share the
machine's load; the last columns are old / new.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50, 100])
p.add_argument("--json", metavar="PATH")
p.add_argument("--threads", type=int, default=1)
p.add_argument("--baseline", help="git revision to compare with (default: merge base with main)")
p.add_argument("--no-baseline", action="store_true", help="skip the comparison")
ARGS = p.parse_args()
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = str(ARGS.threads)
ROOT = Path(__file__).resolve().parent.parent
sys.path.append(str(ROOT))  # after PYTHONPATH: a baseline tree given there wins

from beamavc_core import Rayleigh, build_model, modal_analysis, placement_map, secular  # noqa: E402


def measure(n: int) -> list[dict]:
    modes = modal_analysis(build_model(n=n))
    # untimed: the first map in a process pays one-time costs (scipy.optimize's import, ~0.5 s here,
    # for secular.pair_conjugates; the solvers' buffers): in a median of 3 they showed at N = 50
    placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0, workers=1)
    rows = []
    for workers in (1, 2):
        times, cpu, before = [], [], secular.FALLBACKS
        while len(times) < 3 and sum(times) < 20.0:
            t0, c0 = time.perf_counter(), time.process_time()
            pm = placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0, workers=workers)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        rows.append(dict(n=n, pairs=n * n, workers=workers, seconds=statistics.median(times), runs=len(times),
                         cpu_seconds=statistics.median(cpu), feasible=int(pm.feasible.sum()),
                         dense_per_map=(secular.FALLBACKS - before) / len(times)))
    return rows


def baseline(rev: str, n: int) -> list[dict]:
    """The rows of size n for the core of git revision `rev` (exported to a temporary tree)."""
    with tempfile.TemporaryDirectory(prefix="beamavc-baseline-") as tmp:
        archive = subprocess.run(["git", "archive", rev, "beamavc_core"], cwd=ROOT, check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        out = Path(tmp) / "rows.json"
        env = dict(os.environ, PYTHONPATH=tmp)
        subprocess.run([sys.executable, __file__, "--no-baseline", "--sizes", str(n), "--threads", str(ARGS.threads),
                        "--json", str(out)], cwd=tmp, env=env, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())["rows"]


def main():
    rev = None
    if not ARGS.no_baseline:
        rev = ARGS.baseline or subprocess.run(["git", "merge-base", "HEAD", "main"], cwd=ROOT, check=True,
                                              capture_output=True, text=True).stdout.strip()
    rows, old_rows = [], []
    print(f"placement map, mode 1, sigma = 5/s, BLAS threads = {ARGS.threads}, load {os.getloadavg()[0]:.2f}"
          + (f", baseline {rev[:12]}" if rev else ""))
    print(f"{'N':>4} {'pairs':>6} {'workers':>7} {'seconds':>9} {'cpu s':>8} {'feasible':>8} {'dense':>6}"
          + (f" {'old s':>9} {'old cpu':>8} {'old dense':>9} {'old/new':>8} {'cpu old/new':>11}" if rev else ""))
    for n in ARGS.sizes:
        new = measure(n)
        old = baseline(rev, n) if rev else [None] * len(new)
        for row, before in zip(new, old):
            line = (f"{n:>4} {n * n:>6} {row['workers']:>7} {row['seconds']:>9.3f} "
                    f"{row['cpu_seconds']:>8.3f} {row['feasible']:>8} {row['dense_per_map']:>6.0f}")
            if before is not None:
                row["baseline_seconds"], row["baseline_cpu_seconds"] = before["seconds"], before["cpu_seconds"]
                line += (f" {before['seconds']:>9.3f} {before['cpu_seconds']:>8.3f} {before['dense_per_map']:>9.0f}"
                         f" {before['seconds'] / row['seconds']:>8.2f}"
                         f" {before['cpu_seconds'] / row['cpu_seconds']:>11.2f}")
                old_rows.append(before)
            rows.append(row)
            print(line, flush=True)
    if ARGS.json:
        with open(ARGS.json, "w") as f:
            json.dump(dict(threads=ARGS.threads, load=os.getloadavg()[0], baseline=rev, rows=rows), f, indent=2)
        print(f"wrote {ARGS.json}")


if __name__ == "__main__":
    main()
