"""A class joining at once: joins wait in line at the door, are admitted at a bounded rate (lower
while the server falls behind), and every joiner still gets its whole GUI."""

from __future__ import annotations

import asyncio
import gc
import re
import sys
import time
import typing

import numpy as np
import numpy.typing as npt
import pytest
import viser
from viser import _gui_handles, _messages
from viser.infra._async_message_buffer import AsyncMessageBuffer

from app import listen, viserfix
from app.listen import Edge
from app.server import SWITCH_INTERVAL_S, Labs

from .test_hostile import first_drawn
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
    frozen_seen = []

    def frozen() -> bool:
        """Every built laboratory in the permanent generation (gc.freeze): in none the collector scans."""
        scanned = {id(o) for o in gc.get_objects()}
        built = list(labs.by_client.values())
        if len(built) == k and not any(id(lab) in scanned for lab in built):
            frozen_seen.append(True)
        return bool(frozen_seen)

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
            while not frozen() and time.monotonic() < deadline:  # the last one is frozen as its build ends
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
        assert frozen_seen  # built laboratories are out of the collector's full scans
        for i in range(k):
            for j in range(i + 1, k):  # admissions in [times[i], times[j]]: never more than tokens allow
                assert j - i + 1 <= listen.JOIN_BURST + listen.JOINS_PER_S * (times[j] - times[i]) + 0.01
    finally:
        labs.close()
        server.stop()


def test_a_write_while_its_element_waits_unsent_goes_into_its_create_message():
    """viserfix.folding_push: the browser gets the element as written, in one message; once sent,
    or for a key the create lacks, or on a buffer shared by all browsers, a write is its own update."""
    loop = asyncio.new_event_loop()
    try:
        own = AsyncMessageBuffer(loop, persistent_messages=False)
        shared = AsyncMessageBuffer(loop, persistent_messages=True)
        for buffer in (own, shared):
            buffer.push(_messages.GuiMarkdownMessage(uuid="m", container_uuid="root", props=_messages.GuiMarkdownProps(
                order=1.0, _markdown="", visible=True)))
            buffer.push(_messages.GuiCheckboxMessage(uuid="c", value=False, container_uuid="root",
                                                     props=_messages.GuiCheckboxProps(order=2.0, label="x", hint=None,
                                                                                      visible=True, disabled=False)))
            buffer.push(_messages.GuiUpdateMessage("m", {"_markdown": "text"}))
            buffer.push(_messages.GuiUpdateMessage("c", {"value": True, "label": "y"}))
        markdown, checkbox = own.message_from_id.values()
        assert markdown.props._markdown == "text" and (checkbox.value, checkbox.props.label) == (True, "y")
        assert [type(m).__name__ for m in shared.message_from_id.values()] == [
            "GuiMarkdownMessage", "GuiCheckboxMessage", "GuiUpdateMessage", "GuiUpdateMessage"]
        assert shared.message_from_id[0].props._markdown == ""  # the shared replay keeps every write
        own.push(_messages.GuiUpdateMessage("m", {"no_such_prop": 1}))
        with own.buffer_lock:
            own.pop_message_locked(0)  # the markdown is sent
        own.push(_messages.GuiUpdateMessage("m", {"_markdown": "later"}))
        assert [type(m).__name__ for m in own.message_from_id.values()] == [
            "GuiCheckboxMessage", "GuiUpdateMessage", "GuiUpdateMessage"]
    finally:
        loop.close()


_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


