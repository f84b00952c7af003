"""The frame loop's trim (app/server.py): a laboratory closed while something still held it (a
job running on) is freed once let go, though built laboratories are frozen out of the collector
(`gc.freeze`) and the trim that followed its leave came too early to collect it."""

from __future__ import annotations

import gc
import threading
import weakref

import viser

from app import server as app_server
from app.server import Labs
from tests.test_hostile import first_drawn, run, until
from tests.viser_client import LAST, ViserClient

from .polling import DEADLINE_S


class Trims:
    """A server whose frame loop trims every TRIM_S (monkeypatched), counting the trims, and one browser's
    laboratory closed while a job of its queue still runs (until `release`)."""

    def __init__(self, monkeypatch, trim_s: float, tries: int):
        monkeypatch.setattr(app_server, "TRIM_S", trim_s)
        monkeypatch.setattr(app_server, "TRIM_TRIES", tries, raising=False)
        self.count, unfreeze = 0, gc.unfreeze

        def counted():
            self.count += 1
            unfreeze()
        monkeypatch.setattr(gc, "unfreeze", counted)
        self.srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.labs = Labs(self.srv, shared=False)
        self.gate, self.ended, self.ref = threading.Event(), threading.Event(), None

    def slow(self, job) -> None:  # a recomputation still running when the browser leaves (its queue holds the lab)
        try:
            self.gate.wait(DEADLINE_S)
        finally:
            self.ended.set()

    async def leave_while_held(self) -> int:
        """The browser joins, its laboratory gets a job that waits, the browser leaves: the trims so far."""
        c = ViserClient(f"ws://127.0.0.1:{self.srv.get_port()}")
        await c.connect(timeout_s=60)
        await c.wait_for_gui(LAST, timeout_s=120)
        assert await until(lambda: first_drawn(c) and len(self.labs.by_client) == 1, 120)
        lab = next(iter(self.labs.by_client.values()))
        assert lab.wait_idle(60)
        self.ref = weakref.ref(lab)
        assert lab.run_job("slow", self.slow)
        del lab
        trims = self.count
        await c.close()
        assert await until(lambda: not self.labs.by_client, 60)
        return trims

    def freed(self) -> bool:
        gc.collect()  # what the frozen objects are not part of
        return self.ref() is None

    def close(self) -> None:
        self.gate.set()
        self.labs.close()
        self.srv.stop()


def test_a_laboratory_still_held_when_its_leave_was_trimmed_is_freed_once_let_go(monkeypatch):
    t = Trims(monkeypatch, trim_s=0.05, tries=10 ** 6)

    async def body(clients):
        before = await t.leave_while_held()
        assert await until(lambda: t.count > before, 60), "no trim after the leave"
        assert not t.freed()  # held by its job
        t.gate.set()
        assert await until(t.ended.is_set, 60)
        assert await until(t.freed, 60), "the closed laboratory is still alive (frozen out of the collector)"
        assert await until(lambda: not t.labs._left and not t.labs._unfreed, 60)  # trims stop once it is freed
    try:
        run(body, 300)
    finally:
        t.close()


def test_a_laboratory_held_for_good_is_looked_for_trim_tries_times(monkeypatch):
    t = Trims(monkeypatch, trim_s=0.0, tries=3)

    async def body(clients):
        before = await t.leave_while_held()
        assert await until(lambda: t.count > before, 60), "no trim after the leave"
        assert await until(lambda: not t.labs._left and not t.labs._unfreed, 60)
        assert t.count - before == 3 and t.ref() is not None
    try:
        run(body, 300)
    finally:
        t.close()
