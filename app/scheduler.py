"""One scheduler for every laboratory on a server: fair turns, newest request wins, two lanes.

Each laboratory gets a `Queue`. A queue holds at most one *pending* job per key (a newer
submission with the same key replaces it: coalescing) and runs at most one job per lane at a
time. Workers serve the queue that was served least recently (round-robin in effect), so one
busy laboratory cannot starve the others. A laboratory that used more than its fair share of
the workers lately for quick jobs (workers / laboratories active in the last ACTIVE_S, in worker
seconds per second with a memory of TAU_S) waits while others within their share are active:
a browser sending 30 changes a second gets no more compute than one sending two (alone, or when
every laboratory is over its share, it gets what is free). Expensive jobs (maps, regions, long
downloads) run in the "heavy" lane, which may use only `heavy_workers` of the workers: the rest
always stay free for the quick lane (slider recomputations of every browser). A heavy job's
numerics go further, with `job.compute(fn, …)`: into the scheduler's `lane.Lane`, a child process
at a lower priority, while its worker thread only waits (without the GIL, which the frame loop
and viser's event loop need).

A job is `fn(job)`; a heavy job reports `job.progress(fraction)`, which raises `Cancelled`
once the job was cancelled (Cancel button, browser gone, server stopping), so the core's
progress callbacks stop it (in the lane too: progress comes back from the child, Cancel goes to
it). Every job's whole body is guarded: an exception is logged once per laboratory and cause on
stderr (one line, never per frame) and handed to the queue's `on_error`, which shows a plain
message in that browser; the queue stays usable.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path

QUICK, HEAVY = "quick", "heavy"
TAU_S = 2.0  # memory of a laboratory's recent compute use
ACTIVE_S = 2.0  # a laboratory served this recently (or waiting) counts as active for the fair share


class Cancelled(Exception):
    """Raised inside a job (by `Job.progress` or `Job.check`) once it was cancelled."""


class Job:
    """One submitted piece of work; `token` identifies equal requests (a repeat is ignored)."""

    def __init__(self, key: str, fn: Callable[[Job], None], lane: str, token,
                 on_progress: Callable[[float], None] | None, child):
        self.key, self.fn, self.lane, self.token = key, fn, lane, token
        self._on_progress, self._child = on_progress, child
        self._cancelled = threading.Event()

    @property
    def cancelled(self) -> bool:
        return self._cancelled.is_set()

    def cancel(self) -> None:
        self._cancelled.set()

    def check(self) -> None:
        """Raise Cancelled if this job was cancelled (call between slices of work)."""
        if self._cancelled.is_set():
            raise Cancelled(self.key)

    def progress(self, fraction: float) -> None:
        """Report progress (0…1) to the browser; raises Cancelled if the job was cancelled."""
        self.check()
        if self._on_progress is not None:
            self._on_progress(min(max(float(fraction), 0.0), 1.0))

    def compute(self, fn: Callable, *args, progress: bool = False, **kwargs):
        """fn(*args, **kwargs) in the scheduler's child process (`lane.Lane.run`; fn module-level,
        arguments and result picklable), given progress=<this job's progress> if progress.
        Cancelled if the job was cancelled before (nothing is sent) or while it ran (the child's
        call is interrupted, or the child replaced if it does not stop: `lane.Lane.run`)."""
        self.check()
        result = self._child.run(self, fn, *args, progress=progress, **kwargs)
        self.check()
        return result


def cause(exc: BaseException) -> str:
    """A short, stable name of where an exception came from: type and innermost frame."""
    if getattr(exc, "lane_cause", None):  # raised in the lane's child: where it was raised there
        return exc.lane_cause
    frames = traceback.extract_tb(exc.__traceback__)
    where = frames[-1] if frames else None
    place = f"{Path(where.filename).name}:{where.lineno} in {where.name}" if where else "?"
    return f"{type(exc).__name__} at {place}"


class Queue:
    """The jobs of one laboratory (see the module docstring)."""

    def __init__(self, scheduler: Scheduler, name: str, on_error: Callable[[str, Exception], None]):
        self._sched, self.name, self._on_error = scheduler, name, on_error
        self._pending: dict[str, Job] = {}
        self._running: dict[str, Job] = {}  # by lane
        self.served_at = -math.inf
        self._usage, self._usage_at = 0.0, 0.0  # worker seconds per second (decaying), as of _usage_at
        self.closed = False
        self._logged: set[str] = set()
        self.failures = 0

    def submit(self, key: str, fn: Callable[[Job], None], *, lane: str = QUICK, token=None,
               on_progress: Callable[[float], None] | None = None) -> bool:
        """Queue fn under key (replacing a pending job with that key); False if closed or a repeat.

        With a token, a request equal to the one pending or running under that key is ignored.
        """
        with self._sched._cond:
            if self.closed or self._sched.closed:
                return False
            if token is not None:
                same = [j for j in (self._pending.get(key), *self._running.values())
                        if j is not None and j.key == key and j.token == token and not j.cancelled]
                if same:
                    return False
            self._pending[key] = Job(key, fn, lane, token, on_progress, self._sched.lane)
            self._sched._cond.notify_all()
            return True

    def cancel(self, lane: str = HEAVY, key: str | None = None) -> bool:
        """Drop pending jobs of a lane (or those whose key is key or starts with "key:") and
        cancel the running ones too; True if anything was."""
        def hit(j: Job) -> bool:
            return j.lane == lane if key is None else j.key == key or j.key.startswith(key + ":")
        with self._sched._cond:
            dropped = [k for k, j in self._pending.items() if hit(j)]
            for k in dropped:
                del self._pending[k]
            running = [j for j in self._running.values() if hit(j)]
            for job in running:
                job.cancel()
            self._sched._cond.notify_all()
            return bool(dropped or running)

    def busy(self, lane: str | None = None) -> bool:
        with self._sched._cond:
            jobs = list(self._pending.values()) + list(self._running.values())
            return any(lane is None or j.lane == lane for j in jobs)

    def wait_idle(self, timeout_s: float = 30.0) -> bool:
        """Block until nothing of this laboratory is pending or running (tests, benchmarks)."""
        deadline = time.monotonic() + timeout_s
        with self._sched._cond:
            while (self._pending or self._running) and not self.closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._sched._cond.wait(min(left, 0.1))
            return True

    def close(self) -> None:
        """No more jobs: pending ones are dropped, running ones cancelled."""
        with self._sched._cond:
            self.closed = True
            self._pending.clear()
            for job in self._running.values():
                job.cancel()
            self._sched._queues.discard(self)
            self._sched._cond.notify_all()

    def _ready(self, heavy_free: bool) -> Job | None:
        """The oldest-submitted pending job whose lane is free (dicts keep insertion order)."""
        for job in self._pending.values():
            if job.lane not in self._running and (job.lane == QUICK or heavy_free):
                return job
        return None

    def usage(self, now: float) -> float:
        """Recent compute use: worker seconds per second, decaying with TAU_S."""
        return self._usage * math.exp(-max(now - self._usage_at, 0.0) / TAU_S)

    def spent(self, now: float, seconds: float) -> None:
        """Count a job's wall time into the usage."""
        self._usage, self._usage_at = self.usage(now) + seconds / TAU_S, now

    def note(self, what: str, exc: BaseException) -> None:
        """Log a failure on stderr, once per laboratory and cause (one line, no traceback)."""
        why = cause(exc)
        with self._sched._cond:
            if why in self._logged:
                return
            self._logged.add(why)
        print(f"beamavc: laboratory {self.name}: {what} failed: {why}: {str(exc)[:200]!r} "
              "(logged once per laboratory and cause)", file=sys.stderr, flush=True)

    def _fail(self, job: Job, exc: Exception) -> None:
        self.failures += 1
        self.note(f"job {job.key!r}", exc)
        try:
            self._on_error(job.key, exc)
        except Exception as inner:  # the message itself failed (browser gone): log once, go on
            self.note(f"reporting the failure of job {job.key!r}", inner)


