"""What laboratories share so a class joining at once costs little: one computed result per
Params (app.compute's memo), loop charts and their JSON per result, viser's per-class type hints,
plotly.min.js only when a chart is first shown, and one wake of viser's event loop per frame."""

from __future__ import annotations

import asyncio
import dataclasses
import os
import threading
import typing
import uuid

import numpy as np
import pytest
from viser._messages import GuiUpdateMessage
from viser.infra._async_message_buffer import AsyncMessageBuffer

import beamavc_core as core
from app import charts, viserfix
from app.compute import compute, compute_fresh
from app.lru import LRU
from app.params import Params

from .polling import DEADLINE_S, wait_until


def test_equal_params_share_one_result_equal_to_a_fresh_one():
    p = Params(n=12, sensor=11, actuator=11, sigma_per_s=6.0)
    shared = compute(p)
    assert compute(dataclasses.replace(p)) is shared  # an equal, separately built Params
    fresh = compute_fresh(p)
    np.testing.assert_array_equal(shared.motion.tip_on, fresh.motion.tip_on)
    np.testing.assert_array_equal(shared.motion.at(0.3)[0], fresh.motion.at(0.3)[0])
    np.testing.assert_array_equal(shared.modes.f_hz, fresh.modes.f_hz)
    ref = core.design_pd(core.modal_analysis(core.build_model(core.Beam(), 12)), sensor=11, actuator=11,
                         mode=0, sigma_per_s=6.0)  # the independent reference
    assert shared.design.F == pytest.approx(ref.F, rel=1e-9) and shared.design.T == pytest.approx(ref.T, rel=1e-9)


def test_different_params_never_share():
    p = Params(n=12, sensor=11, actuator=11, sigma_per_s=6.0)
    q = dataclasses.replace(p, sigma_per_s=7.0)
    a, b = compute(p), compute(q)
    assert a is not b and a.params == p and b.params == q
    assert a.design.target.real == pytest.approx(-6.0) and b.design.target.real == pytest.approx(-7.0)


def test_requests_for_one_params_at_once_compute_it_once():
    memo, calls, gate = LRU(4), [], threading.Event()

    def fresh(p):
        calls.append(p)
        assert gate.wait(20)
        return object()
    out = []
    threads = [threading.Thread(target=lambda: out.append(memo.get("same", fresh))) for _ in range(8)]
    for t in threads:
        t.start()
    wait_until(lambda: calls, what="the first computation")
    gate.set()
    for t in threads:
        t.join(20)
    assert len(calls) == 1 and len(out) == 8 and all(o is out[0] for o in out)


def test_a_failed_computation_is_not_remembered_and_the_memo_is_bounded():
    memo, calls = LRU(2), []

    def fresh(p):
        calls.append(p)
        if len(calls) == 1:
            raise core.BeamAVCError("injected")
        return [p]
    with pytest.raises(core.BeamAVCError):
        memo.get("a", fresh)
    first = memo.get("a", fresh)  # computed again, then kept
    assert memo.get("a", fresh) is first and calls == ["a", "a"]
    memo.get("b", fresh)
    memo.get("c", fresh)  # two kept: "a" (least recently used) is dropped
    assert memo.get("a", fresh) is not first and calls == ["a", "a", "b", "c", "a"]


def test_loop_charts_are_built_once_per_result():
    snap = compute(Params(n=8, sensor=7, actuator=7, load_element=7))
    pole, decay = charts.loop_figures(snap)
    assert charts.loop_figures(snap) == (pole, decay) and charts.loop_figures(snap)[0] is pole
    other = compute(Params(n=8, sensor=7, actuator=7, load_element=7, sigma_per_s=7.5))
    assert charts.loop_figures(other)[0] is not pole


def messages(server, kind: str) -> list:
    """The messages of one kind waiting in the module's server's buffer (conftest: one server per module)."""
    buffer = server._websock_server.get_message_buffer()
    with buffer.buffer_lock:
        return [m for m in buffer.message_from_id.values() if type(m).__name__ == kind]


