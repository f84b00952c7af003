"""The closed-loop spectrum of the rank-one PD loop in O(N²) per loop, every result checked.

In scaled modal coordinates A_cl = A0 + b kᵀ (`state.feedback_vectors`): A0 is block-diagonal,
mode n's block [[0, ω_n], [−ω_n, −2σ_n]] with characteristic polynomial P_n(s) = (s − a_n)(s − b_n),
b = [0; V[q]] and k = −[F V[r]/ω; T V[r]]. The determinant lemma gives

    det(sI − A_cl) = Π_n P_n(s) · (1 + (F + T s) Σ_n K_n / P_n(s)),   K_n = v_rn v_qn,

a monic polynomial of degree 2N. Its roots are found by Aberth–Ehrlich iteration started at the
open-loop roots; each iterate evaluates the factor of its home mode h (the largest 1/|P_m|)
g_h = P_h + R (K_h + P_h S_h), R = F + T s, S_h = Σ_{m≠h} K_m / P_m, which has no cancellation as
s → a_h (a mode with K_h = 0 keeps its open-loop root exactly). Iterates whose step is far below
the distance to their neighbours are frozen (deflated). Right eigenvectors are (λI − A0)⁻¹ b up
to scale, in two scalings (one valid when v_qh = 0, one when v_rh = 0); the one with the smaller
residual is kept.

Checks on every result: relative residual of g_h at each root, ‖A_cl x − λx‖ / (‖A_cl‖ ‖x‖)
evaluated in O(N), distinct roots, conjugate pairs, and the traces Σλ = tr A_cl and Σ 1/λ =
tr A_cl⁻¹. A failure means the caller uses LAPACK; `FALLBACKS` counts those. With Rayleigh
damping and N ≳ 25 the slow roots of the overdamped modes crowd towards −1/β and the iteration
would only crawl: such loops go to LAPACK before any iteration (`CROWDED`).

`AbscissaPlan` serves the many loops of a placement map or a stability region on one A0: the
rightmost pole and the stability verdict from one local root per open-loop root.
"""
from __future__ import annotations

import threading

import numpy as np

from . import stability

MAX_SWEEPS = 40
FREEZE = 1e-6          # freeze after a step below FREEZE × the distance to the nearest other root
STEP_TOL = 2e-16       # … or below STEP_TOL × |s|
RESIDUAL_TOL = 1e-12   # |g_h| relative to its terms' size and to |s g_h'|
VECTOR_TOL = 1e-11     # ‖A_cl x − λx‖ / (‖A_cl‖ ‖x‖)
DISTINCT_TOL = 1e-11   # two roots closer than this (relative) count as one root found twice
TRACE_TOL = 1e-10      # Σλ and Σ1/λ against the traces, relative to Σ|λ| and Σ1/|λ|
REAL_TOL = 1e-13       # |Im λ| / |λ| below which a root is real
CROWD_RTOL = 1e-3      # open-loop roots this close (relative) make the iteration crawl: LAPACK

FALLBACKS = 0          # dense LAPACK solves after a failed check (the benchmarks read it)
CROWDED = 0            # dense solves because the open-loop roots crowd (no iteration tried)
_lock = threading.Lock()


def count_fallback(loops: int = 1, crowded: bool = False) -> None:
    """`loops` more dense solves (thread-safe); crowded: sent there before any iteration."""
    global FALLBACKS, CROWDED
    with _lock:
        if crowded:
            CROWDED += loops
        else:
            FALLBACKS += loops


def open_loop_roots(omega: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): the roots −σ ± √(σ² − ω²) of each P_n (a: Im ≥ 0, or the slower real root)."""
    root = np.sqrt((sigma ** 2 - omega ** 2).astype(complex))
    return -sigma + root, -sigma - root


def crowded_roots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Real open-loop roots closer to another root than CROWD_RTOL × their size: the slow roots
    of overdamped modes, which with Rayleigh damping accumulate at s = −α... −1/β."""
    roots = np.concatenate([a, b])
    gap = np.abs(roots[:, None] - roots[None, :])
    gap[np.arange(roots.size), np.arange(roots.size)] = np.inf
    return (roots.imag == 0) & (gap.min(axis=1) < CROWD_RTOL * np.abs(roots))


