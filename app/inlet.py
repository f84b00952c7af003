"""Every message a browser sends passes here before viser sees it: malformed GUI updates are
dropped, values clamped to their control's range, floods coalesced, uploads bounded.

viser 1.1.1 applies every key of a GuiUpdateMessage's `updates` to the handle's state (a key
such as "gui_api" silently breaks the laboratory), casts values with the current value's type
(an exception on its event loop for "abc"), and buffers upload parts up to any declared size.
An `Inlet` wraps one connection's `recv` (see `listen._Connection`) and returns only messages
that are safe, at a bounded rate per browser: excess GUI updates, drags and camera moves are
coalesced (the newest per control wins), so nothing is queued without bound. A browser sending
far more than that (READS_PER_TURN per released message) is simply not read for a while: its
socket fills and its sends wait, costing this server nothing.
"""

from __future__ import annotations

import asyncio
import math
import time

import msgspec

from . import costs

RATE_PER_S = 30.0  # GUI updates, drag updates and camera moves of one browser, each
BURST = 30
READS_PER_TURN = 32  # messages read (and coalesced) per released one while some wait: a flood is left unread
HELD_MAX = 64  # coalesced messages waiting per browser (distinct controls); the oldest is dropped
TEXT_MAX = 1000  # characters of a text value
UPLOADS_OPEN_MAX = 4
_MB = 2**20


class Bucket:
    """A token bucket: `rate` per second, at most `burst` at once."""

    def __init__(self, rate: float, burst: float):
        self.rate, self.burst, self.tokens, self.last = rate, burst, burst, time.monotonic()

    def _fill(self) -> None:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now

    def take(self) -> bool:
        self._fill()
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False

    def wait_s(self) -> float:
        self._fill()
        return max(0.0, (1.0 - self.tokens) / self.rate)


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    x = float(value)
    return x if math.isfinite(x) else None


