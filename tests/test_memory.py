"""Memory after browsers leave (issue 13): nothing of a browser (viser's handle and buffers, our
laboratory) survives its leave; the server runs on glibc's malloc (its free pages can be trimmed);
downloads are streamed part by part, stop when their browser leaves, and a stopped one says so.

A real viser server runs in this process (weakrefs and gc can see its laboratories); the
browsers are tests/viser_client.py speaking viser's protocol."""

from __future__ import annotations

import asyncio
import contextlib
import csv
import gc
import os
import socket
import subprocess
import sys
import weakref

from pathlib import Path

import numpy as np
import plotly
import pytest
from viser import _messages
from viser.infra._infra import WebsockClientConnection

import beamavc_core as core
from app import download
from app.server import Labs
from tests.test_hostile import first_drawn, run, until
from tests.viser_client import DURATION, LAST, N_LABEL, ViserClient

SIM = "Download simulation (CSV)"
ROOT = Path(__file__).resolve().parent.parent
PLOTLY_JS = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"  # what viser itself would send


@pytest.fixture(scope="module")
def labs(server):
    labs = Labs(server, shared=False)
    yield labs
    labs.close()


def url(server) -> str:
    return f"ws://127.0.0.1:{server.get_port()}"


async def open_client(server) -> ViserClient:
    c = ViserClient(url(server), keep=True)
    await c.connect(timeout_s=30)
    await c.wait_for_gui(LAST, timeout_s=60)
    await c.wait_for_gui(SIM, timeout_s=60)  # the Explore folder is built last
    assert await until(lambda: first_drawn(c), 60), "the first result was never drawn"
    return c


async def only_lab(labs):
    """The one laboratory on the server (registered once it is built)."""
    assert await until(lambda: len(labs.by_client) == 1, 60)
    return next(iter(labs.by_client.values()))


def alive(refs) -> list:
    gc.collect()  # closed laboratories are reference cycles
    return [r() for r in refs if r() is not None]


def test_closed_laboratories_are_freed(server, labs):
    refs = []

    async def body(clients):
        cs = [await open_client(server) for _ in range(4)]
        assert await until(lambda: len(labs.by_client) == 4, 60)
        refs.extend(weakref.ref(lab) for lab in labs.by_client.values())
        await cs[0].click("Show convergence with N")  # a job each worker ran last keeps nothing
        await cs[1].click("Download modes (CSV)")
        assert await until(lambda: cs[1].stats.by_type.get("FileTransferStartDownload") == 1, 60)
        for c in cs:
            await c.close()
        assert await until(lambda: not labs.by_client and not alive(refs), 60), \
            f"{len(alive(refs))} closed laboratories are still referenced"

    run(body, 240)
    assert len(refs) == 4


def per_browser(server, labs) -> dict[str, list]:
    """Weak references to every per-browser structure (a function: no local keeps one alive)."""
    refs: dict[str, list] = {}
    live = server._websock_server._live_connections
    for client in server.get_clients().values():
        connection = client._websock_connection
        for name, obj in (("client", client), ("connection", connection), ("buffer", connection.get_message_buffer()),
                          ("gui", client.gui), ("scene", client.scene),
                          ("laboratory", labs.by_client[client.client_id]),
                          ("live connection", live.get(client.client_id))):
            if obj is not None:
                refs.setdefault(name, []).append(weakref.ref(obj))
    return refs


def test_nothing_of_a_browser_survives_its_leave(server, labs):
    """viser's ClientHandle, its connection and message buffer, its GUI and scene APIs and our
    laboratory: all freed once the browsers left (what a class leaving must give back)."""
    refs: dict[str, list] = {}

    async def body(clients):
        cs = [await open_client(server) for _ in range(3)]
        assert await until(lambda: len(labs.by_client) == 3 and len(server.get_clients()) == 3, 60)
        refs.update(per_browser(server, labs))
        for c in cs:
            await c.close()
        assert await until(lambda: not labs.by_client and not server.get_clients(), 60)
        assert await until(lambda: not any(alive(r) for r in refs.values()), 60), \
            {name: len(alive(r)) for name, r in refs.items() if alive(r)}

    run(body, 240)
    assert all(len(refs[name]) == 3 for name in ("client", "connection", "buffer", "gui", "scene", "laboratory"))


def received(c: ViserClient) -> tuple[dict, list[dict]]:
    start = next(m for m in c.kept if m["type"] == "FileTransferStartDownload")
    parts = [m for m in c.kept if m["type"] == "FileTransferPart" and m["transfer_uuid"] == start["transfer_uuid"]]
    return start, parts


