"""A minimal viser websocket client (for load tests and hostile-input tests; 127.0.0.1 only).

Protocol, as implemented by the installed viser (infra/_infra.py):
  * connect to ws://host:port with subprotocol ``viser-v<viser.__version__>`` (anything else is closed 1002);
  * the client must then send one ``ViewerCameraMessage``: only on the first one does viser's
    ``_viser.py`` register the client and run ``on_client_connect`` (so: build our Laboratory); then
    the server replays its persistent (broadcast) messages, then a
    ``ReplayDoneMessage``; per-client messages (our laboratory's GUI and scene) arrive on the same socket;
  * server -> client frames are "hybrid": [u64 LE raw msgpack size][u64 LE zstd size][zstd(msgpack)]
    [8-byte aligned raw binary buffers]; the msgpack is ``{"messages": [...], "timestampSec": t,
    "binaryBufferLengths": [...]}`` and numpy arrays appear as ``{"__binary_index": i, "dtype": "<f4"}``;
  * client -> server is a plain msgpack dict with a ``"type"`` key, e.g.
    ``{"type": "GuiUpdateMessage", "uuid": <gui uuid>, "updates": {"value": 50}}``; a button press is
    ``updates={"value": True}``.
A new beam frame is a ``SceneNodeUpdateMessage`` for ``/beams/elements`` carrying ``batched_positions``.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np
import viser
import websockets
import zstandard

FRAME_NODE = "/beams/elements"  # app/scene.py LabScene.MOVING
SUBPROTOCOL = f"viser-v{viser.__version__}"
_ZSTD = zstandard.ZstdDecompressor()


def decode_frame(data: bytes, arrays: bool = True) -> list[dict]:
    """One websocket frame from the server -> its list of message dicts (arrays as numpy if asked)."""
    raw_size = int.from_bytes(data[0:8], "little")
    comp_size = int.from_bytes(data[8:16], "little")
    inner = msgspec.msgpack.decode(_ZSTD.decompress(data[16:16 + comp_size], max_output_size=raw_size))
    messages = inner["messages"]
    if not arrays or not inner.get("binaryBufferLengths"):
        return messages
    buffers, offset = [], 16 + comp_size
    for length in inner["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        buffers.append(data[offset:offset + length])
        offset += length
    return [_resolve(m, buffers) for m in messages]


def _resolve(obj: Any, buffers: list[bytes]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            return np.frombuffer(buffers[obj["__binary_index"]], dtype=np.dtype(obj["dtype"]))
        return {k: _resolve(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve(v, buffers) for v in obj]
    return obj


def non_finite(obj: Any, path: str = "") -> list[str]:
    """Paths of every NaN/inf float or array element inside a decoded message."""
    out: list[str] = []
    if isinstance(obj, float):
        if not math.isfinite(obj):
            out.append(f"{path}={obj}")
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and not np.all(np.isfinite(obj)):
            out.append(f"{path}: array with {int(np.sum(~np.isfinite(obj)))} non-finite")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            out.extend(non_finite(v, f"{path}.{k}"))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out.extend(non_finite(v, f"{path}[{i}]"))
    return out


@dataclass
class Gui:
    uuid: str
    kind: str
    label: str
    value: Any
    props: dict


@dataclass
class ClientStats:
    ws_frames: int = 0
    bytes: int = 0
    messages: int = 0
    beam_frames: int = 0
    frame_times: list = field(default_factory=list)
    by_type: dict = field(default_factory=dict)
    bad: list = field(default_factory=list)  # non-finite findings (scan mode only)


class ViserClient:
    """Connect, keep a GUI table (label -> uuid/value), count frames/bytes, send GUI updates."""

    def __init__(self, url: str, scan: bool = False, keep: bool = False, origin: str | None = None):
        self.url, self.scan, self.keep, self.origin = url, scan, keep, origin
        self.ws = None
        self.gui: dict[str, Gui] = {}
        self.by_label: dict[str, Gui] = {}
        self.stats = ClientStats()
        self.replay_done = asyncio.Event()
        self.kept: list[dict] = []
        self.drag_owner: dict[str, str] = {}  # scene node name -> owner to echo in drag messages
        self.closed_reason: str | None = None
        self.refusals: set[str] = set()  # distinct "**Not done:** …" texts the app showed (one may fill two markdowns)
        self._task: asyncio.Task | None = None
        self.counting = True

    async def connect(self, timeout_s: float = 10.0) -> "ViserClient":
        self.ws = await asyncio.wait_for(
            websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=64 * 2**20, origin=self.origin,
                               compression=None, open_timeout=timeout_s), timeout_s)
        self._task = asyncio.create_task(self._recv_loop())
        await self.send_camera()  # viser registers a client (and runs on_client_connect) on its first camera
        return self

    async def send_camera(self) -> None:
        await self.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0],
                         "position": [0.12, -0.9, 0.42], "fov": 1.0, "near": 0.01, "far": 100.0,
                         "image_height": 720, "image_width": 1280, "look_at": [0.12, 0.0, 0.26],
                         "up_direction": [0.0, 0.0, 1.0]})

    async def _recv_loop(self) -> None:
        try:
            async for data in self.ws:
                self._handle(data)
        except websockets.ConnectionClosed as exc:
            self.closed_reason = f"closed: {exc}"
        except Exception as exc:  # decode trouble: record, stop
            self.closed_reason = f"client error: {type(exc).__name__}: {exc}"
        else:
            self.closed_reason = "closed"

    def _handle(self, data: bytes) -> None:
        now = time.monotonic()
        st = self.stats
        messages = decode_frame(data, arrays=self.scan)
        if self.counting:
            st.ws_frames += 1
            st.bytes += len(data)
            st.messages += len(messages)
        frame = False
        for m in messages:
            kind = m.get("type", "?")
            if self.counting:
                st.by_type[kind] = st.by_type.get(kind, 0) + 1
            if self.scan:
                st.bad.extend(f"{kind}{p}" for p in non_finite(m))
            if self.keep:
                self.kept.append(m)
            if kind == "SceneNodeUpdateMessage":
                if m.get("name") == FRAME_NODE and "batched_positions" in m.get("updates", {}):
                    frame = True
            elif kind == "GuiUpdateMessage":
                g = self.gui.get(m.get("uuid"))
                if g is not None:
                    upd = m.get("updates", {})
                    if "value" in upd:
                        g.value = upd["value"]
                    if str(upd.get("_markdown", "")).startswith(REFUSED):
                        self.refusals.add(upd["_markdown"])
                    g.props.update({k: v for k, v in upd.items() if k != "value"})
            elif kind == "SetSceneNodeDragBindingsMessage":
                self.drag_owner[m.get("name")] = m.get("owner", "")
            elif kind == "ReplayDoneMessage":
                self.replay_done.set()
            elif kind.startswith("Gui") and "uuid" in m and "props" in m:
                props = m["props"] if isinstance(m["props"], dict) else {}
                label = props.get("label") or ""
                g = Gui(m["uuid"], kind, label, m.get("value", props.get("content")), dict(props))
                self.gui[g.uuid] = g
                if label:
                    self.by_label[label] = g
                if kind == "GuiButtonGroupMessage":  # each option clicks its group (e.g. PLAY)
                    for option in props.get("options", ()):
                        self.by_label.setdefault(option, g)
        if frame and self.counting:
            st.beam_frames += 1
            st.frame_times.append(now)

    def uuid(self, label: str) -> str:
        return self.by_label[label].uuid

    def value(self, label: str) -> Any:
        return self.by_label[label].value

    def markdown_uuids(self) -> list[str]:
        return [g.uuid for g in self.gui.values() if g.kind == "GuiMarkdownMessage"]

    def content(self, uuid: str) -> Any:
        g = self.gui[uuid]
        return g.props.get("content", g.value)

    async def wait_for_gui(self, label: str, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while label not in self.by_label:
            if time.monotonic() > deadline or self.closed_reason:
                raise TimeoutError(f"no GUI element labelled {label!r} ({self.closed_reason})")
            await asyncio.sleep(0.02)

    async def send(self, message: dict) -> None:
        await self.ws.send(msgspec.msgpack.encode(message))

    async def send_raw(self, data: bytes | str) -> None:
        await self.ws.send(data)

    async def set(self, label: str, value: Any) -> None:
        await self.send({"type": "GuiUpdateMessage", "uuid": self.uuid(label), "updates": {"value": value}})

    async def click(self, label: str) -> None:
        """Click a button, or the option `label` of a button group."""
        group = self.by_label[label].kind == "GuiButtonGroupMessage"
        await self.set(label, label if group else True)

    async def show(self, tab: str) -> None:
        """Click the tab bar's button of `tab`: its label with the ○/● mark the server last sent."""
        options = self.by_label["Show"].props.get("options", ())
        await self.set("Show", next((o for o in options if o[2:] == tab), tab))

    async def close(self) -> None:
        if self.ws is not None:
            await self.ws.close()
        if self._task is not None:
            try:
                await asyncio.wait_for(self._task, 5)
            except (asyncio.TimeoutError, Exception):
                self._task.cancel()

    @property
    def alive(self) -> bool:
        return self.closed_reason is None


# Labels in app/panels.py
N_LABEL, PLAY, SENSOR, SIGMA = "N elements", "▶ Play", "Sensor r", "Target σ (1/s)"
DURATION, SPEED, ACTUATOR = "Duration (s)", "Playback speed (log₁₀)", "Actuator q"
REFUSED = "**Not done:**"  # how the app's panels say a request was refused (app/explore.py, robust.py)
LAST = "Gravity g (m/s²)"  # the last control app/panels.py creates: wait for it before using any