def clean_value(handle, value):
    """The value clamped to what this control can hold, or None to drop the update (also for a
    disabled control: no browser can change one)."""
    if getattr(handle, "disabled", False):
        return None
    current = handle.value
    if isinstance(current, bool):
        return value if isinstance(value, bool) else None
    if isinstance(current, (int, float)):
        x = _number(value)
        if x is None:
            return None
        low, high = _number(getattr(handle, "min", None)), _number(getattr(handle, "max", None))
        x = x if low is None else max(x, low)
        x = x if high is None else min(x, high)
        return int(round(x)) if isinstance(current, int) else x
    if isinstance(current, str):
        options = getattr(handle, "options", None)
        if not isinstance(value, str) or len(value) > TEXT_MAX:
            return None
        return value if options is None or value in options else None
    if isinstance(current, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(current):
            return None
        xs = [_number(v) for v in value]
        return None if any(x is None for x in xs) else xs
    return None


class Inlet:
    """The gate of one browser's messages (see the module docstring)."""

    def __init__(self, recv):
        self._recv = recv
        self.guis: tuple = ()  # the GuiApis whose controls this browser may set
        self.say = lambda text: None  # a message in this browser (uploads refused)
        self.expire = lambda transfer_uuid: None  # forget a dropped upload's parts in viser
        self._buckets = {kind: Bucket(RATE_PER_S, BURST) for kind in ("gui", "drag", "camera")}
        self._held: dict[tuple, tuple[str, bytes]] = {}
        self._cameras = 0
        self._reads_held = 0  # messages read since the last release while some were held
        self._uploads: dict[str, list] = {}  # transfer uuid -> [bytes declared, received, started, parts left]
        self.declared_bytes = 0
        self.dropped = 0

    def attach(self, guis: tuple, say, expire) -> None:
        self.guis, self.say, self.expire = guis, say, expire

    async def recv(self):
        while True:
            self._expire_uploads()
            ready = self._release()
            if ready is not None:
                return ready
            now = time.monotonic()
            waits = [self._buckets[k].wait_s() for k, _ in self._held.values()]
            if waits and self._reads_held >= READS_PER_TURN:  # flooding: its socket waits, not this loop
                await asyncio.sleep(max(0.0, min(waits)))
                continue
            self._reads_held = self._reads_held + 1 if waits else 0
            waits += [s[2] + costs.UPLOAD_TIMEOUT_S - now for s in self._uploads.values()]
            wait = max(0.0, min(waits)) if waits else None
            try:
                raw = await (self._recv() if wait is None else asyncio.wait_for(self._recv(), wait + 1e-3))
            except asyncio.TimeoutError:  # a held message's turn, or an upload's time, came (recv is cancel-safe)
                continue
            out = self._admit(raw)
            if out is not None:
                return out

    def _release(self) -> bytes | None:
        for key, (kind, raw) in self._held.items():
            if self._buckets[kind].take():
                del self._held[key]
                self._reads_held = 0
                return raw
        return None

    def _limit(self, kind: str, key: tuple, raw: bytes) -> bytes | None:
        """Pass raw now if its bucket allows and nothing of its key waits; else hold it (newest wins)."""
        if key not in self._held and self._buckets[kind].take():
            return raw
        self._held.pop(key, None)
        self._held[key] = (kind, raw)
        if len(self._held) > HELD_MAX:
            del self._held[next(iter(self._held))]
        self.dropped += 1
        return None

    def _admit(self, raw):
        """raw, a cleaned copy, or None (dropped). Undecodable input goes on: viser closes the socket."""
        if not isinstance(raw, bytes):
            return raw
        try:
            msg = msgspec.msgpack.decode(raw)
        except msgspec.DecodeError:
            return raw
        if not isinstance(msg, dict):
            return raw
        kind = msg.get("type")
        if kind == "GuiUpdateMessage":
            clean = self._gui(msg)
            return None if clean is None else self._limit("gui", ("gui", msg["uuid"]), clean)
        if kind == "SceneNodeDragMessage":
            name = str(msg.get("name"))[:200]
            if msg.get("phase") == "update":
                return self._limit("drag", ("drag", name), raw)
            self._held.pop(("drag", name), None)  # start/end carry the position; an update after "end" would re-grab
            return raw
        if kind == "ViewerCameraMessage":
            self._cameras += 1
            return raw if self._cameras == 1 else self._limit("camera", ("camera",), raw)
        if kind == "FileTransferStartUpload":
            return raw if self._upload_start(msg) else None
        if kind == "FileTransferPart":
            return raw if self._upload_part(msg) else None
        return raw

    def _handle(self, uuid: str):
        for gui in self.guis:
            handle = gui._gui_input_handle_from_uuid.get(uuid)
            if handle is not None:
                return handle
        return None

    def _gui(self, msg: dict) -> bytes | None:
        uuid, updates = msg.get("uuid"), msg.get("updates")
        if not isinstance(uuid, str) or not isinstance(updates, dict) or list(updates) != ["value"]:
            return None  # viser would apply any other key to the handle's state
        handle = self._handle(uuid)
        if handle is None:
            return None if self.guis else msgspec.msgpack.encode(msg)
        value = clean_value(handle, updates["value"])
        if value is None:
            return None
        return msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def _upload_start(self, msg: dict) -> bool:
        size, parts, uuid = msg.get("size_bytes"), msg.get("part_count"), msg.get("transfer_uuid")
        if not (isinstance(size, int) and isinstance(parts, int) and isinstance(uuid, str)) or size < 0 \
                or not 0 <= parts <= size // 1024 + 1:
            return False
        if size > costs.UPLOAD_MAX_BYTES:
            self.say(f"**Not loaded:** the file is {size / _MB:.1f} MB; a design file may be at most "
                     f"{costs.UPLOAD_MAX_BYTES / _MB:.0f} MB.")
            return False
        if self.declared_bytes + size > costs.UPLOAD_MAX_PER_CONNECTION or len(self._uploads) >= UPLOADS_OPEN_MAX:
            self.say(f"**Not loaded:** this browser has sent {self.declared_bytes / _MB:.1f} MB of files "
                     f"(the limit is {costs.UPLOAD_MAX_PER_CONNECTION / _MB:.0f} MB per connection); reload the page.")
            return False
        self.declared_bytes += size
        if parts:
            self._uploads[uuid] = [size, 0, time.monotonic(), parts]
        return True

    def _upload_part(self, msg: dict) -> bool:
        uuid, content = msg.get("transfer_uuid"), msg.get("content")
        state = self._uploads.get(uuid)
        if state is None or not isinstance(content, bytes):
            return False
        state[1] += len(content)
        state[3] -= 1
        if state[1] > state[0] or (state[3] == 0) != (state[1] == state[0]):  # not what it declared: drop it
            del self._uploads[uuid]
            self.expire(uuid)
            return False
        if state[3] == 0:
            del self._uploads[uuid]
        return True

    def _expire_uploads(self) -> None:
        now = time.monotonic()
        for uuid in [u for u, s in self._uploads.items() if now - s[2] > costs.UPLOAD_TIMEOUT_S]:
            del self._uploads[uuid]
            self.expire(uuid)
            self.say(f"**Not loaded:** the upload did not finish within {costs.UPLOAD_TIMEOUT_S:.0f} s.")