def test_a_streamed_download_is_the_whole_file_in_parts(server, labs):
    async def body(clients):
        c = await open_client(server)
        lab = await only_lab(labs)
        await c.click(SIM)
        done = lambda: c.stats.by_type.get("FileTransferPart", 0) and (  # noqa: E731
            sum(len(m["content"]) for m in received(c)[1]) == received(c)[0]["size_bytes"])
        assert await until(done, 120), f"the file did not arrive whole: {lab.explore.io_md.content!r}"
        start, parts = received(c)
        data = b"".join(m["content"] for m in parts)
        assert start["filename"] == "beamavc-simulation.csv" and start["mime_type"] == "text/csv"
        assert [m["part_index"] for m in parts] == list(range(start["part_count"])) and len(parts) > 2
        assert all(len(m["content"]) == download.PART_BYTES for m in parts[:-1])
        p, snap = lab.params, lab.snapshot
        assert p.scenario == "release" and snap.loop is not None  # the first screen: a release, AVC on
        res = core.simulate(snap.modes, snap.damping, core.Scenario("release", p.load_element, p.force_n),
                            sensor=p.sensor, actuator=p.actuator, F=snap.loop.F, T=snap.loop.T,
                            duration_s=p.duration_s, dt_s=p.newmark_dt_s, method=p.method)
        assert data == core.simulation_csv(res).encode()  # byte for byte
        rows = list(csv.reader(data.decode().splitlines()))
        np.testing.assert_array_equal(np.array(rows[1:], dtype=float)[:, 0], res.t_s)
        await c.close()
        assert await until(lambda: not labs.by_client, 60)

    run(body, 240)


def spy_on_queued(monkeypatch, kind) -> list:
    """Every message of this kind the server queues for any browser, in order."""
    queued = []
    original = WebsockClientConnection.queue_message

    def spy(self, message):
        if isinstance(message, kind):
            queued.append(message)
        original(self, message)

    monkeypatch.setattr(WebsockClientConnection, "queue_message", spy)
    return queued


def test_every_browser_gets_plotly_js_from_one_shared_copy(server, labs, monkeypatch):
    sent = spy_on_queued(monkeypatch, _messages.RunJavascriptMessage)

    async def body(clients):
        cs = [await open_client(server) for _ in range(2)]
        for lab in list(labs.by_client.values()):
            lab.set_tab("Control")  # the first tab with charts: plotly.min.js goes before them
        for c in cs:
            assert await until(lambda c=c: any(m["type"] == "RunJavascriptMessage" for m in c.kept), 60)
            scripts = [m for m in c.kept if m["type"] == "RunJavascriptMessage"]
            assert len(scripts) == 1 and scripts[0]["source"] == PLOTLY_JS.read_text(encoding="utf-8")
            await c.close()
        assert await until(lambda: not labs.by_client, 60)

    run(body, 240)
    assert len(sent) == 2 and sent[0].source is sent[1].source  # one string in memory, not one per browser


def test_a_browser_that_leaves_mid_download_stops_its_stream(server, labs, monkeypatch):
    queued = spy_on_queued(monkeypatch, _messages.FileTransferPart)

    async def body(clients):
        c = await open_client(server)
        ref = weakref.ref(await only_lab(labs))
        await c.click(SIM)
        assert await until(lambda: c.stats.by_type.get("FileTransferPart", 0) >= 1, 120, step_s=0.005)
        c.ws.transport.abort()  # the browser is gone, abruptly
        part_count = received(c)[0]["part_count"]
        await c.close()
        assert await until(lambda: not labs.by_client and not alive([ref]), 60), "the download kept its laboratory"
        assert 1 <= len(queued) < part_count, f"{len(queued)} of {part_count} parts were queued"

    run(body, 240)


def test_a_browser_that_stops_reading_has_its_download_stopped(server, labs, monkeypatch):
    monkeypatch.setattr(download, "STALL_S", 2.0)

    async def body(clients):
        c = await open_client(server)
        c.ws.transport.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
        lab = await only_lab(labs)
        await c.set(DURATION, 2.0)
        await c.set(N_LABEL, 50)  # a 22 MB file: more than the socket buffers between us hold
        assert await until(lambda: lab.snapshot.params.n == 50 and lab.snapshot.params.duration_s == 2.0, 120)
        await c.click(SIM)
        assert await until(lambda: c.stats.by_type.get("FileTransferStartDownload"), 120, step_s=0.005)
        c._task.cancel()  # nothing reads any more: the socket fills up
        with contextlib.suppress(asyncio.CancelledError):
            await c._task
        c._task = None
        c.ws.transport.pause_reading()
        assert await until(lambda: "took no part" in lab.explore.io_md.content, 120), lab.explore.io_md.content
        assert await until(lambda: not lab.jobs.busy("heavy"), 60)  # the worker is free again
        c.ws.transport.abort()
        await c.close()
        assert await until(lambda: not labs.by_client, 60)

    run(body, 300)


