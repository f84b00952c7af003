"""Attach laboratories to a viser server: one per browser, or one shared."""

from __future__ import annotations

import threading

import viser

from .laboratory import Laboratory


class Labs:
    """The laboratories currently alive on a server, by client id (0 when shared)."""

    def __init__(self, server: viser.ViserServer, shared: bool):
        self.by_client: dict[int, Laboratory] = {}
        self._lock = threading.Lock()
        server.initial_camera.position = (0.0, -0.95, 0.32)
        server.initial_camera.look_at = (0.0, 0.0, 0.26)
        server.gui.configure_theme(control_width="large", show_share_button=False)
        if shared:
            self.by_client[0] = Laboratory(server.gui, server.scene, server.atomic)
            return
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    def _connect(self, client: viser.ClientHandle) -> None:
        lab = Laboratory(client.gui, client.scene, client.atomic)
        with self._lock:
            self.by_client[client.client_id] = lab

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            lab = self.by_client.pop(client.client_id, None)
        if lab is not None:
            lab.close()

    def close(self) -> None:
        with self._lock:
            labs, self.by_client = list(self.by_client.values()), {}
        for lab in labs:
            lab.close()
