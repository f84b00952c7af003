"""The server's edge (issue 13): Origin, page headers, the port promise, IPv6, signals, private
downloads in --shared, bounded uploads. Servers run as `python -m app` subprocesses on 127.0.0.1."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.polling import wait_until
from tests.test_hostile import markdown, run, until
from tests.test_lane import alive
from tests.viser_client import N_LABEL, SUBPROTOCOL

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from bench_load import Server  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KEY = "dGhlIHNhbXBsZSBub25jZQ=="


def handshake(port: int, origin: str | None, host: str | None = None, protocol: str = SUBPROTOCOL) -> str:
    """The status line the server answers a websocket upgrade with (raw HTTP, no client library)."""
    lines = ["GET / HTTP/1.1", f"Host: {host or f'127.0.0.1:{port}'}", "Upgrade: websocket",
             "Connection: Upgrade", f"Sec-WebSocket-Key: {KEY}", "Sec-WebSocket-Version: 13",
             f"Sec-WebSocket-Protocol: {protocol}"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
        s.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        return s.recv(4096).decode(errors="replace").split("\r\n", 1)[0]


@pytest.fixture(scope="module")
def server():
    srv = Server(args=("--allow-origin", "https://lab.school.example"))
    yield srv
    srv.close()


def test_foreign_origin_is_refused_and_the_page_itself_is_accepted(server):
    port = server.port
    for origin, host in (("http://evil.example", None), ("http://evil.example", f"evil.example:{port}"),
                         (f"http://evil.example:{port}", f"evil.example:{port}"),  # DNS rebinding
                         (f"http://192.168.1.99:{port}", None), (f"http://127.0.0.1:{port + 1}", None),
                         ("null", None), (f"https://127.0.0.1:{port}", None)):
        assert " 403 " in handshake(port, origin, host), (origin, host)
    for origin, host in ((f"http://127.0.0.1:{port}", None), (f"http://localhost:{port}", f"localhost:{port}"),
                         ("https://lab.school.example", None), (None, None)):
        assert " 101 " in handshake(port, origin, host), (origin, host)
    assert " 400 " in handshake(port, None, protocol="viser-v0.0.1")  # wrong client: refused quietly
    assert server.proc.poll() is None


def test_same_origin_browser_gets_its_laboratory(server):
    async def body(clients):
        await clients.lab(server.url)  # no Origin at all (a script): served
        c = await clients.lab(server.url, origin=f"http://127.0.0.1:{server.port}")
        assert N_LABEL in c.by_label

    run(body, 60)


def test_page_has_security_headers(server):
    with socket.create_connection(("127.0.0.1", server.port), timeout=20) as s:
        s.sendall(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n\r\n".encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += s.recv(65536)
    headers = {k.strip().lower(): v.strip() for k, _, v in
               (ln.partition(":") for ln in head.split(b"\r\n\r\n")[0].decode().split("\r\n")[1:])}
    assert headers["x-frame-options"] == "DENY" and headers["x-content-type-options"] == "nosniff"
    csp = headers["content-security-policy"]
    assert "frame-ancestors 'none'" in csp and "object-src 'none'" in csp and "default-src 'self'" in csp


def test_page_works_in_chromium_under_its_csp(server):
    """viser's page runs under the CSP: the first result is shown and no console error mentions the policy."""
    from .browser import FIRST_SCREEN, chromium, lab_page

    with chromium() as browser, lab_page(browser, f"http://127.0.0.1:{server.port}", FIRST_SCREEN) as (page, errors):
        page.get_by_text("N elements").first.wait_for()
    policy = [m for m in errors if "Content Security Policy" in m or "Refused to" in m]
    assert not policy, policy
    assert not errors, errors


def start(*args: str) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "app", *args], cwd=ROOT, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _race(port: int) -> tuple[list, bool]:
    """Two servers started at once on one port: (their processes, whether a third party held it)."""
    procs = [start("--port", str(port)) for _ in range(2)]
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and all(p.poll() is None for p in procs):
        time.sleep(0.05)
    loser = next((p for p in procs if p.poll() is not None), None)
    winner = next(p for p in procs if p is not loser)
    try:  # both refused: the port free_port found was taken by another program in between
        winner.wait(2)
        return procs, loser is not None
    except subprocess.TimeoutExpired:
        return procs, False


def test_two_servers_on_one_port_one_serves_the_other_exits_1():
    from tests.conftest import free_port

    for _ in range(3):
        procs, taken = _race(free_port())
        if not taken:
            break
        for p in procs:
            p.stdout.close()
            p.stderr.close()
    port = int(procs[0].args[-1])
    try:
        loser = next(p for p in procs if p.poll() is not None)
        winner = next(p for p in procs if p is not loser)
        assert loser.returncode == 1
        err = loser.stderr.read()
        assert f"port {port}" in err and "already in use" in err
        assert "open http" not in loser.stdout.read()
        assert winner.poll() is None
        line, deadline = "", time.monotonic() + 60
        while "open http" not in line and time.monotonic() < deadline and winner.poll() is None:
            line = winner.stdout.readline()
        assert f"http://localhost:{port}" in line, f"the winner printed {line!r}, exit {winner.poll()}"
        assert " 101 " in handshake(port, None)
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                p.wait(10)
            p.stdout.close()
            p.stderr.close()


