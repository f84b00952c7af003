"""The heavy lane's numerics in a child process of their own, at a lower CPU priority.

A placement map or a stability region is a long run of numpy calls that hold the GIL; run on a
thread of the server they starved its frame loop and viser's event loop. `Lane.run(job, fn, …)`
sends fn (a module-level function: pickled by name) and its arguments to one long-lived child
(`python -m app.lane`, a fresh interpreter, never a fork of the threaded server; `os.nice(NICE)`)
and waits on a socket, without the GIL, for its progress, its result (its warnings re-issued
here) or its exception. The child's progress callback reports to `job.progress` and stops the
work (Cancelled) once the job was cancelled. Calls without progress stop too: on Cancel the child's
reader thread interrupts its main thread (`_thread.interrupt_main`), whose handler raises `_Stop`
between two bytecodes of the call (never inside a progress report), so any call stops within the
C call it is in. The server waits for that stop as long as the child is getting somewhere: a child
that computed CANCEL_CPU_S of CPU since the Cancel without stopping (one endless C call), or did not
stop within CANCEL_LIMIT_S however little CPU it got (frozen), is replaced, as is one that died (a
fresh child starts with the next call). A niced child on a loaded machine gets little CPU, so its
stop may take seconds of wall time: killing it would cost the next job a fresh child's imports.
The child leaves when the server's end of the socket closes (server stopped or killed), even
mid-computation.
"""

from __future__ import annotations

import _thread
import ctypes
import os
import pickle
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from multiprocessing.connection import Connection
from pathlib import Path

from .scheduler import Cancelled, cause

NICE = 10  # the child's niceness: the server's threads win the cores
POLL_S = 0.05  # how often a waiting job checks for Cancel
CANCEL_CPU_S = 2.0  # a cancelled call whose child computed this long (CPU s) without stopping: replaced
CANCEL_LIMIT_S = 60.0  # … or that did not stop in this long (wall s), however little CPU it got (frozen)
STOP_WAIT_S = 0.3  # a child to be stopped gets this long to leave before it is killed


class LaneDied(RuntimeError):
    """The child stopped in the middle of a job (killed, out of memory)."""


class Lane:
    """One child process serving heavy jobs one at a time (see the module docstring)."""

    def __init__(self):
        self._lock = threading.Lock()  # one job at a time in the child
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._calls = 0
        self.closed = False

    def start(self) -> None:
        """Start the child now (else the first job does): its imports take a second or two."""
        with self._lock:
            self._ensure()

    def _ensure(self) -> Connection:
        if self.closed:
            raise Cancelled("lane closed")
        if self._proc is not None and self._proc.poll() is None:
            return self._conn
        self._stop()
        mine, theirs = socket.socketpair()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            filter(None, (str(Path(__file__).resolve().parent.parent), os.environ.get("PYTHONPATH")))))
        with theirs:
            self._proc = subprocess.Popen([sys.executable, "-m", "app.lane", str(theirs.fileno())],
                                          pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                                          stdout=subprocess.DEVNULL, env=env)
        self._conn = Connection(mine.detach())
        if self.closed:  # closed while it started (close does not wait for the lock): no orphan
            self._stop()
            raise Cancelled("lane closed")
        return self._conn

    def run(self, job, fn, *args, progress: bool = False, **kwargs):
        """fn(*args, **kwargs) in the child (with progress=<callback> if progress); its result.

        Exceptions raised by fn are raised here (their `cause` names fn's innermost frame);
        Cancelled once the job is cancelled; LaneDied if the child stopped.
        """
        with self._lock:
            conn, proc = self._ensure(), self._proc
            self._calls += 1
            call = self._calls
            try:
                conn.send(("run", call, pickle.dumps((fn, args, kwargs, progress))))
                return self._wait(job, conn, proc, call)
            except (EOFError, OSError) as exc:
                if self.closed:  # the server is stopping
                    raise Cancelled(job.key) from exc
                try:
                    code = proc.wait(STOP_WAIT_S)
                except subprocess.TimeoutExpired:  # alive but its socket failed: replaced below
                    code = None
                self._stop()
                raise LaneDied(f"the computing process stopped (exit code {code}); it was restarted, "
                               "try again") from exc

    def _wait(self, job, conn: Connection, proc: subprocess.Popen, call: int):
        cancelled_at = None
        while True:
            if cancelled_at is None and job.cancelled:
                conn.send(("cancel", call))
                cancelled_at = time.monotonic(), _cpu_s(proc.pid)
            if cancelled_at is not None and _stuck(proc.pid, *cancelled_at):
                self._stop()  # it is not getting to a stop: the next call gets a fresh child
                raise Cancelled(job.key)
            if not conn.poll(POLL_S):
                if proc.poll() is not None:  # only with nothing left to read: a result sent first is taken
                    raise EOFError("the child exited")
                continue
            kind, at, *rest = conn.recv()
            if at != call:  # the end of an earlier, cancelled call
                continue
            if kind == "progress":
                if cancelled_at is None:
                    try:
                        job.progress(rest[0])
                    except Cancelled:
                        pass  # sent to the child at the top of the loop
                    except BaseException:  # the job fails here: the child must not compute on for nobody
                        conn.send(("cancel", call))
                        raise
            elif kind == "done":
                result, caught = rest
                for message, category, filename, lineno in caught:  # as if raised here: this filter decides
                    warnings.warn_explicit(message, category, filename, lineno)
                return result
            elif kind == "cancelled":
                raise Cancelled(job.key)
            else:
                exc, where = rest
                exc.lane_cause = where
                raise exc

    def _stop(self) -> None:
        """End the child (if any): its socket closes, it is terminated, killed if it lingers."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                proc.kill()  # certain, but on a loaded machine its end may take a while: reaped aside
                threading.Thread(target=proc.wait, daemon=True, name="beamavc-lane-reaper").start()

    def close(self) -> None:
        """Stop the child; later calls raise Cancelled. Never waits for a running job."""
        self.closed = True
        self._stop()

    @property
    def pid(self) -> int | None:
        """The child's process id while it runs (tests, the memory probe)."""
        proc = self._proc
        return proc.pid if proc is not None and proc.poll() is None else None


