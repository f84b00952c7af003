"""Two measured costs of building a laboratory in viser 1.1.1, paid once per process instead.

- `AssignablePropsBase._prop_hints` is a `functools.cached_property`: `typing.get_type_hints`
  runs once per handle *instance* (it compiles every annotation string), about half of the time
  it takes to build a laboratory's ~120 controls. Here it is one lookup per props *class* (the
  hints of a class never change; viser only reads the dict).
- `GuiApi.add_plotly` sends plotly.min.js (3.5 MB, read from disk each time) with a browser's
  first chart: zstd alone takes ~70 ms per browser on viser's event loop, so a class joining at
  once stalls every animation. Here it is read once, and sent to a browser only when a container
  holding charts is first shown (`send_plotly_js`): viser's client mounts no child of a hidden
  folder, so a chart in a hidden tab needs no Plotly yet.

- Every `atomic()` block a thread ends wakes viser's event loop through its self-pipe: a system
  call that lets go of the GIL, and getting it back waits behind any busy thread (up to the 5 ms
  switch interval each time). Inside `one_wakeup` (the frame loop: one block per laboratory)
  the buffers are woken together by one call at the end.

- `GuiApi._root_server` imports `ViserServer` on every call (~380 calls per laboratory, each a
  trip through the import system): here the answer is kept per GuiApi (its owner never changes).
- Every GUI and scene handle gets a `uuid.uuid4()`: one `os.urandom` system call each (~150 per
  laboratory), each letting go of the GIL and waiting to get it back while a class joins. Here
  the random bytes come from a pool filled by one call per IDS_PER_CALL ids (still uuid4s).

- `_prepare_for_serialization` (viser's message → dict, on its event loop for every message to
  every browser: 60 % of the loop's time while a class joins) runs a dozen type checks on each
  string, number and None it meets: here those leaves return at once (`serialize_leaf`), the
  same values viser would make; everything else goes to viser's own function.

- `AssignablePropsBase._cast_value_recursive` (every property write) builds four
  `npt.NDArray[...]` aliases and compares the hint with them, each a trip through `typing`: here
  the answer is kept per hint and property name (`cast_value`, otherwise viser's function).
- `GuiMarkdownHandle.content` parses the text for images at every write, also of the text it
  already shows (then nothing is sent): here an equal text returns at once.

- `_compute_precision_digits_covering` (each number input and slider: its value, bounds and
  step) puts every plain number through numpy: here a float or int goes straight to viser's
  digit count (`precision_digits`).

- A GUI element's first properties are sent as it is created, then each write (a markdown's
  text, a value, a label…) is one more `GuiUpdateMessage`: a quarter of the ~250 messages of a
  laboratory's first screen. While the element's create message still waits in a browser's own
  buffer (always so while its laboratory is built: one atomic block), a write is folded into it
  (`folding_push`): the browser gets the same element, in one message.

- viser sets a buffer's `message_event` (an `asyncio.Event`) from whichever thread pushes a
  message, then wakes it again on the event loop (`call_soon_threadsafe`, at once or when the
  atomic block ends). The first `set` walks the Event's waiters from a foreign thread while the
  loop adds and removes them: "deque mutated during iteration", seen in a frame while a class
  joined. Here the event is a `LoopEvent`, whose `set` off its loop's thread (also on a thread
  running another loop) does nothing (the wake-up on the loop follows).

And `set_figure`: a Plotly figure shown in many browsers (the same shared result) is turned
into JSON once, not once per browser.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import functools
import json
import math
import os
import threading
import typing
from pathlib import Path

import numpy as np
import numpy.typing as npt
from viser import _assignable_props_api as _props
from viser import _gui_api, _gui_handles, _messages
from viser.infra import _messages as _wire
from viser._gui_handles import GuiPlotlyHandle
from viser.infra._async_message_buffer import AsyncMessageBuffer

from .lru import LRU

_hints = functools.cache(typing.get_type_hints)
FIGURES_KEPT = 16  # serialized figures remembered (with their figure, so an id is never reused)
_figures = LRU(FIGURES_KEPT)  # (figure id, config) -> (figure, its JSON)
_batch = threading.local()  # .buffers: the message buffers to wake at the end of one_wakeup
_atomic_end = AsyncMessageBuffer.atomic_end
_push = AsyncMessageBuffer.push
_buffer_init = AsyncMessageBuffer.__init__
_digits, _covering = _gui_api._compute_precision_digits, _gui_api._compute_precision_digits_covering
_root_server = _gui_api.GuiApi._root_server
_prepare = _wire._prepare_for_serialization
_NUMBERS = (float, int, bool)
IDS_PER_CALL = 256
_ids = threading.local()  # .pool: random bytes for uuid4s still unused, .at: where the next one starts


def make_uuid() -> str:
    """A random uuid4 string (viser's `_make_uuid`) from this thread's pool of os.urandom bytes."""
    at = getattr(_ids, "at", IDS_PER_CALL * 16)
    if at >= IDS_PER_CALL * 16:
        _ids.pool, at = os.urandom(IDS_PER_CALL * 16), 0
    _ids.at = at + 16
    b = bytearray(_ids.pool[at:at + 16])
    b[6], b[8] = b[6] & 0x0F | 0x40, b[8] & 0x3F | 0x80  # version 4, RFC 4122 variant (as uuid.UUID sets them)
    h = b.hex()
    return f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:]}"


def serialize_leaf(value, annotation, binary_buffers=None):
    """viser's `_prepare_for_serialization`, answered at once for a str or None (not annotated as a
    number) and for a float, int or bool annotated as its own type or Any: viser returns those as they are;
    a plain tuple annotated Any or tuple, and a dataclass annotated as its own class (a GUI element's
    props), are taken apart here the way viser does it (each item or field as Any)."""
    kind = type(value)
    if kind is str or value is None:
        if annotation not in _NUMBERS:
            return value
    elif kind in _NUMBERS and (annotation is kind or annotation is typing.Any):
        return value
    elif kind is tuple and (annotation is typing.Any or annotation is tuple):
        return tuple([serialize_leaf(v, typing.Any, binary_buffers) for v in value])
    elif annotation is kind and hasattr(kind, "__dataclass_fields__"):
        return {k: serialize_leaf(v, typing.Any, binary_buffers) for k, v in vars(value).items()}
    return _prepare(value, annotation, binary_buffers)


_F16, _F32, _F64, _U8 = (npt.NDArray[t] for t in (np.float16, np.float32, np.float64, np.uint8))
_COLORS = "colors"  # `_cast_kind`: the hint is a uint8 array of a colour property
_kinds: dict = {}  # (hint, property name) -> its `_cast_kind`


def _cast_kind(hint, prop_name: str):
    """The float dtype an array hint casts to, _COLORS, or None (viser's comparisons, in its order)."""
    for alias, dtype in ((_F16, np.float16), (_F32, np.float32), (_F64, np.float64)):
        if hint == alias:
            return dtype
    return _COLORS if hint == _U8 and "color" in prop_name else None


def cast_value(self, hint, value, prop_name: str):
    """viser's `_cast_value_recursive`, with what a hint asks for looked up once per (hint, name)."""
    try:
        kind = _kinds[hint, prop_name]
    except KeyError:
        kind = _kinds[hint, prop_name] = _cast_kind(hint, prop_name)
    except TypeError:  # an unhashable hint
        kind = _cast_kind(hint, prop_name)
    if kind is _COLORS:
        return _props.colors_to_uint8(value)
    if kind is not None:
        return np.asarray(value).astype(kind)
    if isinstance(value, np.ndarray):
        return value
    args = getattr(hint, "__args__", None)
    if (isinstance(value, tuple) and getattr(hint, "__origin__", None) is tuple and args is not None
            and len(args) == 2 and args[1] is ...):
        return tuple(cast_value(self, args[0], item, prop_name) for item in value)
    return value


_set_content = _gui_handles.GuiMarkdownHandle.content.fset


def _content_if_new(self, content: str) -> None:
    """viser's markdown `content` setter, skipped for the text this setter last set (viser would parse
    it again, find its props equal and send nothing); a removed element still raises. (`add_markdown`
    makes the handle with its text, unsent, then sets it: that first write is never skipped.)"""
    state = self.__dict__
    if type(content) is str and content == state.get("_content_set") and not self._impl.removed:
        return
    _set_content(self, content)
    state["_content_set"] = content


def precision_digits(*values) -> int:
    """viser's `_compute_precision_digits_covering`, a float or int counted without numpy."""
    digits = 0
    for value in values:
        if type(value) in (float, int):
            if math.isfinite(value):
                digits = max(digits, _digits(float(value)))
        elif value is not None:
            digits = max(digits, _covering(value))
    return digits


@functools.cache
def _field_names(cls) -> frozenset:
    return frozenset(f.name for f in dataclasses.fields(cls))


def _fold(buffer: AsyncMessageBuffer, update: _messages.GuiUpdateMessage) -> bool:
    """Write `update` into its element's create message if that still waits in `buffer`
    (caller holds the buffer's lock); False if it cannot (sent, removed, or a key it lacks)."""
    at = buffer.id_from_redundancy_key.get(f"gui:{update.uuid}:create-or-remove")
    create = buffer.message_from_id.get(at) if at is not None else None
    if create is None or create.lifecycle_phase != "create" or not dataclasses.is_dataclass(create):
        return False
    props = getattr(create, "props", None)
    fields = _field_names(type(create))
    prop_fields = _field_names(type(props)) if dataclasses.is_dataclass(props) else frozenset()
    targets = [props if k in prop_fields else create if k in fields and k not in ("uuid", "props") else None
               for k in update.updates]
    if any(t is None for t in targets):
        return False
    for target, (k, v) in zip(targets, update.updates.items()):
        setattr(target, k, v)
    return True


def folding_push(self, message) -> None:
    """viser's push, but a GUI element's update goes into its create message while that waits
    in this browser's own buffer (one laboratory's; a shared one's buffer keeps every message)."""
    if type(message) is _messages.GuiUpdateMessage and not self.persistent_messages \
            and message.excluded_self_client is None:
        with self.buffer_lock:
            if _fold(self, message):
                return
    _push(self, message)


def _kept_root_server(self):
    root = self.__dict__.get("_root_server_kept")
    if root is None:
        root = self._root_server_kept = _root_server(self)
    return root


def _prop_hints(self) -> dict:
    return _hints(type(self._impl.props))


@functools.cache
def _plotly_js() -> str:
    import plotly

    return (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_text(encoding="utf-8")


def _deferred_plotly_js(add_plotly):
    @functools.wraps(add_plotly)
    def add(self, *args, **kwargs):
        if not self._setup_plotly_js:  # viser would send plotly.min.js now: send_plotly_js does
            self._setup_plotly_js, self._plotly_js_due = True, True
        return add_plotly(self, *args, **kwargs)
    add.installed = True
    return add


def has_chart(container) -> bool:
    """A Plotly chart anywhere inside this GUI container."""
    return any(isinstance(h, GuiPlotlyHandle) or has_chart(h) for h in getattr(container, "_children", {}).values())


def before_showing(gui, container) -> None:
    """Call before `container` of gui is shown: plotly.min.js goes first if it holds the first
    chart this browser will see (once per GUI)."""
    if getattr(gui, "_plotly_js_due", False) and has_chart(container):
        gui._plotly_js_due = False
        gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=_plotly_js()))


