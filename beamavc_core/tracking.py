"""Follow closed-loop poles as the PD gains ramp from 0 to their full value.

The loop's characteristic equation is 1 + k (F + T s) H_rq(s) = 0 (matrix determinant
lemma). Multiplied by mode d's own denominator P_d(s) it is regular at k = 0, where its
root is mode d's open-loop pole; predictor–corrector continuation in k then tells where
that pole ends at k = 1. Many loops are followed in lockstep, each with its own steps.
"""
from __future__ import annotations

import numpy as np

from .damping import modal_decay


def _g(s, k, d, res, other, c, w2, F, T):
    """g(s, k) = P_d + k R (K_d + P_d S_d), ∂g/∂s and ∂g/∂k for many loops (rows)."""
    P = s[:, None] * s[:, None] + c * s[:, None] + w2
    dP = 2.0 * s[:, None] + c
    Pd, dPd = P[:, d].copy(), dP[:, d]
    P[:, d] = 1.0  # its term is excluded (other[:, d] = 0)
    inv = 1.0 / P
    S = np.sum(other * inv, axis=1)
    dS = -np.sum(other * dP * inv * inv, axis=1)
    R = F + T * s
    inner = res[:, d] + Pd * S
    return Pd + k * R * inner, dPd + k * (T * inner + R * (dPd * S + Pd * dS)), R * inner


def track_poles(res: np.ndarray, c: np.ndarray, w2: np.ndarray, F: np.ndarray, T: np.ndarray,
                mode: int, max_steps: int = 4000) -> np.ndarray:
    """The pole at full gain that starts at mode `mode`'s open-loop pole, for many loops.

    res: (P, N) residues v_rn v_qn; c: 2σ_n, w2: ω_n² (N,); F, T: (P,). Returns the pole at
    full gain that starts at mode `mode`'s open-loop pole, NaN where the continuation fails.
    """
    p = res.shape[0]
    other = res.copy()
    other[:, mode] = 0.0
    s0 = complex(-c[mode] / 2.0, 0.0) + 1j * np.sqrt(complex(w2[mode] - c[mode] ** 2 / 4.0))
    tol, scale = 1e-13 * (abs(s0) + 1.0), abs(s0) + 1.0
    s, k, h = np.full(p, s0), np.zeros(p), np.full(p, 1.0 / 32.0)
    out = np.full(p, complex("nan"))
    active = np.arange(p)
    with np.errstate(all="ignore"):
        for _ in range(max_steps):
            done = k[active] >= 1.0
            out[active[done]] = s[active[done]]
            a = active[~done]
            if not a.size:
                return out
            h[a] = np.minimum(h[a], 1.0 - k[a])
            _, dgs, dgk = _g(s[a], k[a], mode, res[a], other[a], c, w2, F[a], T[a])
            pred = s[a] - dgk / dgs * h[a]
            z, conv = pred.copy(), np.zeros(a.size, dtype=bool)
            for _ in range(6):
                live = np.nonzero(~conv)[0]
                if not live.size:
                    break
                al = a[live]
                g, dgs, _ = _g(z[live], k[al] + h[al], mode, res[al], other[al], c, w2, F[al], T[al])
                dz = g / dgs
                z[live] -= dz
                conv[live] = np.abs(dz) <= tol
            ok = conv & (np.abs(z - pred) <= 0.25 * np.abs(pred - s[a]) + 1e-9 * scale) & np.isfinite(z)
            acc, rej = a[ok], a[~ok]
            s[acc], k[acc], h[acc] = z[ok], k[acc] + h[acc], np.minimum(h[acc] * 1.5, 0.25)
            h[rej] /= 2.0
            active = np.concatenate([acc, rej[h[rej] >= 1e-12]])
    return out


def track_pole(modes, damping, sensor, actuator, F, T, mode) -> complex:
    """The closed-loop pole at full gain that starts at mode `mode`'s open-loop pole (Im ≥ 0)."""
    w = modes.omega_rad_s
    res = modes.residue(sensor, actuator)[None, :]
    c = 2.0 * modal_decay(w, damping)
    return complex(track_poles(res, c, w ** 2, np.array([F]), np.array([T]), mode)[0])
