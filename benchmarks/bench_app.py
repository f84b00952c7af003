"""Server-side cost of a slider change (design, poles, 1 s AVC on/off traces, redraw) and of a frame.

    python benchmarks/bench_app.py [--json PATH] [--dense-too] [--kinds] [--baseline REV | --no-baseline]
                                   [--frames-only]

The switch rows (N = 50, collocated at the tip): the plant (model ↔ real beam) and the controller
(PD ↔ DVF, PD ↔ PPF, their gains by the rule once computed) switched in the Real beam tab, each
after a fresh σ (so no loop is cached), until the published snapshot, the tab's table and
critical delay, and a redrawn frame; beside them, in the same state and run, a σ slider change
(the budget) and the first use of a rule (its gain not yet cached).

slider_delay: a σ change with a loop delay of 1 ms at N = 10 (the Real beam tab's delayed loop).
--kinds: also one slider of each other kind (r, q, damping α, duration, N) at each N, and σ with
the Control tab (its pole map and decay chart) shown; the other rows have the Beam tab shown.
--dense-too: also every slider change with LAPACK only (beamavc_core.state.DENSE, the switch the
environment variable BEAMAVC_DENSE_EIG=1 sets), in the same run: old beside new.
Every row is measured for this tree and, in a subprocess in the same run, for the app of git
revision REV (default: the merge base with main), so old and new share the machine's load; the
last column is old / new for the slider rows.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import msgspec
import viser
import zstandard

from app.params import Params
from app.server import Labs
from beamavc_core import state

ROOT = Path(__file__).resolve().parent.parent

SIZES = (10, 50, 200)
TRACE_EVERY = 8  # frames per trace/caption update: 30 fps / 4 Hz
REPEATS = 9


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


KINDS = {  # --kinds: (Panels input, its k-th value at N = n): each change a value not met before at this N
    "sigma_control_tab": ("sigma", lambda n, k: 4.25 + 0.5 * k),  # σ with the pole map shown
    "r": ("sensor", lambda n, k: max(n - 1 - k, 1)),
    "q": ("actuator", lambda n, k: max(n - 1 - k, 1)),
    "damping": ("alpha", lambda n, k: 0.1 + 0.01 * k + 0.001 * n),
    "duration": ("duration", lambda n, k: round(1.1 + 0.1 * k, 1)),
    "N": ("n", lambda n, k: n - 1 - k),
}


def slider_change_ms(lab, n: int, change=None) -> tuple[float, float]:
    """Medians of the wall time from a σ slider change (or a KINDS `change`) to the published
    snapshot and a redrawn frame, and of the process's CPU time (all threads) meanwhile: steadier
    on a loaded machine."""
    lab.panels.n.value = n
    lab.wait_idle(120)
    times, cpu = [], []
    for k in range(REPEATS):
        t0, c0 = time.perf_counter(), time.process_time()
        if change is None:
            lab.panels.sigma.value = 4.0 + 0.5 * k
        else:
            getattr(lab.panels, change[0]).value = change[1](n, k)
        lab.wait_idle(120)
        lab.draw(lab.snapshot, lab.view, time.monotonic())
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    if change is not None:
        lab.apply(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1))
        lab.wait_idle(120)
    return 1e3 * statistics.median(times), 1e3 * statistics.median(cpu)


def delayed_change_ms(lab, n: int = 10) -> tuple[float, float]:
    """A σ slider change with a loop delay of 1 ms (Real beam tab): the delayed design, poles and
    traces (the tab's own analysis job not included: it runs on the heavy lane)."""
    lab.apply(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1, delay_s=1e-3))
    lab.wait_idle(120)
    out = slider_change_ms(lab, n)
    lab.apply(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1))
    lab.wait_idle(120)
    return out


def timed_ms(lab, change) -> float:
    """Time from change() to the published snapshot, every job it started, and a redrawn frame."""
    t0 = time.perf_counter()
    change()
    lab.wait_idle(120)
    lab.draw(lab.snapshot, lab.view, time.monotonic())
    return 1e3 * (time.perf_counter() - t0)