def _batched_atomic_end(self) -> None:
    """viser's atomic_end, the wake-up left to the enclosing one_wakeup (if this thread is in one)."""
    buffers = getattr(_batch, "buffers", None)
    if buffers is None:
        return _atomic_end(self)
    with self.buffer_lock:
        self.atomic_counter -= 1
        flush = self.atomic_counter == 0
    if flush:
        buffers.append(self)


class LoopEvent(asyncio.Event):
    """An asyncio.Event set only on its own event loop's thread (see the module docstring)."""

    def __init__(self, loop: asyncio.AbstractEventLoop):
        super().__init__()
        self._home = loop

    def set(self) -> None:
        if asyncio._get_running_loop() is self._home:
            super().set()


def _buffer_with_loop_event(self, *args, **kwargs) -> None:
    _buffer_init(self, *args, **kwargs)
    self.message_event = LoopEvent(self.event_loop)


def _wake(buffers) -> None:
    for buffer in buffers:
        buffer.message_event.set()


@contextlib.contextmanager
def one_wakeup():
    """Atomic blocks ended inside wake viser's event loop once, at the end (not nestable)."""
    _batch.buffers = []
    try:
        yield
    finally:
        buffers, _batch.buffers = _batch.buffers, None
        loops: dict = {}
        for buffer in buffers:
            loops.setdefault(buffer.event_loop, []).append(buffer)
        for loop, woken in loops.items():
            with contextlib.suppress(RuntimeError):  # the loop closed (server stopping): nothing to wake
                loop.call_soon_threadsafe(_wake, woken)


