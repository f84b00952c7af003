"""A browser sending malformed or hostile websocket messages must not crash the server, must not
touch another browser's laboratory, and nothing the server sends may contain NaN or inf.

Runs `python -m app` in a subprocess (OPENBLAS_NUM_THREADS=1) and talks viser's protocol with
tests/viser_client.py.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import re
import sys
import time
from pathlib import Path

import msgspec
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from bench_load import Server  # noqa: E402
from tests.viser_client import (ACTUATOR, DURATION, LAST, N_LABEL, PLAY, SENSOR, SIGMA, SPEED,  # noqa: E402
                                ViserClient)

NONFINITE_TEXT = re.compile(r"(?<![\w.])(nan|-?inf|-?infinity)(?![\w])", re.I)


@pytest.fixture(scope="module")
def server():
    srv = Server()
    yield srv
    srv.close()


def run(body, timeout_s: float = 30.0):
    """asyncio.run(body(clients)) where every client opened through `clients` is closed in the end."""
    async def main():
        async with contextlib.AsyncExitStack() as stack:
            await asyncio.wait_for(body(Clients(stack)), timeout_s)
    return asyncio.run(main())


class Clients:
    """Opens clients and registers each one's close with the exit stack (closed even on failure)."""

    def __init__(self, stack: contextlib.AsyncExitStack):
        self._stack = stack

    async def raw(self, url: str) -> ViserClient:
        c = ViserClient(url)
        self._stack.push_async_callback(c.close)
        return await c.connect()

    async def lab(self, url: str, origin: str | None = None) -> ViserClient:
        c = ViserClient(url, scan=True, keep=True, origin=origin)
        self._stack.push_async_callback(c.close)
        await c.connect()
        await c.wait_for_gui(LAST, timeout_s=15)
        assert await until(lambda: first_drawn(c), 20), "the first result was never drawn"
        return c


async def until(predicate, timeout_s: float = 8.0, step_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        await asyncio.sleep(step_s)
    return predicate()


def first_drawn(c: ViserClient) -> bool:
    """The frame loop has drawn a result (it writes the exaggeration readout then)."""
    return any(str(g.props.get("_markdown", "")).startswith("Exaggeration") for g in list(c.gui.values()))


LONG_NUMBER = re.compile(r"\d{25,}")


def text_problems(client: ViserClient) -> list[str]:
    """NaN/inf written as text (markdown, labels), or absurd 25+-digit numbers, in anything received.

    A "**Not applied:**" status that names the rejected non-finite input is allowed to say nan/inf."""
    out = []
    for m in client.kept:
        if m.get("type") == "RunJavascriptMessage":  # library code (plotly.min.js), not text a user reads
            continue
        for s in _strings(m):
            hit = LONG_NUMBER.search(s)
            if hit is None and not s.startswith("**Not applied:**"):
                hit = NONFINITE_TEXT.search(s)
            if hit:
                out.append(f"{m.get('type')}: …{s[max(0, hit.start() - 60):][:160]}…")
    return out


def _strings(obj):
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _strings(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _strings(v)


def markdown(c: ViserClient) -> list[str]:
    return [str(g.props.get("_markdown", "")) for g in list(c.gui.values()) if g.kind == "GuiMarkdownMessage"]


async def victim_still_works(victim: ViserClient) -> None:
    """The victim's design follows its own σ (a new result is shown), and its Play gives frames."""
    sigma = 7.3 if victim.value(SIGMA) != 7.3 else 6.1
    await victim.set(SIGMA, sigma)
    assert await until(lambda: any(f"−{sigma}" in md for md in markdown(victim)), 20), \
        f"the readouts did not show the new target σ = {sigma}: {markdown(victim)[:6]}"
    frames = victim.stats.beam_frames
    await victim.click(PLAY)
    assert await until(lambda: victim.stats.beam_frames > frames + 10), "victim's Play gives no frames"
    assert victim.alive, victim.closed_reason


async def fresh_client_answers(clients: Clients, url: str) -> None:
    c = await clients.lab(url)
    await c.click(PLAY)
    assert await until(lambda: c.stats.beam_frames > 5), "a fresh client gets no frames"
    assert not c.stats.bad, c.stats.bad[:5]


def test_protocol_garbage_does_not_crash_server_or_touch_others(server):
    async def body(clients):
        victim = await clients.lab(server.url)
        garbage = [
            b"\x00\x01\x02garbage\xff\xfe",                                   # not msgpack
            "a text frame, not bytes",                                          # str frame
            msgspec.msgpack.encode([1, 2, 3]),                                  # msgpack, not a dict
            msgspec.msgpack.encode({"no": "type"}),                             # no "type"
            msgspec.msgpack.encode({"type": "NoSuchMessage", "x": 1}),          # unknown type
            msgspec.msgpack.encode({"type": "GuiUpdateMessage"}),               # missing fields
            msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": 5, "updates": [1]}),
            msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": "x"}),
            msgspec.msgpack.encode({"type": "ResetGuiMessage"}),                # server->client only
            b"\xc1" * 1000,                                                     # never-used msgpack byte
            msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "u" * 100_000, "updates": {}}),
        ]
        for data in garbage:  # a new connection for each: viser closes a socket after bad input
            attacker = await clients.raw(server.url)
            with contextlib.suppress(Exception):
                await attacker.send_raw(data)
            await asyncio.sleep(0.05)
            await attacker.close()
        assert server.proc.poll() is None, "server process died"
        await victim_still_works(victim)
        await fresh_client_answers(clients, server.url)
        assert not victim.stats.bad, victim.stats.bad[:5]

    run(body, 60)


