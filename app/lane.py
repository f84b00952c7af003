"""The heavy lane's numerics in a child process of their own, at a lower CPU priority.

A placement map or a stability region is a long run of numpy calls that hold the GIL; run on a
thread of the server they starved its frame loop and viser's event loop. `Lane.run(job, fn, …)`
sends fn (a module-level function: pickled by name) and its arguments to one long-lived child
(`python -m app.lane`, a fresh interpreter, never a fork of the threaded server; `os.nice(NICE)`)
and waits on a socket, without the GIL, for its progress, its result (its warnings re-issued
here) or its exception. The child's progress callback reports to `job.progress` and stops the
work (Cancelled) once the job was cancelled; a cancelled call that does not stop within
CANCEL_WAIT_S, or a child that died, gets a fresh child (started with the next call). The child
leaves when the server's end of the socket closes (server stopped or killed), even mid-computation.
"""

from __future__ import annotations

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
CANCEL_WAIT_S = 2.0  # a cancelled computation that has not stopped by then: the child is replaced
STOP_WAIT_S = 0.3  # at close, the child gets this long to leave before it is killed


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
                cancelled_at = time.monotonic()
            if cancelled_at is not None and time.monotonic() - cancelled_at > CANCEL_WAIT_S:
                self._stop()  # it did not stop in time: the next call gets a fresh child
                raise Cancelled(job.key)
            if proc.poll() is not None:
                raise EOFError("the child exited")
            if not conn.poll(POLL_S):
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
                proc.kill()
                proc.wait(STOP_WAIT_S)

    def close(self) -> None:
        """Stop the child; later calls raise Cancelled. Never waits for a running job."""
        self.closed = True
        self._stop()

    @property
    def pid(self) -> int | None:
        """The child's process id while it runs (tests, the memory probe)."""
        proc = self._proc
        return proc.pid if proc is not None and proc.poll() is None else None


def _serve(fd: int) -> None:
    """The child: run calls one at a time; a reader thread takes Cancel and notices the server's end."""
    os.nice(NICE)
    import beamavc_core  # noqa: F401 -- what the calls need, imported before the first one
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle; it stops us
    conn, calls, sending = Connection(fd), queue.Queue(), threading.Lock()
    trim = getattr(ctypes.CDLL(None), "malloc_trim", None)
    cancelled: set[int] = set()

    def read() -> None:
        try:
            while True:
                msg = conn.recv()
                if msg[0] == "cancel":
                    cancelled.add(msg[1])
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

        def report(fraction: float, call=call) -> None:
            if call in cancelled:
                raise Cancelled(call)
            send("progress", call, float(fraction))
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")  # every one goes to the server, whose filters decide
                fn, args, kwargs, progress = pickle.loads(payload)
                result = fn(*args, **({**kwargs, "progress": report} if progress else kwargs))
            send("done", call, result, [(str(w.message), w.category, w.filename, w.lineno) for w in caught])
        except Cancelled:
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
