"""Classroom load: K simulated browsers (websocket clients on 127.0.0.1) against `python -m app`.

    python benchmarks/bench_load.py [--clients 1,10,30] [--seconds 20] [--json PATH]
    python benchmarks/bench_load.py --churn 1000 [--parallel 5]
    python benchmarks/bench_load.py --soak 120 [--soak-clients 4]
    python benchmarks/bench_load.py --adversary maps,flood [--seconds 20] [--compare /tmp/old-tree]
    python benchmarks/bench_load.py --probe-memory [--probe-browsers 30] [--seconds 30] [--compare …]
    python benchmarks/bench_load.py --profile-frame [--clients 30] [--seconds 10]

Adversary: 10 watching browsers (N = 50, playing, a σ change every ~0.5 s whose recomputation
latency is timed until their design readout shows it) beside one browser doing one row of
issue 14's table, in a process of its own; --compare runs the same against another source tree
first (old vs new). server_cores: the server's CPU during the measurement; fps_of_baseline (with
`none` among the kinds): the watchers' median fps over the same server's baseline in this run.
The server's CPU and RSS (here and in --probe-memory) include its child processes (the heavy lane's).

Load: each client gets its own laboratory, sets N = 50, Duration = 5 s and playback speed 10^-2
(one play lasts 500 s of wall time, longer than any measurement), presses Play, and counts the
beam frames it receives (SceneNodeUpdateMessage of /beams/elements with batched_positions).
Reported per K: server CPU (from /proc/<pid>/stat) per delivered frame and in cores, frames per
client per second (min/median), fraction of the app's 30 fps target, worst inter-frame gap, bytes
per client per second. Everything is bounded: --seconds per K and --timeout overall.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from viser_client import (ACTUATOR, DURATION, FRAME_NODE, LAST, N_LABEL, PLAY, SENSOR, SIGMA,  # noqa: E402
                          SPEED, ViserClient)

ROOT = Path(__file__).resolve().parent.parent
TARGET_FPS = 30.0
CLK_TCK = os.sysconf("SC_CLK_TCK")
MAX_CLIENTS = 64
SIM_S = 1.0  # the memory probe's simulated time: its simulation CSV fits the app's download limit


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """`python -m app` in a subprocess with OPENBLAS_NUM_THREADS=1; stderr kept in a file."""

    def __init__(self, shared: bool = False, args: tuple[str, ...] = (), root: str | Path = ROOT):
        self.port = free_port()
        self.err_path = Path(tempfile.mkstemp(prefix="beamavc-server-", suffix=".err")[1])
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1", PYTHONFAULTHANDLER="1")
        cmd = [sys.executable, "-m", "app", "--host", "127.0.0.1", "--port", str(self.port)]
        if shared:
            cmd.append("--shared")
        cmd.extend(args)
        self._err = open(self.err_path, "w")
        self.proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.PIPE, stderr=self._err, text=True)
        seen, self.stdout_tail = "", ""
        for _ in range(60):  # viser's banner comes first; our "open http://…" line ends the start-up
            line = self.proc.stdout.readline()
            seen += line
            if "open http" in line or not line:
                break
        if "open http" not in line:
            self.close()
            raise RuntimeError(f"server did not start: {seen!r} {self.stderr()[-2000:]}")
        # keep draining stdout so the pipe can never fill up; the drain closes it at EOF
        self._drain = threading.Thread(target=self._drain_stdout, daemon=True)
        self._drain.start()
        self.url = f"ws://127.0.0.1:{self.port}"

    def _drain_stdout(self) -> None:
        for line in self.proc.stdout:
            self.stdout_tail = (self.stdout_tail + line)[-4000:]
        self.proc.stdout.close()

    def children(self) -> list[int]:
        """The server's child processes (its heavy lane's), from every /proc/<pid>/stat's parent."""
        out = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == self.proc.pid:
                    out.append(int(stat.parent.name))
            except (OSError, ValueError, IndexError):  # gone meanwhile
                pass
        return out

    def cpu_s(self) -> float:
        """CPU seconds of the server and its children (live ones, and those it has waited for)."""
        total = 0
        for pid, own in [(self.proc.pid, True)] + [(c, False) for c in self.children()]:
            try:
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total += sum(int(x) for x in fields[11:15 if own else 13])  # utime, stime (+ cutime, cstime)
        return total / CLK_TCK

    def status(self) -> dict:
        """RSS of the server and its children summed; threads and child processes."""
        if self.proc.poll() is not None:
            return {"rss_mb": None, "threads": None, "exit_code": self.proc.returncode}
        rss, threads, kids = 0, 0, self.children()
        for pid in [self.proc.pid] + kids:
            try:
                text = Path(f"/proc/{pid}/status").read_text()
            except OSError:
                continue
            rss += int(re.search(r"VmRSS:\s+(\d+) kB", text).group(1))
            threads += int(re.search(r"Threads:\s+(\d+)", text).group(1))
        return {"rss_mb": round(rss / 1024, 1), "threads": threads, "children": len(kids)}

    def stderr(self) -> str:
        if not self._err.closed:
            self._err.flush()
        return self.err_path.read_text(errors="replace")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        drain = getattr(self, "_drain", None)
        if drain is not None:
            drain.join(5)
        elif not self.proc.stdout.closed:
            self.proc.stdout.close()
        self._err.close()


