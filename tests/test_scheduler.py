"""The scheduler that serves every laboratory: fair turns, coalescing, lanes, cancel, guarded jobs.

Jobs here are small Python functions that record what ran; waits poll a condition with a deadline.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

import beamavc_core as core
from app import lane
from app.scheduler import HEAVY, Cancelled, Scheduler

from .polling import DEADLINE_S, wait_until


def until(predicate, timeout_s: float = 20.0) -> bool:
    """True once predicate() holds (polled every 5 ms); fails the test on timeout."""
    return bool(wait_until(predicate, timeout_s, getattr(predicate, "__name__", "the condition"),
                           interval_s=0.005))


@pytest.fixture
def sched():
    s = Scheduler(workers=2, heavy_workers=1)
    yield s
    s.close()


def gate():
    """A job that blocks until released (so the test controls what is running)."""
    release = threading.Event()
    started = threading.Event()

    def job(_):
        started.set()
        assert release.wait(20)
    return job, started, release


def test_newest_request_wins_and_only_one_runs_per_laboratory(sched):
    errors = []
    q = sched.queue("a", lambda key, exc: errors.append(exc))
    ran = []
    block, started, release = gate()
    q.submit("recompute", block)
    assert until(started.is_set)
    for k in range(50):  # while it runs, 50 newer requests: only the newest is kept
        q.submit("recompute", lambda _, k=k: ran.append(k))
    release.set()
    assert q.wait_idle(20)
    assert ran == [49] and not errors


def test_laboratories_are_served_in_turn_not_in_arrival_order(sched):
    """One laboratory that always has work cannot starve the others (least recently served first)."""
    order = []
    lock = threading.Lock()
    queues = [sched.queue(name, lambda key, exc: None) for name in "abc"]
    blocks = [gate() for _ in range(2)]
    for job, started, _ in blocks:  # two other laboratories occupy both workers
        sched.queue("busy", lambda key, exc: None).submit("recompute", job)
        assert until(started.is_set)

    def record(name):
        def job(_):
            with lock:
                order.append(name)
        return job
    for q in queues:  # every queue has work; "a" has a backlog under other keys
        q.submit("x", record(q.name))
    for k in range(5):
        queues[0].submit(f"more{k}", record("a"))
    for _, _, release in blocks:
        release.set()
    for q in queues:
        assert q.wait_idle(20)
    assert set(order[:3]) == {"a", "b", "c"}, order  # c, never served, is not behind a's backlog
    assert order.count("a") == 6


def test_heavy_jobs_leave_a_worker_for_recomputations(sched):
    quick_q = sched.queue("quick", lambda key, exc: None)
    holds = []
    for k in range(3):  # three expensive requests of three laboratories... one lane, one at a time
        job, started, release = gate()
        holds.append((started, release))
        sched.queue(f"h{k}", lambda key, exc: None).submit("map", job, lane=HEAVY)
    assert until(lambda: sum(s.is_set() for s, _ in holds) == 1)
    done = threading.Event()
    quick_q.submit("recompute", lambda _: done.set())
    assert until(done.is_set, 5), "a recomputation waited behind expensive jobs"
    assert sum(s.is_set() for s, _ in holds) == 1, "two heavy jobs ran at once"
    for _, release in holds:
        release.set()


def test_cancel_stops_a_heavy_job_at_its_next_progress_call(sched):
    q = sched.queue("a", lambda key, exc: None)
    seen, finished = [], threading.Event()

    def long_job(job):
        try:
            for k in range(10_000):
                job.progress(k / 10_000)
                seen.append(k)
                time.sleep(0.001)
        finally:
            finished.set()
    q.submit("map", long_job, lane=HEAVY)
    assert until(lambda: len(seen) > 5)
    assert q.cancel()
    assert until(finished.is_set, 5)
    assert len(seen) < 10_000 and q.wait_idle(5) and q.failures == 0


def test_repeated_identical_request_is_ignored_while_it_runs(sched):
    q = sched.queue("a", lambda key, exc: None)
    job, started, release = gate()
    assert q.submit("map", job, lane=HEAVY, token=("map", 1))
    assert until(started.is_set)
    assert not q.submit("map", job, lane=HEAVY, token=("map", 1))  # ten clicks: one map
    assert q.submit("map", lambda _: None, lane=HEAVY, token=("map", 2))  # a different request waits
    release.set()
    assert q.wait_idle(20)


def test_a_failing_job_is_reported_once_per_cause_and_the_queue_goes_on(sched, capfd):
    reports = []
    q = sched.queue("7", lambda key, exc: reports.append((key, type(exc).__name__)))

    def broken(_):
        raise AttributeError("'int' object has no attribute 'queue_message'")
    for _ in range(5):
        q.submit("recompute", broken)
        assert q.wait_idle(20)
    ran = threading.Event()
    q.submit("recompute", lambda _: ran.set())
    assert q.wait_idle(20) and ran.is_set(), "the laboratory stopped recomputing after a failure"
    assert reports == [("recompute", "AttributeError")] * 5
    err = capfd.readouterr().err
    assert err.count("laboratory 7") == 1 and "Traceback" not in err
    assert "AttributeError at test_scheduler.py" in err


def test_closing_drops_pending_and_cancels_running(sched):
    q = sched.queue("a", lambda key, exc: None)
    cancelled, started = threading.Event(), threading.Event()

    def job(j):
        started.set()
        while True:
            try:
                j.progress(0.5)
            except Cancelled:
                cancelled.set()
                raise
            time.sleep(0.001)
    q.submit("map", job, lane=HEAVY)
    assert until(started.is_set)
    ran = []
    block, block_started, release = gate()
    sched.queue("busy", lambda key, exc: None).submit("recompute", block)  # the quick worker
    assert until(block_started.is_set)
    q.submit("recompute", lambda _: ran.append(1))  # pending behind it
    q.close()
    assert until(cancelled.is_set, 5)
    release.set()
    assert not q.submit("recompute", lambda _: ran.append(2))
    assert q.wait_idle(5) and ran == []


def test_laboratory_recovers_after_a_job_raises(lab, monkeypatch):
    """Watchdog: a recomputation that raises (a stand-in for any bug) leaves a message in that
    browser and the laboratory computes the next change; independent reference: design_pd."""
    from app import panels as panels_module

    real = panels_module.Panels.show
    calls = {"n": 0}

    def flaky(self, snap, view):
        calls["n"] += 1
        if calls["n"] == 1:
            raise AttributeError("injected")
        return real(self, snap, view)
    monkeypatch.setattr(panels_module.Panels, "show", flaky)
    lab.panels.sigma.value = 6.0
    assert lab.wait_idle(30)
    assert "Something went wrong" in lab.panels.status.content
    assert "injected" not in lab.panels.status.content and "AttributeError" not in lab.panels.status.content
    lab.panels.sigma.value = 7.0
    assert lab.wait_idle(30)
    assert lab.panels.status.content == ""
    p = lab.snapshot.params
    ref = core.design_pd(lab.snapshot.modes, sensor=p.sensor, actuator=p.actuator, mode=p.mode, sigma_per_s=7.0)
    assert lab.snapshot.design.T == pytest.approx(ref.T, rel=1e-9)


def test_explore_before_the_first_result_says_so(lab):
    """A click that arrives before any result exists gets a plain message, not AttributeError."""
    lab.snapshot = None
    for key in ("map", "region", "fidelity", "design", "modes", "sim"):
        assert not lab.explore.submit(key)
        assert "first result is still being computed" in lab.panels.status.content


def test_a_laboratory_over_its_fair_share_waits_while_others_are_active(sched):
    """A flooding laboratory (recent compute use above workers / active laboratories) is passed
    over while another laboratory has work, gets a finite wait, and runs as soon as it is alone."""
    blocks = [gate() for _ in range(2)]
    busy = [sched.queue(f"busy{k}", lambda key, exc: None) for k in range(2)]
    for q, (job, started, _) in zip(busy, blocks):  # both workers taken: nothing below runs yet
        q.submit("recompute", job)
        assert until(started.is_set)
    flood, calm = sched.queue("flood", lambda key, exc: None), sched.queue("calm", lambda key, exc: None)
    ran = []
    with sched._cond:
        flood.spent(time.monotonic(), 10.0)  # ten worker-seconds just now: far above 2 / 4 active
        calm.served_at = flood.served_at = time.monotonic()  # calm was served after flood last time
    flood.submit("recompute", lambda _: ran.append("flood"))
    calm.submit("recompute", lambda _: ran.append("calm"))
    with sched._cond:
        pick, _ = sched._next(time.monotonic())
        assert pick is not None and pick[0] is calm  # though served more recently than flood
        del calm._pending["recompute"]
        pick, wait = sched._next(time.monotonic())
        assert pick is None and wait is not None and 0 < wait < float("inf")
    for q in (*busy, calm):
        q.close()
    for _, _, release in blocks:
        release.set()
    assert flood.wait_idle(20) and ran == ["flood"]  # alone: its fair share is every worker


def test_heavy_jobs_do_not_count_against_recomputations(sched):
    """Hours of maps in the heavy lane (it has its own limit) never delay the same laboratory's sliders."""
    q, other = sched.queue("mapper", lambda key, exc: None), sched.queue("other", lambda key, exc: None)
    job, started, release = gate()
    other.submit("recompute", job)  # another active laboratory
    assert until(started.is_set)
    done = threading.Event()
    q.submit("map", lambda _: time.sleep(0.05), lane=HEAVY)
    assert q.wait_idle(20)
    assert q.usage(time.monotonic()) == 0.0
    q.submit("recompute", lambda _: done.set())
    assert until(done.is_set)
    release.set()


