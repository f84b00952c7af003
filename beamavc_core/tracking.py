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


def _g(s, k, d, res, cres, c, w2, F, T):
    """g(s, k) = P_d + k R (K_d + P_d S_d), ∂g/∂s and ∂g/∂k for many loops (rows, mode d[i]);
    cres = res · c. S_d = Σ_{n≠d} K_n / P_n in real arithmetic (P_n has real coefficients:
    complex passes cost several times more), mode d's term excluded, no copy of res."""
    rows = np.arange(s.size)
    sr, si = s.real[:, None], s.imag[:, None]
    Q = np.empty((4, s.size, c.size))  # 1/P_n = Q0 − i Q1, 1/P_n² = Q2 + i Q3
    D = np.add.outer(2.0 * s.real, c, out=Q[3])  # Re P_n' = 2 Re s + c_n
    Pi = np.multiply(D, si, out=Q[1])
    Pr = np.add.outer(s.real * s.real - s.imag * s.imag, w2, out=Q[0])
    Pr += c * sr
    mag = Pr * Pr
    tmp = Pi * Pi
    mag += tmp
    mag[rows, d] = np.inf  # its term is excluded: 1/P_d → 0
    np.divide(1.0, mag, out=mag)
    cr, ci = np.multiply(Pr, mag, out=Pr), np.multiply(Pi, mag, out=Pi)
    X = np.multiply(cr, cr, out=Q[2])
    X -= np.multiply(ci, ci, out=tmp)
    U = np.multiply(cr, ci, out=Q[3])
    U *= -2.0
    sums, csums = np.einsum("ij,kij->ki", res, Q), np.einsum("ij,kij->ki", cres, Q[2:])
    S = sums[0] - 1j * sums[1]
    dS = -(2.0 * s * (sums[2] + 1j * sums[3]) + csums[0] + 1j * csums[1])
    Pd, dPd = s * s + c[d] * s + w2[d], 2.0 * s + c[d]
    R = F + T * s
    inner = res[rows, d] + Pd * S
    return Pd + k * R * inner, dPd + k * (T * inner + R * (dPd * S + Pd * dS)), R * inner


def track_poles(res: np.ndarray, c: np.ndarray, w2: np.ndarray, F: np.ndarray, T: np.ndarray,
                mode, max_steps: int = 20000, rtol: float = RTOL,
                max_step: float = MAX_STEP) -> np.ndarray:
    """The pole at full gain that starts at mode `mode`'s open-loop pole (Im ≥ 0), per loop.

    res: (P, N) residues v_rn v_qn; c: 2σ_n, w2: ω_n² (N,); F, T: (P,); mode: one mode
    index or one per loop (P,). NaN where the continuation fails.
    """
    p = res.shape[0]
    d = np.broadcast_to(np.asarray(mode, dtype=int), (p,)).copy()
    rows = np.arange(p)
    cres = res * c
    s0 = -c[d] / 2.0 + 1j * np.sqrt((w2[d] - c[d] ** 2 / 4.0).astype(complex))
    scale = np.abs(s0) + 1.0
    tol = 1e-13 * scale
    s, k, h = s0.copy(), np.zeros(p), np.full(p, max_step)  # the error control halves it where needed
    out = np.full(p, complex("nan"))
    active = rows.copy()
    with np.errstate(all="ignore"):
        _, dgs, dgk = _g(s, k, d, res, cres, c, w2, F, T)
        lead = -dgk / dgs  # ds/dk at each loop's point: the Euler predictor's direction
        for _ in range(max_steps):
            done = k[active] >= 1.0
            out[active[done]] = s[active[done]]
            a = active[~done]
            if not a.size:
                return out
            h[a] = np.minimum(h[a], 1.0 - k[a])
            every = a.size == p and bool(np.all(a == rows))  # all loops, in order: no gathers
            ra, ca = (res, cres) if every else (res[a], cres[a])
            pred = s[a] + lead[a] * h[a]
            z, conv, ahead = pred.copy(), np.zeros(a.size, dtype=bool), np.full(a.size, complex("nan"))
            for _ in range(6):
                live = np.nonzero(~conv)[0]
                if not live.size:
                    break
                al = a[live]
                rl, cl = (ra, ca) if live.size == a.size else (ra[live], ca[live])
                g, dgs, dgk = _g(z[live], k[al] + h[al], d[al], rl, cl, c, w2, F[al], T[al])
                dz = g / dgs
                z[live] -= dz
                ahead[live] = -dgk / dgs  # the direction at the new point, to within the last |dz| ≤ tol
                conv[live] = np.abs(dz) <= tol[al]
            error = np.abs(z - pred)
            ok = conv & (error <= rtol * np.abs(pred - s[a]) + 1e-9 * scale[a]) & np.isfinite(z)
            acc, rej = a[ok], a[~ok]
            s[acc], k[acc], h[acc] = z[ok], k[acc] + h[acc], np.minimum(h[acc] * 1.5, max_step)
            lead[acc] = ahead[ok]
            h[rej] /= 2.0
            active = np.concatenate([acc, rej[h[rej] >= 1e-12]])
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