def stderr_summary(text: str) -> dict:
    return {"tracebacks": text.count("Traceback (most recent call last)"),
            "warnings": len(re.findall(r"Warning:", text)),
            "error_lines": sum(1 for ln in text.splitlines() if re.search(r"\berror\b", ln, re.I)),
            "bytes": len(text)}


async def open_lab(url: str, n: int = 50, scan: bool = False, duration_s: float = 5.0) -> ViserClient:
    c = await ViserClient(url, scan=scan).connect()
    await c.wait_for_gui(LAST, timeout_s=30)
    await c.set(DURATION, duration_s)
    await c.set(SPEED, -2.0)
    await c.set(N_LABEL, n)
    return c


async def wait_computed(clients, n: int, timeout_s: float) -> None:
    """Until every client's sensor slider max follows N (follow_n ran) and a little settle time."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(c.by_label[SENSOR].props.get("max") == n for c in clients):
            break
        await asyncio.sleep(0.1)
    await asyncio.sleep(1.0 + 0.05 * len(clients))


async def load_case(server: Server, k: int, seconds: float, warmup_s: float = 2.0) -> dict:
    clients = []
    for _ in range(k):
        clients.append(await open_lab(server.url))
    await wait_computed(clients, 50, 60)
    for c in clients:
        await c.click(PLAY)
    await asyncio.sleep(warmup_s)
    snap0 = [(c.stats.beam_frames, c.stats.bytes, len(c.stats.frame_times)) for c in clients]
    cpu0, wall0, me0 = server.cpu_s(), time.monotonic(), time.process_time()
    await asyncio.sleep(seconds)
    cpu1, wall1, me1 = server.cpu_s(), time.monotonic(), time.process_time()
    dt = wall1 - wall0
    fps, bps, gaps = [], [], []
    for c, (f0, b0, i0) in zip(clients, snap0):
        fps.append((c.stats.beam_frames - f0) / dt)
        bps.append((c.stats.bytes - b0) / dt)
        times = [t for t in c.stats.frame_times[i0:] if t <= wall1]
        gaps.extend(b - a for a, b in zip(times, times[1:]))
    alive = sum(c.alive for c in clients)
    for c in clients:
        await c.close()
    frames = sum(fps) * dt
    return {
        "K": k, "seconds": round(dt, 1), "alive": alive,
        "server_cpu_cores": round((cpu1 - cpu0) / dt, 3),
        "server_cpu_ms_per_frame": round(1e3 * (cpu1 - cpu0) / frames, 3) if frames else None,
        "fps_min": round(min(fps), 2), "fps_median": round(statistics.median(fps), 2),
        "fraction_min": round(min(fps) / TARGET_FPS, 3),
        "fraction_median": round(statistics.median(fps) / TARGET_FPS, 3),
        "clients_ge_95pct": sum(f >= 0.95 * TARGET_FPS for f in fps),
        "gap_p99_ms": round(1e3 * sorted(gaps)[int(0.99 * (len(gaps) - 1))], 1) if gaps else None,
        "gap_max_ms": round(1e3 * max(gaps), 1) if gaps else None,
        "kB_per_client_s": round(statistics.mean(bps) / 1e3, 1),
        "bench_cpu_cores": round((me1 - me0) / dt, 3),
    }


def print_load(rows) -> None:
    cols = ["K", "alive", "server_cpu_cores", "server_cpu_ms_per_frame", "fps_min", "fps_median",
            "fraction_min", "clients_ge_95pct", "gap_p99_ms", "gap_max_ms", "kB_per_client_s", "bench_cpu_cores"]
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(str(r[c]) for c in cols))


async def still_answers(server: Server) -> dict:
    """A fresh client gets its GUI, and frames once it presses Play."""
    try:
        c = await open_lab(server.url, n=10)
        await wait_computed([c], 10, 20)
        await c.click(PLAY)
        f0 = c.stats.beam_frames
        await asyncio.sleep(2.0)
        frames = c.stats.beam_frames - f0
        await c.close()
        return {"answers": frames > 0, "frames_in_2s": frames}
    except Exception as exc:
        return {"answers": False, "error": f"{type(exc).__name__}: {exc}"}


async def churn(server: Server, cycles: int, parallel: int) -> dict:
    await asyncio.sleep(1.0)
    before = server.status()
    t0 = time.monotonic()
    failures, done = 0, 0

    async def one() -> None:
        nonlocal failures
        c = ViserClient(server.url)
        try:
            await c.connect()
            await c.wait_for_gui(PLAY, timeout_s=30)
        except Exception:
            failures += 1
        finally:
            await c.close()

    samples = []
    while done < cycles:
        batch = min(parallel, cycles - done)
        await asyncio.gather(*(one() for _ in range(batch)))
        done += batch
        if server.proc.poll() is not None:
            samples.append({"cycles": done, "server_died": True, "exit_code": server.proc.returncode})
            break
        if done % 100 < parallel:
            samples.append({"cycles": done, **server.status()})
    elapsed = time.monotonic() - t0
    right_after = server.status()
    await asyncio.sleep(5.0)
    settled = server.status()
    answer = await still_answers(server)
    return {"cycles": cycles, "cycles_done": done, "parallel": parallel, "seconds": round(elapsed, 1),
            "failures": failures, "before": before, "right_after": right_after, "after_5s": settled,
            "samples": samples, **answer}


async def soak(server: Server, seconds: float, n_clients: int, seed: int = 1) -> dict:
    rng = random.Random(seed)
    clients = [await open_lab(server.url, n=20) for _ in range(n_clients)]
    await wait_computed(clients, 20, 30)
    for c in clients:
        await c.click(PLAY)
    samples = [{"t_s": 0, **server.status()}]
    t0 = last = time.monotonic()
    changes = 0
    while (now := time.monotonic()) - t0 < seconds:
        c = rng.choice(clients)
        what = rng.random()
        n = int(round(c.value(N_LABEL)))
        if what < 0.2:
            await c.set(N_LABEL, rng.randint(2, 80))
        elif what < 0.4:
            await c.set(SENSOR, rng.randint(1, max(n, 1)))
        elif what < 0.55:
            await c.set(ACTUATOR, rng.randint(1, max(n, 1)))
        elif what < 0.8:
            await c.set(SIGMA, round(rng.uniform(0.1, 50.0), 1))
        elif what < 0.9:
            await c.set(DURATION, round(rng.uniform(0.5, 5.0), 1))
        else:
            await c.click(PLAY)
        changes += 1
        await asyncio.sleep(rng.uniform(0.05, 0.4))
        if now - last >= 10:
            last = now
            samples.append({"t_s": round(now - t0), **server.status()})
    frames = [c.stats.beam_frames for c in clients]
    alive = sum(c.alive for c in clients)
    for c in clients:
        await c.close()
    await asyncio.sleep(3.0)
    samples.append({"t_s": "after close +3 s", **server.status()})
    answer = await still_answers(server)
    return {"seconds": seconds, "clients": n_clients, "changes": changes, "alive": alive,
            "frames_per_client": frames, "samples": samples, **answer}


ADVERSARIES = ("none", "maps", "maps100", "regions", "csv", "nflip", "flood", "drags", "join100", "join300")
WATCHERS = 10


DESIGN_WORDS = "pole s = −"  # the design readout, "(target) pole s = −σ ± ω i", in this build and older ones


def design_uuid(c: ViserClient) -> str:
    """The markdown that shows the design (its placed pole s = −σ ± …): the latency probe reads it."""
    return next(g.uuid for g in c.gui.values()
                if g.kind == "GuiMarkdownMessage" and DESIGN_WORDS in str(g.props.get("_markdown", "")))


async def latency_probe(c: ViserClient, stop: asyncio.Event, out: list, timeout_s: float = 30.0) -> None:
    """σ changes every ~0.5 s; the time until this browser's design readout shows the new σ."""
    deadline = time.monotonic() + timeout_s
    while not any(g.kind == "GuiMarkdownMessage" and DESIGN_WORDS in str(g.props.get("_markdown", ""))
                  for g in c.gui.values()) and time.monotonic() < deadline:
        await asyncio.sleep(0.05)  # the design readout is shown with the first result
    uuid, k = design_uuid(c), 0
    while not stop.is_set():
        k += 1
        sigma = round(5.0 + (k % 49) * 0.1, 1)
        t0 = time.monotonic()
        await c.set(SIGMA, sigma)
        text = f"−{sigma:g} ±"
        while text not in str(c.gui[uuid].props.get("_markdown", "")) and time.monotonic() - t0 < timeout_s:
            await asyncio.sleep(0.005)
        out.append(time.monotonic() - t0 if text in str(c.gui[uuid].props.get("_markdown", "")) else None)
        await asyncio.sleep(0.5)