def test_hostile_gui_values_are_contained(server):
    async def body(clients):
        victim = await clients.lab(server.url)
        attacker = await clients.lab(server.url)
        n, sigma = attacker.uuid(N_LABEL), attacker.uuid(SIGMA)
        await asyncio.sleep(0.5)
        victim_frames = victim.stats.beam_frames
        upd = lambda uuid, value: {"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}}  # noqa: E731
        hostile = [
            upd(n, 1e9), upd(n, -5), upd(n, 0), upd(n, float("nan")), upd(n, float("inf")), upd(n, 1e308),
            upd(sigma, float("nan")), upd(sigma, float("inf")), upd(sigma, -1e300), upd(sigma, "abc"),
            upd(sigma, [1, 2]), upd(sigma, None), upd(sigma, {"a": 1}),
            upd(attacker.uuid(SENSOR), 1e6), upd(attacker.uuid(ACTUATOR), -1e6),
            upd(attacker.uuid(DURATION), 1e308), upd(attacker.uuid(SPEED), 1e6),
            upd(attacker.uuid("Length L (m)"), 1e300), upd(attacker.uuid("Thickness h (m)"), 0.0),
            upd(attacker.uuid("Density ρ (kg/m³)"), -1.0), upd(attacker.uuid("Young's modulus E (GPa)"), 1e-300),
            upd(attacker.uuid("Show"), "no such view"), upd(attacker.uuid("Load case"), "no such case"),
            upd(attacker.uuid("Integrator"), "no such method"), upd(attacker.uuid("Joint stiffness"), "bogus"),
            upd(attacker.uuid("Ω = ω_d"), "yes"),
            upd("no-such-uuid", 1.0),
            {"type": "GuiUpdateMessage", "uuid": sigma, "updates": {"no_such_prop": 1}},
            {"type": "GuiUpdateMessage", "uuid": sigma, "updates": {"max": float("nan")}},
            upd(victim.uuid(PLAY), True),  # another browser's handle: must do nothing
            upd(victim.uuid(N_LABEL), 3),
            {"type": "SceneNodeUpdateMessage", "name": "/beams/elements",
             "updates": {"batched_positions": float("nan")}, "owner": ""},
            {"type": "ViewerCameraMessage", "wxyz": [float("nan")] * 4, "position": [float("inf")] * 3,
             "fov": float("nan"), "near": -1.0, "far": float("nan"), "image_height": -1, "image_width": 0,
             "look_at": [float("nan")] * 3, "up_direction": [0.0, 0.0, 0.0]},
        ]
        for m in hostile:
            if attacker.alive:
                await attacker.send(m)
                await asyncio.sleep(0.02)
        # Rapid fire: 1 000 σ and N updates as fast as the socket takes them.
        for k in range(1000):
            if not attacker.alive:
                break
            await attacker.send(upd(sigma, 0.1 + (k % 500) * 0.1) if k % 2 else upd(n, 1 + k % 200))
        await asyncio.sleep(1.0)
        assert server.proc.poll() is None, "server process died"
        assert victim.stats.beam_frames <= victim_frames + 2, "another browser's Play started this laboratory"
        await victim_still_works(victim)
        assert victim.value(N_LABEL) == 10, "another browser changed this browser's N"
        await fresh_client_answers(clients, server.url)
        # The attacker's own laboratory recovers once it sends sane values again.
        if attacker.alive:
            await attacker.set(SIGMA, 5.0)
            await attacker.set(N_LABEL, 12)
            assert await until(lambda: attacker.by_label[SENSOR].props.get("max") == 12), \
                "attacker's own laboratory did not recover after sane input"
        for who, c in (("victim", victim), ("attacker", attacker)):
            assert not c.stats.bad, f"{who} received non-finite numbers: {c.stats.bad[:8]}"
            assert not text_problems(c), f"{who} received NaN/inf as text: {text_problems(c)[:5]}"

    run(body, 90)


def test_hostile_values_raise_no_tracebacks_in_app_code(server):
    """Bad values must become a status message, not an exception in a laboratory callback."""
    async def body(clients):
        c = await clients.lab(server.url)
        before = server.stderr()
        for label, value in ((N_LABEL, float("nan")), (N_LABEL, float("inf")), (SIGMA, 5.5),
                             ("Load case", "no such case"), (SIGMA, 5.6), ("Integrator", "no such method"),
                             (SIGMA, 5.7)):
            await c.set(label, value)
            await asyncio.sleep(0.2)
        await asyncio.sleep(0.5)
        new = server.stderr()[len(before):]
        app_frames = [ln for ln in new.splitlines() if "/app/" in ln and "File " in ln]
        assert not app_frames, "app code raised on hostile input:\n" + new[-3000:]

    run(body, 30)


def test_server_sends_no_nonfinite_in_normal_use(server):
    """Extreme but legal inputs (tiny/huge σ, N = 200, every view) never put NaN/inf on the wire."""
    async def body(clients):
        c = await clients.lab(server.url)
        for label, value in ((N_LABEL, 200), (SIGMA, 50.0), (SIGMA, 0.1), ("Show", "Beam"),
                             ("Show", "Modes"), ("Show mode", 200), ("Show", "Control"), (N_LABEL, 1),
                             ("Gravity g (m/s²)", 0.0), ("Force (N) / impulse (N s)", 0.0)):
            await (c.show(value) if label == "Show" else c.set(label, value))
            await asyncio.sleep(0.3)
        await c.click(PLAY)
        await asyncio.sleep(1.0)
        assert c.alive
        assert not c.stats.bad, c.stats.bad[:8]
        assert not text_problems(c), text_problems(c)[:5]

    run(body, 40)


def test_server_survives(server):
    assert server.proc.poll() is None
    assert math.isfinite(server.cpu_s())


HOSTILE_KEYS = ({"gui_api": 0}, {"value": 1.0, "gui_api": 0}, {"_impl": None}, {"update_cb": []},
                {"value": 120.0, "visible": False}, {"removed": True}, {"uuid": "x"}, {})


@pytest.mark.parametrize("shared", [False, True], ids=["per-browser", "shared"])
def test_unknown_update_keys_never_stop_recomputation(shared):
    """viser applies any key of `updates` to the handle's state; {"gui_api": 0} on Ω used to make
    every later recomputation raise inside its job, silently, for good (with --shared: for all)."""
    srv = Server(shared=shared)
    try:
        async def body(clients):
            c = await clients.lab(srv.url)
            omega = c.uuid("Ω (rad/s)")
            for updates in HOSTILE_KEYS:
                for uuid in (omega, c.uuid(SIGMA), c.uuid(PLAY)):
                    await c.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": updates})
            for _ in range(2):  # it keeps recomputing, change after change
                await victim_still_works(c)
            await fresh_client_answers(clients, srv.url)

        run(body, 90)
        assert srv.proc.poll() is None
        assert "Traceback" not in srv.stderr(), srv.stderr()[-3000:]
    finally:
        srv.close()


def test_gui_fuzz_leaves_no_traceback_and_at_most_one_line_per_cause(server):
    """Every input of one laboratory × hostile values (incl. "Show mode" = −1e308, which used to
    print a traceback every frame): nothing on stderr but one-line notes, none repeated."""
    values = (-1e308, 1e308, -1, 0, 0.5, 1e9, float("nan"), float("inf"), "abc", "", None, True, [1, 2],
              {"a": 1}, "x" * 5000, -5, 3, 2**63)

    async def body(clients):
        c = await clients.lab(server.url)
        before = len(server.stderr())
        rng = random.Random(13)
        inputs = [g for g in c.gui.values() if g.kind in ("GuiSliderMessage", "GuiNumberMessage", "GuiDropdownMessage",
                                                          "GuiCheckboxMessage", "GuiTextMessage")]
        assert len(inputs) >= 20
        for g in inputs:
            for v in rng.sample(values, len(values)):
                await c.send({"type": "GuiUpdateMessage", "uuid": g.uuid, "updates": {"value": v}})
        await c.show("Modes")
        await c.send({"type": "GuiUpdateMessage", "uuid": c.uuid("Show mode"), "updates": {"value": -1e308}})
        frames = c.stats.by_type.get("SceneNodeUpdateMessage", 0)
        assert await until(lambda: c.stats.by_type.get("SceneNodeUpdateMessage", 0) > frames + 30, 20), \
            "the Mode view does not animate after the fuzz"
        await c.click("Reset")  # the fuzz left values the core refuses (said in the status); start over
        await c.show("Control")
        for sigma in (7.3, 6.1, 7.3):  # the Reset runs on viser's thread pool and may land after a σ
            await c.set(SIGMA, sigma)
            if await until(lambda s=sigma: any(f"−{s} ±" in md for md in markdown(c)), 10):
                break
        else:
            raise AssertionError(f"the laboratory no longer recomputes after the fuzz: {markdown(c)[:6]}")
        new = server.stderr()[before:]
        assert "Traceback" not in new, new[-3000:]
        lines = [ln for ln in new.splitlines() if ln.strip()]
        assert len(lines) == len(set(lines)), f"a cause was logged twice: {lines}"
        assert server.proc.poll() is None

    run(body, 120)


def test_explore_buttons_before_the_first_result_say_so(server):
    """Clicks from the moment the Explore controls exist until the first result: a plain message,
    never a traceback. (The build race itself — a click between Explore's wiring and the
    laboratory's `snapshot` attribute, seen 4 times in 100 probe joins — is closed by setting the
    attribute first; this test does not hit that window reliably.)"""
    buttons = ("Compute placement map", "Compute stability region", "Show convergence with N",
               "Download design (JSON)", "Download modes (CSV)", "Download simulation (CSV)")

    async def body(clients):
        before = len(server.stderr())
        for _ in range(6):
            c = await clients.raw(server.url)
            await c.wait_for_gui("Load a design file", timeout_s=30)  # Explore's last control: wired next
            deadline = time.monotonic() + 30
            while not first_drawn(c) and time.monotonic() < deadline:  # click on until the first result
                for label in buttons:
                    await c.click(label)
                await asyncio.sleep(0.002)
            await c.close()
        c = await clients.lab(server.url)
        new = server.stderr()[before:]
        assert "Traceback" not in new and "AttributeError" not in new, new[-3000:]
        assert not any("NoneType" in md for md in markdown(c))

    run(body, 120)