def test_shared_figure_json_is_what_viser_makes(server):
    gui = server.gui
    fig = charts.loop_figures(compute(Params(n=6, sensor=5, actuator=5, load_element=5)))[0]
    own, shared, again = (charts.add(gui, "pole-map") for _ in range(3))
    own.figure = fig  # viser's own setter
    viserfix.set_figure(shared, fig)
    viserfix.set_figure(again, fig)  # from the remembered JSON
    assert shared._plotly_json_str == own._plotly_json_str == again._plotly_json_str
    assert again.figure is fig


@pytest.mark.parametrize("n", [6, 50])
def test_figure_json_is_byte_for_byte_what_viser_makes(server, n):
    """viserfix's one-dumps JSON against viser's setter (dumps, loads, dumps): both loop charts, and a
    figure with NaN, ±inf, numpy arrays, '<>/' and non-ASCII text, a config of its own merged."""
    import plotly.graph_objects as go

    gui = server.gui
    odd = go.Figure(go.Scatter(x=np.array([0.0, 1e-300, 2.5e16]), y=[np.nan, np.inf, -np.inf], name="<b>σ/ω</b>"),
                    layout={"title": {"text": "a < b > c / d — NaN Infinity"}})
    odd.update_layout(xaxis_range=[np.float64(0.1), 3])
    snap = compute(Params(n=n, sensor=n - 1, actuator=n - 1, load_element=n - 1))
    for name, fig in zip(("pole-map", "decay", "pole-map"), (*charts.loop_figures(snap), odd)):
        own = charts.add(gui, name)
        own.figure = fig  # viser's own setter
        assert viserfix.figure_json(fig, own._config) == own._plotly_json_str
    assert viserfix.figure_json(odd, None) == odd.to_json()


def test_type_hints_are_looked_up_once_per_props_class(server):
    viserfix.install()
    a, b = server.gui.add_markdown("a"), server.gui.add_markdown("b")
    assert a._prop_hints is b._prop_hints
    assert a._prop_hints == typing.get_type_hints(type(a._impl.props))
    a.content = "changed"  # viser's setters still work through the hints
    assert a.content == "changed" and a._impl.props._markdown == "changed"


def test_plotly_js_is_sent_when_a_chart_is_first_shown(server):
    from app.laboratory import Laboratory
    from app.scheduler import Scheduler

    scheduler = Scheduler(2, 1)
    try:
        before = len(messages(server, "RunJavascriptMessage"))
        lab = Laboratory(server.gui, server.scene, server.atomic, scheduler)
        assert lab.wait_idle(90)
        assert lab.view.tab == "Beam" and not viserfix.has_chart(lab.panels.tabs["Beam"])
        assert len(messages(server, "RunJavascriptMessage")) == before  # a chart-free first screen
        lab.set_tab("Control")
        sent = messages(server, "RunJavascriptMessage")[before:]
        assert len(sent) == 1 and "Plotly" in sent[0].source[:5000]
        lab.set_tab("Explore")
        lab.set_tab("Control")
        assert len(messages(server, "RunJavascriptMessage")) == before + 1  # once per browser
        lab.close()
    finally:
        scheduler.close()


def test_atomic_blocks_in_one_wakeup_wake_the_event_loop_once(server, monkeypatch):
    viserfix.install()
    buffer = server._websock_server.get_message_buffer()
    real_loop, calls = buffer.event_loop, []

    class Counting:
        def call_soon_threadsafe(self, *args):
            calls.append(args)
            return real_loop.call_soon_threadsafe(*args)
    monkeypatch.setattr(buffer, "event_loop", Counting())
    handles = [server.gui.add_markdown("") for _ in range(5)]
    calls.clear()
    with viserfix.one_wakeup():
        for k, handle in enumerate(handles):
            with server.atomic():
                handle.content = f"frame {k}"
        assert calls == []  # nothing woken inside
    assert len(calls) == 1
    assert wait_until(lambda: buffer.message_event.is_set(), what="the woken buffer")
    assert [h.content for h in handles] == [f"frame {k}" for k in range(5)]


