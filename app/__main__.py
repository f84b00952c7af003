"""`python -m app`: start the beamavc laboratory server."""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
import warnings

# Small dense eigenproblems: one BLAS thread is ~10× faster on a 2-core machine and leaves the
# other core to the other laboratories (set before numpy is imported).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def port_is_free(host: str, port: int) -> bool:
    """True if host:port can be bound (viser itself would silently move to port + 1)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m app", description="beamavc browser laboratory")
    parser.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8080, help="TCP port (default 8080)")
    parser.add_argument("--shared", action="store_true",
                        help="one laboratory that every browser sees and drives (default: one each)")
    args = parser.parse_args(argv)
    if not 1 <= args.port <= 65535:
        parser.error(f"--port {args.port} is outside 1…65535")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    everyone = args.host in ("0.0.0.0", "::")
    if everyone:
        print("warning: listening on all interfaces — anyone on the network can connect.", file=sys.stderr)
    if not port_is_free(args.host, args.port):
        print(f"error: port {args.port} on {args.host} is already in use; choose another with --port.",
              file=sys.stderr)
        return 1
    import viser

    from .server import Labs

    # A browser that leaves while its laboratory is still being built makes viser warn once per
    # message it can no longer deliver; that is expected, not an error.
    warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection")

    server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    labs = Labs(server, shared=args.shared)
    shown = "localhost" if args.host in ("127.0.0.1", "0.0.0.0", "::") else args.host
    mode = "shared laboratory" if args.shared else "one laboratory per browser"
    print(f"beamavc laboratory ({mode}): open http://{shown}:{args.port}", flush=True)
    if everyone:
        print(f"on other machines: http://{socket.gethostname()}:{args.port} (or this machine's "
              "network address)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        labs.close()
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
