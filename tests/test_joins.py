"""A class joining at once: joins wait in line at the door, are admitted at a bounded rate (lower
while the server falls behind), and every joiner still gets its whole GUI."""

from __future__ import annotations

import asyncio
import sys
import time

import pytest

from app import listen
from app.listen import Edge
from app.server import SWITCH_INTERVAL_S, Labs

from .viser_client import LAST, ViserClient


def test_tokens_come_at_the_strained_rate_while_the_server_is_behind():
    edge = Edge(0)
    assert [edge.take(0.0) for _ in range(listen.JOIN_BURST)] == [0.0] * listen.JOIN_BURST  # the burst
    wait = edge.take(0.0)
    assert wait == pytest.approx(1 / listen.JOINS_PER_S)
    assert edge.take(wait) == 0.0 and edge.take(wait) > 0.0  # one token per 1/JOINS_PER_S
    behind = {"yes": True}
    edge.strained = lambda: behind["yes"]
    slow = edge.take(wait)
    assert slow == pytest.approx(1 / listen.JOINS_STRAINED_PER_S)
    assert edge.take(wait + slow) == 0.0 and edge.take(wait + slow) > 0.0
    behind["yes"] = False
    edge.lag_s = 2 * listen.LAG_S  # a late event loop slows joins too
    assert edge.take(wait + slow) == pytest.approx(1 / listen.JOINS_STRAINED_PER_S)
    edge.lag_s = 0.0
    assert edge.take(wait + slow) == pytest.approx(1 / listen.JOINS_PER_S)
    assert listen.JOINS_STRAINED_PER_S < listen.JOINS_PER_S


def test_joins_wait_in_line_and_only_the_first_polls():
    async def scenario():
        edge = Edge(0)
        building, pollers = {"busy": True}, []

        def busy():
            pollers.append(asyncio.current_task())
            return building["busy"]
        edge.busy = busy
        admitted = []

        async def join(k):
            await edge.admit()
            admitted.append(k)
        tasks = [asyncio.create_task(join(k)) for k in range(5)]
        while len(pollers) < 5:  # five polls while the server builds
            await asyncio.sleep(0)
        assert admitted == [] and len(set(pollers)) == 1  # the others wait in line, not polling
        building["busy"] = False
        await asyncio.wait_for(asyncio.gather(*tasks), 60)
        return admitted
    assert asyncio.run(scenario()) == [0, 1, 2, 3, 4]  # in the order they came


def test_a_class_joining_at_once_is_paced_and_every_browser_gets_its_whole_gui():
    """More joiners than one burst: in any stretch of time no more are admitted than the burst and
    the token rate allow, and every browser ends with the same, complete GUI (its laboratory's
    last control)."""
    k = listen.JOIN_BURST + 4
    sock = listen.bind("127.0.0.1", 0)
    edge = Edge(sock.getsockname()[1])
    server = listen.viser_server(sock, edge, verbose=False)
    labs = Labs(server, shared=False, edge=edge)
    times, attach = [], edge.on_inlet

    def admitted(inlet):
        times.append(server._websock_server._background_event_loop.time())
        attach(inlet)
    edge.on_inlet = admitted
    url = f"ws://127.0.0.1:{edge.port}"

    async def storm():
        clients = [ViserClient(url) for _ in range(k)]

        async def join(c):
            await c.connect(timeout_s=120)
            await c.wait_for_gui(LAST, timeout_s=120)
        def kinds():
            return [sorted(g.kind for g in c.gui.values()) for c in clients]
        try:
            await asyncio.gather(*(join(c) for c in clients))
            deadline = time.monotonic() + 120  # the tabs built after the panel's last control may still be coming
            while len({tuple(g) for g in kinds()}) > 1 and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            return kinds()
        finally:
            for c in clients:
                await c.close()
    try:
        assert sys.getswitchinterval() == SWITCH_INTERVAL_S  # the event loop gets the GIL back soon
        guis = asyncio.run(storm())
        assert len(times) == k
        assert all(g == guis[0] for g in guis) and len(guis[0]) > 100
        for i in range(k):
            for j in range(i + 1, k):  # admissions in [times[i], times[j]]: never more than tokens allow
                assert j - i + 1 <= listen.JOIN_BURST + listen.JOINS_PER_S * (times[j] - times[i]) + 0.01
    finally:
        labs.close()
        server.stop()