def _canonical(value):
    """A GUI value with every uuid replaced (each browser's elements have their own), arrays as
    their dtype and values (where their bytes sat in a websocket frame differs)."""
    if isinstance(value, np.ndarray):
        return value.dtype.str, tuple(value.ravel().tolist())
    if isinstance(value, str):
        return _UUID.sub("<id>", value)
    if isinstance(value, dict):
        return tuple(sorted((k, _canonical(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_canonical(v) for v in value)
    return value


def test_folded_writes_leave_a_browsers_first_screen_as_it_was():
    """A browser's whole GUI (every element's kind, label, value and properties) is the same with
    writes folded into creates as with each write sent on its own, in fewer messages."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    labs = Labs(server, shared=False)
    url = f"ws://127.0.0.1:{server.get_port()}"

    async def screen():
        c = ViserClient(url, scan=True)
        try:
            await c.connect(timeout_s=60)
            await c.wait_for_gui(LAST, timeout_s=120)
            await c.wait_for_gui("Load a design file", timeout_s=120)  # the Explore folder is built last
            deadline = time.monotonic() + 120
            while not first_drawn(c) and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            assert first_drawn(c)
            first = min(g.props["order"] for g in c.gui.values())  # viser counts orders across browsers
            return sorted((_canonical((g.kind, g.label, g.value, {**g.props, "order": g.props["order"] - first}))
                           for g in c.gui.values()), key=repr), c.stats.by_type.get("GuiUpdateMessage", 0)
        finally:
            await c.close()
    try:
        folded, folded_updates = asyncio.run(screen())
        AsyncMessageBuffer.push = viserfix._push
        try:
            plain, plain_updates = asyncio.run(screen())
        finally:
            viserfix.install()
    finally:
        labs.close()
        server.stop()
    assert len(folded) > 100 and folded == plain
    assert folded_updates < plain_updates


def test_property_casts_are_viser_s_own():
    """viserfix.cast_value (built array hints): arrays to the hinted dtype, colors to uint8 (0…1 floats
    scaled to 0…255), tuples of arrays element by element, anything else as it came."""
    f32 = viserfix.cast_value(None, npt.NDArray[np.float32], [1, 2], "points")
    assert f32.dtype == np.float32 and f32.tolist() == [1.0, 2.0]
    assert viserfix.cast_value(None, npt.NDArray[np.float64], (3,), "x").dtype == np.float64
    assert viserfix.cast_value(None, npt.NDArray[np.float16], [0.5], "x").dtype == np.float16
    assert viserfix.cast_value(None, npt.NDArray[np.uint8], np.array([0.0, 1.0]), "colors").tolist() == [0, 255]
    raw = np.array([0.0, 1.0])
    assert viserfix.cast_value(None, npt.NDArray[np.uint8], raw, "mask") is raw  # only colors are scaled
    pair = viserfix.cast_value(None, tuple[npt.NDArray[np.float32], ...], ([1], [2, 3]), "points")
    assert [a.dtype for a in pair] == [np.float32, np.float32] and pair[1].tolist() == [2.0, 3.0]
    assert viserfix.cast_value(None, tuple[float, ...], (1, 2), "x") == (1, 2)
    assert viserfix.cast_value(None, str, "text", "label") == "text"
    again = viserfix.cast_value(None, npt.NDArray[np.uint8], np.array([0.0, 1.0]), "colors")  # the kept answer
    assert again.dtype == np.uint8 and again.tolist() == [0, 255]
    assert viserfix.cast_value(None, npt.NDArray[np.uint8], raw, "mask") is raw
    unhashable = typing.Annotated[float, {"unit": "m"}]
    assert viserfix.cast_value(None, unhashable, 1.5, "x") == 1.5


def test_markdown_text_already_shown_is_neither_parsed_nor_sent(server, monkeypatch):
    """viserfix: an equal markdown text returns at once; a new one is parsed and sent as viser does;
    a removed element still refuses any text."""
    md = server.gui.add_markdown("a")
    assert md._impl.props._markdown == "a"  # viser's add_markdown creates it empty, then sets its text
    sent, parsed = [], []
    monkeypatch.setattr(md, "_queue_update", lambda name, value: sent.append((name, value)))
    parse = _gui_handles._parse_markdown
    monkeypatch.setattr(_gui_handles, "_parse_markdown", lambda text, root: (parsed.append(text), parse(text, root))[1])
    md.content = "a"
    assert md.content == "a" and sent == parsed == []
    md.content = "b"
    md.content = "b"
    assert md.content == "b" and sent == [("_markdown", "b")] and parsed == ["b"]
    md.remove()
    with pytest.raises(RuntimeError):
        md.content = "b"


@pytest.mark.parametrize("values", [(0.5, 1.0, 2.0), (3, None, 0.125), (float("nan"), 0.25), (float("inf"), 7),
                                    ((0.5, 0.25), 1e-9), (np.array([0.001, 2.0]), 1), (np.float32(0.1),), ()])
def test_precision_digits_are_viser_s_own(values):
    """viserfix.precision_digits (plain numbers without numpy) counts what viser's function counts."""
    assert viserfix.precision_digits(*values) == viserfix._covering(*values)