async def adversary(kind: str, url: str, stop: asyncio.Event, seconds: float) -> dict:
    """One browser doing one row of issue 14's table (legal GUI inputs only)."""
    if kind == "none":
        return {}
    if kind.startswith("join"):
        count, t0 = int(kind[4:]), time.monotonic()
        clients = [ViserClient(url) for _ in range(count)]

        async def join(c):
            try:
                await c.connect(timeout_s=60)
                await c.wait_for_gui(LAST, timeout_s=120)
                return time.monotonic() - t0
            except Exception:  # a refused or timed-out join is counted, not raised
                return None
        times = await asyncio.gather(*(join(c) for c in clients))
        await stop.wait()
        for c in clients:
            await c.close()
        ok = [t for t in times if t is not None]
        return {"joined": len(ok), "all_guis_s": round(max(ok), 2) if len(ok) == count else None}
    n = {"maps": 60, "maps100": 100, "regions": 60, "csv": 4, "nflip": 150, "flood": 50, "drags": 200}[kind]
    a = await open_lab(url, n=n)
    await wait_computed([a], n, 60)
    sent = 0
    if kind in ("maps", "maps100", "regions"):  # maps100: one map of ~15 s, the longest allowed below N = 101
        label = "Compute stability region" if kind == "regions" else "Compute placement map"
        for _ in range(10):
            await a.click(label)
            sent += 1
            await asyncio.sleep(0.2)
    elif kind == "csv":
        await a.set(DURATION, 4.99)
        await a.set("Newmark step (s)", 1e-6)
        await asyncio.sleep(1.0)
        for _ in range(2):
            await a.click("Download simulation (CSV)")
            sent += 1
    elif kind == "nflip":
        while not stop.is_set():
            await a.set(N_LABEL, 200 if sent % 2 == 0 else 150)
            sent += 1
            await asyncio.sleep(0.2)
    elif kind == "flood":
        uuid, t_end = a.uuid(SIGMA), time.monotonic() + min(10.0, seconds)
        while time.monotonic() < t_end and a.alive:
            await a.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": 0.1 + (sent % 499) * 0.1}})
            sent += 1
    elif kind == "drags":
        owner = a.drag_owner.get(FRAME_NODE, "")
        base = {"type": "SceneNodeDragMessage", "name": FRAME_NODE, "instance_index": 150,
                "start_position": [0.0, 0.0, 0.3], "start_screen_pos": [0.5, 0.5], "end_screen_pos": [0.5, 0.5],
                "button": "left", "modifier": None, "owner": owner}
        await a.send({**base, "phase": "start", "end_position": [0.0, 0.0, 0.3]})
        t_end = time.monotonic() + min(20.0, seconds)
        while time.monotonic() < t_end and a.alive:
            await a.send({**base, "phase": "update", "end_position": [0.001 * (sent % 50), 0.0, 0.3]})
            sent += 1
            if sent % 50 == 0:
                await asyncio.sleep(0)
        await a.send({**base, "phase": "end", "end_position": [0.01, 0.0, 0.3]})
    await stop.wait()
    status = [str(g.props.get("_markdown", ""))[:160] for g in a.gui.values()
              if g.kind == "GuiMarkdownMessage" and str(g.props.get("_markdown", "")).startswith("**Not")]
    alive = a.alive
    await a.close()
    return {"sent": sent, "attacker_alive": alive, "attacker_messages": status[:3]}


