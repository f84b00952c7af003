"""Server-side cost of a slider change (design, poles, 1 s AVC on/off traces, redraw) and of a frame.

    python benchmarks/bench_app.py [--json PATH] [--dense-too] [--kinds] [--baseline REV | --no-baseline]
                                   [--frames-only] [--rounds K] [--cpus LIST] [--callgrind [--changes M]]

The switch rows (N = 50, collocated at the tip): the plant (model ↔ real beam) and the controller
(PD ↔ DVF, PD ↔ PPF, their gains by the rule once computed) switched in the Real beam tab, each
after a fresh σ (so no loop is cached), until the published snapshot, the tab's table and
critical delay, and a redrawn frame; beside them, in the same state and run, a σ slider change
(the budget) and the first use of a rule (its gain not yet cached).

slider_delay: a σ change with a loop delay of 1 ms at N = 10 (the Real beam tab's delayed loop).
--kinds: also one slider of each other kind (r, q, damping α, duration, N) at each N, and σ with
the Control tab (its pole map, decay chart and pole table) shown; the other rows have the Beam tab shown.
--dense-too: also every slider change with LAPACK only (beamavc_core.state.DENSE, the switch the
environment variable BEAMAVC_DENSE_EIG=1 sets), in the same run: old beside new.

Old beside new: this tree's app and the app of git revision REV (default: the merge base with
main) each run in a subprocess (`--serve`, alike but for the tree they import; the parent only
asks and collects), both alive throughout, both with PYTHONHASHSEED=0 (and with --cpus pinned to
the same CPUs), both on the allocator `python -m app` runs on: glibc's malloc with the app's settings
(`app.server.tune_malloc`; until 2026-12-22 the bench ran on Python's allocator and glibc's defaults,
which hid the page faults of the app's 256 KB mmap threshold: 19 vs 36 ms per N = 200 change).
Every row (REPEATS changes at one N, well under a second) is measured by both in
turn (who goes first alternates), so both meet the same load; the rows go round K times
(--rounds, default 5) after one unreported warm-up round. A row's value is the median over the
rounds of each round's median of its changes; `spread_ROW` is [min, max] over the rounds
(`baseline_…` the same for the old app); `ratio_ROW` is the median of the K paired ratios
old / new (the two measurements taken one after the other) and `ratio_spread_ROW` their
[min, max]: a ratio is trustworthy when its spread is narrow and excludes 1. `--baseline HEAD`
(this tree against its last commit) shows what equal code gives: quiet, --cpus 0, 5 rounds, two
runs (2026-12-22), the CPU ratios at N = 10, 50, 200 were 0.99, 1.01, 0.89 and 1.02, 1.00, 0.95 —
at N = 200 a side's own bias, its heap's layout: the baseline side's 0 and 765 page faults per change,
this side's 943 and 1 097 (until 2026-12-22 the pinning missed threads; the ratios at load 13 were
1.00, 1.00, 1.11 with --cpus 0, 0.86, 0.89, 1.06 without). The `_cpu_` rows (CPU time of the whole
process, all threads) are steadier than wall time on a loaded machine; the `_faults_` rows (minor
page faults per change: memory the allocator gave back to the OS and touched afresh) do not depend
on the load at all (b0899b0, with glibc's mmap threshold at 256 KB: ~9 300 per change at N = 200,
against 1 600–2 900 at 4 MB and 0–1 100 with the trim threshold at 8 MB). The frame loop is stopped
while measuring: the bench draws the frame after each change itself (the loop drew it a second time,
in its own thread, at a random phase). The frame rows (CPU of the frame thread) are measured once.

--callgrind: instead, the σ slider change counted in CPU instructions (valgrind's callgrind, all
threads, insensitive to load; ~15 min): each app (this tree, the baseline) under callgrind at
once, M changes (default 5) at each N and tab after warm-up ones, counted from a zeroed count to
a dump with Python's collector paused (a full collection landing among a few changes is noise;
the client requests come from a small helper library compiled with gcc and valgrind's headers);
rows `slider_change_minstr_N{n}` (Beam tab) and `slider_sigma_control_tab_minstr_N{n}` (10⁶
instructions per change) and their ratio old / new.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib
import json
import os
import resource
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
import app.server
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


def minor_faults() -> int:
    """This process's minor page faults so far (pages touched afresh, all threads)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def slider_change_ms(lab, n: int, change=None) -> tuple[float, float, float]:
    """Medians of the wall time from a σ slider change (or a KINDS `change`) to the published
    snapshot and a redrawn frame, of the process's CPU time (all threads) meanwhile: steadier
    on a loaded machine, and of its minor page faults meanwhile (memory the allocator had handed
    back to the OS, touched afresh): whatever the load."""
    lab.panels.n.value = n
    lab.wait_idle(120)
    times, cpu, faults = [], [], []
    for k in range(REPEATS):
        t0, c0, f0 = time.perf_counter(), time.process_time(), minor_faults()
        if change is None:
            lab.panels.sigma.value = 4.0 + 0.5 * k
        else:
            getattr(lab.panels, change[0]).value = change[1](n, k)
        lab.wait_idle(120)
        lab.draw(lab.snapshot, lab.view, time.monotonic())
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        faults.append(minor_faults() - f0)
    if change is not None:
        lab.apply(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1))
        lab.wait_idle(120)
    return 1e3 * statistics.median(times), 1e3 * statistics.median(cpu), statistics.median(faults)


