"""Attach laboratories to a viser server: one per browser, or one shared; one frame loop for all."""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import sys
import threading
import time
import weakref

import viser

from . import viserfix
from .laboratory import Laboratory
from .scheduler import Scheduler

FRAME_S = 1 / 30
WORKERS = 2  # recomputations of different laboratories run side by side (LAPACK releases the GIL)
HEAVY_WORKERS = 1  # expensive jobs (maps, regions, long downloads) never take the other worker
BUILDING_MAX = 2  # laboratories built at once; further joins wait at the door (the GIL is shared)
BEHIND_HOLD_S = 1.0  # after a frame half a frame late, joins are admitted more slowly for this long
STILL_BUDGET_S = FRAME_S / 4  # per frame, for laboratories that are not moving (see _frame_loop)
CAMERA_SHIFT_M = (0.2, 0.06)  # (right, up) of the view's centre from the beams' midpoint
SWITCH_INTERVAL_S = 0.001  # the GIL's switch interval (Python's default is 5 ms; see Labs)
TRIM_S = 5.0  # at most this often, after a browser left: collect its laboratory, return the heap to the OS
# A built laboratory's objects live as long as its browser, and Python's collector scans every old
# object each time the old generation grew by a quarter: while a class joined, 100 laboratories cost
# ~5 full scans of up to 170 ms each, every thread (the frame loop too) stopped meanwhile. So a built
# laboratory is frozen out of the scans (`gc.freeze`: O(1)); the trim below, after browsers left,
# unfreezes, collects the closed ones and freezes what lives. A closed laboratory still held then (a
# job running on) would stay frozen once let go: it is looked for again at the next trims.
TRIM_TRIES = 12  # … at most this many (a minute), so a laboratory leaked elsewhere costs no scans for good


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD, M_ARENA_MAX = -1, -3, -8  # glibc's mallopt parameters (malloc.h)
ARENA_MAX = 2  # glibc heaps for all threads (its default, 8 per core, let viser's 32 callback threads fragment 16)
MMAP_THRESHOLD_BYTES = 4 * 1024 * 1024  # larger blocks are mapped, and unmapped when freed. Fixed: glibc's own
# threshold rises to the largest block freed, after which every browser's 5 MB plotly.js message and its
# serialized frames came from the heaps and stayed there (300 joins: RSS 2 GB, 330 MB after they left).
# Not lower: at 256 KB every temporary array of a recomputation above it was mapped afresh and page-faulted
# (N = 200: 400 × 200 complex is 1.3 MB), a σ change took 36 ms against 21 ms at 4 MB (2026-12-22)
TRIM_THRESHOLD_BYTES = 2 * MMAP_THRESHOLD_BYTES  # free memory a heap keeps at its top before returning it:
# glibc's own rule (twice the mmap threshold), which fixing the mmap threshold turns off, leaving 128 KB. At
# 128 KB the 1–2.5 MB temporaries a recomputation frees at a heap's top went back to the OS and page-faulted
# when next allocated: N = 200, 1 700–1 900 faults per σ change (median), 21.5–21.8 ms against 18.8–19.1 ms
# here (bench_app.py, 2026-12-22); 16 MB: no faults, 17.8 ms, but 9 MB more left after a class (bench_load)


def _libc():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None


_LIBC = _libc()
_TRIM = getattr(_LIBC, "malloc_trim", None)  # glibc's: without it RSS stays at its peak for good


