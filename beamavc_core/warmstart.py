"""All 2N closed-loop poles of chains of neighbouring loops on one A0, each started from the last.

The loops of a placement map that `secular.AbscissaPlan` cannot settle have large gains (r or q
near the clamp, a small residue): their poles leave the open-loop discs, and LAPACK costs
O(N³) a loop. Neighbouring cells of one sensor row differ little, so Aberth–Ehrlich iteration
(`secular.aberth_rows`) started near the previous cells' poles (on the line through the two
before) converges in a few dozen sweeps of O(N²), most with only the crowd of slow overdamped
roots still moving. Every result must pass `secular.roots_checked`; a loop that fails is solved
by LAPACK (counted by `secular.count_fallback`) and its chain goes on from there. The first loop
of a chain is solved by LAPACK too (counted).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import secular


def chain_poles(omega: np.ndarray, sigma: np.ndarray, res: np.ndarray, F: np.ndarray, T: np.ndarray,
                chain: np.ndarray, dense: Callable[[np.ndarray], np.ndarray],
                progress: Callable[[float], None] | None = None) -> np.ndarray:
    """All 2N poles (C, 2N) of loops res (C, N), F, T (C,) on the open loop ω_n, σ_n [1/s].

    chain (C,): loops with the same label form a chain in their given order, each started from
    the ones before it (chains advance in lockstep); dense(indices) returns LAPACK's poles of
    those loops (C', 2N), used for the first loop of each chain and wherever a check fails.
    progress(fraction) after each lockstep; it may raise to cancel.
    """
    a, b = secular.open_loop_roots(omega, sigma)
    count = res.shape[0]
    poles = np.empty((count, 2 * omega.size), dtype=complex)
    if not count:
        return poles
    order = np.argsort(chain, kind="stable")
    labels = chain[order]
    starts = np.r_[0, np.nonzero(np.diff(labels))[0] + 1]
    lengths = np.diff(np.r_[starts, count])
    first = order[starts]
    poles[first] = dense(first)
    secular.count_fallback(first.size)
    for j in range(1, int(lengths.max())):
        live = lengths > j
        now, before = order[starts[live] + j], order[starts[live] + j - 1]
        # from the line through the two cells before (a quarter fewer sweeps), else from the last one
        tries = [poles[before]] if j == 1 else [2 * poles[before] - poles[order[starts[live] + j - 2]], poles[before]]
        todo = np.arange(now.size)
        for start in tries:
            k = now[todo]
            z = secular.aberth_rows(start[todo], a, b, res[k], F[k], T[k])
            ok = secular.roots_checked(z, a, b, omega, sigma, res[k], F[k], T[k])
            poles[k[ok]] = z[ok]
            todo = todo[~ok]
            if not todo.size:
                break
        if todo.size:
            poles[now[todo]] = dense(now[todo])
            secular.count_fallback(todo.size)
        if progress is not None:
            progress(j / (lengths.max() - 1))
    return poles
