"""The inlet every browser message passes: key filter, clamping, coalescing, upload bounds."""

from __future__ import annotations

import asyncio
import time
from types import SimpleNamespace

import msgspec
import pytest

from app import costs
from app.inlet import BURST, Inlet, clean_value

enc = msgspec.msgpack.encode


def handle(value, **props):
    return SimpleNamespace(value=value, disabled=props.pop("disabled", False), **props)


@pytest.mark.parametrize("h, value, expected", [
    (handle(1, min=1, max=10), -1e308, 1),       # "Show mode" = −1e308 → the first mode
    (handle(1, min=1, max=10), 1e308, 10),
    (handle(1, min=1, max=10), 3.6, 4),
    (handle(5.0, min=0.1, max=50.0), float("nan"), None),
    (handle(5.0, min=0.1, max=50.0), "abc", None),
    (handle(5.0, min=0.1, max=50.0), True, None),  # a bool is not a number here
    (handle(100.0, min=0.0, disabled=True), 5.0, None),  # no browser can change a disabled control
    (handle(False), True, True),
    (handle(False), 1, None),
    (handle("Control", options=("Static", "Mode", "Control")), "Mode", "Mode"),
    (handle("Control", options=("Static", "Mode", "Control")), "no such view", None),
    (handle("text"), "x" * 5000, None),
    (handle((1.0, 2.0)), [3, 4], [3.0, 4.0]),
    (handle((1.0, 2.0)), [3], None),
])
def test_values_are_clamped_or_dropped(h, value, expected):
    assert clean_value(h, value) == expected


class Feed:
    """A fake websocket recv: returns queued frames, then waits."""

    def __init__(self, frames):
        self.q = asyncio.Queue()
        for f in frames:
            self.q.put_nowait(f)

    async def recv(self):
        return await self.q.get()


def collect(inlet: Inlet, seconds: float) -> list:
    async def main():
        got, t_end = [], time.monotonic() + seconds
        while time.monotonic() < t_end:
            try:
                got.append(await asyncio.wait_for(inlet.recv(), max(0.01, t_end - time.monotonic())))
            except asyncio.TimeoutError:
                break
        return got
    return asyncio.run(main())


def test_unknown_keys_are_dropped_and_floods_coalesce_to_the_newest():
    sigma = handle(5.0, min=0.1, max=50.0)
    frames = [enc({"type": "GuiUpdateMessage", "uuid": "s", "updates": {"gui_api": 0}}),
              enc({"type": "GuiUpdateMessage", "uuid": "s", "updates": {"value": 1.0, "visible": False}})]
    frames += [enc({"type": "GuiUpdateMessage", "uuid": "s", "updates": {"value": 0.1 * k}}) for k in range(1, 1001)]
    feed = Feed(frames)
    inlet = Inlet(feed.recv)
    inlet.attach((SimpleNamespace(_gui_input_handle_from_uuid={"s": sigma}),), lambda text: None, lambda t: None)
    got = [msgspec.msgpack.decode(m) for m in collect(inlet, 1.0)]
    assert all(list(m["updates"]) == ["value"] for m in got)
    assert BURST <= len(got) <= BURST + 40, len(got)  # 1 000 updates in a second: about 30 + 30 pass
    assert got[-1]["updates"]["value"] == 50.0  # the newest (100, clamped to the slider's max) arrives
    assert all(0.1 <= m["updates"]["value"] <= 50.0 for m in got[:-1])


def test_uploads_are_refused_by_declared_size_and_liars_dropped():
    said, expired = [], []
    start = lambda tid, size, parts: enc({"type": "FileTransferStartUpload", "transfer_uuid": tid,  # noqa: E731
                                          "source_component_uuid": "u", "filename": "f", "mime_type": "x",
                                          "part_count": parts, "size_bytes": size})
    part = lambda tid, n: enc({"type": "FileTransferPart", "transfer_uuid": tid, "source_component_uuid": "u",  # noqa: E731
                               "part_index": 0, "content": b"\0" * n})
    frames = [start("big", 100 * 2**20, 200), part("big", 1000), start("liar", 10, 1), part("liar", 11),
              start("short", 10, 1), part("short", 9), start("ok", 100, 1), part("ok", 100)]
    inlet = Inlet(Feed(frames).recv)
    inlet.attach((), said.append, expired.append)
    got = [msgspec.msgpack.decode(m)["transfer_uuid"] for m in collect(inlet, 0.5)]
    assert got == ["liar", "short", "ok", "ok"]  # big refused with its parts; parts that lie dropped
    assert expired == ["liar", "short"] and "at most 1 MB" in said[0]
    assert inlet.declared_bytes == 120 <= costs.UPLOAD_MAX_PER_CONNECTION


def test_an_unfinished_upload_is_dropped_after_its_timeout(monkeypatch):
    """The browser goes silent mid-upload: its parts are forgotten (viser's buffer too) in time."""
    monkeypatch.setattr(costs, "UPLOAD_TIMEOUT_S", 0.2)
    said, expired = [], []
    frames = [enc({"type": "FileTransferStartUpload", "transfer_uuid": "slow", "source_component_uuid": "u",
                   "filename": "f", "mime_type": "x", "part_count": 2, "size_bytes": 2000}),
              enc({"type": "FileTransferPart", "transfer_uuid": "slow", "source_component_uuid": "u",
                   "part_index": 0, "content": b"\0" * 500})]
    inlet = Inlet(Feed(frames).recv)
    inlet.attach((), said.append, expired.append)
    got = collect(inlet, 1.0)  # two frames pass, then silence: the inlet wakes itself for the timeout
    assert len(got) == 2 and expired == ["slow"] and "did not finish" in said[0]
