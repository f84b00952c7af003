"""Server-side cost of a slider change (design, poles, 1 s AVC on/off traces, redraw) and of a frame.

    python benchmarks/bench_app.py [--json PATH] [--dense-too]

--dense-too: also every slider change with LAPACK only (beamavc_core.state.DENSE, the switch the
environment variable BEAMAVC_DENSE_EIG=1 sets), in the same run: old beside new.
"""

from __future__ import annotations

import argparse
import json
import socket
import statistics
import time

import viser

from app.server import Labs
from beamavc_core import state

SIZES = (10, 50, 200)
REPEATS = 5


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def slider_change_ms(lab, n: int) -> float:
    """Median time from a σ slider change to the published snapshot and a redrawn frame."""
    lab.panels.n.value = n
    lab.wait_idle(120)
    times = []
    for k in range(REPEATS):
        t0 = time.perf_counter()
        lab.panels.sigma.value = 4.0 + 0.5 * k
        lab.wait_idle(120)
        lab.draw(lab.snapshot, lab.view, time.monotonic())
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def frame_ms(lab, n: int, frames: int = 300) -> float:
    """Server CPU per frame of a live simulation (scene update + traces every third frame)."""
    lab.panels.n.value = n
    lab.wait_idle(120)
    snap, view = lab.snapshot, lab.view
    t0 = time.process_time()
    for k in range(frames):
        lab.t_s = snap.motion.end_s * k / frames
        lab.draw(snap, view, time.monotonic(), traces=k % 3 == 0)
    return 1e3 * (time.process_time() - t0) / frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", help="also write the results to this file")
    parser.add_argument("--dense-too", action="store_true", help="also measure the LAPACK-only path")
    args = parser.parse_args()
    paths = ((False, ""), (True, "_dense")) if args.dense_too else ((state.DENSE, ""),)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    labs = Labs(server, shared=True)
    lab = labs.by_client[0]
    lab.wait_idle(120)
    results = {}
    try:
        for n in SIZES:
            for dense, suffix in paths:
                state.DENSE = dense
                state.loop_eigensystem.cache_clear()
                results[f"slider_change_ms_N{n}{suffix}"] = round(slider_change_ms(lab, n), 2)
        state.DENSE = paths[0][0]
        results["frame_ms_N50"] = round(frame_ms(lab, 50), 3)
    finally:
        labs.close()
        server.stop()
    print(f"{'measurement':<28}{'value':>10}")
    for key, value in results.items():
        print(f"{key:<28}{value:>10}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
