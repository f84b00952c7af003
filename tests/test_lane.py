"""The heavy lane's child process (app/lane.py): the same results and progress as in-process, Cancel
stops the child's work, a killed child is a failure message and is replaced, the child never
outlives the server. Jobs run through a real Scheduler; waits poll conditions with a deadline."""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import beamavc_core as core
from app import lane
from app.lane import LaneDied
from app.scheduler import HEAVY, Cancelled, Scheduler, cause
from beamavc_core import Beam, Rayleigh, build_model, modal_analysis
from beamavc_core.placement import placement_map

from .polling import wait_until

ROOT = Path(__file__).resolve().parents[1]
cpu_s = lane._cpu_s
LONG_N = 200  # a map of several seconds (3.8 s of CPU, 2026-12-22): Cancel and the kill below land in its middle


def args(n: int, scenario: bool = False) -> tuple[tuple, dict]:
    modes = modal_analysis(build_model(Beam(), n))
    kw = dict(mode=0, sigma_per_s=3.0, design_on="damped", workers=1,
              scenario=core.Scenario("release", n - 1, 1.0) if scenario else None)
    return (modes, Rayleigh()), kw


class Run:
    """One heavy job of a queue: fn(job) → result; its progress, errors and whether it was cancelled."""

    def __init__(self, sched: Scheduler, fn, on_progress=None):
        self.result, self.progress, self.errors, self.cancelled = None, [], [], False
        self.q = sched.queue("t", lambda key, exc: self.errors.append(exc))

        def body(job):
            try:
                self.result = fn(job)
            except Cancelled:
                self.cancelled = True
                raise

        def progress(f):
            self.progress.append(f)
            if on_progress is not None:
                on_progress(self)
        self.q.submit("map", body, lane=HEAVY, on_progress=progress)
        assert self.q.wait_idle(300), "the job did not end"


def same(a, b) -> None:
    """Every field of two result dataclasses equal (arrays bit for bit)."""
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f.name
        else:
            assert x == y, f.name


@pytest.fixture
def sched():
    s = Scheduler(workers=2, heavy_workers=1)
    yield s
    s.close()


@pytest.mark.parametrize("scenario", [False, True], ids=["structured", "peak-force"])
def test_map_through_the_lane_is_the_in_process_map_with_the_same_progress(sched, scenario):
    a, kw = args(12, scenario)
    reference_progress = []
    reference = placement_map(*a, progress=reference_progress.append, **kw)
    run = Run(sched, lambda job: job.compute(placement_map, *a, progress=True, **kw))
    assert not run.errors and sched.lane.pid is not None and sched.lane.pid != os.getpid()
    same(reference, run.result)
    assert run.progress == reference_progress and len(run.progress) > 1


def test_cancel_stops_the_childs_work_and_the_next_job_runs(sched):
    # the lane's own patience: on a loaded machine the niced child may take seconds of wall time to
    # stop, and it is not replaced while it gets little CPU (the old 2 s wall limit replaced it)
    a, kw = args(LONG_N)
    run = Run(sched, lambda job: job.compute(placement_map, *a, progress=True, **kw),
              on_progress=lambda r: r.q.cancel())  # Cancel at the first progress
    pid = sched.lane.pid
    assert run.cancelled and run.result is None and not run.errors
    small, small_kw = args(6)
    after = Run(sched, lambda job: job.compute(placement_map, *small, progress=True, **small_kw))
    # the child itself stopped at its next progress call (else it would have been replaced)
    assert sched.lane.pid == pid
    same(placement_map(*small, **small_kw), after.result)


def cancel_when_busy(sched, run_in_child, spent_s: float = 0.2):
    """Run run_in_child(job) as a heavy job, cancelled once the child has computed spent_s of it."""
    assert Run(sched, lambda job: job.compute(len, ())).result == 0  # the child has started
    pid = sched.lane.pid
    start = cpu_s(pid)

    def body(job):
        def cancel():
            wait_until(lambda: cpu_s(pid) > start + spent_s, what="the child to compute")
            job.cancel()
        threading.Thread(target=cancel, daemon=True).start()
        return run_in_child(job)
    return pid, Run(sched, body)


