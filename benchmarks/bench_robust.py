"""The Robust tab's two jobs, timed against the estimates `app/costs.py` shows before they run.

    python benchmarks/bench_robust.py [--n 5 10 50 100 200] [--repeat 1] [--json PATH]

"Compare controllers" (DVF and PPF gain rules, the three controllers on both plants, the PD
margins on both) at each N for the collocated tip pair, and the N × stiffness map once (its size
does not depend on N). Wall-clock median of the repeats (time.perf_counter), one BLAS thread.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from app import costs  # noqa: E402
from app.compute import compute  # noqa: E402
from app.params import Params  # noqa: E402
from app.robust import map_inputs, run_comparison  # noqa: E402
from app.lane import Lane  # noqa: E402
from app.scheduler import HEAVY, Job  # noqa: E402
from beamavc_core.judge import beam_stability_map  # noqa: E402
from bench_realbeam import median_s  # noqa: E402 (this folder is on the path when run as a script)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, nargs="+", default=[5, 10, 50, 100, 200])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", type=str, default=None)
    args = parser.parse_args()
    lane = Lane()  # the comparison's core calls run in its child, as in the server
    job = Job("bench", lambda job: None, HEAVY, None, None, lane)
    rows = []
    for n in args.n:
        snap = compute(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1))
        rows.append({"job": "compare", "n": n, "seconds": median_s(lambda: run_comparison(snap, job), args.repeat),
                     "estimate_s": costs.controllers_s(n)})
    snap = compute(Params())
    inputs = map_inputs(snap)
    rows.append({"job": "map", "n": None, "estimate_s": costs.BEAM_MAP_S, "seconds": median_s(
        lambda: beam_stability_map(snap.modes.model.beam, snap.damping, sensor_fraction=inputs["r/N"],
                                   actuator_fraction=inputs["q/N"]), args.repeat)})
    lane.close()
    print(f"load average {os.getloadavg()[0]:.1f}\n")
    print("| job | N | measured (s) | estimate (s) |\n| --- | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['job']} | {r['n'] or '1…40'} | {r['seconds']:.2f} | {r['estimate_s']:.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"load_average": os.getloadavg()[0], "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