def _factor(z, res, F, T, a, b):
    """At iterates z (M,) with residue rows res (M, N) and gains F, T (M,) or scalars:
    (home, g_h, g_h', Σ_{m≠h} P_m'/P_m, P_h, S_h, 1/P with the home column 0, size of g_h's terms);
    home: the mode with the smallest |P_m(z)|."""
    rows = np.arange(z.size)
    zz = z[:, None]
    P = (zz - a) * (zz - b)
    with np.errstate(all="ignore"):
        inv = 1.0 / P
        mag = P.real ** 2 + P.imag ** 2
    mag[np.isnan(mag)] = np.inf
    home = np.argmin(mag, axis=1)
    Ph = P[rows, home]
    dPh = 2.0 * z - (a[home] + b[home])
    inv[rows, home] = 0.0
    apb = a + b
    q = res * inv
    qi = q * inv
    S = q.sum(axis=1)
    dS = -(2.0 * z * qi.sum(axis=1) - qi @ apb)
    L = 2.0 * z * inv.sum(axis=1) - inv @ apb
    R = F + T * z
    kh = res[rows, home]
    base = kh + Ph * S
    g = Ph + R * base
    dg = dPh + T * base + R * (dPh * S + Ph * dS)
    # the terms' sizes, and the change of g over a rounding-sized move of s
    size = (np.abs(Ph) + np.abs(R) * (np.abs(kh) + np.abs(Ph) * np.abs(q).sum(axis=1))
            + np.abs(z) * np.abs(dg))
    return home, g, dg, L, Ph, S, inv, size


def aberth(a, b, res, F, T, max_sweeps: int = MAX_SWEEPS):
    """Roots of many loops on one A0: res (C, N), F, T (C,) → (C, 2N) roots; a row is NaN where
    the iteration did not converge within max_sweeps."""
    c, n = res.shape
    start = np.concatenate([a, b])
    near = np.abs(start[:, None] - start[None, :])
    near[np.arange(2 * n), np.arange(2 * n)] = np.inf
    # a tiny asymmetric shift lets a conjugate pair split into two real roots
    shift = 1e-7 * np.minimum(near.min(axis=1), np.abs(start)) * np.exp(1j * np.linspace(0.3, 2.8, 2 * n))
    z = np.repeat(start[None, :], c, axis=0)
    z = np.where(np.concatenate([res, res], axis=1) != 0.0, z + shift, z)
    cell, idx = (x.ravel() for x in np.meshgrid(np.arange(c), np.arange(2 * n), indexing="ij"))
    F, T = np.asarray(F, dtype=float), np.asarray(T, dtype=float)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for _ in range(max_sweeps):
            zi = z[cell, idx]
            _, g, dg, L, *_ = _factor(zi, res[cell], F[cell], T[cell], a, b)
            newton = g / (dg + L * g)
            diff = zi[:, None] - z[cell]
            diff[np.arange(zi.size), idx] = np.inf
            w = newton / (1.0 - newton * (1.0 / diff).sum(axis=1))
            w = np.where(np.isfinite(w), w, newton)
            bad = ~np.isfinite(w)
            w[bad] = 0.0
            z[cell, idx] = zi - w
            dmin = np.sqrt((diff.real ** 2 + diff.imag ** 2).min(axis=1))
            keep = (np.abs(w) > FREEZE * dmin) & (np.abs(w) > STEP_TOL * np.abs(zi)) | bad
            if bad.any():
                z[cell[bad]] = np.nan
                keep &= ~np.isnan(z[cell, idx])
            cell, idx = cell[keep], idx[keep]
            if not cell.size:
                return z
    z[np.unique(cell)] = np.nan
    return z