def report_then_wait(release: str, progress) -> str:
    """In the child: one progress report, then wait (no more reports) until `release` exists."""
    progress(0.5)
    while not Path(release).exists():
        time.sleep(0.01)
    return "released"


def test_a_progress_callback_that_raises_stops_the_childs_call(sched, tmp_path):
    """The job fails in the server (review R1): its call in the child is cancelled, not left to run on
    in front of the next job (which, here, would wait for a file nobody writes)."""
    release = tmp_path / "release"

    def fail(run):
        raise RuntimeError("a GUI write failed")
    run = Run(sched, lambda job: job.compute(report_then_wait, str(release), progress=True), on_progress=fail)
    assert [str(e) for e in run.errors] == ["a GUI write failed"] and run.progress == [0.5]
    pid = sched.lane.pid
    after = Run(sched, lambda job: job.compute(len, (1, 2)))
    assert after.result == 2 and not after.errors and not release.exists() and sched.lane.pid == pid


def test_cancel_stops_a_call_without_progress_in_the_child(sched):
    """No progress callback, no check point of its own: the child's interrupt stops it mid-map."""
    a, kw = args(LONG_N)
    pid, run = cancel_when_busy(sched, lambda job: job.compute(placement_map, *a, **kw))
    assert run.cancelled and run.result is None and not run.errors  # stopped, not finished
    assert sched.lane.pid == pid  # by itself: not replaced
    assert Run(sched, lambda job: job.compute(len, (1, 2, 3))).result == 3


def test_a_call_cancelled_before_it_starts_in_the_child_does_not_run(sched):
    """Its Cancel may reach the child before the call (the interrupt then finds nothing to stop)."""
    a, kw = args(LONG_N)

    def body(job):
        job.cancel()
        return job.compute(placement_map, *a, **kw)
    assert Run(sched, lambda job: job.compute(len, ())).result == 0
    pid = sched.lane.pid
    run = Run(sched, body)
    assert run.cancelled and run.result is None and not run.errors and sched.lane.pid == pid
    assert Run(sched, lambda job: job.compute(len, (1, 2, 3))).result == 3


def test_a_child_stuck_in_one_c_call_is_replaced_after_its_cpu_budget(sched, monkeypatch):
    """sum over a huge range is one C call: no bytecode between, so no interrupt lands."""
    monkeypatch.setattr(lane, "CANCEL_CPU_S", 0.3)
    monkeypatch.setattr(lane, "CANCEL_LIMIT_S", math.inf)  # only the CPU budget can end this wait
    pid, run = cancel_when_busy(sched, lambda job: job.compute(sum, range(10**15)))
    assert run.cancelled and not run.errors and sched.lane.pid is None, run.errors
    wait_until(lambda: not alive(pid), what=f"the stuck child {pid} to die")
    assert Run(sched, lambda job: job.compute(len, (1, 2, 3))).result == 3 and sched.lane.pid != pid


def test_a_frozen_child_is_replaced_at_the_hard_limit(sched, monkeypatch):
    """A child that gets no CPU at all after Cancel (stopped here with SIGSTOP) is replaced at CANCEL_LIMIT_S."""
    monkeypatch.setattr(lane, "CANCEL_CPU_S", math.inf)  # only the wall-time limit can end this wait
    monkeypatch.setattr(lane, "CANCEL_LIMIT_S", 0.5)
    a, kw = args(LONG_N)

    def freeze(r):
        if not r.progress[1:]:
            os.kill(sched.lane.pid, signal.SIGSTOP)
            r.q.cancel()
    sched.lane.start()
    pid = sched.lane.pid
    run = Run(sched, lambda job: job.compute(placement_map, *a, progress=True, **kw), on_progress=freeze)
    assert run.cancelled and not run.errors and sched.lane.pid is None, run.errors
    wait_until(lambda: not alive(pid), what=f"the frozen child {pid} to die")
    assert Run(sched, lambda job: job.compute(len, (1, 2, 3))).result == 3