def ipv6_available() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
    except OSError:
        return False
    return True


@pytest.mark.skipif(not ipv6_available(), reason="no IPv6 on this machine")
@pytest.mark.parametrize("host, shown", [("::1", "http://[::1]:"), ("::", "http://localhost:")])
def test_ipv6_hosts_are_printed_in_brackets(host, shown):
    from tests.conftest import free_port

    port = free_port()
    proc = start("--host", host, "--port", str(port))
    try:
        out = ""
        deadline = time.monotonic() + 60
        while "open http" not in out and time.monotonic() < deadline and proc.poll() is None:
            out += proc.stdout.readline()
        if host == "::":
            out += proc.stdout.readline()
            assert "every IPv6 and IPv4 interface" in out and f"http://[::]:{port}" in out
            with socket.create_connection(("127.0.0.1", port), timeout=10):
                pass  # IPv4 too
        assert f"{shown}{port}" in out and ":::" not in out
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()
        proc.stderr.close()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_during_the_heaviest_job_exits_0_within_2_s(sig):
    srv = Server()
    try:
        async def body(clients):
            c = await clients.lab(srv.url)
            await c.set(N_LABEL, 60)  # the largest placement map allowed (~5 s of one worker)
            assert await until(lambda: c.by_label["Sensor r"].props.get("max") == 60, 60)
            await c.click("Compute placement map")
            assert await until(lambda: any(str(g.props.get("_markdown", "")).startswith("Computing the placement")
                                           for g in list(c.gui.values())), 60), "the map never started"

        run(body, 120)  # (the client closes; the job runs on for seconds)
        kids = srv.children()
        assert len(kids) == 1, kids  # the heavy lane's child, computing the map
        t0 = time.monotonic()
        srv.proc.send_signal(sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            srv.proc.wait(30)
        elapsed = time.monotonic() - t0
        assert srv.proc.returncode == 0, (srv.proc.returncode, srv.stderr()[-2000:])
        assert elapsed < 2.0, f"stopping took {elapsed:.2f} s"
        assert "Traceback" not in srv.stderr()
        wait_until(lambda: not alive(kids[0]), 30, "the lane's child to leave with the server")
    finally:
        srv.close()
    assert "stopped" in srv.stdout_tail


def test_shared_downloads_go_only_to_the_browser_that_asked():
    srv = Server(shared=True)
    try:
        async def body(clients):
            asker, other = await clients.lab(srv.url), await clients.lab(srv.url)
            await asker.click("Download modes (CSV)")
            starts = lambda c: c.stats.by_type.get("FileTransferStartDownload", 0)  # noqa: E731
            assert await until(lambda: starts(asker) == 1, 30), "the asking browser got no file"
            late = await clients.lab(srv.url)  # a browser joining later must not get it from the replay
            assert starts(other) == 0 and starts(late) == 0, "another browser received the download"

        run(body, 90)
    finally:
        srv.close()


def test_uploads_are_bounded_before_they_are_buffered(server):
    async def body(clients):
        c = await clients.lab(server.url)
        upload = c.uuid("Load a design file")
        start_msg = lambda uuid, size, parts: {"type": "FileTransferStartUpload", "source_component_uuid": upload,  # noqa: E731
                                               "transfer_uuid": uuid, "filename": "x.json",
                                               "mime_type": "application/json", "part_count": parts,
                                               "size_bytes": size}
        await c.send(start_msg("big", 100 * 2**20, 200))
        assert await until(lambda: any("may be at most 1 MB" in md for md in markdown(c)), 20)
        part = {"type": "FileTransferPart", "source_component_uuid": upload, "transfer_uuid": "big",
                "part_index": 0, "content": b"\0" * (512 * 1024)}
        for _ in range(8):  # parts of a refused transfer are dropped, not buffered
            await c.send(part)
        await c.send(start_msg("liar", 10, 1))  # declares 10 bytes, sends 512 kB
        await c.send({**part, "transfer_uuid": "liar"})
        good = b'{"format": "not a design"}'
        await c.send(start_msg("ok", len(good), 1))
        await c.send({**part, "transfer_uuid": "ok", "content": good})
        assert await until(lambda: any("Not done" in md for md in markdown(c)), 20), \
            "a small upload is no longer read"
        assert c.alive

    run(body, 60)
    assert server.proc.poll() is None and "Traceback" not in server.stderr()

