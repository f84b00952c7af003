"""The server's edge: the listening socket (bound before anything is printed), the HTTP page's
security headers, the websocket Origin check, joins admitted at a bounded rate (lower while the
server falls behind), and an `Inlet` on every connection.

viser 1.1.1 starts `websockets.asyncio.server.serve(ws_handler, host, port, process_request=…)`
on its own thread and, if the port is busy, silently tries port + 1. `viser_server` replaces
that call, for the moment viser starts, by one that serves the socket bound here (so the port
check and the bind are one step, and the port never moves), wraps `process_request` (Origin,
headers, version) and the handler (admission, inlet).
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import socket
import threading
import weakref
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server as ws_server

from .inlet import Inlet

JOINS_PER_S = 20.0  # new browsers admitted per second (a class joining at once waits a few seconds)
JOINS_STRAINED_PER_S = 12.0  # while the frames or this event loop fall behind (100 joins still take < 10 s)
JOIN_BURST = 10
LAG_S = 0.004  # the event loop counts as behind when its wake-ups are this late (smoothed)
LAG_SMOOTHING = 0.2  # weight of the newest wake-up in lag_s
POLL_S = 0.02  # while laboratories are being built, joins look again this often
MAX_MESSAGE_BYTES = 2 * 2**20  # one websocket message from a browser (uploads come in 512 kB parts)
SUBPROTOCOL = f"viser-v{viser.__version__}"
# viser's page is one inline, self-decompressing script with inline styles and data: images.
CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' 'wasm-unsafe-eval' blob:; "
       "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
       "connect-src 'self' ws: wss: data: blob:; worker-src 'self' blob:; media-src 'self' data: blob:; "
       "object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'")
HEADERS = {"Content-Security-Policy": CSP, "X-Frame-Options": "DENY", "X-Content-Type-Options": "nosniff",
           "Referrer-Policy": "no-referrer", "Cross-Origin-Opener-Policy": "same-origin"}
_START_LOCK = threading.Lock()  # `serve` is replaced process-wide while one viser server starts


class _ClientFaults(logging.Filter):
    """A malformed request (HEAD, garbage, a closed socket) is the client's fault: no traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.getMessage() not in ("opening handshake failed", "connection rejected (200 OK)")


_LOG = logging.getLogger("beamavc.websockets")
_LOG.addFilter(_ClientFaults())


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on host:port (OSError if taken). `::` listens on IPv6 and IPv4."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # restart while old sockets linger
        if family == socket.AF_INET6:
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 0 if host == "::" else 1)
        sock.bind((host, port))
        sock.listen(128)  # with SO_REUSEADDR a second bind can succeed; the second listen cannot
    except OSError:
        sock.close()
        raise
    sock.setblocking(False)
    return sock


def url(host: str, port: int) -> str:
    """http://host:port with IPv6 literals in brackets."""
    return f"http://[{host}]:{port}" if ":" in host else f"http://{host}:{port}"


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


class Edge:
    """Origin policy, admission and the inlets of one server (one instance per server)."""

    def __init__(self, port: int, allow_origins: tuple[str, ...] = ()):
        self.port = port
        self.allowed = {o.rstrip("/").lower() for o in allow_origins}
        self.names = {"localhost", socket.gethostname().lower(), socket.getfqdn().lower()}
        self.inlets: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
        self.on_inlet = lambda inlet: None  # the server attaches laboratories to new inlets
        self.busy = lambda: False  # the server is still building earlier laboratories: wait
        self.strained = lambda: False  # the server's frames are late: admit at JOINS_STRAINED_PER_S
        self.lag_s = 0.0  # how late this event loop woke up lately (see admit)
        self._tokens, self._last = float(JOIN_BURST), None
        self._door = asyncio.Lock()  # joins wait in line: only the first one polls (asyncio's lock is FIFO)

    def origin_ok(self, origin: str | None, host_header: str | None) -> bool:
        """No Origin (not a browser), an allowed one, or this very page (same host and port) by a
        name this machine has or an IP literal — never a foreign name (DNS rebinding)."""
        if origin is None:
            return True
        origin = origin.rstrip("/").lower()
        if origin in self.allowed:
            return True
        try:
            parts = urlsplit(origin)
            port = parts.port or 80
        except ValueError:
            return False
        same_page = host_header is not None and origin == f"http://{host_header.lower()}"
        hostname = parts.hostname or ""
        return (same_page and parts.scheme == "http" and port == self.port
                and (hostname in self.names or _is_ip(hostname)))

    def process_request(self, inner):
        def process(connection, request):
            headers = request.headers
            if headers.get("Upgrade", "").lower() == "websocket":
                if not self.origin_ok(headers.get("Origin"), headers.get("Host")):
                    return connection.respond(403, "This page may not drive the laboratory (foreign Origin).\n")
                offered = ",".join(headers.get_all("Sec-WebSocket-Protocol"))
                if SUBPROTOCOL not in [p.strip() for p in offered.split(",")]:
                    return connection.respond(400, f"Wrong viser client version (this server speaks {SUBPROTOCOL}).\n")
                return None
            response = inner(connection, request) if inner is not None else None
            if response is not None:
                for name, value in HEADERS.items():
                    response.headers[name] = value
            return response
        return process

    def rate(self) -> float:
        """Joins per second admitted now: fewer while the server falls behind."""
        return JOINS_STRAINED_PER_S if self.lag_s > LAG_S or self.strained() else JOINS_PER_S

    def take(self, now: float) -> float:
        """Take a join token at time `now` (seconds): 0.0, or how long to wait before asking again."""
        if self._last is not None:
            self._tokens = min(float(JOIN_BURST), self._tokens + (now - self._last) * self.rate())
        self._last = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return 0.0
        return (1.0 - self._tokens) / self.rate()

    async def admit(self) -> None:
        """In line behind earlier joins: wait until the server is not busy building laboratories,
        then for a join token. Every wait measures how late this event loop wakes up (`lag_s`,
        smoothed): a loop busy sending the joiners' GUIs admits the next ones more slowly."""
        loop = asyncio.get_running_loop()
        async with self._door:
            while True:
                wait = POLL_S if self.busy() else self.take(loop.time())
                if wait == 0.0:
                    return
                t0 = loop.time()
                await asyncio.sleep(wait)
                late = max(0.0, loop.time() - t0 - wait)
                self.lag_s += LAG_SMOOTHING * (late - self.lag_s)

    def handler(self, inner):
        async def handle(connection) -> None:
            await self.admit()
            self.on_inlet(connection.inlet)
            await inner(connection)
        return handle


class _Connection(ws_server.ServerConnection):
    """A websocket whose received messages pass through an Inlet first."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.inlet = Inlet(super().recv)

    async def recv(self, *args, **kwargs):
        return await self.inlet.recv()


def viser_server(sock: socket.socket, edge: Edge, **kwargs) -> viser.ViserServer:
    """A ViserServer serving `sock` through `edge` (kwargs go to ViserServer)."""
    real = ws_server.serve

    def serve(handler, host=None, port=None, **kw):
        kw.update(process_request=edge.process_request(kw.get("process_request")), max_size=MAX_MESSAGE_BYTES,
                  create_connection=_Connection, sock=sock, logger=_LOG)
        return real(edge.handler(handler), **kw)

    host, port = sock.getsockname()[:2]
    host = f"[{host}]" if ":" in host else host  # only shown (viser's banner); the socket is bound
    with _START_LOCK:
        ws_server.serve = serve
        try:
            return viser.ViserServer(host=host, port=port, **kwargs)
        finally:
            ws_server.serve = real