def test_a_child_getting_no_cpu_is_not_stuck_before_the_hard_limit():
    """The rule itself: wall time passed with no CPU spent (a niced child on a loaded machine) is
    patience, not a reason to replace it; CPU spent or the hard limit passed is."""
    sleeper = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"], stdin=subprocess.PIPE)
    try:
        wait_until(lambda: lane._cpu_s(sleeper.pid) is not None, what="the sleeper's /proc entry")
        cpu = lane._cpu_s(sleeper.pid)
        now = time.monotonic()
        assert not lane._stuck(sleeper.pid, now - 5 * lane.CANCEL_CPU_S, cpu)
        assert lane._stuck(sleeper.pid, now - 5 * lane.CANCEL_CPU_S, cpu - 2 * lane.CANCEL_CPU_S)
        assert lane._stuck(sleeper.pid, now - 2 * lane.CANCEL_LIMIT_S, cpu)
    finally:
        sleeper.communicate()


def test_a_killed_child_is_one_failure_message_and_the_next_job_succeeds(sched, capfd):
    a, kw = args(LONG_N)
    killed = []

    def kill(r):
        if not killed:
            killed.append(sched.lane.pid)
            os.kill(killed[0], signal.SIGKILL)
    run = Run(sched, lambda job: job.compute(placement_map, *a, progress=True, **kw), on_progress=kill)
    assert len(run.errors) == 1 and isinstance(run.errors[0], LaneDied), run.errors
    assert "restarted" in str(run.errors[0]) and str(-signal.SIGKILL) in str(run.errors[0])
    log = [line for line in capfd.readouterr().err.splitlines() if "failed" in line]
    assert len(log) == 1 and "LaneDied" in log[0], log
    small, small_kw = args(6)
    after = Run(sched, lambda job: job.compute(placement_map, *small, **small_kw))
    assert not after.errors and sched.lane.pid not in (None, killed[0])
    same(placement_map(*small, **small_kw), after.result)


def test_an_error_in_the_child_is_the_in_process_error(sched):
    a, kw = args(6)
    kw["mode"] = 99
    with pytest.raises(core.ParameterError) as expected:
        placement_map(*a, **kw)
    run = Run(sched, lambda job: job.compute(placement_map, *a, **kw))
    (exc,) = run.errors
    assert type(exc) is type(expected.value) and str(exc) == str(expected.value)
    assert cause(exc) == cause(expected.value) and "lane.py" not in cause(exc)


def test_closing_the_scheduler_ends_the_child():
    s = Scheduler(workers=2, heavy_workers=1)
    s.lane.start()
    pid = s.lane.pid
    s.close()
    assert s.lane.pid is None
    wait_until(lambda: not alive(pid), what=f"the child {pid} to end")


def alive(pid: int) -> bool:
    """A process that runs (not gone, not a zombie)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_the_child_leaves_when_the_server_is_killed_mid_job():
    """SIGKILL leaves the server no chance to stop it: the child sees its socket close, mid-map."""
    script = textwrap.dedent(f"""
        import sys, threading
        from tests.test_lane import args
        from app.scheduler import HEAVY, Scheduler
        from beamavc_core.placement import placement_map
        s = Scheduler(2, 1)
        a, kw = args({LONG_N})
        told = threading.Event()
        def progress(f):
            if not told.is_set():
                told.set()
                print(s.lane.pid, flush=True)
        q = s.queue("t", lambda key, exc: None)
        q.submit("map", lambda job: job.compute(placement_map, *a, progress=True, **kw), lane=HEAVY,
                 on_progress=progress)
        threading.Event().wait(300)
    """)
    server = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        child = int(server.stdout.readline())
        assert alive(child)
        server.kill()
        server.wait(60)
        wait_until(lambda: not alive(child), what=f"the lane's child {child} to leave")
    finally:
        server.kill()
        server.wait(60)
        server.stdout.close()


def test_the_map_costs_the_child_cpu_and_the_waiting_thread_almost_none(sched):
    """The job's worker thread waits in poll (no GIL, no CPU) while the child does the work."""
    a, kw = args(LONG_N)
    sched.lane.start()
    pid = sched.lane.pid
    spent = {}

    def body(job):
        child0, mine0, wall0 = cpu_s(pid), time.thread_time(), time.monotonic()
        out = job.compute(placement_map, *a, **kw)
        spent.update(child=cpu_s(pid) - child0, thread=time.thread_time() - mine0, wall=time.monotonic() - wall0)
        return out
    run = Run(sched, body)
    assert not run.errors and run.result is not None
    # at most 1 % of a core while it waits (a starved child's map may take minutes of wall time)
    assert spent["child"] > 0.2 and spent["thread"] < 0.01 * spent["wall"], spent