def delayed_change_ms(lab, n: int = 10) -> tuple[float, float, float]:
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


def row_specs(kinds: bool, dense_too: bool) -> list[str]:
    """The rows of one round, in order: sigma:N[:dense], kind:KIND:N, delay, switch."""
    specs = [f"sigma:{n}{suffix}" for n in SIZES for suffix in (("", ":dense") if dense_too else ("",))]
    specs += [f"kind:{kind}:{n}" for kind in (KINDS if kinds else ()) for n in SIZES]
    return specs + ["delay", "switch"]


def run_row(lab, spec: str) -> dict:
    """One row (ms, each a median of its changes); {} for a row the app predates."""
    what, *rest = spec.split(":")
    lab.set_tab("Control" if rest[:1] == ["sigma_control_tab"] else "Beam")
    if what == "sigma":
        n, dense = int(rest[0]), rest[1:] == ["dense"]
        state.DENSE, default = dense, state.DENSE
        state.loop_eigensystem.cache_clear()
        try:
            wall, cpu, faults = slider_change_ms(lab, n)
        finally:
            state.DENSE = default
        suffix = "_dense" if dense else ""
        return {f"slider_change_ms_N{n}{suffix}": round(wall, 2), f"slider_change_cpu_ms_N{n}{suffix}": round(cpu, 2),
                f"slider_change_faults_N{n}{suffix}": faults}
    if what == "kind":
        kind, n = rest[0], int(rest[1])
        wall, cpu, _ = slider_change_ms(lab, n, KINDS[kind])
        return {f"slider_{kind}_ms_N{n}": round(wall, 2), f"slider_{kind}_cpu_ms_N{n}": round(cpu, 2)}
    if not hasattr(importlib.import_module("app.params"), "CONTROLLER_NAMES"):  # before the Real beam tab
        return {}
    if what == "delay":
        wall, cpu, _ = delayed_change_ms(lab)
        return {"slider_delay_ms_N10": round(wall, 2), "slider_delay_cpu_ms_N10": round(cpu, 2)}
    if what == "switch":
        return switch_costs(lab)
    raise ValueError(f"unknown row {spec!r}")


APP_LIKE = {"PYTHONHASHSEED": "0", "PYTHONMALLOC": "malloc",  # each side's environment: `python -m app`
            **dict.fromkeys(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), "1")}
# runs on glibc's malloc (app.__main__.use_glibc_allocator) with its settings (`tune_malloc`, in Bench)
# and one BLAS thread (app.__main__; until 2026-12-22 the bench's sides ran OpenBLAS's default two)