def _cpu_s(pid: int) -> float | None:
    """The CPU seconds a process has used (Linux's /proc), None where that cannot be read."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stuck(pid: int, since: float, cpu0: float | None) -> bool:
    """A cancelled call's child is to be replaced: CANCEL_CPU_S of CPU used since the Cancel (its
    wall time where CPU time cannot be read), or CANCEL_LIMIT_S passed."""
    waited = time.monotonic() - since
    cpu = _cpu_s(pid)
    spent = waited if cpu is None or cpu0 is None else cpu - cpu0
    return spent > CANCEL_CPU_S or waited > CANCEL_LIMIT_S


class _Stop(BaseException):
    """Raised in the child's main thread inside a cancelled call (a BaseException: no `except
    Exception` of the call's own swallows it)."""


def _serve(fd: int) -> None:
    """The child: run calls one at a time; a reader thread takes Cancel and notices the server's end."""
    os.nice(NICE)
    import beamavc_core  # noqa: F401 -- what the calls need, imported before the first one
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle; it stops us
    conn, calls, sending = Connection(fd), queue.Queue(), threading.Lock()
    trim = getattr(ctypes.CDLL(None), "malloc_trim", None)
    cancelled: set[int] = set()
    stoppable = [None]  # the call whose fn runs now in the main thread, outside a progress report

    def stop(signum, frame) -> None:  # the main thread, between two bytecodes
        if stoppable[0] is not None and stoppable[0] in cancelled:
            stoppable[0] = None  # once
            raise _Stop
    signal.signal(signal.SIGUSR1, stop)

    def read() -> None:
        try:
            while True:
                msg = conn.recv()
                if msg[0] == "cancel":
                    cancelled.add(msg[1])
                    _thread.interrupt_main(signal.SIGUSR1)  # as if the signal arrived: stop() runs
                else:
                    calls.put(msg)
        except (EOFError, OSError):
            os._exit(0)  # the server is gone: stop at once, whatever is running
    threading.Thread(target=read, daemon=True, name="beamavc-lane-reader").start()

    def send(*msg) -> None:
        with sending:
            conn.send(msg)

    while True:
        _, call, payload = calls.get()
        cancelled.difference_update([c for c in list(cancelled) if c < call])  # Cancels after their call ended

        def report(fraction: float, call=call) -> None:
            if call in cancelled:
                raise Cancelled(call)
            stoppable[0] = None  # never half a message on the socket
            send("progress", call, float(fraction))
            stoppable[0] = call
            if call in cancelled:
                raise Cancelled(call)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")  # every one goes to the server, whose filters decide
                fn, args, kwargs, progress = pickle.loads(payload)
                stoppable[0] = call
                try:
                    if call in cancelled:  # before this point: its interrupt found nothing to stop
                        raise Cancelled(call)
                    result = fn(*args, **({**kwargs, "progress": report} if progress else kwargs))
                finally:
                    stoppable[0] = None
            send("done", call, result, [(str(w.message), w.category, w.filename, w.lineno) for w in caught])
        except (Cancelled, _Stop):
            send("cancelled", call)
        except Exception as exc:  # fn's, or its arguments' or result's pickling
            send("error", call, *_travelling(exc))
        cancelled.discard(call)
        payload = fn = args = kwargs = result = None  # an idle child keeps no arrays…
        if trim is not None:
            trim(0)  # … and gives their pages back (glibc's malloc, as the server uses)


def _travelling(exc: Exception) -> tuple[Exception, str]:
    """exc as it can be pickled (else a RuntimeError with its type and text) and its `cause`."""
    where = cause(exc)
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        exc = RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc.with_traceback(None), where


if __name__ == "__main__":
    _serve(int(sys.argv[1]))