def install() -> None:
    """Idempotent: per-class hints, plotly.min.js deferred, batched wake-ups, pooled ids, kept root
    server, quick leaves in serialization, casts without typing, equal markdown texts not parsed again,
    digits without numpy, updates folded into waiting creates, message events set on the loop only."""
    _props.AssignablePropsBase._prop_hints = property(_prop_hints)
    _props.AssignablePropsBase._cast_value_recursive = cast_value
    _gui_handles.GuiMarkdownHandle.content = _gui_handles.GuiMarkdownHandle.content.setter(_content_if_new)
    _gui_api._compute_precision_digits_covering = precision_digits
    _wire._prepare_for_serialization = serialize_leaf
    _gui_api._make_uuid = _gui_handles._make_uuid = make_uuid
    _gui_api.GuiApi._root_server = _kept_root_server
    AsyncMessageBuffer.atomic_end = _batched_atomic_end
    AsyncMessageBuffer.push = folding_push
    AsyncMessageBuffer.__init__ = _buffer_with_loop_event
    if not getattr(_gui_api.GuiApi.add_plotly, "installed", False):
        _gui_api.GuiApi.add_plotly = _deferred_plotly_js(_gui_api.GuiApi.add_plotly)


def figure_json(figure, config) -> str:
    """The JSON viser's `GuiPlotlyHandle.figure` setter makes: Plotly's compact JSON, or with a
    `config` that JSON loaded, `config` merged in and dumped again; here by one `json.dumps` of the
    figure's dict (Plotly's encoder: its arrays, NaN and ±inf as null)."""
    from _plotly_utils.utils import PlotlyJSONEncoder

    if config is None:
        return figure.to_json()
    fig_dict = figure.to_dict()
    for trace in fig_dict.get("data", []):
        trace.pop("uid", None)
    fig_dict["config"] = {**fig_dict.get("config", {}), **config}
    return json.dumps(fig_dict, cls=PlotlyJSONEncoder)


def set_figure(handle, figure) -> None:
    """`handle.figure = figure` with its JSON from `figure_json`, reused for this very figure object
    and config (the figure is shared and never changed after it was built)."""
    key = (id(figure), json.dumps(handle._config, sort_keys=True))
    hit = _figures.peek(key)
    if hit is None or hit[0] is not figure:
        hit = (figure, figure_json(figure, handle._config))
        _figures.put(key, hit)
    handle._figure = figure  # what viser's setter does, with its JSON
    handle._plotly_json_str = hit[1]


install()  # importing this module is enough: charts and laboratories import it before building anything