def switch_costs(lab, n: int = 50) -> dict:
    """The Real beam tab's switches beside a σ slider change, in one state (collocated tip)."""
    from app.judged import rule_gain
    from app.params import CONTROLLER_NAMES, Params

    real = lab.panels.real
    lab.apply(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1), tab="Real beam")
    lab.wait_idle(120)
    beam = "The real beam (FE Euler–Bernoulli)"
    plants, model = (beam, "The design model (N elements)"), "The design model (N elements)"
    out = {f"switch_sigma_ms_N{n}": [timed_ms(lab, lambda k=k: setattr(lab.panels.sigma, "value", 4.0 + 0.5 * k))
                                     for k in range(REPEATS)]}
    for key, handle, values in (("plant", real.plant, plants),
                                ("controller_dvf", real.controller, (CONTROLLER_NAMES["dvf"], CONTROLLER_NAMES["pd"])),
                                ("controller_ppf", real.controller, (CONTROLLER_NAMES["ppf"], CONTROLLER_NAMES["pd"]))):
        timed_ms(lab, lambda: setattr(handle, "value", values[0]))  # warm: plant built, rule gain cached
        timed_ms(lab, lambda: setattr(handle, "value", values[1]))
        times = []
        for k in range(2 * REPEATS):  # a fresh σ first (untimed): the switch meets no cached loop
            lab.panels.sigma.value = 6.0 + 0.25 * k + (0.1 if key == "plant" else 0.0)
            lab.wait_idle(120)
            times.append(timed_ms(lab, lambda v=values[k % 2]: setattr(handle, "value", v)))
        out[f"switch_{key}_ms_N{n}"] = times
    real.plant.value = model
    lab.wait_idle(120)
    rule_gain.cache_clear()
    out[f"switch_dvf_rule_first_ms_N{n}"] = [timed_ms(lab, lambda: setattr(real.controller, "value",
                                                                          CONTROLLER_NAMES["dvf"]))]
    real.controller.value = CONTROLLER_NAMES["pd"]
    lab.wait_idle(120)
    return {k: round(statistics.median(v), 2) for k, v in out.items()}


def frame_costs(server, lab, n: int, frames: int = 600) -> dict:
    """CPU of the frame thread per frame of a live simulation (scene update; traces and captions
    every 8th frame, as the app's 4 Hz at 30 fps): drawing (poses, messages queued) and the wire
    encoding viser's producer does per browser (as_serializable_dict, msgpack, zstd; not the
    websocket send and the event loop's wake-up, see bench_load.py --profile-frame)."""
    lab.panels.n.value = n
    lab.wait_idle(120)
    snap, view = lab.snapshot, lab.view
    ws = server._websock_server
    queued = []
    push = ws.queue_message
    ws.queue_message = lambda m: (queued.append(m), push(m))
    zstd = zstandard.ZstdCompressor(level=1)
    draw_s = encode_s = 0.0
    size = messages = 0
    try:
        for k in range(frames):
            lab.t_s = snap.motion.end_s * k / frames
            queued.clear()
            t0 = time.thread_time()
            lab.draw(snap, view, time.monotonic(), traces=k % TRACE_EVERY == 0)
            t1 = time.thread_time()
            buffers: list = []
            messages_out = tuple(m.as_serializable_dict(buffers) for m in queued)
            inner = msgspec.msgpack.encode({"messages": messages_out, "timestampSec": 0.0,
                                            "binaryBufferLengths": tuple(b.nbytes for b in buffers)})
            size += len(zstd.compress(inner)) + sum(b.nbytes for b in buffers)
            encode_s += time.thread_time() - t1
            draw_s += t1 - t0
            messages += len(queued)
    finally:
        ws.queue_message = push
    return {f"frame_draw_ms_N{n}": round(1e3 * draw_s / frames, 3),
            f"frame_encode_ms_N{n}": round(1e3 * encode_s / frames, 3),
            f"frame_messages_N{n}": round(messages / frames, 2),
            f"frame_bytes_N{n}": round(size / frames)}


