"""`python -m app`: start the beamavc laboratory server."""

from __future__ import annotations

import argparse
import errno
import os
import signal
import socket
import sys
import threading
import time
import warnings

# Small dense eigenproblems: one BLAS thread is ~10× faster on a 2-core machine and leaves the
# other core to the other laboratories (set before numpy is imported).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m app", description="beamavc browser laboratory")
    parser.add_argument("--host", default="127.0.0.1",
                        help="interface to listen on (default 127.0.0.1; 0.0.0.0 or :: for every interface)")
    parser.add_argument("--port", type=int, default=8080, help="TCP port (default 8080)")
    parser.add_argument("--shared", action="store_true",
                        help="one laboratory that every browser sees and drives (default: one each)")
    parser.add_argument("--allow-origin", action="append", default=[], metavar="URL",
                        help="also accept browsers whose page came from URL (e.g. https://lab.school.example "
                             "behind a proxy); repeatable")
    args = parser.parse_args(argv)
    if not 1 <= args.port <= 65535:
        parser.error(f"--port {args.port} is outside 1…65535")
    for origin in args.allow_origin:
        if not origin.startswith(("http://", "https://")):
            parser.error(f"--allow-origin {origin!r} must start with http:// or https://")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    from .listen import Edge, bind, url, viser_server

    everyone = args.host in ("0.0.0.0", "::")
    if everyone:
        print("warning: listening on all interfaces — anyone on the network can connect.", file=sys.stderr)
    try:  # the bind is the port check: nothing can take the port in between
        sock = bind(args.host, args.port)
    except OSError as exc:
        busy = exc.errno == errno.EADDRINUSE
        why = "is already in use; choose another with --port" if busy else f"cannot be opened ({exc.strerror})"
        print(f"error: port {args.port} on {args.host} {why}.", file=sys.stderr)
        return 1
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    from .server import Labs, tune_malloc

    tune_malloc()  # before viser's threads start

    # A browser that leaves while its laboratory is still being built makes viser warn once per
    # message it can no longer deliver; that is expected, not an error.
    warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection")

    edge = Edge(args.port, tuple(args.allow_origin))
    server = viser_server(sock, edge, verbose=False)
    labs = Labs(server, shared=args.shared, edge=edge)
    labs.scheduler.lane.start()  # the heavy lane's child process: its imports now, not at the first map
    shown = {"127.0.0.1": "localhost", "0.0.0.0": "localhost", "::": "localhost"}.get(args.host, args.host)
    mode = "shared laboratory" if args.shared else "one laboratory per browser"
    print(f"beamavc laboratory ({mode}): open {url(shown, args.port)}", flush=True)
    if args.host == "::":
        print(f"listening on every IPv6 and IPv4 interface ({url('::', args.port)} and 0.0.0.0:{args.port})",
              flush=True)
    if everyone:
        print(f"on other machines: {url(socket.gethostname(), args.port)} (or this machine's "
              "network address)", flush=True)
    while not stop.wait(0.5):
        pass
    shutdown(labs, server)
    return 0


def shutdown(labs, server, timeout_s: float = 1.5) -> None:
    """Cancel every job, stop the frame loop and viser, within timeout_s; then leave at once
    (a job still inside one long core call is a daemon thread and does not hold the exit)."""
    deadline = time.monotonic() + timeout_s
    labs.close(timeout_s / 3)
    stopper = threading.Thread(target=server.stop, daemon=True, name="beamavc-stop")
    stopper.start()
    stopper.join(max(0.0, deadline - time.monotonic()))
    print("beamavc laboratory stopped.", flush=True)
    sys.stderr.flush()
    os._exit(0)


def use_glibc_allocator() -> None:
    """Run this server again (same pid, arguments, pipes) with PYTHONMALLOC=malloc, once, on Linux.

    Python's own allocator gives a 1 MiB arena back only when every object in it is gone; a class
    joining and leaving leaves a few long-lived objects in most arenas it used (300 browsers: 122
    arenas, 31 MB of objects in them, RSS 198 MB against 95 MB idle, and malloc_trim could not help).
    With glibc's malloc the frame loop's malloc_trim after the leave returns the free pages (132 MB).
    An allocator the user chose (PYTHONMALLOC set) is kept.
    """
    if sys.platform.startswith("linux") and "PYTHONMALLOC" not in os.environ:
        os.environ["PYTHONMALLOC"] = "malloc"
        os.execv(sys.executable, [sys.executable, *sys.orig_argv[1:]])  # the same interpreter options


if __name__ == "__main__":
    use_glibc_allocator()
    sys.exit(main())