def pair_conjugates(z: np.ndarray):
    """(upper, real) roots of a real polynomial from all 2N roots z, or None if they do not
    come in conjugate pairs; upper: Im > 0, the mean of each root and its partner's conjugate."""
    tol = REAL_TOL * np.abs(z)
    up, lo, re = z[z.imag > tol], z[z.imag < -tol], z[np.abs(z.imag) <= tol].real
    if up.size != lo.size:
        return None
    if up.size:
        from scipy.optimize import linear_sum_assignment  # not at import: startup stays light
        cost = np.abs(up[:, None] - np.conj(lo)[None, :])
        i, j = linear_sum_assignment(cost)
        if np.any(cost[i, j] > 1e-8 * np.abs(up[i])):
            return None
        up = 0.5 * (up[i] + np.conj(lo[j]))
    return up, re


def _unit_vectors(coef, lam, omega, sigma, v_r, v_q, F, T, norm_a):
    """x = coef·[ω; λ] per mode, normalised, and ‖A_cl x − λx‖ / ‖A_cl‖ (inf for x = 0)."""
    top, bot = coef * omega, coef * lam[:, None]
    scale = np.sqrt((np.abs(top) ** 2).sum(axis=1) + (np.abs(bot) ** 2).sum(axis=1))
    zero = ~(scale > 0)  # a zero vector is no eigenvector
    scale = np.where(zero, 1.0, scale)
    top, bot = top / scale[:, None], bot / scale[:, None]
    kx = -(top @ (F * v_r / omega) + bot @ (T * v_r))
    r_top = omega * bot - lam[:, None] * top
    r_bot = -omega * top - 2.0 * sigma * bot + v_q * kx[:, None] - lam[:, None] * bot
    err = np.sqrt((np.abs(r_top) ** 2).sum(axis=1) + (np.abs(r_bot) ** 2).sum(axis=1)) / norm_a
    return np.concatenate([top, bot], axis=1).T, np.where(np.isfinite(err) & ~zero, err, np.inf)


def eigenvectors(lam, omega, sigma, v_r, v_q, F, T, a, b):
    """Unit right eigenvectors (2N, M) of A_cl for roots lam (M,), their relative residuals
    ‖A_cl x − λx‖ / (‖A_cl‖ ‖x‖), and the relative residuals of g_h at lam.

    Scaling B (home component 1 + R S_h, the others −R v_rh v_qm / P_m) is tried first; where
    its residual is above VECTOR_TOL (v_rh ≈ 0), scaling A (v_qh, and v_qm P_h / P_m)."""
    res = v_r * v_q
    m = lam.size
    rows = np.arange(m)
    home, g, _, _, Ph, S, inv, size = _factor(lam, np.broadcast_to(res, (m, res.size)), F, T, a, b)
    R = F + T * lam
    norm_a = np.sqrt(2.0 * omega ** 2 + 4.0 * sigma ** 2).max()
    norm_a += np.linalg.norm(v_q) * np.hypot(np.linalg.norm(F * v_r / omega), np.linalg.norm(T * v_r))
    coef = -(R * v_r[home])[:, None] * v_q * inv
    coef[rows, home] = 1.0 + R * S
    X, err = _unit_vectors(coef, lam, omega, sigma, v_r, v_q, F, T, norm_a)
    redo = np.nonzero(err > VECTOR_TOL)[0]
    if redo.size:
        coef = v_q * Ph[redo, None] * inv[redo]
        coef[np.arange(redo.size), home[redo]] = v_q[home[redo]]
        Xa, err_a = _unit_vectors(coef, lam[redo], omega, sigma, v_r, v_q, F, T, norm_a)
        pick = err_a < err[redo]
        X[:, redo[pick]], err[redo[pick]] = Xa[:, pick], err_a[pick]
    with np.errstate(invalid="ignore", divide="ignore"):
        secular = np.abs(g) / size
    return X, err, np.where(np.isfinite(secular), secular, np.inf)