def baseline(rev: str, frames_only: bool, kinds: bool) -> dict:
    """The rows for the app and core of git revision `rev` (exported to a temporary tree)."""
    with tempfile.TemporaryDirectory(prefix="beamavc-baseline-") as tmp:
        archive = subprocess.run(["git", "archive", rev, "app", "beamavc_core"], cwd=ROOT, check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        out = Path(tmp) / "rows.json"
        env = dict(os.environ, PYTHONPATH=tmp)
        only = (["--frames-only"] if frames_only else []) + (["--kinds"] if kinds else [])
        subprocess.run([sys.executable, __file__, *only, "--no-baseline", "--json", str(out)],
                       cwd=tmp, env=env, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", help="also write the results to this file")
    parser.add_argument("--dense-too", action="store_true", help="also measure the LAPACK-only path")
    parser.add_argument("--baseline", help="git revision to compare the frame rows with (default: merge base "
                                           "with main)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the comparison")
    parser.add_argument("--frames-only", action="store_true", help="only the frame rows")
    parser.add_argument("--kinds", action="store_true", help="also r, q, damping, duration and N slider rows")
    args = parser.parse_args()
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    labs = Labs(server, shared=True)
    lab = labs.by_client[0]
    lab.wait_idle(120)
    results = {}
    try:
        if not args.frames_only:
            paths = ((False, ""), (True, "_dense")) if args.dense_too else ((state.DENSE, ""),)
            for n in SIZES:
                for dense, suffix in paths:
                    state.DENSE = dense
                    state.loop_eigensystem.cache_clear()
                    wall, cpu = slider_change_ms(lab, n)
                    results[f"slider_change_ms_N{n}{suffix}"] = round(wall, 2)
                    results[f"slider_change_cpu_ms_N{n}{suffix}"] = round(cpu, 2)
            state.DENSE = paths[0][0]
            for kind, change in KINDS.items() if args.kinds else ():
                for n in SIZES:
                    lab.set_tab("Control" if kind == "sigma_control_tab" else "Beam")
                    wall, cpu = slider_change_ms(lab, n, change)
                    results[f"slider_{kind}_ms_N{n}"] = round(wall, 2)
                    results[f"slider_{kind}_cpu_ms_N{n}"] = round(cpu, 2)
            lab.set_tab("Beam")
            params_module = importlib.import_module("app.params")
            if hasattr(params_module, "CONTROLLER_NAMES"):  # a baseline before the Real beam tab has none
                wall, cpu = delayed_change_ms(lab)
                results["slider_delay_ms_N10"], results["slider_delay_cpu_ms_N10"] = round(wall, 2), round(cpu, 2)
                results.update(switch_costs(lab))
        for n in (10, 50):
            results.update(frame_costs(server, lab, n))
    finally:
        labs.close()
        server.stop()
    old = {}
    if not args.no_baseline:
        rev = args.baseline or subprocess.run(["git", "merge-base", "HEAD", "main"], cwd=ROOT, check=True,
                                              capture_output=True, text=True).stdout.strip()
        old = baseline(rev, args.frames_only, args.kinds)
        results["baseline_rev"] = rev[:12]
        results.update({f"baseline_{k}": v for k, v in old.items()})
    print(f"load {os.getloadavg()[0]:.2f}")
    print(f"{'measurement':<40}{'value':>10}{'baseline':>10}{'old/new':>9}")
    for key, value in results.items():
        if not key.startswith("baseline_"):
            ratio = f"{old[key] / value:.2f}" if key.startswith("slider") and key in old and value else ""
            print(f"{key:<40}{value:>10}{old.get(key, ''):>10}{ratio:>9}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
