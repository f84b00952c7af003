"""A 30 fps loop's frames while a placement map computes: the map on a thread of this process (as
the heavy lane ran it before app/lane.py) or in the lane's child process (`Job.compute`).

    python benchmarks/bench_lane.py [--n 100] [--repeat 3] [--json PATH]

The loop stands in for the server's frame loop: every 1/30 s a little Python and numpy work
(`tick`), then a wait until the next frame is due (re-anchored when more than a frame late, as
`Labs._frame_loop`). Reported per way and repeat, alternating thread / lane in one run: frames
delivered over the map's wall time as a fraction of 30 fps, the 99th percentile and the worst
lateness of a frame, the map's wall time. One BLAS thread.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np

from app.scheduler import HEAVY, Scheduler
from beamavc_core import Beam, Rayleigh, build_model, modal_analysis
from beamavc_core.placement import placement_map

FRAME_S = 1 / 30


def tick(x: np.ndarray) -> float:
    """A frame's worth of the server's own work for ten laboratories (positions, messages): ~2 ms
    of Python and short numpy calls, each of which needs the GIL."""
    return sum(sum(float(v) for v in (x * (1 + k))[:300]) + float(np.linalg.norm(x)) for k in range(10))


def frames_during(run_map) -> dict:
    """Run the frame loop while run_map() computes; the frames' figures and the map's wall time."""
    stop, late, x = threading.Event(), [], np.linspace(0.0, 1.0, 600)

    def loop():
        due = time.monotonic()
        while not stop.is_set():
            late.append(max(0.0, time.monotonic() - due))
            tick(x)
            due += FRAME_S
            if time.monotonic() - due > FRAME_S:
                due = time.monotonic()
            stop.wait(max(0.0, due - time.monotonic()))
    frames = threading.Thread(target=loop)
    frames.start()
    t0 = time.monotonic()
    run_map()
    wall = time.monotonic() - t0
    stop.set()
    frames.join()
    return {"fps_fraction": round(len(late) / wall / 30, 3), "late_p99_ms": round(1e3 * np.quantile(late, 0.99), 1),
            "late_max_ms": round(1e3 * max(late), 1), "map_s": round(wall, 2)}


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args()
    modes, damping = modal_analysis(build_model(Beam(), args.n)), Rayleigh()
    kw = dict(mode=0, sigma_per_s=5.0, workers=1)
    sched = Scheduler(2, 1)
    sched.lane.start()
    q = sched.queue("bench", lambda key, exc: print(f"failed: {exc!r}", file=sys.stderr))

    def on_thread():  # the old heavy lane: the core call on a worker thread of this process
        q.submit("map", lambda job: placement_map(modes, damping, progress=job.progress, **kw), lane=HEAVY)
        q.wait_idle(600)

    def in_lane():
        q.submit("map", lambda job: job.compute(placement_map, modes, damping, progress=True, **kw), lane=HEAVY)
        q.wait_idle(600)
    in_lane()  # the child's first call imports what the map needs
    rows = []
    for k in range(args.repeat):
        for way, run_map in (("thread", on_thread), ("lane", in_lane)):
            rows.append({"way": way, "repeat": k, **frames_during(run_map)})
            print(json.dumps(rows[-1]), flush=True)
    sched.close()
    print(f"\nN = {args.n}, load average {os.getloadavg()[0]:.1f}\n| way | fps fraction (median) | late p99 ms "
          "(median) | late max ms (worst) | map s (median) |\n| --- | ---: | ---: | ---: | ---: |")
    for way in ("thread", "lane"):
        mine = [r for r in rows if r["way"] == way]
        med = lambda key: statistics.median(r[key] for r in mine)  # noqa: E731
        print(f"| {way} | {med('fps_fraction'):.3f} | {med('late_p99_ms'):.1f} | "
              f"{max(r['late_max_ms'] for r in mine):.1f} | {med('map_s'):.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"n": args.n, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
