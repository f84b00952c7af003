"""Certified counts of a PD loop's poles right of a vertical line or in a polygon, by the argument principle.

The loop's characteristic polynomial is p = Π_n P_n · f with f = 1 + R H, R = F + T s,
H = Σ_n K_n / P_n, P_n = (s − a_n)(s − b_n) (`secular`). Round the half-plane Re s > α, p has as
many zeros as Π P_n plus f's winding number W: f is real on the real axis (f(s̄) = f̄(s)) and
tends to 1 as |s| → ∞, so W = −Δ/π with Δ the change of arg f along s = α + iy, y from 0 to ∞.

Δ is certified, not sampled: on each segment [s_k, s_{k+1}] of the line, |f'| ≤ M_k from lower
bounds of |s − a_n| and |s − b_n| there (f' = T H + R H'); where M_k ℓ_k is below |f| at one end
less its rounding, f stays on that segment in a disc round that end's value that excludes 0, so
arg f changes there by the principal value of arg f(s_{k+1}) / f(s_k). Beyond the last sample
Y ≥ 2 max |a_n|, |b_n|: |R H| ≤ 4 Σ|K_n| (|F|/Y² + |T|/Y) ≤ 1/2 keeps Re f > 0 up to ∞.
The samples are common to all loops on one A0: ℓ_k = LINE_STEP × the distance to the nearest
open-loop root, then geometric up to LINE_REACH × the largest |root|. Round a closed polygon
(`Polygon`) p has as many zeros as Π P_n plus f's winding number, certified the same way.
"""
from __future__ import annotations

import numpy as np

LINE_STEP = 0.2     # segment length / distance of its start to the nearest open-loop root
LINE_REACH = 64.0   # the last sample lies this many times the largest |open-loop root| up the line
TAIL_MAX = 0.5      # |R H| beyond the last sample must stay below this (Re f > 0 there)
COUNT_SLACK = 0.1   # −Δ/π must lie this close to an integer (it is one, to rounding)
REFINE_SPLIT = 8    # a segment whose bound fails for a loop is split in this many, for that loop
REFINE_DEPTH = 2    # … at most this many times
REFINE_MAX = 32     # loops with more failing segments than this are not counted


