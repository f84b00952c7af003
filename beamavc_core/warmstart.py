"""All 2N closed-loop poles of chains of neighbouring loops on one A0, each started from the last.

The loops of a placement map that `secular.AbscissaPlan` cannot settle have large gains (r or q
near the clamp, a small residue): their poles leave the open-loop discs, and LAPACK costs
O(N³) a loop. Neighbouring cells of one sensor row differ little, so Aberth–Ehrlich iteration
on the secular factor (`secular._factor`) started near the previous cells' poles (on the line
through the two before) converges in a few dozen sweeps of O(N²), most with only the crowd of
slow overdamped roots still moving. Every result passes the structured solver's checks (a small
residual of each root, conjugate pairs, distinct roots, Σλ and Σ1/λ against the traces); a
loop that fails is solved by LAPACK (counted by `secular.count_fallback`) and its chain goes
on from there. The first loop of a chain is solved by LAPACK too (counted).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import secular

SWEEPS = 80  # the crowd of slow overdamped roots converges only linearly, but its few iterates are cheap


def _aberth(z, a, b, res, F, T, sweeps: int = SWEEPS):
    """Aberth–Ehrlich sweeps from the rows of z (C, 2N) for loops res (C, N), F, T (C,);
    a row is NaN where it did not converge."""
    z = z.copy()
    c, m = z.shape
    cell, idx = (x.ravel() for x in np.meshgrid(np.arange(c), np.arange(m), indexing="ij"))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for _ in range(sweeps):
            zi = z[cell, idx]
            _, g, dg, L, *_ = secular._factor(zi, res[cell], F[cell], T[cell], a, b)
            newton = g / (dg + L * g)
            diff = zi[:, None] - z[cell]
            diff[np.arange(zi.size), idx] = np.inf
            step = newton / (1.0 - newton * (1.0 / diff).sum(axis=1))
            step = np.where(np.isfinite(step), step, newton)
            z[cell, idx] = zi - step
            dmin = np.sqrt((diff.real ** 2 + diff.imag ** 2).min(axis=1))
            keep = (np.abs(step) > secular.FREEZE * dmin) & (np.abs(step) > secular.STEP_TOL * np.abs(zi))
            keep |= ~np.isfinite(step)
            cell, idx = cell[keep], idx[keep]
            if not cell.size:
                return z
    z[np.unique(cell)] = np.nan
    return z


def _checked(z, a, b, omega, sigma, res, F, T) -> bool:
    """The structured solver's checks on all 2N roots z of one loop."""
    if not np.all(np.isfinite(z)) or secular.pair_conjugates(z) is None or not secular._distinct(z, z):
        return False
    with np.errstate(all="ignore"):
        _, g, _, _, _, _, _, size = secular._factor(z, np.broadcast_to(res, (z.size, res.size)), F, T, a, b)
        residual = np.abs(g) / size
    return bool(np.all(residual <= secular.RESIDUAL_TOL)) and secular._traces_agree(z, omega, sigma, res, F, T)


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
            z = _aberth(start[todo], a, b, res[k], F[k], T[k])
            ok = np.array([_checked(z[i], a, b, omega, sigma, res[m], F[m], T[m]) for i, m in enumerate(k)],
                          dtype=bool)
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
