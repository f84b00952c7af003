"""The largest simulation CSV the laboratory allows, downloaded by one scripted browser: server RSS.

    python benchmarks/bench_download.py [--compare /tmp/old-tree] [--n 50] [--duration 2.0] [--json PATH]

Runs `python -m app` (from --compare's tree first, then this one), opens one laboratory, sets N
and Duration (Newmark step 1e-4 s: N = 50 and 2 s is just inside costs.DOWNLOAD_MAX_BYTES),
presses "Download simulation (CSV)" and samples the server's RSS every 10 ms until the file
has arrived whole. Reported: RSS before, peak, peak − before, seconds to the whole file,
file size, server CPU seconds for it.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import threading
import time
from pathlib import Path

from bench_load import ROOT, Server, wait_computed

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from viser_client import DURATION, LAST, N_LABEL, ViserClient  # noqa: E402

SIM = "Download simulation (CSV)"


class Sampler:
    """The server's RSS every 10 ms in a thread; `peak` is the largest seen."""

    def __init__(self, server: Server):
        self.server, self.peak, self._stop = server, 0.0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            self.peak = max(self.peak, self.server.status()["rss_mb"] or 0.0)

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return self.peak


def arrived(c: ViserClient) -> int | None:
    """Bytes of the simulation file once it has arrived whole, else None."""
    starts = [m for m in c.kept if m.get("type") == "FileTransferStartDownload"]
    if not starts:
        return None
    got = sum(len(m["content"]) for m in c.kept if m.get("type") == "FileTransferPart"
              and m["transfer_uuid"] == starts[0]["transfer_uuid"])
    return got if got == starts[0]["size_bytes"] else None


async def case(server: Server, n: int, duration_s: float) -> dict:
    c = ViserClient(server.url, keep=True)
    await c.connect(timeout_s=60)
    await c.wait_for_gui(LAST, timeout_s=60)
    await c.wait_for_gui(SIM, timeout_s=60)
    await c.set(DURATION, duration_s)
    await c.set(N_LABEL, n)
    await wait_computed([c], n, 120)
    await asyncio.sleep(2.0)
    before, cpu0, t0 = server.status()["rss_mb"], server.cpu_s(), time.monotonic()
    sampler = Sampler(server)
    await c.click(SIM)
    while arrived(c) is None and time.monotonic() - t0 < 300:
        await asyncio.sleep(0.02)
    seconds, cpu = time.monotonic() - t0, server.cpu_s() - cpu0
    peak = sampler.stop()
    size = arrived(c)
    await c.close()
    return {"n": n, "duration_s": duration_s, "file_mb": None if size is None else round(size / 2**20, 1),
            "rss_before_mb": before, "rss_peak_mb": peak, "peak_minus_before_mb": round(peak - before, 1),
            "seconds": round(seconds, 2), "server_cpu_s": round(cpu, 2)}


async def run(args) -> list[dict]:
    rows = []
    for root in ([args.compare] if args.compare else []) + [str(ROOT)]:
        server = Server(root=root)
        try:
            row = {"server": "old" if root != str(ROOT) else "new", **await case(server, args.n, args.duration)}
        finally:
            server.close()
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--compare", help="also run the server from this source tree first (old vs new)")
    parser.add_argument("--n", type=int, default=50)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args()
    rows = asyncio.run(run(args))
    print(f"{'server':>6} {'file MB':>8} {'RSS before':>11} {'peak':>7} {'peak-before':>12} {'s':>6} {'CPU s':>6}")
    for r in rows:
        print(f"{r['server']:>6} {r['file_mb']!s:>8} {r['rss_before_mb']:>11} {r['rss_peak_mb']:>7} "
              f"{r['peak_minus_before_mb']:>12} {r['seconds']:>6} {r['server_cpu_s']:>6}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
