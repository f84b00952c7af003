"""A small least-recently-used cache, safe from many threads (the app's shared results and figures)."""

from __future__ import annotations

import threading
from collections import OrderedDict


class LRU:
    """The `size` most recently used values by key.

    `get(key, fresh)` computes a missing value once: a request for a key being computed waits for
    it instead of computing it again; errors are not kept (the next request retries); an
    unhashable key is computed without being kept. `peek` and `put` serve callers that check a hit
    themselves.
    """

    def __init__(self, size: int):
        self.size = size
        self._lock = threading.Lock()
        self._done: OrderedDict = OrderedDict()
        self._running: dict = {}

    def peek(self, key, default=None):
        """The value kept for key (now the most recently used), else default."""
        with self._lock:
            if key not in self._done:
                return default
            self._done.move_to_end(key)
            return self._done[key]

    def put(self, key, value) -> None:
        """Keep value for key, dropping the least recently used beyond `size`."""
        with self._lock:
            self._done[key] = value
            self._done.move_to_end(key)
            while len(self._done) > self.size:
                self._done.popitem(last=False)

    def get(self, key, fresh):
        """The value for key, fresh(key) computed once if none is kept."""
        try:
            hash(key)
        except TypeError:  # nothing to share
            return fresh(key)
        while True:
            with self._lock:
                if key in self._done:
                    self._done.move_to_end(key)
                    return self._done[key]
                running = self._running.get(key)
                if running is None:
                    running = self._running[key] = threading.Event()
                    break
            running.wait()  # computed (then found above) or failed (then computed here)
        try:
            value = fresh(key)
            self.put(key, value)
            return value
        finally:
            with self._lock:
                del self._running[key]
            running.set()
