"""Waiting without fixed sleeps: poll one specific condition until a generous deadline.

The suite must pass on a loaded 2-core machine, so no test waits a fixed time; it polls what it
needs (a readout's text, a pixel count, a frame counter) and fails naming it on timeout.
"""

from __future__ import annotations

import time
from typing import Callable, TypeVar

DEADLINE_S = 120.0  # every wait; generous: on a 2-core machine at load 14 one wait took up to ~40 s

T = TypeVar("T")


def wait_until(predicate: Callable[[], T], timeout_s: float = DEADLINE_S, what: str = "the condition",
               page=None, interval_s: float = 0.1) -> T:
    """Call `predicate` until it returns something truthy, and return that.

    `what` names the condition in the failure message. Pass the Playwright `page` when the
    predicate reads state that Playwright's event handlers fill in (console messages, websocket
    frames): the pause between polls is then `page.wait_for_timeout`, which lets those events
    arrive; `time.sleep` would not.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        result = predicate()
        if result:
            return result
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        if page is None:
            time.sleep(interval_s)
        else:
            page.wait_for_timeout(interval_s * 1000)


def poll_value(read: Callable[[], T], accept: Callable[[T], bool], timeout_s: float = DEADLINE_S,
               what: str = "the value", page=None, interval_s: float = 0.1,
               describe: Callable[[T], str] = repr) -> T:
    """`read()` until `accept(value)`; return the value. On timeout the message shows
    `describe(last value)`."""
    last: list = []

    def attempt():
        last[:] = [read()]
        return accept(last[0])

    try:
        wait_until(attempt, timeout_s, what, page, interval_s)
    except AssertionError as exc:
        raise AssertionError(f"{exc} (last: {describe(last[0])[:300] if last else 'none'})") from None
    return last[0]