def test_cancel_mid_download_replaces_the_receiving_notice(server, labs):
    """Cancel during a stream: no part after it, and that browser's "Receiving …" notice (viser's
    client shows it under the id "download-" + transfer uuid) is replaced by a closable "stopped" one."""
    async def body(clients):
        c = await open_client(server)
        other = await open_client(server)  # a second browser: its notices are its own
        assert await until(lambda: len(labs.by_client) == 2, 60)
        c.ws.transport.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
        await c.set(DURATION, 2.0)
        await c.set(N_LABEL, 50)  # a 22 MB file: more than the socket buffers between us hold
        assert await until(lambda: any(lab.params.n == 50 for lab in labs.by_client.values()), 60)
        lab = next(lab for lab in labs.by_client.values() if lab.params.n == 50)
        assert await until(lambda: lab.snapshot.params.n == 50 and lab.snapshot.params.duration_s == 2.0, 120)
        await c.click(SIM)
        assert await until(lambda: c.stats.by_type.get("FileTransferPart", 0) >= 1, 120, step_s=0.005)
        c.ws.transport.pause_reading()  # a slow browser: the stream waits with a full window
        assert lab.jobs.busy("heavy")
        lab.jobs.cancel()  # what its Cancel button does (a click would wait behind the unread stream)
        assert await until(lambda: not lab.jobs.busy("heavy"), 60)
        assert lab.explore.job_md.content == "Cancelled preparing the simulation file.", lab.explore.io_md.content
        c.ws.transport.resume_reading()
        start, _ = received(c)
        notice = f"download-{start['transfer_uuid']}"
        updates = lambda: [m for m in c.kept if m["type"] == "NotificationUpdateMessage"  # noqa: E731
                           and m["uuid"] == notice]
        assert await until(updates, 60), "the Receiving notice was left up"
        props = updates()[-1]["props"]
        assert "stopped" in props["title"] and "cancelled" in props["body"] and not props["loading"]
        assert props["with_close_button"] and props["auto_close_seconds"] > 0
        taken = sum(len(m["content"]) for m in received(c)[1])
        assert taken < start["size_bytes"]  # it was stopped mid-stream
        after = c.kept.index(updates()[-1])
        assert not any(m["type"] == "FileTransferPart" for m in c.kept[after:])
        assert not any(m["type"].startswith("Notification") for m in other.kept)
        for x in (c, other):
            await x.close()
        assert await until(lambda: not labs.by_client, 60)

    run(body, 300)


@pytest.mark.parametrize("chosen, expected", [(None, "malloc"), ("pymalloc", "pymalloc")])
def test_the_server_runs_on_glibc_malloc_unless_told_otherwise(chosen, expected):
    """`python -m app` re-runs itself (same pid) with PYTHONMALLOC=malloc: the free pages a class
    leaves behind can then be trimmed; an allocator the user chose is kept."""
    from tests.conftest import free_port

    env = {k: v for k, v in os.environ.items() if k != "PYTHONMALLOC"}
    if chosen is not None:
        env["PYTHONMALLOC"] = chosen
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(free_port())], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        lines = iter(proc.stdout.readline, "")
        assert any("open http" in line for line in lines), "the server did not start"
        environ = Path(f"/proc/{proc.pid}/environ").read_bytes().split(b"\0")
        assert f"PYTHONMALLOC={expected}".encode() in environ
    finally:
        proc.terminate()
        assert proc.wait(30) == 0
        proc.stdout.close()


REUSED = """
import resource
import numpy as np
from app.server import tune_malloc
assert tune_malloc()
faults = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_minflt
a = np.ones(160_000, dtype=complex)  # 2.56 MB: N = 200's eigenvector matrix
del a
before = faults()
for _ in range(10):
    a = np.ones(160_000, dtype=complex)
    del a
print(faults() - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_a_freed_temporary_comes_back_without_page_faults():
    """With `tune_malloc`'s settings a heap keeps a freed 2.56 MB temporary (under the 4 MB mmap
    threshold) and hands it out again: no fresh page is touched. At glibc's 128 KB trim threshold,
    which a fixed mmap threshold leaves, each went back to the OS: 625 page faults every time
    (5 930 for these ten)."""
    out = subprocess.run([sys.executable, "-c", REUSED], cwd=ROOT, env=dict(os.environ, PYTHONMALLOC="malloc"),
                         capture_output=True, text=True, timeout=120, check=True).stdout
    assert int(out) < 100