def _traces_agree(lam, omega, sigma, res, F, T) -> bool:
    """Σλ = tr A_cl = −Σ2σ − T ΣK, and Σ1/λ = tr A_cl⁻¹ = −p'(0)/p(0)."""
    trace = -2.0 * sigma.sum() - T * res.sum()
    if abs(lam.sum() - trace) > TRACE_TOL * np.abs(lam).sum():
        return False
    w2 = omega ** 2
    H0, dH0 = np.sum(res / w2), -np.sum(res * 2.0 * sigma / w2 ** 2)
    f0 = 1.0 + F * H0
    if f0 == 0.0:
        return True  # a root at s = 0: Σ1/λ undefined; the other checks stand
    inv_trace = -(np.sum(2.0 * sigma / w2) + (T * H0 + F * dH0) / f0)
    with np.errstate(divide="ignore", invalid="ignore"):
        recip = 1.0 / lam
    return bool(abs(recip.sum() - inv_trace) <= TRACE_TOL * np.abs(recip).sum())


def loop_spectrum(omega, sigma, v_r, v_q, F: float, T: float):
    """(λ (2N,), X (2N, 2N), None) of A0 + b kᵀ with exact conjugate pairs, or (None, None, the
    check that failed)."""
    a, b = open_loop_roots(omega, sigma)
    if crowded_roots(a, b).any():
        # Aberth converges only linearly in such a crowd (about 90 sweeps at N = 200): LAPACK
        return None, None, "crowded open-loop roots"
    res = v_r * v_q
    z = aberth(a, b, res[None, :], np.array([F]), np.array([T]))[0]
    if np.any(np.isnan(z)):
        return None, None, "no convergence"
    pairs = pair_conjugates(z)
    if pairs is None:
        return None, None, "conjugate pairs"
    up, re = pairs
    lam = np.concatenate([up, re.astype(complex)])
    with np.errstate(all="ignore"):  # non-finite values fail the checks below
        X, vec_err, sec_err = eigenvectors(lam, omega, sigma, v_r, v_q, F, T, a, b)
    if np.any(sec_err > RESIDUAL_TOL):
        return None, None, f"secular residual {sec_err.max():.2e}"
    if np.any(vec_err > VECTOR_TOL):
        return None, None, f"eigenvector residual {vec_err.max():.2e}"
    X[:, up.size:] = X[:, up.size:].real
    lam = np.concatenate([lam, np.conj(up)])
    X = np.concatenate([X, np.conj(X[:, :up.size])], axis=1)
    if not _distinct(lam):
        return None, None, "a root found twice"
    if not _traces_agree(lam, omega, sigma, res, F, T):
        return None, None, "traces"
    return lam, X, None


def _distinct(lam) -> bool:
    """No two roots closer than DISTINCT_TOL relative (one root found twice)."""
    d = np.abs(lam[:, None] - lam[None, :])
    d[np.arange(lam.size), np.arange(lam.size)] = np.inf
    return bool(np.all(d.min(axis=1) > DISTINCT_TOL * np.abs(lam)))


# ---------------------------------------------------------------- many loops: spectral abscissa
SERIES_TERMS = 8       # Taylor terms of S_n(p + δ) around each open-loop root
SERIES_DISC = 0.02     # the series is used for |δ| ≤ SERIES_DISC × its radius of convergence
DISC = 0.45            # a root counts for its slot within DISC × the distance to the nearest other root
ROUCHE_POINTS = 128    # samples of the circle around the crowded slow roots
ROUCHE_MAX = 0.5       # |R H| on that circle below this: it holds as many roots as open-loop ones
BATCH_VALUES = 4_000_000  # bounds the memory of one abscissa call (loops × slots × terms)