def wait_for_file(started: str, release: str) -> str:
    """In the lane's child: mark `started`, then wait (no progress calls: Cancel cannot stop it) for `release`."""
    Path(started).touch()
    deadline = time.monotonic() + DEADLINE_S
    while not Path(release).exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    return "done"


def test_a_cancelled_jobs_compute_neither_starts_nor_returns(sched, tmp_path, monkeypatch):
    """Cancelled before `job.compute`: nothing is sent to the child; cancelled while the child
    computes: no result is handed to the job, which stops there; the child is kept both times."""
    monkeypatch.setattr(lane, "CANCEL_LIMIT_S", DEADLINE_S)  # the child is not replaced while the test waits
    sched.lane.start()
    pid, seen, q = sched.lane.pid, [], sched.queue("t", lambda key, exc: seen.append(exc))
    started, release = tmp_path / "started", tmp_path / "release"

    def before(job):
        job.cancel()
        try:
            seen.append(job.compute(wait_for_file, str(started), str(release)))
        except Cancelled:
            seen.append("cancelled")
            raise
    q.submit("before", before, lane=HEAVY)
    assert q.wait_idle(DEADLINE_S) and seen == ["cancelled"] and not started.exists()
    assert sched.lane.pid == pid  # the child was not replaced: it never got the call

    def during(job):
        try:
            seen.append(job.compute(wait_for_file, str(started), str(release)))
        except Cancelled:
            seen.append("cancelled")
            raise
    seen.clear()
    q.submit("during", during, lane=HEAVY)
    until(started.exists)
    q.cancel()
    release.touch()
    assert q.wait_idle(DEADLINE_S) and seen == ["cancelled"]
    assert sched.lane.pid == pid