def test_gui_ids_are_distinct_uuid4s_from_one_system_call_per_pool(server, monkeypatch):
    viserfix.install()
    calls, real = [], os.urandom

    def urandom(n):
        calls.append(n)
        return real(n)
    monkeypatch.setattr(viserfix.os, "urandom", urandom)
    ids = [viserfix.make_uuid() for _ in range(3 * viserfix.IDS_PER_CALL)]
    handles = [server.gui.add_markdown(f"{k}") for k in range(20)]  # viser's own handles draw from the pool
    ids += [h._impl.uuid for h in handles]
    assert len(set(ids)) == len(ids)
    assert all(uuid.UUID(i).version == 4 and uuid.UUID(i).variant == uuid.RFC_4122 and str(uuid.UUID(i)) == i
               for i in ids)
    assert len(calls) <= 4 and all(n == 16 * viserfix.IDS_PER_CALL for n in calls)
    for h in handles:
        h.remove()


def test_the_root_server_is_looked_up_once_per_gui(server):
    viserfix.install()
    assert server.gui._root_server() is server
    assert server.gui.__dict__["_root_server_kept"] is server  # kept: no import on the next call
    assert server.gui._root_server() is server


def test_quick_leaves_serialize_every_message_as_viser_does(server, monkeypatch):
    """A laboratory's whole GUI and scene (and a frame) on the wire: the same bytes with viser's
    own `_prepare_for_serialization`."""
    import msgspec
    from viser.infra import _messages as wire

    from app.laboratory import Laboratory
    from app.scheduler import Scheduler

    viserfix.install()
    scheduler = Scheduler(2, 1)
    try:
        lab = Laboratory(server.gui, server.scene, server.atomic, scheduler)
        assert lab.wait_idle(90)
        lab.tick(1.0)
        sent = list(server._websock_server.get_message_buffer().message_from_id.values())

        def wire_bytes():
            out = []
            for m in sent:
                buffers: list = []
                out.append((msgspec.msgpack.encode(m.as_serializable_dict(buffers)), [bytes(b) for b in buffers]))
            return out
        assert wire._prepare_for_serialization is viserfix.serialize_leaf
        quick = wire_bytes()
        monkeypatch.setattr(wire, "_prepare_for_serialization", viserfix._prepare)
        assert quick == wire_bytes()
        assert len(sent) > 200 and any(b for _, b in quick)  # GUI, scene and arrays were compared
        lab.close()
    finally:
        scheduler.close()


def test_message_events_are_set_on_the_event_loop_only():
    """viser sets a buffer's message event from the pushing thread, then again on its loop: the
    first walked the Event's waiters off the loop (a race). Now only the loop's set wakes them, and
    a push from another thread still does."""
    viserfix.install()
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    try:
        buffer = AsyncMessageBuffer(loop, persistent_messages=False)
        event = buffer.message_event
        assert isinstance(event, viserfix.LoopEvent)
        waiter = asyncio.run_coroutine_threadsafe(event.wait(), loop)
        assert wait_until(lambda: len(event._waiters) == 1, what="the waiter parked")
        event.set()  # off the loop: the waiters are left alone
        assert not event.is_set() and not waiter.done()
        loop.call_soon_threadsafe(event.set)
        assert waiter.result(timeout=DEADLINE_S) is True
        loop.call_soon_threadsafe(event.clear)
        assert wait_until(lambda: not event.is_set(), what="the event cleared")
        again = asyncio.run_coroutine_threadsafe(event.wait(), loop)
        buffer.push(GuiUpdateMessage(uuid="nobody", updates={"value": 1.0}))  # viser's push, this thread
        assert again.result(timeout=DEADLINE_S) is True
    finally:
        loop.call_soon_threadsafe(loop.stop)
        thread.join(DEADLINE_S)
        loop.close()


def test_a_message_event_is_not_set_from_a_thread_running_another_event_loop():
    """Off the buffer's own loop is off it, also where another loop runs (its waiters are the buffer loop's)."""
    viserfix.install()
    loop = asyncio.new_event_loop()
    try:
        buffer = AsyncMessageBuffer(loop, persistent_messages=False)

        async def elsewhere():
            buffer.message_event.set()
        asyncio.run(elsewhere())
        assert not buffer.message_event.is_set()
        loop.run_until_complete(elsewhere())  # on its own loop it is set
        assert buffer.message_event.is_set()
    finally:
        loop.close()