class AbscissaPlan:
    """What every loop on one A0 shares: the open-loop roots (slots), the Taylor coefficients of
    1/P_m around each slot, and a circle around the crowded slow roots of overdamped modes."""

    def __init__(self, omega: np.ndarray, sigma: np.ndarray):
        a, b = open_loop_roots(omega, sigma)
        n = omega.size
        over = np.abs(a - b) > 0  # overdamped modes contribute both real roots as slots
        under = np.abs(a.imag) > 0
        self.valid = bool(np.all(np.abs(a - b) > 1e-8 * np.abs(a)))  # no critically damped mode
        self.mode = np.concatenate([np.arange(n), np.nonzero(over & ~under)[0]])
        self.p = np.concatenate([a, b[over & ~under]])
        self.other = np.concatenate([b, a[over & ~under]])
        roots = np.concatenate([a, b])
        dist = np.abs(self.p[:, None] - roots[None, :])
        dist[dist == 0] = np.inf
        self.d = dist.min(axis=1)  # discs of radius < d/2 around the slots are disjoint
        dist[np.arange(self.p.size), self.mode] = np.inf
        dist[np.arange(self.p.size), n + self.mode] = np.inf
        self.d_series = dist.min(axis=1)  # radius of convergence of the series of S_n
        self.a, self.b = a, b
        # 1/P_m(p + δ) = Σ c_k δ^k: P0 c_k + P1 c_{k-1} + c_{k-2} = 0
        P0 = (self.p[:, None] - a) * (self.p[:, None] - b)
        P1 = 2.0 * self.p[:, None] - a - b
        P0[np.arange(self.p.size), self.mode] = 1.0
        c = [1.0 / P0, -P1 / P0 ** 2]
        for _ in range(SERIES_TERMS - 2):
            c.append(-(P1 * c[-1] + c[-2]) / P0)
        for ck in c:
            ck[np.arange(self.p.size), self.mode] = 0.0
        J = self.p.size
        stack = np.concatenate([np.concatenate([ck.real, ck.imag], axis=0) for ck in c], axis=0)
        self.coef = np.ascontiguousarray(stack.T)  # (N, 2 J K)
        self.J = J
        self.batch = max(1, BATCH_VALUES // (4 * J * SERIES_TERMS))  # loops per call of abscissa
        crowded = (self.p.imag == 0) & (self.d < CROWD_RTOL * np.abs(self.p))
        self.circle = None
        if crowded.any():
            lo, hi = self.p[crowded].real.min(), self.p[crowded].real.max()
            centre, radius = 0.5 * (lo + hi), 0.6 * (hi - lo) + 1e-3 * abs(0.5 * (lo + hi))
            gap = np.abs(self.p - centre)
            self.inside = gap < radius
            # the discs of the other slots must stay outside the circle
            if not np.any(~self.inside & (gap <= 1.05 * radius + DISC * self.d)):
                s = centre + radius * np.exp(2j * np.pi * np.arange(ROUCHE_POINTS) / ROUCHE_POINTS)
                self.circle = (centre, radius, s, 1.0 / ((s[:, None] - a) * (s[:, None] - b)))
        if self.circle is None:
            self.inside = np.zeros(J, dtype=bool)

    def abscissa(self, res: np.ndarray, F: np.ndarray, T: np.ndarray):
        """(max Re of all poles (C,), stable (C,): no pole grows (`stability.stable`), ok (C,))
        of the loops res (C, N), F, T (C,); ok False: the local roots did not settle in their
        discs — compute those loops another way."""
        C, J, K = res.shape[0], self.J, SERIES_TERMS
        ok = np.full(C, self.valid)
        if not self.valid or C == 0:
            return np.zeros(C), np.zeros(C, dtype=bool), ok & False
        if C > 1 and res.strides[0] == 0:  # one residue row broadcast (a stability region)
            st = np.broadcast_to(res[:1] @ self.coef, (C, self.coef.shape[1]))
        else:
            st = res @ self.coef  # (C, 2 J K)
        st = st.reshape(C, K, 2, J)
        S = st[:, :, 0, :] + 1j * st[:, :, 1, :]  # (C, K, J): S_k per slot
        S = S.transpose(0, 2, 1).reshape(C * J, K)  # row c J + j: slot j of loop c
        cc, jj = np.divmod(np.arange(C * J), J)
        p, e, kh = self.p[jj], (self.p - self.other)[jj], res[cc, self.mode[jj]]
        Fc, Tc = F[cc], T[cc]
        delta = np.zeros(C * J, dtype=complex)
        done = np.zeros(C * J, dtype=bool)
        live = np.arange(C * J)
        with np.errstate(all="ignore"):
            for _ in range(12):
                first = live.size == C * J
                d, Sl = (delta, S) if first else (delta[live], S[live])
                Sv, dS = Sl[:, K - 1], np.zeros(live.size, dtype=complex)
                for k in range(K - 2, -1, -1):
                    dS = dS * d + Sv
                    Sv = Sv * d + Sl[:, k]
                Pn, dPn = d * (d + e[live]), 2.0 * d + e[live]
                R = Fc[live] + Tc[live] * (p[live] + d)
                base = kh[live] + Pn * Sv
                g = Pn + R * base
                step = g / (dPn + Tc[live] * base + R * (dPn * Sv + Pn * dS))
                delta[live] = d - step
                conv = np.abs(step) <= 4e-16 * np.abs(p[live]) + 1e-15 * np.abs(d)
                done[live[conv]] = True
                far = np.abs(d) > SERIES_DISC * self.d_series[jj[live]]
                live = live[~conv & ~far & np.isfinite(step)]
                if not live.size:
                    break
        delta, done = delta.reshape(C, J), done.reshape(C, J)
        settled = done & (np.abs(delta) <= SERIES_DISC * self.d_series) & np.isfinite(delta)
        redo = ~settled & ~self.inside
        if redo.any():  # the exact factor (all N terms) where the series is not accurate enough
            c_idx, j_idx = np.nonzero(redo)
            z, fine = self._exact(self.p[j_idx] + np.where(np.isfinite(delta[redo]), delta[redo], 0.0),
                                  res[c_idx], F[c_idx], T[c_idx])
            delta[c_idx, j_idx] = z - self.p[j_idx]
            settled[c_idx, j_idx] = fine & (np.abs(z - self.p[j_idx]) <= DISC * self.d[j_idx])
        roots = self.p + delta
        local = np.where(self.inside, -np.inf, roots.real)
        out = local.max(axis=1)
        # the roots inside the circle have Re ≤ centre + radius < 0: they never grow
        stable = ~np.any(stability.growing(roots) & ~self.inside, axis=1)
        need = ~self.inside
        ok &= np.all(settled | ~need, axis=1)
        if self.circle is not None:
            centre, radius, s, invP = self.circle
            H = res @ invP.T  # (C, points)
            RH = np.abs((F[:, None] + T[:, None] * s) * H)
            ok &= (RH.max(axis=1) <= ROUCHE_MAX) & (centre + radius < np.minimum(out, 0.0))
        return out, stable, ok

    def _exact(self, z, res, F, T, sweeps: int = 30):
        """Newton on the exact home factor g_h from z (M,) for loops res (M, N), F, T (M,):
        (roots, converged with a small residual)."""
        fine = np.zeros(z.size, dtype=bool)
        live = np.arange(z.size)
        with np.errstate(all="ignore"):
            for _ in range(sweeps):
                _, g, dg, _, _, _, _, _ = _factor(z[live], res[live], F[live], T[live], self.a, self.b)
                step = g / dg
                z[live] -= step
                conv = np.abs(step) <= 4e-16 * np.abs(z[live])
                fine[live[conv]] = True
                live = live[~conv & np.isfinite(step)]
                if not live.size:
                    break
            _, g, _, _, _, _, _, size = _factor(z, res, F, T, self.a, self.b)
        return z, fine & (np.abs(g) <= RESIDUAL_TOL * size) & np.isfinite(z)
