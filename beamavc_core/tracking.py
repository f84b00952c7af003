"""Follow a closed-loop pole as the PD gains ramp from 0 to their full value.

The loop's characteristic equation is 1 + k (F + T s) H_rq(s) = 0 (matrix determinant
lemma). Multiplied by the mode's own denominator P_n(s) it is regular at k = 0, where its
root is the open-loop pole of mode n; predictor–corrector continuation in k then tells
where that pole ends at k = 1.
"""
from __future__ import annotations

import numpy as np

from .damping import modal_decay


def _g(s, k, n, res, c, w2, F, T):
    """g(s, k) = P_n + k R (K_n + P_n S_n) and ∂g/∂s, ∂g/∂k."""
    P = s * s + c * s + w2
    dP = 2.0 * s + c
    mask = np.ones_like(w2, dtype=bool)
    mask[n] = False
    S = np.sum(res[mask] / P[mask])
    dS = -np.sum(res[mask] * dP[mask] / P[mask] ** 2)
    R = F + T * s
    inner = res[n] + P[n] * S
    g = P[n] + k * R * inner
    dg_ds = dP[n] + k * (T * inner + R * (dP[n] * S + P[n] * dS))
    return g, dg_ds, R * inner


def track_pole(modes, damping, sensor, actuator, F, T, mode, max_steps=4000) -> complex:
    """The closed-loop pole at full gain that starts at mode `mode`'s open-loop pole (Im ≥ 0)."""
    w = modes.omega_rad_s
    c = 2.0 * modal_decay(w, damping)
    w2 = w ** 2
    res = modes.residue(sensor, actuator)
    s = complex(-c[mode] / 2.0, 0.0) + 1j * np.sqrt(complex(w2[mode] - c[mode] ** 2 / 4.0))
    scale = abs(s) + 1.0
    k, h = 0.0, 1.0 / 32.0
    for _ in range(max_steps):
        if k >= 1.0:
            return s
        h = min(h, 1.0 - k)
        g, dgs, dgk = _g(s, k, mode, res, c, w2, F, T)
        pred = s - dgk / dgs * h
        z = pred
        ok = False
        for _ in range(6):
            g, dgs, _ = _g(z, k + h, mode, res, c, w2, F, T)
            dz = g / dgs
            z = z - dz
            if abs(dz) <= 1e-13 * scale:
                ok = True
                break
        if ok and abs(z - pred) <= 0.25 * abs(pred - s) + 1e-9 * scale and np.isfinite(z):
            s, k, h = z, k + h, min(h * 1.5, 0.25)
        else:
            h /= 2.0
            if h < 1e-12:
                break
    return complex("nan")