async def attacker(kind: str, url: str, seconds: float) -> None:
    """`--attacker`: the misbehaving browser in a process of its own (as a real one is, so its
    busy loop never delays the watchers' clients); stops at EOF on stdin, prints its result."""
    loop, stop = asyncio.get_running_loop(), asyncio.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), loop.call_soon_threadsafe(stop.set)), daemon=True).start()
    print(json.dumps(await adversary(kind, url, stop, seconds), ensure_ascii=False), flush=True)


async def adversary_case(server: Server, kind: str, seconds: float) -> dict:
    watchers = [await open_lab(server.url) for _ in range(WATCHERS)]
    await wait_computed(watchers, 50, 90)
    for c in watchers:
        await c.click(PLAY)
    await asyncio.sleep(2.0)
    stop, lat = asyncio.Event(), [[] for _ in watchers]
    probes = [asyncio.create_task(latency_probe(c, stop, out)) for c, out in zip(watchers, lat)]
    f0, rss0, t0 = [c.stats.beam_frames for c in watchers], server.status()["rss_mb"], time.monotonic()
    cpu0 = server.cpu_s()
    bad = await asyncio.create_subprocess_exec(
        sys.executable, __file__, "--attacker", kind, "--url", server.url, "--seconds", str(seconds),
        stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    await asyncio.sleep(seconds)
    dt = time.monotonic() - t0
    fps = [(c.stats.beam_frames - f) / dt for c, f in zip(watchers, f0)]
    rss_peak, cores = server.status()["rss_mb"], (server.cpu_s() - cpu0) / dt
    stop.set()
    await asyncio.gather(*probes)
    bad.stdin.close()
    out, _ = await asyncio.wait_for(bad.communicate(), 180)
    lines = out.decode().strip().splitlines()
    extra = json.loads(lines[-1]) if lines else {"attacker_exit": bad.returncode}
    for c in watchers:
        await c.close()
    await asyncio.sleep(3.0)
    flat = [x for out in lat for x in out]
    done = [x for x in flat if x is not None]
    return {"adversary": kind, "seconds": round(dt, 1), "fps_median": round(statistics.median(fps), 1),
            "fps_min": round(min(fps), 1), "fraction_of_30fps_min": round(min(fps) / TARGET_FPS, 3),
            "latency_median_s": round(statistics.median(done), 3) if done else None,
            "latency_max_s": round(max(done), 3) if done else None, "unanswered": len(flat) - len(done),
            "server_cores": round(cores, 2),
            "rss_before_mb": rss0, "rss_peak_mb": rss_peak, "rss_after_mb": server.status()["rss_mb"], **extra}


async def rss_after(server: Server, seconds: float) -> float:
    """The server's RSS after `seconds` of rest (the frame loop trims the heap after browsers leave)."""
    await asyncio.sleep(seconds)
    return server.status()["rss_mb"]


def downloads(clients) -> tuple[int, int]:
    """(files whose download started, requests the app refused with a message) over the clients."""
    return (sum(c.stats.by_type.get("FileTransferStartDownload", 0) for c in clients),
            sum(len(c.refusals) for c in clients))


async def memory_probe(server: Server, browsers: int, rest_s: float) -> dict:
    """Issue 13's memory probe: refused uploads, downloads, abrupt resets mid-download, 300 joins.

    Its labs simulate SIM_S (N = 50: a 7.9 MB simulation CSV; 5 s would be 40 MB, refused by the
    app's 16 MB limit before anything is computed: until 2026-12-22 every probe's simulation was)."""
    out = {"idle_mb": await rss_after(server, 3.0)}
    clients = [await open_lab(server.url, n=50, duration_s=SIM_S) for _ in range(browsers)]
    await wait_computed(clients, 50, 120)
    peak = server.status()["rss_mb"]
    for k, c in enumerate(clients):
        upload = c.uuid("Load a design file")
        for j, size in enumerate((100 * 2**20,) * 4 + (50 * 2**20,)):  # declared sizes: refused before buffering
            tid = f"probe-{k}-{j}"
            await c.send({"type": "FileTransferStartUpload", "source_component_uuid": upload, "transfer_uuid": tid,
                          "filename": "big.json", "mime_type": "application/json",
                          "part_count": size // (512 * 1024), "size_bytes": size})
            for part in range(4):
                await c.send({"type": "FileTransferPart", "source_component_uuid": upload, "transfer_uuid": tid,
                              "part_index": part, "content": b"\0" * (512 * 1024)})
        for label in ("Download design (JSON)", "Download modes (CSV)", "Download simulation (CSV)"):
            await c.click(label)
        peak = max(peak, server.status()["rss_mb"])
    deadline = time.monotonic() + 600  # the simulation files go one at a time through the heavy lane
    while time.monotonic() < deadline and sum(downloads(clients)) < 3 * browsers:
        peak = max(peak, server.status()["rss_mb"])
        await asyncio.sleep(0.2)
    got, refused = downloads(clients)
    out.update(downloads_asked=3 * browsers, downloads_received=got, downloads_refused=refused,
               refusals=sorted(set().union(*(c.refusals for c in clients))))
    for c in clients:
        await c.close()
    out.update(peak_with_browsers_mb=peak, right_after_mb=server.status()["rss_mb"])
    out[f"after_{rest_s:g}s_mb"] = await rss_after(server, rest_s)
    t0 = time.monotonic()
    for _ in range(100):  # abrupt resets mid-download
        c = await open_lab(server.url, n=50, duration_s=SIM_S)
        await c.wait_for_gui("Load a design file", timeout_s=30)  # the Explore folder is built last
        await c.click("Download simulation (CSV)")
        c.ws.transport.abort()
        await c.close()
    out["resets_s"] = round(time.monotonic() - t0, 1)
    out["resets_cpu_s"] = round(server.cpu_s(), 1)
    out[f"after_resets_{rest_s:g}s_mb"] = await rss_after(server, rest_s)
    many = [ViserClient(server.url) for _ in range(300)]

    async def join(c):
        try:
            await c.connect(timeout_s=60)
            await c.wait_for_gui(LAST, timeout_s=120)
        except Exception:  # counted below
            pass
    await asyncio.gather(*(join(c) for c in many))
    out["joined_of_300"] = sum(LAST in c.by_label for c in many)
    out["with_300_mb"] = server.status()["rss_mb"]
    for c in many:
        await c.close()
    out[f"after_300_left_{rest_s:g}s_mb"] = await rss_after(server, rest_s)
    return out


async def on_each_tree(args, case) -> list[dict]:
    """case(server) on a fresh server from --compare's tree (old) first, then this one (new)."""
    rows = []
    for root in ([args.compare] if args.compare else []) + [str(ROOT)]:
        server = Server(root=root)
        try:
            row = {"server": "old" if root != str(ROOT) else "new", **await case(server)}
        finally:
            server.close()
        row["server_stderr"] = stderr_summary(server.stderr())
        print(json.dumps(row, ensure_ascii=False), flush=True)
        rows.append(row)
    return rows


async def run(args) -> dict:
    out: dict = {}
    if args.probe_memory:
        out["memory"] = await on_each_tree(args, lambda s: memory_probe(s, args.probe_browsers, args.seconds))
        return out
    if args.adversary:
        out["adversary"] = []
        for kind in args.adversary.split(","):
            out["adversary"] += await on_each_tree(args, lambda s, kind=kind: adversary_case(s, kind, args.seconds))
        base = {r["server"]: r["fps_median"] for r in out["adversary"] if r["adversary"] == "none"}
        for r in out["adversary"]:  # a shared machine moves every row: the ratio to this run's baseline moves less
            if base.get(r["server"]):
                r["fps_of_baseline"] = round(r["fps_median"] / base[r["server"]], 3)
        return out
    server = Server()
    try:
        out["start"] = server.status()
        if args.churn:
            out["churn"] = await churn(server, args.churn, args.parallel)
        elif args.soak:
            out["soak"] = await soak(server, args.soak, args.soak_clients)
        else:
            rows = []
            for k in [int(x) for x in args.clients.split(",")]:
                if not 1 <= k <= MAX_CLIENTS:
                    raise SystemExit(f"K = {k} outside 1…{MAX_CLIENTS}")
                rows.append(await load_case(server, k, args.seconds))
                print(json.dumps(rows[-1]), flush=True)
                await asyncio.sleep(3.0)  # let the closed laboratories wind down
            out["load"] = rows
            out["end"] = server.status()
    finally:
        server.close()
        err = server.stderr()
        out["server_stderr"] = stderr_summary(err)
        out["server_stderr_head"] = err[:3000]
    return out


def profile_frame(args) -> None:
    """The frame profile (benchmarks/frame_profile.py) for the first K of --clients."""
    import frame_profile

    result = frame_profile.profile(int(args.clients.split(",")[0]), args.seconds)
    frame_profile.print_profile(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, ensure_ascii=False))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clients", default="1,10,30", help="comma-separated K values (default 1,10,30)")
    parser.add_argument("--seconds", type=float, default=20.0, help="measurement per K (default 20 s)")
    parser.add_argument("--churn", type=int, default=0, help="connect/disconnect cycles instead of load")
    parser.add_argument("--parallel", type=int, default=5, help="simultaneous churn clients (default 5)")
    parser.add_argument("--soak", type=float, default=0, help="soak seconds (clients moving sliders)")
    parser.add_argument("--soak-clients", type=int, default=4)
    parser.add_argument("--adversary", help=f"comma-separated kinds of one misbehaving browser beside {WATCHERS} "
                                             f"watchers: {', '.join(ADVERSARIES)}")
    parser.add_argument("--probe-memory", action="store_true",
                        help="issue 13's memory probe (uploads, downloads, resets, 300 joins); --seconds of rest")
    parser.add_argument("--probe-browsers", type=int, default=30)
    parser.add_argument("--compare", help="also run the server from this source tree first (old vs new)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="global limit in seconds")
    parser.add_argument("--profile-frame", action="store_true",
                        help="in-process server: CPU per delivered frame by thread and section (one K)")
    parser.add_argument("--json", help="also write the results to this file")
    parser.add_argument("--attacker", help=argparse.SUPPRESS)  # one adversary's process (see adversary_case)
    parser.add_argument("--url", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.attacker:
        return asyncio.run(attacker(args.attacker, args.url, args.seconds))
    if args.profile_frame:
        return profile_frame(args)
    result = asyncio.run(asyncio.wait_for(run(args), args.timeout))
    if "load" in result:
        print()
        print_load(result["load"])
    if "adversary" in result:
        print()
        cols = ["server", "adversary", "fps_median", "fps_min", "fps_of_baseline", "latency_median_s", "latency_max_s",
                "unanswered", "all_guis_s", "server_cores", "rss_before_mb", "rss_peak_mb", "rss_after_mb"]
        print(" | ".join(cols))
        for r in result["adversary"]:
            print(" | ".join(str(r.get(c)) for c in cols))
    for key in ("churn", "soak"):
        if key in result:
            print(json.dumps(result[key], indent=1, ensure_ascii=False))
    if "server_stderr" not in result:  # probes and adversaries report it per row
        if args.json:
            Path(args.json).write_text(json.dumps(result, indent=1, ensure_ascii=False))
        return
    print("server stderr:", result["server_stderr"])
    if result["server_stderr"]["bytes"]:
        print(result["server_stderr_head"][:1500])
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, ensure_ascii=False))


if __name__ == "__main__":
    main()