def tune_malloc() -> bool:
    """Set ARENA_MAX, MMAP_THRESHOLD_BYTES and TRIM_THRESHOLD_BYTES (glibc; call before any thread
    starts); False elsewhere."""
    mallopt = getattr(_LIBC, "mallopt", None)
    if mallopt is None:
        return False
    settings = ((M_ARENA_MAX, ARENA_MAX), (M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
                (M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return all(mallopt(option, value) for option, value in settings)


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
        self._left = False  # a laboratory closed since the last trim (or one not freed by it)
        self._unfreed: list[tuple[weakref.ref, int]] = []  # closed laboratories not yet freed, trims left
        self._behind_until = 0.0  # until then joins are admitted more slowly (a frame came late)
        self._building = 0  # laboratories under construction (joins wait while BUILDING_MAX are)
        # Every socket write of viser's event loop (and every wake of it) lets go of the GIL; getting it
        # back waits until a busy thread (a laboratory being built, a recomputation) is asked to yield,
        # after the switch interval. At Python's 5 ms that capped the loop at ~200 sends a second while
        # a class joined: the watchers' frames waited behind the joiners' builds.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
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
                edge.strained = lambda: time.monotonic() < self._behind_until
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
            self._close(lab)
        gc.freeze()

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            lab = self.by_client.pop(client.client_id, None)
            if lab is None:
                self._gone.add(client.client_id)
        if lab is not None:
            self._close(lab)

    def _close(self, lab: Laboratory) -> None:
        """Close a browser's laboratory; the trim that collects it is due."""
        lab.close()
        with self._lock:
            self._unfreed.append((weakref.ref(lab), TRIM_TRIES))
            self._left = True

    def _left_shared(self, client: viser.ClientHandle) -> None:
        """A browser left the shared laboratory: its download is no longer computed."""
        lab = self.by_client.get(0)
        if lab is not None:
            lab.jobs.cancel(key=f"download:{client.client_id}")
        self._left = True

    def _frame_loop(self) -> None:
        """Tick every laboratory on a fixed schedule (re-anchored if more than a frame late).

        Moving laboratories (playing, a mode shown, a drag to draw) are ticked every frame; the others (a first
        result, a changed view) in turn while the frame's STILL_BUDGET_S lasts, at least one per
        frame: a class joining at once does not stop the animations.
        """
        due = trimmed = time.monotonic()
        turn = 0  # where the still laboratories' turn goes on next frame
        while not self._stop.is_set():
            now = time.monotonic()
            turn = self._frame(now, turn)
            if self._left and now - trimmed > TRIM_S:  # closed laboratories are reference cycles
                self._left, trimmed = False, now
                gc.unfreeze()  # the laboratories frozen when built (see TRIM_S) are scanned again, once
                gc.collect()
                gc.freeze()
                with self._lock:  # those still held are looked for again after TRIM_S
                    self._unfreed = [(ref, n - 1) for ref, n in self._unfreed if ref() is not None and n > 1]
                    self._left = self._left or bool(self._unfreed)
                if _TRIM is not None:
                    _TRIM(0)
            due += FRAME_S
            late = time.monotonic() - due
            if late > FRAME_S / 2:
                self._behind_until = time.monotonic() + BEHIND_HOLD_S
            if late > FRAME_S:
                due = time.monotonic()
            self._stop.wait(max(0.0, due - time.monotonic()))

    def _frame(self, now: float, turn: int) -> int:
        """One frame (a method: its locals must not keep a closed laboratory alive); the next turn."""
        with self._lock:
            labs = list(self.by_client.values())
        moving = [lab.moving for lab in labs]
        still = [lab for lab, m in zip(labs, moving) if not m]
        with viserfix.one_wakeup():  # one wake of viser's event loop per frame, not one per laboratory
            for lab, m in zip(labs, moving):
                if m:
                    self._tick(lab, now)
            turn %= max(len(still), 1)
            for k, lab in enumerate(still[turn:] + still[:turn]):
                if k and time.monotonic() - now > STILL_BUDGET_S:
                    break
                self._tick(lab, now)
                turn += 1
        return turn

    @staticmethod
    def _tick(lab: Laboratory, now: float) -> None:
        try:
            lab.tick(now)
        except Exception as exc:  # one laboratory's failure must not stop the others
            lab.jobs.note("a frame", exc)

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the frame loop and every laboratory; running jobs are cancelled, not awaited long."""
        self._stop.set()
        with self._lock:
            labs, self.by_client = list(self.by_client.values()), {}
        for lab in labs:
            lab.close()
        self.scheduler.close(timeout_s / 2)
        self._frames.join(timeout=timeout_s / 2)