class Scheduler:
    """`workers` daemon threads shared by every queue; at most `heavy_workers` run heavy jobs;
    one `lane` (its child process started by the first `Job.compute`, or by `lane.start()`)."""

    def __init__(self, workers: int = 2, heavy_workers: int = 1):
        from .lane import Lane  # which imports this module

        if not 1 <= heavy_workers < workers:
            raise ValueError(f"heavy_workers = {heavy_workers} must be in 1…workers − 1 = {workers - 1}")
        self.lane = Lane()
        self._cond = threading.Condition()
        self._queues: set[Queue] = set()
        self._heavy_running = 0
        self._heavy_workers, self._workers = heavy_workers, workers
        self.closed = False
        self._threads = [threading.Thread(target=self._worker, daemon=True, name=f"beamavc-compute-{i}")
                         for i in range(workers)]
        for t in self._threads:
            t.start()

    def queue(self, name: str, on_error: Callable[[str, Exception], None]) -> Queue:
        q = Queue(self, name, on_error)
        with self._cond:
            self._queues.add(q)
        return q

    def _next(self, now: float) -> tuple[tuple[Queue, Job] | None, float | None]:
        """The least recently served queue with a runnable job within its fair share, and else
        how long until a queue over its share may run again (called with the lock held)."""
        heavy_free = self._heavy_running < self._heavy_workers
        active = [q for q in self._queues if q._pending or q._running or now - q.served_at < ACTIVE_S]
        share = self._workers / max(len(active), 1)
        modest = any(q.usage(now) <= share for q in active)  # else nobody is held back (no idle workers)
        best, wait = None, None
        for q in self._queues:
            job = q._ready(heavy_free)
            if job is None:
                continue
            used = q.usage(now) if job.lane == QUICK else 0.0  # the heavy lane has its own limit
            if modest and used > share:
                later = TAU_S * math.log(used / share)
                wait = later if wait is None else min(wait, later)
            elif best is None or q.served_at < best[0].served_at:
                best = (q, job)
        return best, wait

    def _worker(self) -> None:
        while True:
            with self._cond:
                while not self.closed:
                    pick, wait = self._next(time.monotonic())
                    if pick is not None:
                        break
                    self._cond.wait(wait)
                if self.closed:
                    return
                q, job = pick
                del q._pending[job.key]
                q._running[job.lane] = job
                q.served_at = started = time.monotonic()
                self._heavy_running += job.lane == HEAVY
            try:
                job.check()
                job.fn(job)
            except Cancelled:
                pass
            except Exception as exc:  # every job's whole body: a message, never a dead laboratory
                if not q.closed:
                    q._fail(job, exc)
            finally:
                with self._cond:
                    now = time.monotonic()
                    if job.lane == QUICK:
                        q.spent(now, now - started)
                    q._running.pop(job.lane, None)
                    self._heavy_running -= job.lane == HEAVY
                    self._cond.notify_all()
            del q, job, pick  # an idle worker must keep no closed laboratory alive

    def close(self, timeout_s: float = 1.0) -> None:
        """Cancel everything and stop the workers (waits at most timeout_s: they are daemons)."""
        with self._cond:
            self.closed = True
            queues = list(self._queues)
        for q in queues:
            q.close()
        self.lane.close()
        deadline = time.monotonic() + timeout_s
        for t in self._threads:
            t.join(max(0.0, deadline - time.monotonic()))