def segment_distance(x: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """Distance (K, M) from each point x (M,) to each segment [s0[k], s1[k]] (K,)."""
    e = (s1 - s0)[:, None]
    rel = x[None, :] - s0[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip((rel * np.conj(e)).real / np.abs(e) ** 2, 0.0, 1.0)
    t = np.where(np.isfinite(t), t, 0.0)
    return np.abs(rel - t * e)


class Polyline:
    """The path through the samples s (K+1,), away from the open-loop roots a, b (N,), and what
    every loop's change of arg f along it shares: 1/P_n at the samples, and per segment the
    bounds on |H|, |H'|."""

    def __init__(self, s: np.ndarray, a: np.ndarray, b: np.ndarray):
        self.s, self.a, self.b = s, a, b
        self.length = np.abs(np.diff(s))
        invP = 1.0 / ((s[:, None] - a) * (s[:, None] - b))
        self.values = np.ascontiguousarray(np.concatenate([invP.real, invP.imag]).T)  # (N, 2(K+1))
        da, db = segment_distance(a, s[:-1], s[1:]), segment_distance(b, s[:-1], s[1:])
        # on segment k: |1/P_n| ≤ 1/(da db), |P_n'/P_n²| = |1/((s−a)(s−b)²) + 1/((s−a)²(s−b))| ≤ (da+db)/(da db)²
        self.bounds = np.ascontiguousarray(np.concatenate([1.0 / (da * db), (da + db) / (da * db) ** 2]).T)
        self.smax = np.maximum(np.abs(s[1:]), np.abs(s[:-1]))  # |s| on a segment: at most at an end

    def turn(self, res: np.ndarray, F: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(change of arg f along the path (C,), certified (C,), f at the samples (C, K+1)) for loops
        res (C, N), F, T (C,). Segments whose bound fails are split in REFINE_SPLIT, up to
        REFINE_DEPTH times, for loops with at most REFINE_MAX such segments (a root near the path
        fails at every depth)."""
        k = self.s.size
        G = res @ self.values
        G = G[:, :k] + 1j * G[:, k:]  # H at the samples
        f = 1.0 + (F[:, None] + T[:, None] * self.s) * G
        hb = np.abs(res) @ self.bounds
        fine = _certified(f, hb[:, :k - 1], hb[:, k - 1:], F[:, None], T[:, None], self.smax,
                          self.length, res.shape[1])
        with np.errstate(all="ignore"):
            turn = np.angle(f[:, 1:] * np.conj(f[:, :-1]))  # arg of f(s_k+1) / f(s_k)
        ok = np.count_nonzero(~fine, axis=1) <= REFINE_MAX
        cell, seg = np.nonzero(~fine & ok[:, None])
        if cell.size:
            part, good = self._refine(res[cell], F[cell], T[cell], self.s[seg], self.s[seg + 1], f[cell, seg])
            turn[cell, seg] = part
            ok[cell[~good]] = False
        return turn.sum(axis=1), ok, f

    def _refine(self, res, F, T, s0, s1, f0, depth: int = 0):
        """(change of arg f along [s0, s1] (P,), certified (P,)) for loops res (P, N), F, T (P,), each
        on its own segment, f0 = f(s0): split in REFINE_SPLIT pieces, the failing ones again."""
        p, m, n = s0.size, REFINE_SPLIT, res.shape[1]
        pts = s0[:, None] + (s1 - s0)[:, None] * (np.arange(m + 1) / m)  # (P, m + 1)
        a, b = self.a, self.b
        with np.errstate(all="ignore"):
            inv = 1.0 / ((pts[:, 1:, None] - a) * (pts[:, 1:, None] - b))  # (P, m, N)
        f = np.empty((p, m + 1), dtype=complex)
        f[:, 0] = f0
        f[:, 1:] = 1.0 + (F[:, None] + T[:, None] * pts[:, 1:]) * np.einsum("pn,pkn->pk", res, inv)
        lo, hi = pts[:, :-1].ravel(), pts[:, 1:].ravel()
        da = segment_distance(a, lo, hi).reshape(p, m, n)
        db = segment_distance(b, lo, hi).reshape(p, m, n)
        absres = np.abs(res)[:, None, :]
        with np.errstate(all="ignore"):
            h0 = np.sum(absres / (da * db), axis=2)
            h1 = np.sum(absres * (da + db) / (da * db) ** 2, axis=2)
        fine = _certified(f, h0, h1, F[:, None], T[:, None],
                          np.maximum(np.abs(pts[:, 1:]), np.abs(pts[:, :-1])),
                          np.abs(pts[:, 1:] - pts[:, :-1]), n)
        with np.errstate(all="ignore"):
            turn = np.angle(f[:, 1:] * np.conj(f[:, :-1]))  # arg of f(s_k+1) / f(s_k)
        ok = np.ones(p, dtype=bool)
        cell, piece = np.nonzero(~fine)
        if cell.size and depth + 1 < REFINE_DEPTH:
            part, good = self._refine(res[cell], F[cell], T[cell], pts[cell, piece], pts[cell, piece + 1],
                                      f[cell, piece], depth + 1)
            turn[cell, piece] = part
            ok[cell[~good]] = False
        elif cell.size:
            ok[cell] = False
        return turn.sum(axis=1), ok



class HalfPlane(Polyline):
    """The line Re s = alpha (< 0, away from the open-loop roots a, b (N,)) from y = 0 up: samples
    LINE_STEP × the distance to the nearest root apart, to LINE_REACH × the largest |root|."""

    def __init__(self, alpha: float, a: np.ndarray, b: np.ndarray):
        roots = np.concatenate([a, b])
        top = LINE_REACH * max(np.abs(roots).max(), abs(alpha))
        y = [0.0]
        while y[-1] < top:
            near = np.abs(alpha + 1j * y[-1] - roots).min()
            y.append(y[-1] + LINE_STEP * max(near, 1e-3 * y[-1], 1e-9 * top))
        super().__init__(alpha + 1j * np.array(y), a, b)
        self.alpha, self.top = alpha, float(y[-1])
        self.open_right = int(np.count_nonzero(roots.real > alpha))  # zeros of Π P_n right of the line

    def count(self, res: np.ndarray, F: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(zeros of the loops' p right of the line (C,), certified (C,)) for loops res (C, N), F, T (C,)."""
        delta, ok, f = self.turn(res, F, T)
        ok &= 4.0 * np.abs(res).sum(axis=1) * (np.abs(F) / self.top ** 2 + np.abs(T) / self.top) <= TAIL_MAX
        with np.errstate(all="ignore"):
            wind = (np.angle(f[:, -1]) - delta) / np.pi
        turns = np.round(wind)
        ok &= np.abs(wind - turns) <= COUNT_SLACK
        return self.open_right + np.where(ok, turns, 0).astype(int), ok


class Polygon(Polyline):
    """The closed polygon through the points s (K,) (counter-clockwise, away from the open-loop
    roots a, b (N,)): f's winding number round it, certified as along a line."""

    def __init__(self, s: np.ndarray, a: np.ndarray, b: np.ndarray):
        super().__init__(np.append(s, s[:1]), a, b)

    def winding(self, res: np.ndarray, F: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f's winding number round the polygon (C,), certified (C,)) for loops res (C, N), F, T (C,):
        the polygon holds as many zeros of p as of Π P_n plus that."""
        delta, ok, _ = self.turn(res, F, T)
        wind = delta / (2.0 * np.pi)
        turns = np.round(wind)
        ok &= np.abs(wind - turns) <= COUNT_SLACK
        return np.where(ok, turns, 0).astype(int), ok


def _certified(f, h0, h1, F, T, smax, length, n: int) -> np.ndarray:
    """Whether f, with |f'| ≤ |T| h0 + (|F| + |T| smax) h1 on each segment of that length between
    the computed values f (…, K+1) (all broadcast), stays in a disc round one end that excludes 0;
    the rounding of f at an end: H by N products of a few eps each, then R H."""
    rmax = np.abs(F) + np.abs(T) * smax
    slope = np.abs(T) * h0 + rmax * h1
    err = 4.0 * (n + 8) * np.finfo(float).eps * (1.0 + rmax * h0)
    mag = np.abs(f)
    with np.errstate(invalid="ignore"):
        return slope * length < np.maximum(mag[..., :-1], mag[..., 1:]) - err