def test_a_warning_in_the_child_is_issued_here(sched):
    """Under this suite's filterwarnings=error it fails the job, as it would in-process."""
    run = Run(sched, lambda job: job.compute(warnings.warn, "from the child", RuntimeWarning))
    (exc,) = run.errors
    assert type(exc) is RuntimeWarning and str(exc) == "from the child"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Run(sched, lambda job: job.compute(warnings.warn, "kept", UserWarning))
    assert [(w.category, str(w.message)) for w in caught] == [(UserWarning, "kept")]


def test_what_cannot_travel_is_an_error_and_the_lane_goes_on(sched):
    bad = Run(sched, lambda job: job.compute(len, lambda: 0))  # a lambda cannot be pickled
    assert len(bad.errors) == 1 and "pickle" in str(bad.errors[0]).lower(), bad.errors
    good = Run(sched, lambda job: job.compute(len, (1, 2, 3)))
    assert good.result == 3 and not good.errors


def test_a_killed_child_is_a_message_in_the_laboratory_and_the_next_map_is_made(lab, monkeypatch, capfd):
    lab.apply(dataclasses.replace(lab.params, n=40))
    assert lab.wait_idle(60)
    shown = lab.explore._progress
    lane = lab.jobs._sched.lane

    def kill_once(fraction):
        if lane.pid is not None and not killed:
            killed.append(lane.pid)
            os.kill(lane.pid, signal.SIGKILL)
        shown(fraction)
    killed = []
    monkeypatch.setattr(lab.explore, "_progress", kill_once)  # read by submit: this request's progress
    assert lab.explore.submit("map")
    assert lab.wait_idle(120) and killed
    assert "Something went wrong** while computing the placement map" in lab.explore.io_md.content
    assert lab.explore.map is None and not lab.explore.job_progress.visible
    assert sum("LaneDied" in line for line in capfd.readouterr().err.splitlines()) == 1
    monkeypatch.setattr(lab.explore, "_progress", shown)
    assert lab.explore.submit("map")
    assert lab.wait_idle(120)
    snap = lab.snapshot
    same(placement_map(snap.modes, snap.damping, mode=snap.params.mode, sigma_per_s=snap.params.sigma_per_s,
                       omega_rad_s=snap.params.omega_rad_s, design_on=snap.params.design_on, workers=1),
         lab.explore.map)
    assert lane.pid not in (None, killed[0])


class _Waiting:
    """A job nobody cancels, for `Lane._wait` alone."""
    cancelled = False
    key = "t"

    def progress(self, fraction: float) -> None:
        pass


def test_a_result_sent_before_the_child_exited_is_taken():
    # the exit is seen first only when nothing is left to read (review R7: a finished call's result was lost)
    import multiprocessing

    ours, theirs = multiprocessing.Pipe()
    theirs.send(("done", 7, "the result", []))
    exited = subprocess.Popen([sys.executable, "-c", "pass"])
    exited.wait()
    assert lane.Lane()._wait(_Waiting(), ours, exited, 7) == "the result"
    with pytest.raises(EOFError):  # … and then the exit, with nothing more to read
        lane.Lane()._wait(_Waiting(), ours, exited, 8)
