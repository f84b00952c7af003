"""Where one delivered frame's server CPU goes: the app and viser in this process, K websocket
clients on the same event loop thread of this process (their CPU is not counted).

Used by `python benchmarks/bench_load.py --profile-frame [--clients K] [--seconds S]`.
Every section is timed with time.thread_time() (CPU of the thread that runs it, so waiting for
the GIL is not counted); whole threads are read from /proc/self/task/<tid>/stat.
"""

from __future__ import annotations

import asyncio
import collections
import functools
import os
import threading
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")


class Sections:
    """CPU seconds and calls per named section (nested sections are counted in both)."""

    def __init__(self):
        self.cpu = collections.Counter()
        self.calls = collections.Counter()

    def wrap(self, name: str, fn):
        @functools.wraps(fn)
        def timed(*args, **kwargs):
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu[name] += time.thread_time() - t0
                self.calls[name] += 1
        return timed

    def wrap_async(self, name: str, fn):
        @functools.wraps(fn)
        async def timed(*args, **kwargs):  # CPU of this thread until the coroutine returns
            t0 = time.thread_time()
            try:
                return await fn(*args, **kwargs)
            finally:
                self.cpu[name] += time.thread_time() - t0
                self.calls[name] += 1
        return timed


def thread_cpu_s(native_id: int) -> float:
    fields = Path(f"/proc/self/task/{native_id}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def instrument(sec: Sections) -> None:
    """Patch the frame path (app) and the send path (viser infra) with timers."""
    import msgspec
    import websockets.asyncio.connection as wsconn
    import zstandard
    from viser import _assignable_props_api as props_api
    from viser.infra import _async_message_buffer, _infra, _messages

    from app import laboratory, scene

    L = laboratory.Laboratory
    L.tick = sec.wrap("frame: Laboratory.tick (all)", L.tick)
    L._show_time = sec.wrap("frame: traces + time text (4 Hz)", L._show_time)
    for name in ("element_poses", "frame_poses"):
        if hasattr(scene, name):
            setattr(scene, name, sec.wrap(f"frame: pose math ({name})", getattr(scene, name)))
    if hasattr(scene, "LabScene"):
        scene.LabScene.show = sec.wrap("frame: LabScene.show (poses + scene messages)", scene.LabScene.show)
    props_api.AssignablePropsBase.__setattr__ = sec.wrap(
        "frame: handle property writes (cast, compare, copy, queue)", props_api.props_setattr)
    buf = _async_message_buffer.AsyncMessageBuffer
    buf.push = sec.wrap("frame: message buffer push", buf.push)
    msg = _messages.Message
    msg.as_serializable_dict = sec.wrap("loop: Message.as_serializable_dict", msg.as_serializable_dict)

    class _Msgpack:
        encode = staticmethod(sec.wrap("loop: msgpack encode", msgspec.msgpack.encode))
        decode = staticmethod(msgspec.msgpack.decode)

    class _Msgspec:
        msgpack = _Msgpack

    class _Compressor:
        def __init__(self, **kw):
            self._c = zstandard.ZstdCompressor(**kw)
            self.compress = sec.wrap("loop: zstd compress", self._c.compress)

        def __getattr__(self, name):
            return getattr(self._c, name)

    class _Zstd:
        ZstdCompressor = _Compressor

    _infra.msgspec, _infra.zstandard = _Msgspec, _Zstd
    wsconn.Connection.send = sec.wrap_async("loop: websocket send", wsconn.Connection.send)


async def _drive(url: str, k: int, seconds: float, open_lab, wait_computed, play_label: str):
    clients = [await open_lab(url) for _ in range(k)]
    await wait_computed(clients, 50, 60)
    for c in clients:
        await c.click(play_label)
    await asyncio.sleep(2.0)
    yield clients
    await asyncio.sleep(seconds)
    yield clients
    for c in clients:
        await c.close()


def profile(k: int, seconds: float) -> dict:
    """Run K clients for `seconds` of playback; CPU per delivered frame by thread and section."""
    import viser
    from bench_load import PLAY, free_port, open_lab, wait_computed

    sec = Sections()
    instrument(sec)
    from app.server import Labs

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    labs = Labs(server, shared=False)
    loop_thread = server._websock_server._server_thread
    threads = {"frame thread": labs._frames.native_id, "viser event loop": loop_thread.native_id}
    out: dict = {}
    try:
        async def main():
            gen = _drive(f"ws://127.0.0.1:{server.get_port()}", k, seconds, open_lab, wait_computed, PLAY)
            clients = await gen.__anext__()
            f0 = sum(c.stats.beam_frames for c in clients)
            cpu0 = {n: thread_cpu_s(t) for n, t in threads.items()}
            pool0 = _pool_cpu()
            sec.cpu.clear()
            sec.calls.clear()
            wall0 = time.monotonic()
            clients = await gen.__anext__()
            dt = time.monotonic() - wall0
            frames = sum(c.stats.beam_frames for c in clients) - f0
            cpu = {n: thread_cpu_s(t) - cpu0[n] for n, t in threads.items()}
            cpu["compute pool"] = _pool_cpu() - pool0
            sections = dict(sec.cpu)
            calls = dict(sec.calls)
            async for _ in gen:
                pass
            return dt, frames, cpu, sections, calls, [c.stats.beam_frames for c in clients]

        dt, frames, cpu, sections, calls, _ = asyncio.run(main())
        per = lambda s: round(1e3 * s / frames, 4) if frames else None
        out = {"K": k, "seconds": round(dt, 1), "frames_delivered": frames,
               "fps_per_client": round(frames / dt / k, 2),
               "threads_ms_per_frame": {n: per(s) for n, s in cpu.items()},
               "sections_ms_per_frame": {n: per(s) for n, s in sorted(sections.items())},
               "section_calls_per_frame": {n: round(c / frames, 2) for n, c in sorted(calls.items())} if frames else {}}
    finally:
        labs.close()
        server.stop()
    return out


def _pool_cpu() -> float:
    return sum(thread_cpu_s(t.native_id) for t in threading.enumerate() if t.name.startswith("beamavc-compute"))


def print_profile(p: dict) -> None:
    print(f"K = {p['K']}, {p['seconds']} s, {p['frames_delivered']} frames delivered, "
          f"{p['fps_per_client']} fps per client")
    print(f"{'server CPU per delivered frame':<64}{'ms':>9}{'calls':>8}")
    for name, ms in p["threads_ms_per_frame"].items():
        print(f"{'thread: ' + name:<64}{ms:>9}")
    for name, ms in p["sections_ms_per_frame"].items():
        print(f"{'  ' + name:<64}{ms:>9}{p['section_calls_per_frame'].get(name, ''):>8}")
