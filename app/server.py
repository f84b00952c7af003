"""Attach laboratories to a viser server: one per browser, or one shared; one frame loop for all."""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import threading
import time

import viser

from .laboratory import Laboratory
from .scheduler import Scheduler

FRAME_S = 1 / 30
WORKERS = 2  # recomputations of different laboratories run side by side (LAPACK releases the GIL)
HEAVY_WORKERS = 1  # expensive jobs (maps, regions, long downloads) never take the other worker
BUILDING_MAX = 2  # laboratories built at once; further joins wait at the door (the GIL is shared)
CAMERA_SHIFT_M = (0.2, 0.06)  # (right, up) of the view's centre from the beams' midpoint
TRIM_S = 5.0  # at most this often, after a browser left: collect its laboratory, return the heap to the OS


def _malloc_trim():
    """glibc's malloc_trim(0), or None elsewhere: without it RSS stays at its peak for good."""
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


_TRIM = _malloc_trim()


class Labs:
    """The laboratories alive on a server, by client id (0 when shared), and their frame loop."""

    def __init__(self, server: viser.ViserServer, shared: bool, edge=None):
        """edge: the `listen.Edge` the server was started with (None in-process: no inlets)."""
        self.by_client: dict[int, Laboratory] = {}
        self._server = server
        self._gone: set[int] = set()  # clients that left before their laboratory was built
        self._lock = threading.Lock()
        self.scheduler = Scheduler(WORKERS, HEAVY_WORKERS)
        self._stop = threading.Event()
        self._left = False  # a laboratory closed since the last trim
        self._building = 0  # laboratories under construction (joins wait while BUILDING_MAX are)
        # the camera looks right of and above the beams: they and their captions sit in the part of
        # the canvas the panel leaves free, the headline inside the top edge (also at 1280×720)
        server.initial_camera.position = (CAMERA_SHIFT_M[0], -0.75, 0.3 + CAMERA_SHIFT_M[1])
        server.initial_camera.look_at = (CAMERA_SHIFT_M[0], 0.0, 0.26 + CAMERA_SHIFT_M[1])
        server.gui.configure_theme(control_width="large", show_share_button=False)
        if shared:
            self.by_client[0] = Laboratory(server.gui, server.scene, server.atomic, self.scheduler,
                                           server.send_file_download)
            server.on_client_disconnect(self._left_shared)
            if edge is not None:
                lab = self.by_client[0]
                edge.on_inlet = lambda inlet: self._attach(inlet, (server.gui,), lab)
        else:
            server.on_client_connect(self._connect)
            server.on_client_disconnect(self._disconnect)
            if edge is not None:
                edge.busy = lambda: self._building >= BUILDING_MAX
        self._frames = threading.Thread(target=self._frame_loop, daemon=True, name="beamavc-frames")
        self._frames.start()

    @staticmethod
    def _attach(inlet, guis: tuple, lab: Laboratory) -> None:
        """Let a browser's inlet check values against these controls and speak in this laboratory."""
        def expire(transfer_uuid: str) -> None:
            for gui in guis:
                gui._current_file_upload_states.pop(transfer_uuid, None)
        inlet.attach(guis, lab.explore.say, expire)

    def _connect(self, client: viser.ClientHandle) -> None:
        connection = self._server._websock_server._live_connections.get(client.client_id)
        inlet = getattr(connection, "inlet", None)
        with self._lock:
            self._building += 1
        try:
            lab = Laboratory(client.gui, client.scene, client.atomic, self.scheduler, client.send_file_download,
                             name=str(client.client_id))
        finally:
            with self._lock:
                self._building -= 1
        if inlet is not None:
            self._attach(inlet, (client.gui,), lab)
        with self._lock:
            left = client.client_id in self._gone
            self._gone.discard(client.client_id)
            if not left:
                self.by_client[client.client_id] = lab
        if left:  # the browser closed while its laboratory was being built
            lab.close()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            lab = self.by_client.pop(client.client_id, None)
            if lab is None:
                self._gone.add(client.client_id)
        if lab is not None:
            lab.close()
            self._left = True

    def _left_shared(self, client: viser.ClientHandle) -> None:
        """A browser left the shared laboratory: its download is no longer computed."""
        lab = self.by_client.get(0)
        if lab is not None:
            lab.jobs.cancel(key=f"download:{client.client_id}")
        self._left = True

    def _frame_loop(self) -> None:
        """Tick every laboratory on a fixed schedule (re-anchored if more than a frame late)."""
        due = trimmed = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                labs = list(self.by_client.values())
            for lab in labs:
                try:
                    lab.tick(now)
                except Exception as exc:  # one laboratory's failure must not stop the others
                    lab.jobs.note("a frame", exc)
            if self._left and now - trimmed > TRIM_S:  # closed laboratories are reference cycles
                self._left, trimmed = False, now
                gc.collect()
                if _TRIM is not None:
                    _TRIM(0)
            due += FRAME_S
            late = time.monotonic() - due
            if late > FRAME_S:
                due = time.monotonic()
            self._stop.wait(max(0.0, due - time.monotonic()))

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the frame loop and every laboratory; running jobs are cancelled, not awaited long."""
        self._stop.set()
        with self._lock:
            labs, self.by_client = list(self.by_client.values()), {}
        for lab in labs:
            lab.close()
        self.scheduler.close(timeout_s / 2)
        self._frames.join(timeout=timeout_s / 2)