class Bench:
    """This process's server and shared laboratory; the frame loop stopped (the bench draws)."""

    def __enter__(self) -> Bench:
        tune = getattr(app.server, "tune_malloc", None)  # the allocator as `python -m app` sets it (trees that do)
        if tune is not None:
            tune()
        self.server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
        self.labs = Labs(self.server, shared=True)
        self.lab = self.labs.by_client[0]
        self.lab.wait_idle(120)
        stop, frames = getattr(self.labs, "_stop", None), getattr(self.labs, "_frames", None)
        if stop is not None and frames is not None:
            stop.set()
            frames.join(10)
        return self

    def __exit__(self, *exc) -> None:
        self.labs.close()
        self.server.stop()

    def run(self, what: str) -> dict:
        """`frames` (the frame rows) or one row of `row_specs`."""
        if what == "frames":
            return {k: v for n in (10, 50) for k, v in frame_costs(self.server, self.lab, n).items()}
        return run_row(self.lab, what)


def exported(rev: str, tmp: str) -> dict:
    """The app and core of git revision `rev` exported into `tmp`; the environment that imports them."""
    archive = subprocess.run(["git", "archive", rev, "app", "beamavc_core"], cwd=ROOT, check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
    return dict(os.environ, PYTHONPATH=tmp)


class Served:
    """One side in a subprocess (`--serve`) importing the app from `tree` (the environment `env`),
    measuring when asked (`run`). Both sides are such subprocesses: neither is the parent."""

    def __init__(self, name: str, tree: str, env: dict, cpus: str | None = None):
        self.name = name
        pin = ["--cpus", cpus] if cpus else []
        self._proc = subprocess.Popen([sys.executable, __file__, "--serve", *pin], cwd=tree, env=env,
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self._read()  # ready

    def run(self, what: str) -> dict:
        self._proc.stdin.write(what + "\n")
        self._proc.stdin.flush()
        return self._read()

    def _read(self) -> dict:
        line = self._proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the {self.name} side stopped (exit code {self._proc.wait()})")
        return json.loads(line)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._proc.stdin.write("quit\n")
            self._proc.stdin.close()
        self._proc.wait(60)


def serve(args) -> None:
    """--serve (one side): a command a line on stdin (a row, frames, quit), a JSON line back."""
    if args.cpus:  # every thread: those started by the imports too (0 would pin this one only)
        for task in os.listdir("/proc/self/task"):
            os.sched_setaffinity(int(task), {int(c) for c in args.cpus.split(",")})
    channel = os.fdopen(os.dup(1), "w")
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)  # viser's banner and any print: not on the channel
    with Bench() as bench:
        print("{}", file=channel, flush=True)
        for line in sys.stdin:
            if line.strip() == "quit":
                break
            print(json.dumps(bench.run(line.strip())), file=channel, flush=True)


def spread(values: list[float], digits: int = 2) -> list[float]:
    return [round(min(values), digits), round(max(values), digits)]


def summary(rounds: list[dict]) -> dict:
    """Each row's median over the rounds, and `spread_ROW`: [min, max] of the rounds."""
    out = {}
    for key in rounds[0]:
        values = [r[key] for r in rounds]
        out[key] = round(statistics.median(values), 2)
        out[f"spread_{key}"] = spread(values)
    return out


def ratios(old: list[dict], new: list[dict]) -> dict:
    """`ratio_ROW`: the median of the paired rounds' old / new, `ratio_spread_ROW` their [min, max]."""
    out = {}
    for key in new[0]:
        pairs = [o[key] / n[key] for o, n in zip(old, new) if key in o and n[key]]
        if pairs:
            out[f"ratio_{key}"] = round(statistics.median(pairs), 3)
            out[f"ratio_spread_{key}"] = spread(pairs, 3)
    return out


def interleaved(args) -> dict:
    """The rows of this tree and (unless --no-baseline) of the baseline: row by row, taking turns."""
    rev = None if args.no_baseline else args.baseline or subprocess.run(
        ["git", "merge-base", "HEAD", "main"], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()
    specs = [] if args.frames_only else row_specs(args.kinds, args.dense_too)
    with tempfile.TemporaryDirectory(prefix="beamavc-baseline-") as tmp, contextlib.ExitStack() as stack:
        same = APP_LIKE  # the same dict and set orders on both sides, glibc's malloc as the app
        sides = [Served("new", str(ROOT), dict(os.environ, PYTHONPATH=str(ROOT), **same), args.cpus)]
        if rev:
            sides.append(Served("old", tmp, {**exported(rev, tmp), **same}, args.cpus))
        for side in sides:
            stack.callback(side.close)
        rounds = {side.name: [{} for _ in range(args.rounds)] for side in sides}
        turn = 0
        for r in range(-1, args.rounds):  # round −1: warm-up, not kept
            for spec in specs:
                turn += 1
                for side in sides if turn % 2 else sides[::-1]:  # who goes first alternates
                    rows = side.run(spec)
                    if r >= 0:
                        rounds[side.name][r].update(rows)
        frames = {side.name: side.run("frames") for side in sides}
    results = {**(summary(rounds["new"]) if specs else {}), **frames["new"]}
    if rev:
        results["baseline_rev"] = rev[:12]
        base = {**(summary(rounds["old"]) if specs and rounds["old"][0] else {}), **frames["old"]}
        results.update({f"baseline_{k}": v for k, v in base.items()})
        if specs:
            results.update(ratios(rounds["old"], rounds["new"]))
        results["rounds"] = args.rounds
    return results


CALLGRIND_HELPER = """#include <valgrind/callgrind.h>
void bench_start(void) { CALLGRIND_START_INSTRUMENTATION; }
void bench_zero(void) { CALLGRIND_ZERO_STATS; }
void bench_dump(const char *name) { CALLGRIND_DUMP_STATS_AT(name); }
"""
WARM_CHANGES = 2  # σ changes at each N before the counted ones


CALLGRIND_TABS = {"Beam": "slider_change", "Control": "slider_sigma_control_tab"}  # tab shown: its row


def counted_changes(helper: str, changes: int) -> None:
    """--callgrind-child (under callgrind): at each N and with each of CALLGRIND_TABS shown,
    WARM_CHANGES σ changes, then `changes` of them between a zeroed count and a dump named TAB:N."""
    import ctypes

    lib = ctypes.CDLL(helper)
    with Bench() as bench:
        lab = bench.lab
        lib.bench_start()
        for n in SIZES:
            lab.panels.n.value = n
            lab.wait_idle(600)
            for j, tab in enumerate(CALLGRIND_TABS):
                lab.set_tab(tab)
                lab.wait_idle(600)
                for k in range(WARM_CHANGES + changes):
                    if k == WARM_CHANGES:  # a full collection landing among a few changes is noise
                        gc.collect()
                        gc.disable()
                        lib.bench_zero()
                    lab.panels.sigma.value = 4.0 + 0.5 * k + 0.25 * j
                    lab.wait_idle(600)
                    lab.draw(lab.snapshot, lab.view, time.monotonic())
                lib.bench_dump(f"{tab}:N{n}".encode())
                gc.enable()


def dumped_instructions(directory: Path, prefix: str) -> dict:
    """{(tab, N): instructions} of the dumps callgrind wrote for one side (`desc: Trigger` names them)."""
    counts = {}
    for path in directory.glob(f"{prefix}.*"):
        lines = path.read_text(errors="replace").splitlines()
        trigger = next((line for line in lines if line.startswith("desc: Trigger: Client Request: ")), None)
        # totals: the count since the zeroing (every thread); summary: since instrumentation began
        total = next((line for line in lines if line.startswith("totals:")), None)
        if trigger is not None and total is not None:
            tab, n = trigger.rsplit(" ", 1)[1].split(":N")
            counts[tab, int(n)] = int(total.split()[1])
    return counts


def callgrind(args) -> dict:
    """--callgrind: this tree and the baseline, each under callgrind at once (counts ignore load)."""
    rev = None if args.no_baseline else args.baseline or subprocess.run(
        ["git", "merge-base", "HEAD", "main"], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="beamavc-callgrind-") as tmp:
        out = Path(tmp)
        helper = out / "helper.so"
        (out / "helper.c").write_text(CALLGRIND_HELPER)
        subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-o", str(helper), str(out / "helper.c")], check=True)
        same = APP_LIKE
        sides = {"new": (dict(os.environ, PYTHONPATH=str(ROOT), **same), str(ROOT))}
        if rev:
            (out / "old").mkdir()
            sides["old"] = ({**exported(rev, str(out / "old")), **same}, str(out / "old"))
        procs = {}
        for name, (env, cwd) in sides.items():
            with open(out / f"{name}.log", "w") as log:
                procs[name] = subprocess.Popen(
                    ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}/{name}.%p",
                     sys.executable, __file__, "--callgrind-child", str(helper), "--changes", str(args.changes)],
                    cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=log)
        for name, proc in procs.items():
            if proc.wait() != 0:
                tail = (out / f"{name}.log").read_text(errors="replace")[-2000:]
                raise RuntimeError(f"the {name} side under callgrind failed (exit code {proc.returncode}):\n{tail}")
        counts = {name: dumped_instructions(out, name) for name in sides}
    results = {}
    for (tab, n), row in ((key, f"{CALLGRIND_TABS[key[0]]}_minstr_N{key[1]}") for key in sorted(counts["new"])):
        results[row] = round(counts["new"][tab, n] / args.changes / 1e6, 2)
        if rev:
            results[f"baseline_{row}"] = round(counts["old"][tab, n] / args.changes / 1e6, 2)
            results[f"ratio_{row}"] = round(counts["old"][tab, n] / counts["new"][tab, n], 3)
    if rev:
        results["baseline_rev"] = rev[:12]
    results["changes"] = args.changes
    return results


