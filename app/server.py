"""Attach laboratories to a viser server: one per browser, or one shared; one frame loop for all."""

from __future__ import annotations

import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor

import viser

from .laboratory import Laboratory

FRAME_S = 1 / 30
WORKERS = 2  # recomputations of different laboratories run side by side (LAPACK releases the GIL)


class Labs:
    """The laboratories alive on a server, by client id (0 when shared), and their frame loop."""

    def __init__(self, server: viser.ViserServer, shared: bool):
        self.by_client: dict[int, Laboratory] = {}
        self._gone: set[int] = set()  # clients that left before their laboratory was built
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(WORKERS, thread_name_prefix="beamavc-compute")
        self._stop = threading.Event()
        server.initial_camera.position = (0.0, -0.75, 0.3)
        server.initial_camera.look_at = (0.0, 0.0, 0.26)
        server.gui.configure_theme(control_width="large", show_share_button=False)
        if shared:
            self.by_client[0] = Laboratory(server.gui, server.scene, server.atomic, self._pool,
                                           server.send_file_download)
        else:
            server.on_client_connect(self._connect)
            server.on_client_disconnect(self._disconnect)
        self._frames = threading.Thread(target=self._frame_loop, daemon=True, name="beamavc-frames")
        self._frames.start()

    def _connect(self, client: viser.ClientHandle) -> None:
        lab = Laboratory(client.gui, client.scene, client.atomic, self._pool, client.send_file_download)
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

    def _frame_loop(self) -> None:
        """Tick every laboratory on a fixed schedule (re-anchored if more than a frame late)."""
        due = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                labs = list(self.by_client.values())
            for lab in labs:
                try:
                    lab.tick(now)
                except Exception:  # one laboratory's failure must not stop the others
                    traceback.print_exc()
            due += FRAME_S
            late = time.monotonic() - due
            if late > FRAME_S:
                due = time.monotonic()
            self._stop.wait(max(0.0, due - time.monotonic()))

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            labs, self.by_client = list(self.by_client.values()), {}
        for lab in labs:
            lab.close()
        self._frames.join(timeout=2.0)
        self._pool.shutdown(wait=True, cancel_futures=True)
