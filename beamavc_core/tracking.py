"""Follow closed-loop poles as the PD gains ramp from 0 to their full value.

The loop's characteristic equation is 1 + k (F + T s) H_rq(s) = 0 (matrix determinant
lemma). Multiplied by mode d's own denominator P_d(s) it is regular at k = 0, where its
root is mode d's open-loop pole; predictor–corrector continuation in k then tells where
that pole ends at k = 1. Steps adapt: a step is accepted only when Newton's corrector
converges and lands within `rtol` of the step's own length from the Euler predictor (the
local error), else it is halved. The predictor's direction comes from the corrector's last
evaluation (one evaluation of g fewer per step; a rejected step keeps its direction). Many
loops are followed in lockstep, each with its own steps and its own mode.

`landing` adds the uniqueness check: the modes nearest in frequency are followed too, and if
one of them also ends at μ, both are followed again with steps a hundred times finer; a
design is feasible only when mode d alone ends at μ.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


RTOL, MAX_STEP = 0.25, 0.25  # local error / step length; largest step in k
STRICT_RTOL, STRICT_MAX_STEP = 0.002, 1.0 / 1024.0  # the re-follow of a suspected clash


def lands_at(pole, mu: complex):
    """The followed pole ends at μ (to 1e-6 relative): the design moved the mode it meant to."""
    return np.abs(pole - mu) <= 1e-6 * abs(mu)


SMALL = 4000  # rows × modes up to which track_poles works in complex arithmetic: fewer numpy calls


def _sums_real(s, at, res, cres, c, w2):
    """S_d = Σ_{n≠d} K_n / P_n and dS_d/ds per loop in real arithmetic (P_n has real
    coefficients: for many loops complex passes cost several times more); cres = res · c."""
    sr, si = s.real[:, None], s.imag[:, None]
    Q = np.empty((4, s.size, c.size))  # 1/P_n = Q0 − i Q1, 1/P_n² = Q2 + i Q3
    D = np.add.outer(2.0 * s.real, c, out=Q[3])  # Re P_n' = 2 Re s + c_n
    Pi = np.multiply(D, si, out=Q[1])
    Pr = np.add.outer(s.real * s.real - s.imag * s.imag, w2, out=Q[0])
    Pr += c * sr
    mag = Pr * Pr
    tmp = Pi * Pi
    mag += tmp
    mag.put(at, np.inf)  # its term is excluded: 1/P_d → 0
    np.divide(1.0, mag, out=mag)
    cr, ci = np.multiply(Pr, mag, out=Pr), np.multiply(Pi, mag, out=Pi)
    X = np.multiply(cr, cr, out=Q[2])
    X -= np.multiply(ci, ci, out=tmp)
    U = np.multiply(cr, ci, out=Q[3])
    U *= -2.0
    sums, csums = np.einsum("ij,kij->ki", res, Q), np.einsum("ij,kij->ki", cres, Q[2:])
    return sums[0] - 1j * sums[1], -(2.0 * s * (sums[2] + 1j * sums[3]) + csums[0] + 1j * csums[1])


def _sums_complex(s, at, res, c, w2):
    """_sums_real's S_d and dS_d/ds for complex res, c, w2: fewer numpy calls, faster for few loops."""
    z = s[:, None]
    zc = z + c
    P = zc * z + w2
    P.put(at, np.inf)  # its term is excluded: 1/P_d → 0
    inv = 1.0 / P
    term = res * inv
    slope = term * inv
    slope *= zc + z  # P_n' = 2 s + c_n
    return np.add.reduce(term, axis=1), -np.add.reduce(slope, axis=1)


def _g(s, k, d, res, cres, c, w2, F, T):
    """g(s, k) = P_d + k R (K_d + P_d S_d), ∂g/∂s and ∂g/∂k for many loops (rows, mode d[i]);
    cres = res · c. S_d = Σ_{n≠d} K_n / P_n, mode d's term excluded, no copy of res. Complex
    res, c, w2, F, T (few loops): the sums in complex arithmetic, else in real."""
    at = d + np.arange(0, s.size * c.size, c.size)  # (row, d) in the flattened (P, N) block
    S, dS = (_sums_complex(s, at, res, c, w2) if res.dtype.kind == "c"
             else _sums_real(s, at, res, cres, c, w2))
    sc = s + c[d]
    Pd, dPd = sc * s + w2[d], sc + s
    R = F + T * s
    inner = res.take(at) + Pd * S
    dgk = R * inner
    return Pd + k * dgk, dPd + k * (T * inner + R * (dPd * S + Pd * dS)), dgk