def print_table(results: dict) -> None:
    print(f"load {os.getloadavg()[0]:.2f}")
    print(f"{'measurement':<36}{'value':>9}{'spread':>16}{'baseline':>10}{'spread':>16}{'old/new':>9}"
          f"{'spread':>14}")
    show = lambda v: "" if v is None else f"{v[0]}–{v[1]}" if isinstance(v, list) else v  # noqa: E731
    for key, value in results.items():
        if key.startswith(("baseline_", "spread_", "ratio_")) or key in ("rounds", "changes"):
            continue
        print(f"{key:<36}{show(value):>9}{show(results.get(f'spread_{key}')):>16}"
              f"{show(results.get(f'baseline_{key}')):>10}{show(results.get(f'baseline_spread_{key}')):>16}"
              f"{show(results.get(f'ratio_{key}')):>9}{show(results.get(f'ratio_spread_{key}')):>14}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="also write the results to this file")
    parser.add_argument("--dense-too", action="store_true", help="also measure the LAPACK-only path")
    parser.add_argument("--baseline", help="git revision to compare with (default: merge base with main)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the comparison")
    parser.add_argument("--frames-only", action="store_true", help="only the frame rows")
    parser.add_argument("--kinds", action="store_true", help="also r, q, damping, duration and N slider rows")
    parser.add_argument("--rounds", type=int, default=5, help="measurement rounds of each side (default 5)")
    parser.add_argument("--callgrind", action="store_true", help="σ changes in CPU instructions (valgrind)")
    parser.add_argument("--changes", type=int, default=5, help="--callgrind: σ changes counted per N (default 5)")
    parser.add_argument("--cpus", help="pin both sides to these CPUs (e.g. 0 or 0,1): the same cores' load")
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--callgrind-child", metavar="HELPER", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rounds < 1 or args.changes < 1:
        parser.error(f"--rounds {args.rounds} and --changes {args.changes} must be ≥ 1")
    if args.serve:
        serve(args)
        return
    if args.callgrind_child:
        counted_changes(args.callgrind_child, args.changes)
        return
    results = callgrind(args) if args.callgrind else interleaved(args)
    print_table(results)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
