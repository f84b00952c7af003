"""Files to one browser, streamed: sized exactly first, then sent part by part as they are made.

viser's `send_file_download` takes the file whole and queues every part at once (the 22 MB CSV
of N = 50 over 2 s raised the server's RSS by 67 MB: text, bytes, parts, the serialized window;
streamed, by 39 MB, most of it the simulation itself: benchmarks/bench_download.py). Its browser side
finishes a download when the bytes received equal the start message's `size_bytes`, so the
size must be exact before the first part: `stream` makes the file twice from `make` (a first
pass that only counts bytes and parts, then the pass that sends) and never holds more than
WINDOW_PARTS parts that the browser has not taken yet. It stops when the job is cancelled
(Cancel, browser gone, server stopping), when the browser's connection closes, or when the
browser takes nothing for STALL_S (a client that stops reading must not hold a worker). A stream
stopped while its browser is still there replaces that browser's "Receiving …" notice (viser's
client names it "download-" + the transfer's uuid) by one that says it was stopped.
"""

from __future__ import annotations

import mimetypes
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Iterator

from viser import _messages

from beamavc_core import BeamAVCError

from .scheduler import Cancelled

PART_BYTES = 256 * 1024  # bytes per FileTransferPart message
WINDOW_PARTS = 4  # parts queued for the browser and not yet taken by its connection
STALL_S = 30.0  # the browser took no part for this long: the download is given up
POLL_S = 0.005  # how often a full window looks whether the browser took a part
STOPPED_NOTICE_S = 8.0  # the "download stopped" notice closes itself after this long


def parts(pieces: Iterable[str | bytes], part_bytes: int = PART_BYTES) -> Iterator[bytes]:
    """The pieces (text as UTF-8) regrouped into parts of part_bytes (the last one shorter)."""
    buf = bytearray()
    for piece in pieces:
        buf += piece.encode() if isinstance(piece, str) else piece
        while len(buf) >= part_bytes:
            yield bytes(buf[:part_bytes])
            del buf[:part_bytes]
    if buf:
        yield bytes(buf)


def stream(client, name: str, make: Callable[[], Iterable[str | bytes]], check: Callable[[], None]) -> int:
    """Send the file `make()` produces to this browser (a viser ClientHandle); its size in bytes.

    `make` must produce the same pieces each time it is called; `check` raises Cancelled to stop.
    """
    size = count = 0
    for part in parts(make()):
        check()
        size, count = size + len(part), count + 1
    connection = client._websock_connection
    buffer = connection.get_message_buffer()
    transfer = str(uuid.uuid4())
    connection.queue_message(_messages.FileTransferStartDownload(
        save_immediately=False, transfer_uuid=transfer, filename=name,
        mime_type=mimetypes.guess_type(name, strict=False)[0] or "application/octet-stream",
        part_count=count, size_bytes=size))
    queued: deque[str] = deque()  # redundancy keys of parts the connection has not taken yet
    sent = 0
    try:
        for index, part in enumerate(parts(make())):
            _wait_for_room(buffer, queued, check)
            message = _messages.FileTransferPart(None, transfer_uuid=transfer, part_index=index, content=part)
            connection.queue_message(message)
            client.flush()
            queued.append(message.redundancy_key())
            sent += len(part)
    except (Cancelled, BeamAVCError) as exc:
        if not buffer.done:
            stopped_notice(connection, transfer, name, "cancelled" if isinstance(exc, Cancelled) else str(exc))
            client.flush()
        raise
    if sent != size:
        raise RuntimeError(f"{name}: the second pass made {sent} bytes, the first {size}")
    return size


def _wait_for_room(buffer, queued: deque[str], check: Callable[[], None]) -> None:
    """Until fewer than WINDOW_PARTS parts wait in the browser's buffer (raises Cancelled/BeamAVCError)."""
    since = time.monotonic()
    while True:
        check()
        if buffer.done:
            raise Cancelled("the browser left during its download")
        while queued and queued[0] not in buffer.id_from_redundancy_key:  # taken by the connection
            queued.popleft()
            since = time.monotonic()
        if len(queued) < WINDOW_PARTS:
            return
        if time.monotonic() - since > STALL_S:
            raise BeamAVCError(f"the browser took no part of the file for {STALL_S:.0f} s; the download "
                               "was stopped (try again)")
        time.sleep(POLL_S)


def stopped_notice(connection, transfer: str, name: str, why: str) -> None:
    """Replace the browser's "Receiving name" notice of this transfer by "name: download stopped (why)"."""
    connection.queue_message(_messages.NotificationUpdateMessage(
        uuid=f"download-{transfer}",
        props=_messages.NotificationProps(title=f"{name}: download stopped", body=f"Nothing was saved ({why}).",
                                          loading=False, with_close_button=True,
                                          auto_close_seconds=STOPPED_NOTICE_S, color="yellow")))