def track_poles(res: np.ndarray, c: np.ndarray, w2: np.ndarray, F: np.ndarray, T: np.ndarray,
                mode, max_steps: int = 20000, rtol: float = RTOL,
                max_step: float = MAX_STEP) -> np.ndarray:
    """The pole at full gain that starts at mode `mode`'s open-loop pole (Im ≥ 0), per loop.

    res: (P, N) residues v_rn v_qn; c: 2σ_n, w2: ω_n² (N,); F, T: (P,); mode: one mode
    index or one per loop (P,). NaN where the continuation fails.
    """
    p = res.shape[0]
    d = np.broadcast_to(np.asarray(mode, dtype=int), (p,)).copy()
    cres = res * c
    s = -c[d] / 2.0 + 1j * np.sqrt((w2[d] - c[d] ** 2 / 4.0).astype(complex))
    scale = np.abs(s) + 1.0
    tol = 1e-13 * scale
    k, h = np.zeros(p), np.full(p, max_step)  # the error control halves h where needed
    out = np.full(p, complex("nan"))
    floor = 1e-9 * scale  # the error control's absolute part
    if p * c.size <= SMALL:  # few loops: complex operands spare _g's mixed-type (slower) operations
        res, c, w2, F, T = (np.asarray(x, dtype=complex) for x in (res, c, w2, F, T))
    idx = np.arange(p)  # the loops still followed; their state below is compacted as they end
    with np.errstate(all="ignore"):
        _, dgs, dgk = _g(s, k, d, res, cres, c, w2, F, T)
        back = dgk / dgs  # −ds/dk at each loop's point: the Euler predictor's direction, reversed
        for _ in range(max_steps):
            h = np.minimum(h, 1.0 - k)
            pred = s - back * h
            kh = k + h
            m = idx.size
            z, conv, ahead, live = pred.copy(), np.zeros(m, dtype=bool), np.empty(m, dtype=complex), slice(None)
            for _ in range(6):  # Newton's corrector on the loops not yet converged (first: all, as views)
                g, dgs, dgk = _g(z[live], kh[live], d[live], res[live], cres[live], c, w2, F[live], T[live])
                dz = g / dgs
                z[live] -= dz
                hit = np.abs(dz) <= tol[live]
                conv[live] = hit
                if np.count_nonzero(hit):  # their direction at the new point, to within |dz| ≤ tol
                    ahead[live] = dgk / dgs
                n_conv = np.count_nonzero(conv)
                if n_conv == m:
                    break
                if n_conv:
                    live = np.nonzero(~conv)[0]
            ok = conv & (np.abs(z - pred) <= rtol * np.abs(pred - s) + floor) & np.isfinite(z)
            np.copyto(s, z, where=ok)
            np.copyto(k, kh, where=ok)
            np.copyto(back, ahead, where=ok)
            h = np.minimum(h * (ok + 0.5), max_step)  # accepted: × 1.5 up to max_step; rejected: halved
            done = k >= 1.0
            keep = ~done & (ok | (h >= 1e-12))  # a step rejected down to h < 1e-12: the loop fails
            if np.count_nonzero(keep) == keep.size:
                continue
            out[idx[done]] = s[done]
            if not np.count_nonzero(keep):
                return out
            idx, s, k, h, back, d, res, cres, F, T, tol, floor = (
                x[keep] for x in (idx, s, k, h, back, d, res, cres, F, T, tol, floor))
    return out


def rival_modes(omega_rad_s: np.ndarray, mode: int, target_omega: float) -> np.ndarray:
    """The modes whose pole could be mistaken for mode d's: its neighbours d ± 1 and the
    two modes nearest in frequency to the target Ω (without d)."""
    n = len(omega_rad_s)
    near = np.argsort(np.abs(omega_rad_s - target_omega), kind="stable")[:2]
    cand = {mode - 1, mode + 1, *(int(m) for m in near)} - {mode}
    return np.array(sorted(m for m in cand if 0 <= m < n), dtype=int)


@dataclass(frozen=True, eq=False)
class Landing:
    """Per loop: end (mode d's pole at full gain, NaN if the continuation failed), lands
    (mode d alone ends at μ), rival (the other mode that ends at μ, or −1) and ambiguous
    (mode d and a rival both end at μ even with the finer steps)."""

    end: np.ndarray
    lands: np.ndarray
    rival: np.ndarray
    ambiguous: np.ndarray


def landing(res, c, w2, F, T, mode: int, mu: complex, omega_rad_s: np.ndarray) -> Landing:
    """Follow mode d's pole for each loop, and its rivals' in the same lockstep; where a rival
    also ends at μ, follow both again with fine steps."""
    p = len(F)
    rivals = rival_modes(omega_rad_s, mode, mu.imag)
    modes = np.concatenate([[mode], rivals])
    rep = np.repeat(np.arange(p), modes.size)
    ends = track_poles(res[rep], c, w2, F[rep], T[rep], np.tile(modes, p)).reshape(p, modes.size)
    end = ends[:, 0].copy()
    lands = lands_at(end, mu)
    clash = lands & lands_at(ends[:, 1:], mu).any(axis=1)
    rival = np.full(p, -1)
    ambiguous = np.zeros(p, dtype=bool)
    sus = np.nonzero(clash)[0]
    if sus.size:  # follow mode d and the rivals again, a hundred times more carefully
        rep = np.repeat(sus, modes.size)
        fine = track_poles(res[rep], c, w2, F[rep], T[rep], np.tile(modes, sus.size),
                           rtol=STRICT_RTOL, max_step=STRICT_MAX_STEP).reshape(sus.size, modes.size)
        end[sus] = fine[:, 0]
        own, again = lands_at(fine[:, 0], mu), lands_at(fine[:, 1:], mu)
        hit = again.any(axis=1)
        rival[sus[hit]] = rivals[np.argmax(again[hit], axis=1)]
        ambiguous[sus] = own & hit
        lands[sus] = own & ~hit
    return Landing(end=end, lands=lands, rival=rival, ambiguous=ambiguous)
