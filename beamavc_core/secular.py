"""The closed-loop spectrum of the rank-one PD loop in O(N²) per loop, every result checked.

In scaled modal coordinates A_cl = A0 + b kᵀ (`state.feedback_vectors`): A0 is block-diagonal,
mode n's block [[0, ω_n], [−ω_n, −2σ_n]] with characteristic polynomial P_n(s) = (s − a_n)(s − b_n),
b = [0; V[q]] and k = −[F V[r]/ω; T V[r]]. The determinant lemma gives

    det(sI − A_cl) = Π_n P_n(s) · (1 + (F + T s) Σ_n K_n / P_n(s)),   K_n = v_rn v_qn,

a real monic polynomial of degree 2N. Its roots are found by Aberth–Ehrlich iteration started at
the open-loop roots moved by a Halley step of their factor where it is small against their gap
(`_first_order`), one iterate per underdamped mode standing for a conjugate pair, and one per
pair of neighbouring real poles that merge into a conjugate pair by a 2-pole model, in a crowd
of many pairs moved to a root of a model with its neighbours' poles (`aberth`, `_crowd_pairs`,
`_crowd_model`); each iterate evaluates the factor of its home mode h (the smallest |P_m|)
g_h = P_h + R (K_h + P_h S_h), R = F + T s, S_h = Σ_{m≠h} K_m / P_m, which has no cancellation as
s → a_h (a mode with K_h = 0 keeps its open-loop root exactly). Iterates whose Aberth correction
and step are small against the distance to their neighbours go on with plain Newton steps (no
repulsion, O(N) less each; many real ones from the first sweep on, by a bound of that correction,
`_apart_on_axis`), and those whose Newton error left (step² / that distance, or step² × Newton's
error constant for those alone from the start) is below LOOP_ACC |s| are frozen (deflated). Real
starts that barely move stay on the real axis (until ON_AXIS sweeps), and they and the real
roots' eigenvectors go in real arithmetic where there are enough of them to pay for the extra
calls (`_apart`). Right eigenvectors are (λI − A0)⁻¹ b up to scale, in two scalings (one valid
when v_qh = 0, one when v_rh = 0); the one with the smaller residual bound is kept.

Checks on every result: relative residual of g_h at each root, a bound on ‖A_cl x − λx‖ /
(‖A_cl‖ ‖x‖) from g_h and the rounding (O(1) per root, `eigenvectors`), distinct roots (by
sorted moduli, O(N log N)), conjugate pairs, and the traces Σλ = tr A_cl and Σ 1/λ = tr A_cl⁻¹.
A failure means a second try with 2N independent iterates, then the caller uses LAPACK;
`FALLBACKS` counts those.

`AbscissaPlan` serves the many loops of a placement map or a stability region on one A0: the
rightmost pole and the stability verdict from the local roots (one per open-loop root) right of a
line whose certified count (`winding`) finds no others; else from those of all open-loop roots;
where those do not settle, the roots outside a polygon whose certified count holds the crowd of
slow roots, else all 2N roots, by `aberth_rows` (many loops at once, given starts, some roots held fixed), accepted when
they pass the checks.
"""
from __future__ import annotations

import threading

import numpy as np

from . import stability, winding

MAX_SWEEPS = 60
SPLIT_AFTER = 6        # sweeps after which a conjugate pair near the real axis may split
ON_AXIS = 6            # sweeps after which real iterates still moving leave the real axis
REAL_SHIFT = 0.25      # real starts that move begin this fraction of the gap to their neighbour off the axis
MOVE_RATIO = 0.1       # … they move: first-order move above MOVE_RATIO × that gap
FREEZE = 1e-6          # freeze after a step below FREEZE × the distance to the nearest other root
STEP_TOL = 2e-16       # … or below STEP_TOL × |s|
LOOP_ACC = 1e-15       # `aberth` (one loop) freezes instead after a step s from z with s²/d ≤ LOOP_ACC |z|,
                       # d: that distance (Newton's error left): at FREEZE a root started at its first-order
                       # move froze with neighbours still far off, 2e-12 from its pole (1 000 random loops)
START_CAP = 0.5        # symmetric starts take their first-order move δ where it (and |R K_h / P_h'|) ≤ START_CAP × gap
ALONE = 1e-3           # plain Newton once the Aberth correction and the step / that distance are below this
                       # (larger: fewer repulsion sums, less accurate poles: 1e-2 → 4e-15, 3e-2 → 3e-13 worst)
PAIR_REACH = 2.0       # `_crowd_pairs` trusts its 2-pole model where the root is within this many gaps of
                       # the pair (beyond it a random loop at N = 200 took 26 sweeps from those starts, not 13)
CROWD_PAIRS = 60       # where at least this many pairs merge, each pair's start is moved to a root of a wider model
                       # (its ~0.1–0.2 ms pays off in a large crowd: tip/root design, N = 200, 94 pairs: 10 % faster;
                       # N = 100, 44 pairs: 1 % slower; N = 50, 19 pairs: 8 % slower) …
CROWD_WINDOW = 16      # … with this many poles on each side of the pair (the 2-pole model: 0.42 of the distance to
CROWD_NEWTON = 4       # the nearest other root off, median; this one after this many Newton steps 0.011, at most
                       # 0.016, N = 200): the crowd's iterates freeze after 2 sweeps, not 4
RESIDUAL_TOL = 1e-12   # |g_h| relative to its terms' size and to |s g_h'|
VECTOR_TOL = 1e-11     # ‖A_cl x − λx‖ / (‖A_cl‖ ‖x‖), its bound
DISTINCT_TOL = 1e-11   # two roots closer than this (relative) count as one root found twice
TRACE_TOL = 1e-10      # Σλ and Σ1/λ against the traces, relative to Σ|λ| and Σ1/|λ|
REAL_TOL = 1e-13       # |Im λ| / |λ| below which a root is real
CROWD_RTOL = 1e-3      # open-loop roots this close (relative) count as crowded (AbscissaPlan)
DENSE_BELOW_N = 40     # state.structured_eigensystem: LAPACK is faster below this many modes

FALLBACKS = 0          # dense LAPACK solves after a failed check (the benchmarks read it)
_lock = threading.Lock()
_buffers = threading.local()  # `_work`


def count_fallback(loops: int = 1) -> None:
    """`loops` more dense solves after a failed check (thread-safe)."""
    global FALLBACKS
    with _lock:
        FALLBACKS += loops


def open_loop_roots(omega: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, b): the roots −σ ± √(σ² − ω²) of each P_n (a: Im ≥ 0, or the slower real root).
    The slower real root is ω²/b (a b = ω²): −σ + √(σ² − ω²) cancels where σ ≫ ω (Rayleigh
    damping: 5e-12 relative at N = 200)."""
    root = np.sqrt(((sigma - omega) * (sigma + omega)).astype(complex))
    b = -sigma - root
    return np.where(root.imag == 0, omega ** 2 / b, -sigma + root), b


def _factor(z, res, F, T, a, b):
    """At iterates z (M,) of many loops, residue rows res (M, N) and gains F, T (M,):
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


_KINDS = dict(terms=(2, 2), pull=(0, 4), vectors=(1, 0), real_terms=(0, 3))  # (complex, real)


def _work(kind: str, rows: int, cols: int) -> list:
    """This thread's buffers of one kind ("terms": 2 complex and 2 real arrays for `_terms`,
    "pull": 4 real for `_repulsion`, "vectors": 1 complex for `eigenvectors`, "real_terms": 3
    real for `_terms_real`), at least
    rows × cols. Fresh temporaries of this size cost more than the arithmetic on them (page
    faults), so they are kept."""
    kept = _buffers.__dict__.setdefault(kind, [])
    if not kept or kept[0].shape[0] < rows or kept[0].shape[1] != cols:
        n_complex, n_real = _KINDS[kind]
        kept[:] = [np.empty((rows, cols), dtype=complex) for _ in range(n_complex)]
        kept += [np.empty((rows, cols)) for _ in range(n_real)]
    return kept


def _terms(z, a, b, res, work, log_derivative: bool = True):
    """At points z (L,) of one loop res (N,): (home, P_h, P_h', S_h, S_h', Σ_{m≠h} P_m'/P_m (None
    unless log_derivative), conj(1/P_m) and 1/|P_m|² with the home column 0); home: the mode with
    the smallest |P_m(z)|. The last two live in `work` (`_work("terms", …)`) until its next use."""
    n = z.size
    P, Q, mag, tmp = (w[:n] for w in work)
    rows = np.arange(n)
    zz = z[:, None]
    np.subtract(zz, a, out=P)
    np.subtract(zz, b, out=Q)
    P *= Q
    np.multiply(P.real, P.real, out=mag)
    np.multiply(P.imag, P.imag, out=tmp)
    mag += tmp
    home = np.argmin(mag, axis=1)
    Ph = P[rows, home]
    mag[rows, home] = np.inf
    np.divide(1.0, mag, out=mag)
    cinv = np.multiply(P, mag, out=P)  # P / |P|² = conj(1 / P): the sums below are conjugated once each
    cinv2 = np.multiply(cinv, cinv, out=Q)
    apb = a.real + b.real  # = −2σ (a_m + b_m, real)
    damped = apb.any()
    dS = -2.0 * z * np.conj(cinv2 @ res)
    if damped:
        dS += np.conj(cinv2 @ (res * apb))
    L = None
    if log_derivative:
        L = 2.0 * z * np.conj(cinv @ np.ones(apb.size))  # a product: faster than .sum(axis=1)
        if damped:
            L -= np.conj(cinv @ apb)
    return home, Ph, 2.0 * z - apb[home], np.conj(cinv @ res), dS, L, cinv, mag


def _real_products(x, a, b, P, Q):
    """P_m(x) (L, N) at real points x (L,) into P (Q: scratch): (x − Re a_m)(x − Re b_m) −
    Im a_m Im b_m, real (a_m, b_m real or a conjugate pair), a product form: relative rounding
    of a few eps, as the complex product (x − a_m)(x − b_m); returns (Re a, Re b, Im a Im b)."""
    ar, br, ab = np.ascontiguousarray(a.real), np.ascontiguousarray(b.real), a.imag * b.imag
    np.subtract(x[:, None], ar, out=P)
    np.subtract(x[:, None], br, out=Q)
    P *= Q
    P -= ab
    return ar, br, ab


REAL_APART = 10_000     # real points × modes from which they go apart in real arithmetic (fewer: the
                       # extra numpy calls cost more than the complex passes they save)


def _apart(points: int, n: int) -> bool:
    """Whether `points` real points of a loop with n modes go apart in real arithmetic."""
    return points * n >= REAL_APART


def _terms_real(x, a, b, res, work, log_derivative: bool = True):
    """`_terms` at real points x (L,), in real arithmetic: P_m(x) = (x − Re a_m)(x − Re b_m) −
    Im a_m Im b_m is real (a_m, b_m real or a conjugate pair), the real part of `_terms`' complex
    product (whose imaginary part is rounding): the same values to rounding. (home, P_h, P_h',
    S_h, S_h', Σ_{m≠h} P_m'/P_m (None unless log_derivative), 1/P_m and 1/P_m² with the home
    column 0), real, the last two in `work` (`_work("real_terms", …)`, its third buffer free)
    until its next use."""
    n = x.size
    P, Q, mag = (w[:n] for w in work)
    rows = np.arange(n)
    ar, br, _ = _real_products(x, a, b, P, Q)
    home = np.argmin(np.abs(P, out=mag), axis=1)
    Ph = P[rows, home]
    P[rows, home] = np.inf
    inv = np.divide(1.0, P, out=P)
    inv2 = np.multiply(inv, inv, out=Q)
    apb = ar + br  # = −2σ
    damped = apb.any()
    dS = -2.0 * x * (inv2 @ res)
    if damped:
        dS += inv2 @ (res * apb)
    L = None
    if log_derivative:
        L = 2.0 * x * (inv @ np.ones(apb.size))
        if damped:
            L -= inv @ apb
    return home, Ph, 2.0 * x - apb[home], inv @ res, dS, L, inv, inv2


def _newton(z, a, b, res, F, T, work, bend: bool = False):
    """Newton corrections p/p' of p = Π_m P_m · (1 + R H) at iterates z (L,), through the factor
    g_h of each iterate's home mode h: p/p' = g_h / (g_h' + g_h Σ_{m≠h} P_m'/P_m); real z: in
    real arithmetic (`_terms_real`, work: `_work("real_terms", …)`). bend: also |Σ 1/(z − π)| over
    the open-loop roots π but the nearest of mode h: Newton's error constant p''/2p' =
    Σ_{j≠i} 1/(ζ_i − ζ_j) where the roots are near their poles (~50× 1/distance for a fast real
    root with all others on one side, Rayleigh damping)."""
    home, Ph, dPh, S, dS, L, _, _ = (_terms if z.dtype.kind == "c" else _terms_real)(z, a, b, res, work)
    R = F + T * z
    base = res[home] + Ph * S
    g = Ph + R * base
    dg = dPh + T * base + R * (dPh * S + Ph * dS)
    step = g / (dg + L * g)
    if not bend:
        return step
    ah, bh = a[home], b[home]
    far = np.where(np.abs(z - ah) <= np.abs(z - bh), bh, ah)
    return step, np.abs(L + 1.0 / (z - far))


def _first_order(p, mode, a, b, res, F, T, work):
    """The Halley steps δ (L,) of g_h from open-loop roots p (L,) of modes `mode` (L,) (P_h(p) = 0:
    g_h = R K_h, g_h' = P_h'(1 + R S_h) + T K_h, g_h'' = 2(1 + R S_h) + 2 P_h'(T S_h + R S_h')),
    NaN where undefined; work: `_work("terms", …)`, real p: `_work("real_terms", …)` (real
    arithmetic). Halley's, not Newton's: of the fast real roots of overdamped modes (Rayleigh, the
    tip/root design, N = 200) 28 then take a second sweep, 103 from Newton's steps."""
    n = p.size
    res_apb = res * (a.real + b.real)  # K_m (a_m + b_m): S_h' = Σ K_m (a_m + b_m − 2p) / P_m²
    if p.dtype.kind != "c":
        P, Q = work[0][:n], work[1][:n]
        _real_products(p, a, b, P, Q)
        P[np.arange(n), mode] = np.inf
        inv = np.divide(1.0, P, out=P)
        S = inv @ res
        inv2 = np.multiply(inv, inv, out=Q)
        dS = -2.0 * p * (inv2 @ res) + inv2 @ res_apb
    else:
        P, Q, mag, tmp = (w[:n] for w in work)
        np.subtract(p[:, None], a, out=P)
        np.subtract(p[:, None], b, out=Q)
        P *= Q
        np.multiply(P.real, P.real, out=mag)
        np.multiply(P.imag, P.imag, out=tmp)
        mag += tmp
        mag[np.arange(n), mode] = np.inf
        np.divide(1.0, mag, out=mag)
        cinv = np.multiply(P, mag, out=P)  # conj(1/P_m)
        S = np.conj(cinv @ res)
        cinv2 = np.multiply(cinv, cinv, out=Q)
        dS = -2.0 * p * np.conj(cinv2 @ res) + np.conj(cinv2 @ res_apb)
    R, kh = F + T * p, res[mode]
    with np.errstate(all="ignore"):
        dPh = 2.0 * p - (a[mode] + b[mode])
        dg = dPh * (1.0 + R * S) + T * kh
        newton = -R * kh / dg
        d2g = 2.0 * (1.0 + R * S) + 2.0 * dPh * (T * S + R * dS)  # g_h'' at the root of P_h
        delta = newton / (1.0 + 0.5 * newton * d2g / dg)
    return np.where(np.isfinite(delta), delta, np.nan)


def _crowd_pairs(start, mode, moves, a, b, res, F, T):
    """(i, j, t): real starts i, j (neighbours among the moving real starts `moves`, in the order
    of Re from the right) whose two roots become one conjugate pair, at start[i] + t (Im t > 0).

    Two neighbouring real poles p_i, p_j with residues of opposite sign merge into a complex pair
    (Rayleigh damping: the slow roots crowding towards −1/β, 1e-9 … 2e-2 apart relative). Near
    them f = 1 + R H ≈ A + r_i/(s − p_i) + r_j/(s − p_j), r = R K_n / (p − the mode's other root),
    A: 1 + R × the other modes' terms at the midpoint; its roots p_i + t solve
    A t² + (r_i + r_j − A g) t − r_i g = 0 (g = p_j − p_i), a pair where the discriminant is
    negative. Pairs are taken greedily from the right (the dense end): (i, i+1) unless i is
    already taken."""
    idx = np.nonzero(moves)[0]
    idx = idx[np.argsort(start[idx].real)[::-1]]
    p = start[idx].real
    n_mode = mode[idx]
    other = np.where(np.abs(a[n_mode] - p) <= np.abs(b[n_mode] - p), b[n_mode], a[n_mode]).real
    r = (F + T * p) * res[n_mode] / (p - other)
    mid = 0.5 * (p[:-1] + p[1:])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.empty((mid.size, a.size))
        _real_products(mid, a, b, inv, np.empty_like(inv))  # P_m(mid), real
        np.divide(1.0, inv, out=inv)
        k = np.arange(mid.size)
        inv[k, n_mode[:-1]] = 0.0
        inv[k, n_mode[1:]] = 0.0
        A = 1.0 + (F + T * mid) * (inv @ res)
        g = p[1:] - p[:-1]
        ri, rj = r[:-1], r[1:]
        B = ri + rj - A * g
        disc = B * B + 4.0 * A * ri * g
        t = -B / (2.0 * A) + 0.5j * np.sqrt(np.maximum(-disc, 0.0)) / np.abs(A)  # Im t ≥ 0
    pair = (disc < 0) & np.isfinite(t) & (t.imag > 0) & (np.abs(t) <= PAIR_REACH * np.abs(g))
    # greedy: in each run of pairable neighbours (q, q+1), (q+1, q+2), … the 1st, 3rd, … are taken
    q = np.arange(pair.size)
    first = pair & ~np.concatenate([[False], pair[:-1]])
    take = pair & ((q - np.maximum.accumulate(np.where(first, q, 0))) % 2 == 0)
    t = t[take]
    if t.size >= CROWD_PAIRS:
        t = _crowd_model(q[take], p, r, A, t)
    return idx[:-1][take], idx[1:][take], t


def _crowd_model(q, p, r, A, t):
    """`_crowd_pairs`' starts p[q] + t of the pairs of neighbours (q, q + 1) (positions in the real
    poles p, residues r), moved to a root of the model with CROWD_WINDOW poles on each side:
    A'_q + Σ_window r_m/(s − p_m), A'_q: the 2-pole model's A_q less the window's other poles' terms
    at the pair's midpoint (the same model there); CROWD_NEWTON Newton steps from p[q] + t. Kept
    where finite, off the axis (Im > 0) and within PAIR_REACH gaps of the pair, else t."""
    h = CROWD_WINDOW
    win = q[:, None] + np.arange(1, 2 * h + 1)  # p[q − h + 1 … q + h], padded with poles of residue 0
    pw = np.concatenate([np.full(h, p[0]), p, np.full(h, p[-1])])[win]
    rw = np.concatenate([np.zeros(h), r, np.zeros(h)])[win]
    lo, hi = p[q], p[q + 1]
    mid = 0.5 * (lo + hi)
    with np.errstate(all="ignore"):
        Aw = A[q] - (rw / (mid[:, None] - pw)).sum(axis=1) + r[q] / (mid - lo) + r[q + 1] / (mid - hi)
        s, ones = lo + t, np.ones(2 * h)
        for _ in range(CROWD_NEWTON):
            u = np.subtract(s[:, None], pw)
            np.reciprocal(u, out=u)  # 1/(s − p_m)
            ru = u * rw
            f = Aw + ru @ ones
            ru *= u
            s = s + f / (ru @ ones)
        moved = s - lo
        fine = np.isfinite(moved) & (moved.imag > 0) & (np.abs(moved) <= PAIR_REACH * (lo - hi))
    return np.where(fine, moved, t)


def _repulsion(zl, live, roots, work, real: int = 0):
    """(Σ_{j≠i} 1/(z_i − ζ_j), 1 / min_j |z_i − ζ_j|²) for the iterates zl = roots[live] against
    all roots ζ; work: 4 real buffers, at least (L, roots.size) each (`_work("pull", …)`).
    Real and imaginary parts apart: contiguous real passes cost less than complex ones. The
    first `real` iterates are real points: only the real part of their sum, from
    |x_i − ζ_j|² = (x_i − Re ζ_j)² + (Im ζ_j)²."""
    n = zl.size
    dr, di, d2, tmp = (w[:n] for w in work)
    ri = np.ascontiguousarray(roots.imag)
    np.subtract.outer(zl.real, np.ascontiguousarray(roots.real), out=dr)
    np.multiply(dr, dr, out=d2)
    if real:
        d2[:real] += ri * ri
    if real < n:
        np.subtract.outer(zl.imag[real:], ri, out=di[real:])
        np.multiply(di[real:], di[real:], out=tmp[real:])
        d2[real:] += tmp[real:]
    d2[np.arange(n), live] = np.inf
    np.divide(1.0, d2, out=d2)
    if not real:
        return np.vecdot(dr, d2) - 1j * np.vecdot(di, d2), d2.max(axis=1)
    pull = np.vecdot(dr, d2).astype(complex)
    if real < n:
        pull[real:] -= 1j * np.vecdot(di[real:], d2[real:])
    return pull, d2.max(axis=1)


def _apart_on_axis(x, roots) -> np.ndarray:
    """A lower bound on the distance from each real point x (L,) (each one of roots) to the other
    roots: the gap to the nearest other real part (|x − ζ| ≥ |x − Re ζ|), by sorting, O(N log N);
    0 where another root has the same real part."""
    ranked = np.concatenate([[-np.inf], np.sort(roots.real), [np.inf]])
    k = np.searchsorted(ranked, x)  # ranked[k] == x: the first root with x's real part
    return np.minimum(x - ranked[k - 1], ranked[k + 1] - x)


def aberth(a, b, res, F, T, symmetric: bool = True, max_sweeps: int = MAX_SWEEPS):
    """(z (M,), conj (M,)) with all 2N roots z ∪ conj(z[conj]) of one loop res (N,), F, T, or None
    where the iteration did not converge within max_sweeps.

    symmetric: one iterate per underdamped mode stands for a conjugate pair (half the work);
    each overdamped mode has two (real roots may pair up into complex ones). A pair that after
    SPLIT_AFTER sweeps still moves with its own conjugate as its nearest root becomes two
    independent iterates (a gain may make two real roots of it); symmetric=False: 2N
    independent iterates from the start (the caller's second try). Real starts whose roots move
    begin REAL_SHIFT × the gap to their nearest neighbour off the axis, alternately up and down:
    where the slow roots of overdamped modes crowd (Rayleigh damping, towards −1/β) neighbouring
    real poles pair up into complex roots about a gap apart, and starts a tiny distance off the
    axis took ~90 sweeps to get there (6 from a quarter gap, N = 200). Symmetric: neighbouring
    moving real starts whose 2-pole model has complex roots (`_crowd_pairs`) begin instead as
    one iterate for that conjugate pair, at the model's root (within 0.15–0.94 of their gap:
    4 sweeps at N = 200, not 6). The other symmetric starts
    take their first-order move (`_first_order`) where it is below START_CAP × the gap: one sweep
    fewer for modes that move a fair part of their gap (a tip/root design, N = 200: 3 sweeps, not 4)."""
    n = a.size
    mode = np.arange(n)
    if symmetric:
        under = a.imag > 0
        start = np.concatenate([a[under], a[~under], b[~under]])
        conj = np.arange(start.size) < np.count_nonzero(under)
        mode = np.concatenate([mode[under], mode[~under], mode[~under]])
    else:
        start, conj, mode = np.concatenate([a, b]), np.zeros(2 * n, dtype=bool), np.concatenate([mode, mode])
    m = start.size
    rows = np.arange(m)
    # the distance to the nearest other start, near enough: neighbours in the order of (Im, Re)
    order = np.lexsort((start.real, start.imag))
    step = np.abs(np.diff(start[order]))
    gap = np.empty(m)
    inf = np.full(1, np.inf)
    gap[order] = np.minimum(np.concatenate([step, inf]), np.concatenate([inf, step]))
    gap = np.where(conj, np.minimum(gap, 2.0 * start.imag), gap)
    gap = np.where(gap > 0, gap, 1e-8 * np.abs(start))  # a critically damped mode: a = b
    # a shift into general position; a mode with v_rn v_qn = 0 keeps its open-loop roots exactly.
    # Real starts that move (first-order move |R K_h / P_h'|, other modes neglected, above
    # MOVE_RATIO × gap) go REAL_SHIFT × gap off the axis, the others a tiny distance
    side = np.where(start.imag == 0, (-1.0) ** rows, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        move = np.abs((F + T * start) * res[mode] / (a[mode] - b[mode]))
    moves = (start.imag == 0) & ~(move <= MOVE_RATIO * gap)
    shift = np.where(moves, REAL_SHIFT, 1e-7) * np.minimum(gap, np.abs(start))
    # symmetric: the other real starts stay on the axis, in real arithmetic, until ON_AXIS sweeps
    axis = symmetric & (start.imag == 0) & ~moves
    angle = np.linspace(0.3, 2.8, m)
    turn = np.cos(angle) + 1j * (side * np.sin(angle))  # exp(i side angle), by real cos and sin (faster)
    z = np.where((res[mode] != 0.0) & ~axis, start + shift * turn, start)
    newton_work, pull_work = _work("terms", 2 * n, n), _work("pull", 2 * n, 2 * n)
    real_work = _work("real_terms", 2 * n, n)
    if symmetric:  # the first-order move where it stays within START_CAP × the gap (moving real starts: above)
        fits = ~moves & (res[mode] != 0.0) & (move <= START_CAP * gap)
        groups = [fits]
        if _apart(np.count_nonzero(fits & axis), n):  # the real starts apart, in real arithmetic
            groups = [fits & axis, fits & ~axis]
        for group in groups:
            near = np.nonzero(group)[0]
            if near.size:
                on = bool(axis[near].all())
                p = start[near].real if on else start[near]
                delta = _first_order(p, mode[near], a, b, res, F, T, real_work if on else newton_work)
                small = np.abs(delta) <= START_CAP * gap[near]  # False where NaN
                z[near[small]] += delta[small]
    if symmetric and np.count_nonzero(moves) > 1:  # moving real starts that pair up: one iterate per pair
        i, j, t = _crowd_pairs(start, mode, moves, a, b, res, F, T)
        z[i], conj[i] = start[i] + t, True
        keep = np.ones(m, dtype=bool)
        keep[j] = False
        z, conj, axis = z[keep], conj[keep], axis[keep]
        m = z.size
        rows = np.arange(m)
    live = rows
    close2 = np.zeros(m)  # 1 / (distance to the nearest other root)² at each iterate's last Aberth step
    # (Newton's error left by a step s: |s|² √close2)
    alone = np.zeros(m, dtype=bool)  # isolated iterates: Newton steps without the repulsion
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for sweep in range(max_sweeps):
            zl, on = z[live], axis[live]
            on_axis = int(np.count_nonzero(on))
            bound = sweep == 0 and _apart(on_axis, n)  # real iterates alone by a bound (below)
            if _apart(on_axis, n):
                w = np.empty(zl.size, dtype=complex)
                if bound:
                    w[on], bend = _newton(zl[on].real, a, b, res, F, T, real_work, bend=True)
                else:
                    w[on] = _newton(zl[on].real, a, b, res, F, T, real_work)
                if not on.all():
                    w[~on] = _newton(zl[~on], a, b, res, F, T, newton_work)
            else:  # the same steps (real at real points), in one call
                w = _newton(zl, a, b, res, F, T, newton_work)
            roots = np.concatenate([z, np.conj(z[conj])])
            if bound:
                # real iterates that are alone by a bound, before any repulsion sum: |correction| ≤
                # |w| Σ_j 1/|x − ζ_j| ≤ |w| (roots − 1) / d, d ≤ the distance to the nearest other root
                # (where they are many: fewer, their sums cost less than the bound). Their Newton
                # steps leave step² × Newton's error constant, for which `close2` holds the larger
                # of 1/d² and the square of `_newton`'s bend (without the Aberth step's cubic
                # convergence, 1/d alone left a fast root 5.5e-14 off: a loop of N = 200)
                d = _apart_on_axis(zl[on].real, roots)
                sure = np.abs(w[on]) * (roots.size - 1) <= ALONE * d
                alone[live[on][sure]] = True
                close2[live[on][sure]] = np.maximum(1.0 / d[sure], bend[sure]) ** 2
            crowd = np.nonzero(~alone[live])[0]
            if crowd.size:
                real = np.count_nonzero(on[crowd]) if on_axis else 0
                if real and _apart(real, 2 * n):  # the iterates on the axis first, their sums in real arithmetic
                    crowd = np.concatenate([crowd[on[crowd]], crowd[~on[crowd]]])
                else:
                    real = 0
                pull, close2[live[crowd]] = _repulsion(zl[crowd], live[crowd], roots, pull_work, real)
                if on_axis:
                    pull.imag[on[crowd]] = 0.0  # iterates on the axis stay there
                newton = w[crowd]
                correction = newton * pull
                aberth_step = newton / (1.0 - correction)
                w[crowd] = np.where(np.isfinite(aberth_step), aberth_step, newton)
                step2 = np.abs(w[crowd]) ** 2
                alone[live[crowd]] = (np.abs(correction) <= ALONE) & (step2 * close2[live[crowd]] <= ALONE ** 2)
            if not np.isfinite(w).all():
                return None
            z[live] = zl - w
            step2 = w.real * w.real + w.imag * w.imag
            near2 = close2[live]
            size2 = zl.real ** 2 + zl.imag ** 2
            keep = (step2 * step2 * near2 > LOOP_ACC ** 2 * size2) & (step2 > STEP_TOL ** 2 * size2)
            split = np.zeros(0, dtype=int)
            if sweep + 1 >= SPLIT_AFTER:
                # a pair still moving whose nearest root is its own conjugate may be two real roots
                # (a gain that overdamps a mode): from here on it is two independent iterates
                split = live[keep & conj[live] & ~alone[live] & (z[live].imag ** 2 * near2 <= 0.25)]
            live = live[keep]
            if sweep + 1 == ON_AXIS and on_axis and axis[live].any():
                # still moving on the axis: maybe a root off it (two real roots that merge); off it
                # by 1e-3 of the distance to the nearest root, alternately up and down (a quarter of
                # it sent some to a root found twice: ON_AXIS = 1, N = 50 Rayleigh)
                off = live[axis[live]]
                z[off] += 1e-3j * (-1.0) ** np.arange(off.size) / np.sqrt(close2[off])
                axis[off] = False
            if split.size:
                nudge = 0.1 * np.abs(z[split].imag)
                z = np.concatenate([z, np.conj(z[split]) - nudge])
                z[split] += nudge
                conj[split] = False
                live = np.concatenate([live, np.arange(conj.size, z.size)])
                conj = np.concatenate([conj, np.zeros(split.size, dtype=bool)])
                axis = np.concatenate([axis, np.zeros(split.size, dtype=bool)])
                close2 = np.concatenate([close2, close2[split]])
                alone = np.concatenate([alone, alone[split]])
            if not live.size:
                return z, conj
    return None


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


VECTOR_SLACK = 4.0     # eigenvectors: the rounding bound's factor on N eps (sums) and eps (forming x)


def eigenvectors(lam, omega, sigma, v_r, v_q, F, T, a, b, out=None):
    """Unit right eigenvectors (2N, M) of A_cl for roots lam (M,) (the transpose of out (M, 2N)
    if given), bounds on their relative residuals ‖A_cl x − λx‖ / (‖A_cl‖ ‖x‖), and the relative
    residuals of g_h at lam.

    x = c·[ω; λ] per mode. Scaling B: c_h = 1 + R S_h, c_m = −R v_rh v_qm / P_m; scaling A:
    c_h = v_qh, c_m = v_qm P_h / P_m. In exact arithmetic A_cl x − λx is −g_h e_h (B) and −g_h v_q
    (A) in the lower half, 0 in the upper; the rounding of c_m (relative few eps: P_m by the
    product form), of S_h (N eps Σ|K_m/P_m|) and of forming x, and a, b against σ, ω (`drift`)
    add at most the rest of the bound.
    Each root keeps the scaling with the smaller bound (B fails where v_rh ≈ 0, A where v_qh ≈ 0).
    ‖x‖ comes from Σ|c_m|²(ω_m² + |λ|²), |c_m|² = (|R v_rh|² or |P_h|²) v_qm² / |P_m|².
    Real roots (Im λ = 0 exactly) go apart in real arithmetic where that pays (`_apart`,
    `_terms_real`: the same values to rounding); their vectors are real."""
    m = lam.size
    X = np.empty((m, 2 * omega.size), dtype=complex) if out is None else out
    real = lam.imag == 0
    k = m - np.count_nonzero(real)
    if not _apart(m - k, omega.size):
        err, sec = _vectors(lam, _VectorLoop(omega, sigma, v_r, v_q, F, T, a, b), X)
        if k < m:
            X.imag[real] = 0.0
        return X.T, err, sec
    if not real[k:].all():  # the real roots last, as `_checked` orders them
        order = np.argsort(real, kind="stable")
        Xo, err, sec = eigenvectors(lam[order], omega, sigma, v_r, v_q, F, T, a, b)
        X[order] = Xo.T
        back = np.empty(m, dtype=int)
        back[order] = np.arange(m)
        return X.T, err[back], sec[back]
    err, sec = np.empty(m), np.empty(m)
    loop = _VectorLoop(omega, sigma, v_r, v_q, F, T, a, b)
    for part, lam_part in ((slice(0, k), lam[:k]), (slice(k, m), lam[k:].real)):
        if lam_part.size:
            err[part], sec[part] = _vectors(lam_part, loop, X[part])
    return X.T, err, sec


class _VectorLoop:
    """`_vectors`' per-loop quantities (one `eigenvectors` call)."""

    def __init__(self, omega, sigma, v_r, v_q, F, T, a, b):
        self.omega, self.v_r, self.v_q, self.F, self.T, self.a, self.b = omega, v_r, v_q, F, T, a, b
        self.res = v_r * v_q
        self.abs_res = np.abs(self.res)
        self.w2, self.vq2 = w2, vq2 = omega ** 2, v_q ** 2
        # (λ − a)(λ − b) against λ² + 2σλ + ω² (A_cl's blocks): |ΔP_m| ≤ |λ| ds_m + dp_m
        self.ds, self.dp = ds, dp = np.abs(a + b + 2.0 * sigma), np.abs(a * b - w2)
        self.vq2_w2, self.vq2_ds2, self.vq2_dp2 = vq2 * w2, vq2 * ds ** 2, vq2 * dp ** 2
        self.norm_q = np.linalg.norm(v_q)
        self.norm_a = (np.sqrt(2.0 * w2 + 4.0 * sigma ** 2).max()
                       + self.norm_q * np.hypot(np.linalg.norm(F * v_r / omega), np.linalg.norm(T * v_r)))


def _vectors(lam, loop: _VectorLoop, X):
    """`eigenvectors` of roots lam (M,), all complex or all real (then in real arithmetic), into
    the rows of X (M, 2N): (bound, secular residual)."""
    omega, v_r, v_q, F, T, a, b, res = loop.omega, loop.v_r, loop.v_q, loop.F, loop.T, loop.a, loop.b, loop.res
    m, n = lam.size, res.size
    rows = np.arange(m)
    if lam.dtype.kind == "c":
        home, Ph, dPh, S, dS, _, cinv, rmag = _terms(lam, a, b, res, _work("terms", m, n), False)
        coef = np.conjugate(cinv, out=_work("vectors", m, n)[0][:m])
        kp = None
    else:
        work = _work("real_terms", m, n)
        home, Ph, dPh, S, dS, _, coef, rmag = _terms_real(lam, a, b, res, work, False)
        kp = np.abs(coef, out=work[2][:m]) @ loop.abs_res  # Σ_{m≠h} |K_m / P_m|
    R = F + T * lam
    kh = res[home]
    base = kh + Ph * S
    g = Ph + R * base
    dg = dPh + T * base + R * (dPh * S + Ph * dS)
    w2, vq2, lam2, abs_lam = loop.w2, loop.vq2, lam.real ** 2 + lam.imag ** 2, np.abs(lam)
    tail = rmag @ loop.vq2_w2 + lam2 * (rmag @ vq2)  # Σ_{m≠h} v_qm² (ω_m² + |λ|²) / |P_m|²
    drift = abs_lam * np.sqrt(rmag @ loop.vq2_ds2) + np.sqrt(rmag @ loop.vq2_dp2)
    drift_h = abs_lam * loop.ds[home] + loop.dp[home]
    if kp is None:
        kp = np.sqrt(rmag, out=rmag) @ loop.abs_res  # Σ_{m≠h} |K_m / P_m|
    # the terms' sizes, and the change of g over a rounding-sized move of s
    size = np.abs(Ph) + np.abs(R) * (np.abs(kh) + np.abs(Ph) * kp) + abs_lam * np.abs(dg)
    eps = np.finfo(float).eps
    norm_a, norm_q, gam, head = loop.norm_a, loop.norm_q, VECTOR_SLACK * n * eps, w2[home] + lam2
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        rv, absg, absR = np.abs(R * v_r[home]), np.abs(g), np.abs(R)
        c_b = 1.0 + R * S
        x_b = np.sqrt(rv ** 2 * tail + np.abs(c_b) ** 2 * head)
        e_b = (absg + gam * (size + rv * norm_q * (1.0 + absR * kp) + absR ** 2 * np.abs(kh) * kp)
               + rv * drift + np.abs(c_b) * drift_h)
        x_a = np.sqrt(np.abs(Ph) ** 2 * tail + vq2[home] * head)
        e_a = (norm_q * (absg + gam * (size + np.abs(Ph) * (1.0 + absR * kp)))
               + np.abs(Ph) * drift + np.abs(v_q[home]) * drift_h)
        floor = VECTOR_SLACK * eps * (1.0 + abs_lam / norm_a)
        err_b, err_a = e_b / (norm_a * x_b) + floor, e_a / (norm_a * x_a) + floor
        err_b = np.where(np.isfinite(err_b) & (x_b > 0), err_b, np.inf)
        err_a = np.where(np.isfinite(err_a) & (x_a > 0), err_a, np.inf)
        use_a = err_a < err_b
        scale = np.where(use_a, x_a, x_b)
        coef *= (np.where(use_a, Ph, -R * v_r[home]) / scale)[:, None]
        coef *= v_q
        coef[rows, home] = np.where(use_a, v_q[home], c_b) / scale
        np.multiply(coef, omega, out=X[:, :n])
        np.multiply(coef, lam[:, None], out=X[:, n:])
        secular = absg / size
    return np.where(use_a, err_a, err_b), np.where(np.isfinite(secular), secular, np.inf)


def _traces_agree(z, omega, sigma, res, F, T) -> np.ndarray:
    """Per loop, rows of z (C, 2N) as the roots of loops res (C, N), F, T (C,): Σλ = tr A_cl =
    −Σ2σ − T ΣK, and Σ1/λ = tr A_cl⁻¹ = −p'(0)/p(0) (not checked where p(0) = 0: a root at s = 0),
    each relative to Σ|λ| and Σ1/|λ| (TRACE_TOL)."""
    trace = -2.0 * sigma.sum() - T * res.sum(axis=1)
    ok = np.abs(z.sum(axis=1) - trace) <= TRACE_TOL * np.abs(z).sum(axis=1)
    w2 = omega ** 2
    H0, dH0 = res @ (1.0 / w2), -(res @ (2.0 * sigma / w2 ** 2))
    f0 = 1.0 + F * H0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_trace = -(np.sum(2.0 * sigma / w2) + (T * H0 + F * dH0) / f0)
        recip = 1.0 / z
        return ok & ((f0 == 0.0) | (np.abs(recip.sum(axis=1) - inv_trace) <= TRACE_TOL * np.abs(recip).sum(axis=1)))


def loop_spectrum(omega, sigma, v_r, v_q, F: float, T: float):
    """(λ (2N,), X (2N, 2N), None) of A0 + b kᵀ with exact conjugate pairs, or (None, None, the
    check that failed). The symmetric iteration first, all 2N iterates if its result fails."""
    a, b = open_loop_roots(omega, sigma)
    res = v_r * v_q
    why = None
    for symmetric in (True, False):
        found = aberth(a, b, res, F, T, symmetric=symmetric)
        if found is None:
            why = "no convergence"
            continue
        lam, X, why = _checked(*found, omega, sigma, v_r, v_q, F, T, a, b)
        if why is None:
            return lam, X, None
    return None, None, why


def _checked(z, conj, omega, sigma, v_r, v_q, F, T, a, b):
    """The checked spectrum (λ, X, None) from the roots z ∪ conj(z[conj]), or (None, None, why)."""
    pairs = pair_conjugates(z[~conj])
    if pairs is None:
        return None, None, "conjugate pairs"
    up, re = pairs
    up = np.concatenate([np.where(z[conj].imag < 0, np.conj(z[conj]), z[conj]), up])
    lam = np.concatenate([up, re.astype(complex)])
    rows = np.empty((z.size + np.count_nonzero(conj), 2 * a.size), dtype=complex)  # one eigenvector a row
    with np.errstate(all="ignore"):  # non-finite values fail the checks below
        _, vec_err, sec_err = eigenvectors(lam, omega, sigma, v_r, v_q, F, T, a, b, rows[:lam.size])
        polish = np.nonzero(sec_err > RESIDUAL_TOL)[0]
        if polish.size:  # frozen a little early: one more Aberth step for those, then check them again
            full = np.concatenate([lam, np.conj(up)])
            newton = _newton(lam[polish], a, b, v_r * v_q, F, T, _work("terms", polish.size, a.size))
            pull, _ = _repulsion(lam[polish], polish, full, _work("pull", polish.size, full.size))
            step = newton / (1.0 - newton * pull)
            lam[polish] -= np.where(polish < up.size, step, step.real)
            up = lam[:up.size]
            X, vec_err[polish], sec_err[polish] = eigenvectors(lam[polish], omega, sigma, v_r, v_q, F, T, a, b)
            rows[polish] = X.T
    if np.any(sec_err > RESIDUAL_TOL):
        return None, None, f"secular residual {sec_err.max():.2e}"
    if np.any(vec_err > VECTOR_TOL):
        return None, None, f"eigenvector residual {vec_err.max():.2e}"
    full = np.concatenate([lam, np.conj(up)])
    if not _distinct(lam, full):
        return None, None, "a root found twice"
    if not _traces_agree(full[None], omega, sigma, (v_r * v_q)[None], F, T)[0]:
        return None, None, "traces"
    np.conjugate(rows[:up.size], out=rows[lam.size:])
    return full, rows.T, None


def _distinct(lam, full) -> bool:
    """No root of full (which holds lam first) closer than DISTINCT_TOL relative to any root of
    lam (one root found twice; full = lam and the conjugates of lam's upper half).

    Two roots that close have moduli that close: only the pairs within a window of the sorted
    moduli (conjugate pairs, rarely more) are compared, O(N log N); the all-pairs distances if
    the windows hold many."""
    if not np.all(np.isfinite(full)):
        return False
    mod = np.abs(full)
    order = np.argsort(mod)
    ranked = mod[order]
    tol = DISTINCT_TOL * mod[:lam.size]
    lo = np.searchsorted(ranked, mod[:lam.size] - tol, side="left")
    count = np.searchsorted(ranked, mod[:lam.size] + tol, side="right") - lo
    if count.sum() > 4 * full.size:
        _, close2 = _repulsion(lam, np.arange(lam.size), full, _work("pull", lam.size, full.size))
        return bool(np.all(close2 * DISTINCT_TOL ** 2 * (lam.real ** 2 + lam.imag ** 2) < 1.0))
    i = np.repeat(np.arange(lam.size), count)
    j = order[np.repeat(lo - np.cumsum(count) + count, count) + np.arange(i.size)]
    near = (j != i) & (np.abs(lam[i] - full[j]) <= tol[i])
    return not bool(near.any())


# ---------------------------------------------------------------- many loops: spectral abscissa
SERIES_TERMS = 8       # Taylor terms of S_n(p + δ) around each open-loop root
SERIES_DISC = 0.02     # the series is used for |δ| ≤ SERIES_DISC × its radius of convergence
DISC = 0.45            # a root counts for its slot within DISC × the distance to the nearest other root
ROUCHE_POINTS = 128    # corners of the polygon in the circle around the crowded slow roots: where
                       # 1 + R H's winding number round it is 0 (certified, `winding.Polygon`) it
                       # holds as many roots as open-loop ones (its inradius > 0.9997 × the circle's)
BATCH_VALUES = 4_000_000  # bounds the memory of one abscissa call (loops × slots × terms)
LINES = 6              # AbscissaPlan: lines Re s = α between the rightmost Re levels of the open-loop roots …
LINE_RATIO = 2.0       # … where one level is at least this many times the one to its right (α: their geometric mean)
LINE_MARGIN = 1.25     # a loop's line: the first with α < LINE_MARGIN × its rightmost settled Re (< 0) …
LINE_TRIES = 2         # … or the next one left of it, if that count fails
PAIR_IM = 1e-8         # a root kept for a line's count with |Im| above this × |z| stands for a conjugate pair


ROWS_SWEEPS = 80  # aberth_rows: the crowd of slow overdamped roots converges only linearly, its few iterates cheaply
COMPLETE_SWEEPS = ROWS_SWEEPS  # AbscissaPlan's completion of the loops its local roots do not settle (0: none)


def _rows_newton(z, res, F, T, a, b, work):
    """Newton corrections p/p' at iterates z (M,) of the loops res (M, N), F, T (M,), through each
    iterate's home factor g_h as `_newton`, in real arithmetic on contiguous real arrays (complex
    passes cost several times more); work: 6 real buffers, at least (M, N) each."""
    m, n = res.shape
    X, Y, U, W, mag, tmp = (w[:m] for w in work)
    rows = np.arange(m)
    zr, zi = z.real[:, None], z.imag[:, None]
    np.subtract(zr, a.real, out=X)  # P_m(z) = (z − a_m)(z − b_m) = (X + iY)(U + iW)
    np.subtract(zi, a.imag, out=Y)
    np.subtract(zr, b.real, out=U)
    np.subtract(zi, b.imag, out=W)
    np.multiply(X, U, out=tmp)
    np.multiply(Y, W, out=mag)
    np.subtract(tmp, mag, out=tmp)  # Re P
    np.multiply(X, W, out=X)
    np.multiply(Y, U, out=Y)
    np.add(X, Y, out=Y)  # Im P
    Pr, Pi = tmp, Y
    np.multiply(Pr, Pr, out=mag)
    np.multiply(Pi, Pi, out=X)
    mag += X
    mag[np.isnan(mag)] = np.inf
    home = np.argmin(mag, axis=1)
    mag[rows, home] = np.inf
    np.divide(1.0, mag, out=mag)
    cr = np.multiply(Pr, mag, out=Pr)  # 1/P_m = cr + i ci, the home column 0
    ci = np.multiply(Pi, mag, out=Pi)
    np.negative(ci, out=ci)
    c = -(a.real + b.real)  # 2σ: P_m'(z) = 2z + c_m
    np.multiply(cr, cr, out=X)
    np.multiply(ci, ci, out=U)
    np.subtract(X, U, out=X)  # Re 1/P²
    np.multiply(cr, ci, out=U)
    U *= 2.0  # Im 1/P²
    np.multiply(res, c, out=W)

    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    S = dot(res, cr) + 1j * dot(res, ci)
    dS = -(2.0 * z * (dot(res, X) + 1j * dot(res, U)) + dot(W, X) + 1j * dot(W, U))
    # einsum, not matmul: BLAS rounds a row differently with the batch around it (a map must not
    # depend on how its loops are shared out)
    L = 2.0 * z * (cr.sum(axis=1) + 1j * ci.sum(axis=1)) + (np.einsum("ij,j->i", cr, c)
                                                         + 1j * np.einsum("ij,j->i", ci, c))
    ah, bh = a[home], b[home]
    Ph, dPh = (z - ah) * (z - bh), 2.0 * z - (ah + bh)
    R = F + T * z
    base = res[rows, home] + Ph * S
    g = Ph + R * base
    dg = dPh + T * base + R * (dPh * S + Ph * dS)
    return g / (dg + L * g)


def aberth_rows(z, a, b, res, F, T, live=None, sweeps: int = ROWS_SWEEPS):
    """Aberth–Ehrlich sweeps on many loops at once, from given starts: row i of z (C, 2N) holds
    iterates of all 2N roots of loop res[i] (C, N), F[i], T[i] (C,); only the iterates where
    live (C, 2N) is True move (default: all), the others are roots held fixed. Each iterate
    freezes by itself (FREEZE, STEP_TOL); isolated iterates go on with plain Newton steps (ALONE,
    as `aberth`). Returns the new rows, NaN where one did not converge. The buffers of the first
    sweep serve the later ones (fresh temporaries cost page faults)."""
    z = z.copy()
    c, m = z.shape
    live = np.ones((c, m), dtype=bool) if live is None else live
    cell, idx = np.nonzero(live)
    n = res.shape[1]
    work = [np.empty((cell.size, n)) for _ in range(6)]
    dr, di, d2 = (np.empty((cell.size, m)) for _ in range(3))
    dmin = np.full(cell.size, np.inf)  # distance to the nearest other root at the last Aberth step
    alone = np.zeros(cell.size, dtype=bool)  # isolated iterates: Newton steps without the repulsion
    zr, zim = np.ascontiguousarray(z.real), np.ascontiguousarray(z.imag)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for _ in range(sweeps):
            zi = z[cell, idx]
            step = _rows_newton(zi, res[cell], F[cell], T[cell], a, b, work)
            crowd = np.nonzero(~alone)[0]
            if crowd.size:
                # Σ_j 1/(z_i − z_j) and min_j |z_i − z_j| over the other roots of the iterate's own loop
                k, cc = crowd.size, cell[crowd]
                x, y, q = dr[:k], di[:k], d2[:k]
                np.take(zr, cc, axis=0, out=x)
                np.subtract(zi.real[crowd, None], x, out=x)
                np.take(zim, cc, axis=0, out=y)
                np.subtract(zi.imag[crowd, None], y, out=y)
                np.multiply(x, x, out=q)
                q += y * y
                q[np.arange(k), idx[crowd]] = np.inf
                np.divide(1.0, q, out=q)
                newton = step[crowd]
                correction = newton * (np.einsum("ij,ij->i", x, q) - 1j * np.einsum("ij,ij->i", y, q))
                aberth = newton / (1.0 - correction)
                step[crowd] = np.where(np.isfinite(aberth), aberth, newton)
                dmin[crowd] = 1.0 / np.sqrt(q.max(axis=1))
                alone[crowd] = (np.abs(correction) <= ALONE) & (np.abs(step[crowd]) <= ALONE * dmin[crowd])
            z[cell, idx] = zi - step
            zr[cell, idx], zim[cell, idx] = z[cell, idx].real, z[cell, idx].imag
            keep = (np.abs(step) > FREEZE * dmin) & (np.abs(step) > STEP_TOL * np.abs(zi))
            keep |= ~np.isfinite(step)
            cell, idx, dmin, alone = cell[keep], idx[keep], dmin[keep], alone[keep]
            if not cell.size:
                return z
    z[np.unique(cell)] = np.nan
    return z


CHECK_VALUES = 2_000_000  # roots_checked, AbscissaPlan: loops per pass × 2N × N (and × 2N) bound the memory


def roots_checked(z, a, b, omega, sigma, res, F, T) -> np.ndarray:
    """Per loop, whether the rows of z (C, 2N) pass the structured solver's checks as all 2N roots
    of loop res (C, N), F, T (C,): finite, conjugate pairs, distinct (DISTINCT_TOL), a small
    residual of each (RESIDUAL_TOL), Σλ and Σ1/λ against the traces (`_traces_agree`)."""
    ok = np.all(np.isfinite(z), axis=1)
    if not ok.all():
        out = np.zeros(ok.size, dtype=bool)
        out[ok] = roots_checked(z[ok], a, b, omega, sigma, res[ok], F[ok], T[ok])
        return out
    c, m = z.shape
    rows = max(1, CHECK_VALUES // (m * m))
    with np.errstate(all="ignore"):
        for lo in range(0, c, rows):
            sl = slice(lo, lo + rows)
            zs = z[sl]
            d2 = np.abs(zs[:, :, None] - zs[:, None, :]) ** 2
            d2[:, np.arange(m), np.arange(m)] = np.inf
            ok[sl] &= np.all(DISTINCT_TOL ** 2 * np.abs(zs) ** 2 < d2.min(axis=2), axis=1)
            cell = np.repeat(np.arange(lo, lo + zs.shape[0]), m)
            _, g, _, _, _, _, _, size = _factor(zs.ravel(), res[cell], F[cell], T[cell], a, b)
            ok[sl] &= np.all((np.abs(g) / size).reshape(-1, m) <= RESIDUAL_TOL, axis=1)
    ok &= _traces_agree(z, omega, sigma, res, F, T)
    for i in np.nonzero(ok)[0]:
        ok[i] = pair_conjugates(z[i]) is not None
    return ok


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
            # the discs of the other slots must stay outside the circle, the slots inside it in the polygon
            inradius = np.cos(np.pi / ROUCHE_POINTS) * radius
            if (not np.any(~self.inside & (gap <= 1.05 * radius + DISC * self.d))
                    and np.all(gap[self.inside] < inradius)):
                s = centre + radius * np.exp(2j * np.pi * np.arange(ROUCHE_POINTS) / ROUCHE_POINTS)
                self.circle = (centre, radius, winding.Polygon(s, a, b))
        if self.circle is None:
            self.inside = np.zeros(J, dtype=bool)
        self.omega, self.sigma = omega, sigma
        self.pair = np.nonzero(self.p.imag > 0)[0]  # slots that stand for a conjugate pair
        # `_complete`'s starts: real slots REAL_SHIFT × the gap off the axis, alternately up and down
        side = np.where(self.p.imag == 0, (-1.0) ** np.arange(J), 1.0)
        shift = np.where(self.p.imag == 0, REAL_SHIFT, 1e-3) * np.minimum(self.d, np.abs(self.p))
        start = self.p + shift * np.exp(1j * side * np.linspace(0.3, 2.8, J))
        self.start = np.concatenate([start, np.conj(start[self.pair])])
        self.inside_cols = np.concatenate([self.inside, np.zeros(self.pair.size, dtype=bool)])  # of 2N
        # lines Re s = α for `_right_of_line`: between the rightmost levels of Re of the open-loop roots
        level = np.unique(np.round(-roots.real, 12))
        level = level[level > 0][:LINES + 1]
        self.lines = [-float(np.sqrt(lo * hi)) for lo, hi in zip(level[:-1], level[1:])
                      if hi > LINE_RATIO * lo] if self.valid else []
        self._lines = [None] * len(self.lines)
        self.near = np.nonzero(self.p.real > self.lines[-1])[0] if self.lines else np.zeros(0, dtype=int)
        self.coef_near = np.ascontiguousarray(self.coef.reshape(n, SERIES_TERMS, 2, J)[..., self.near].reshape(n, -1))

    def abscissa(self, res: np.ndarray, F: np.ndarray, T: np.ndarray, complete: bool = True):
        """(max Re of all poles (C,), stable (C,): no pole grows (`stability.stable`), ok (C,))
        of the loops res (C, N), F, T (C,). First from the local roots of the slots right of the
        leftmost line alone (`_right_of_line`: a line's count finds no others); the loops left, from
        the local roots of all slots (`_all_slots`)."""
        C = res.shape[0]
        if not self.valid or C == 0:
            return np.zeros(C), np.zeros(C, dtype=bool), np.zeros(C, dtype=bool)
        if not self.lines:
            return self._all_slots(res, F, T, complete)
        J, near = self.J, self.near
        delta, done = self._local(res, F, T, near, self.coef_near)
        full = np.full((C, J), complex("nan"))
        full[:, near] = delta
        settled = np.zeros((C, J), dtype=bool)
        settled[:, near] = done & (np.abs(delta) <= SERIES_DISC * self.d_series[near]) & np.isfinite(delta)
        out, stable, ok = self._right_of_line(self.p + full, full, settled, res, F, T)
        rest = np.nonzero(~ok)[0]
        if rest.size:
            out[rest], stable[rest], ok[rest] = self._all_slots(res[rest], F[rest], T[rest], complete)
        return out, stable, ok

    def _local(self, res, F, T, cols, coef):
        """(δ, converged) (C, len(cols)): Newton on g(p + δ) through the series of S from each slot
        p of `cols`, for loops res (C, N), F, T (C,); coef: self.coef's columns of those slots."""
        C, J, K = res.shape[0], cols.size, SERIES_TERMS
        if C > 1 and res.strides[0] == 0:  # one residue row broadcast (a stability region)
            st = np.broadcast_to(res[:1] @ coef, (C, coef.shape[1]))
        else:
            st = res @ coef  # (C, 2 J K)
        st = st.reshape(C, K, 2, J)
        S = st[:, :, 0, :] + 1j * st[:, :, 1, :]  # (C, K, J): S_k per slot
        S = S.transpose(0, 2, 1).reshape(C * J, K)  # row c J + j: slot j of loop c
        cc, jj = np.divmod(np.arange(C * J), J)
        jj = cols[jj]
        p, e, kh = self.p[jj], (self.p - self.other)[jj], res[cc, self.mode[jj]]
        Fc, Tc = F[cc], T[cc]
        with np.errstate(all="ignore"):
            # Newton on g(p + δ) from δ = 0, where the series is S_0 alone (the first-order move)
            R = Fc + Tc * p
            step = R * kh / (e + Tc * kh + R * (e * S[:, 0]))
            delta = -step
            done = np.abs(step) <= 4e-16 * np.abs(p)
            live = np.nonzero(~done & np.isfinite(step))[0]
            for _ in range(11):
                if not live.size:
                    break
                d, Sl = delta[live], S[live]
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
        return delta.reshape(C, J), done.reshape(C, J)

    def _all_slots(self, res: np.ndarray, F: np.ndarray, T: np.ndarray, complete: bool):
        """`abscissa` from the local roots of all slots: where they all settle in their discs (and
        the circle's count holds), those; else from the settled ones right of a line
        (`_right_of_line`); else the roots outside the circle (`_outside`: the rightmost are among
        them); where that fails too, complete: all 2N roots by `aberth_rows` (the settled ones held,
        the others from the open-loop roots), kept if they pass `roots_checked`. ok False: no way
        worked — compute those loops another way."""
        C, J = res.shape[0], self.J
        ok = np.full(C, self.valid)
        delta, done = self._local(res, F, T, np.arange(J), self.coef)
        settled = done & (np.abs(delta) <= SERIES_DISC * self.d_series) & np.isfinite(delta)
        crowd = np.ones(C, dtype=bool)  # the polygon holds as many roots as open-loop ones
        if self.circle is not None:
            centre, radius, polygon = self.circle
            turns, counted = polygon.winding(res, F, T)
            crowd = counted & (turns == 0)
        redo = ~settled & ~self.inside & crowd[:, None]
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
        ok &= np.all(settled | self.inside, axis=1) & crowd
        if self.circle is not None:
            ok &= centre + radius < np.minimum(out, 0.0)
        redo = np.nonzero(~ok)[0] if self.lines else np.zeros(0, dtype=int)
        if redo.size:  # the settled roots right of a line, if the line's count (`winding`) finds no others
            sa, st, fine = self._right_of_line(roots[redo], delta[redo], settled[redo], res[redo], F[redo], T[redo])
            done = redo[fine]
            out[done], stable[done], ok[done] = sa[fine], st[fine], True
        redo = np.nonzero(~ok & crowd)[0] if self.circle is not None else np.zeros(0, dtype=int)
        if redo.size:  # the polygon counts the crowd's roots: only those outside the circle by Aberth
            lam, fine = self._outside(settled[redo], roots[redo], res[redo], F[redo], T[redo])
            outer = lam[:, ~self.inside_cols]
            sa = outer.real.max(axis=1)
            fine &= centre + radius < np.minimum(sa, 0.0)
            done = redo[fine]
            out[done], stable[done], ok[done] = sa[fine], stability.stable(outer[fine]), True
        redo = np.nonzero(~ok)[0] if complete else np.zeros(0, dtype=int)
        if redo.size:  # all 2N roots: the settled ones held, the others by Aberth (the crowd's too)
            live = ~settled[redo] | self.inside
            start = np.where(live, self.start[:J], roots[redo])
            z = np.concatenate([start, np.where(live[:, self.pair], self.start[J:], np.conj(start[:, self.pair]))],
                               axis=1)
            live = np.concatenate([live, live[:, self.pair]], axis=1)
            lam, fine = self._complete(z, live, res[redo], F[redo], T[redo])
            done = redo[fine]
            out[done], stable[done], ok[done] = lam[fine].real.max(axis=1), stability.stable(lam[fine]), True
        return out, stable, ok

    def _right_of_line(self, roots, delta, settled, res, F, T):
        """(max Re, stable, certified) (C,) of loops res (C, N), F, T (C,) from their local roots
        (C, J): the settled ones (each in its own disc, DISC: distinct), and those of the slots right
        of the loop's line that did not settle, by Newton on the exact factor (`_exact`), kept where
        distinct from the others (DISTINCT_TOL, conjugates too). The line Re s = α_i of `self.lines`:
        the first with α_i < LINE_MARGIN × the rightmost settled Re, else (its count failing) the
        next one left. Certified where `winding.HalfPlane.count` finds as many zeros right of the
        line as there are roots kept there (a slot with Im > 0, or a kept root with Im > PAIR_IM |z|,
        stands for a conjugate pair). Poles left of α_i < 0 do not grow."""
        roots = roots.copy()
        found = settled & np.isfinite(delta) & (np.abs(delta) <= DISC * self.d)
        weight = np.where(found, np.where(self.p.imag > 0, 2, 1), 0)
        best = np.where(found, roots.real, -np.inf).max(axis=1)
        alphas = np.array(self.lines)
        first = np.searchsorted(-alphas, -np.minimum(LINE_MARGIN * best, best), side="right")
        edge = np.append(alphas, np.inf)[first]
        cell, slot = np.nonzero(~found & (self.p.real > edge[:, None]))
        if cell.size:  # unsettled slots right of the line: Newton on the exact factor from where they got to
            z, conv = self._exact(self.p[slot] + np.where(np.isfinite(delta[cell, slot]), delta[cell, slot], 0.0),
                                  res[cell], F[cell], T[cell])
            size = np.abs(z)
            pair, real = np.abs(z.imag) > PAIR_IM * size, np.abs(z.imag) <= REAL_TOL * size
            conv &= pair | real
            roots[cell[conv], slot[conv]] = np.where(pair[conv], z[conv], z[conv].real)
            weight[cell[conv], slot[conv]] = np.where(pair[conv], 2, 1)
            rows = np.unique(cell)
            low = alphas[np.minimum(first[rows] + LINE_TRIES - 1, alphas.size - 1)]  # the leftmost line tried
            near = np.where(roots[rows].real > low[:, None], weight[rows], 0)  # the roots a line may count
            weight[rows] *= self._distinct_rows(roots[rows], near)[:, None]
        re = np.where(weight > 0, roots.real, -np.inf)
        sa, st, fine = re.max(axis=1), np.zeros(best.size, dtype=bool), np.zeros(best.size, dtype=bool)
        for extra in range(LINE_TRIES):
            for i in np.unique(first[~fine] + extra):
                rows = np.nonzero(~fine & (first + extra == i))[0]
                if i >= alphas.size or not rows.size:
                    continue
                right = (weight[rows] > 0) & (re[rows] > alphas[i])
                zeros, counted = self._line(i).count(res[rows], F[rows], T[rows])
                good = counted & (zeros == (right * weight[rows]).sum(axis=1)) & (zeros > 0)
                st[rows] = ~np.any(right & stability.growing(roots[rows]), axis=1)
                fine[rows[good]] = True
        return sa, st, fine

    @staticmethod
    def _distinct_rows(roots, weight) -> np.ndarray:
        """Per row of roots (C, J), whether the kept ones (weight > 0: the few a line may count) and
        the conjugates of those of weight 2 are pairwise distinct (DISTINCT_TOL relative)."""
        k = int(np.count_nonzero(weight > 0, axis=1).max())
        top = np.argsort(np.where(weight > 0, -roots.real, np.inf), axis=1)[:, :k]
        z = np.take_along_axis(roots, top, axis=1)
        w = np.take_along_axis(weight, top, axis=1)
        full = np.concatenate([np.where(w > 0, z, np.nan), np.where(w == 2, np.conj(z), np.nan)], axis=1)
        with np.errstate(invalid="ignore"):
            d2 = np.abs(full[:, :, None] - full[:, None, :]) ** 2
            d2[:, np.arange(2 * k), np.arange(2 * k)] = np.inf
            close = DISTINCT_TOL ** 2 * np.abs(full[:, :, None]) ** 2 >= d2
        return ~np.any(close, axis=(1, 2))

    def _line(self, i: int) -> winding.HalfPlane:
        """The count along line i (made at its first use)."""
        if self._lines[i] is None:
            self._lines[i] = winding.HalfPlane(self.lines[i], self.a, self.b)
        return self._lines[i]

    def _outside(self, settled, roots, res, F, T):
        """The roots outside the circle (C, 2N; the crowd's columns hold its open-loop roots) of
        loops res (C, N), F, T (C,) whose crowd the polygon counts: the settled local roots held, the
        others by `aberth_rows`; and per loop whether they pass `_outside_checked`."""
        J = self.J
        live = ~settled & ~self.inside
        start = np.where(live, self.start[:J], np.where(self.inside, self.p, roots))
        z = np.concatenate([start, np.where(live[:, self.pair], self.start[J:], np.conj(start[:, self.pair]))], axis=1)
        live = np.concatenate([live, live[:, self.pair]], axis=1)
        lam, fine = np.empty_like(z), np.empty(z.shape[0], dtype=bool)
        rows = max(1, CHECK_VALUES // (z.shape[1] * res.shape[1]))  # bounds aberth_rows' memory
        for lo in range(0, z.shape[0], rows):
            sl = slice(lo, lo + rows)
            lam[sl] = aberth_rows(z[sl], self.a, self.b, res[sl], F[sl], T[sl], live[sl], COMPLETE_SWEEPS)
            fine[sl] = self._outside_checked(lam[sl], live[sl], res[sl], F[sl], T[sl])
        return lam, fine

    def _outside_checked(self, z, live, res, F, T) -> np.ndarray:
        """Per loop, whether z (C, 2N) holds all the roots outside the circle: the live ones
        finite, outside it, with a small residual (RESIDUAL_TOL); all outside columns distinct
        (DISTINCT_TOL) and in conjugate pairs. With the crowd's count (the polygon) inside, that is
        every root; the traces of `roots_checked` need the crowd's roots and are not checked."""
        centre, radius = self.circle[:2]
        zo = z[:, ~self.inside_cols]
        ok = np.all(np.isfinite(zo), axis=1)
        if not ok.any():
            return ok
        with np.errstate(all="ignore"):
            ok &= np.all(~live | (np.abs(z - centre) > radius), axis=1)
            m = zo.shape[1]
            rows = max(1, CHECK_VALUES // (m * m))
            for lo in range(0, zo.shape[0], rows):
                zs = zo[lo:lo + rows]
                d2 = np.abs(zs[:, :, None] - zs[:, None, :]) ** 2
                d2[:, np.arange(m), np.arange(m)] = np.inf
                ok[lo:lo + rows] &= np.all(DISTINCT_TOL ** 2 * np.abs(zs) ** 2 < d2.min(axis=2), axis=1)
            cell, col = np.nonzero(live & ok[:, None])
            if cell.size:
                _, g, _, _, _, _, _, size = _factor(z[cell, col], res[cell], F[cell], T[cell], self.a, self.b)
                ok[cell[~(np.abs(g) <= RESIDUAL_TOL * size)]] = False
        for i in np.nonzero(ok)[0]:
            ok[i] = pair_conjugates(zo[i]) is not None
        return ok

    def _complete(self, z, live, res, F, T):
        """All 2N roots (C, 2N) of loops res (C, N), F, T (C,) by `aberth_rows` from z, moving the
        iterates where live, and per loop whether they pass `roots_checked`."""
        lam, fine = np.empty_like(z), np.empty(z.shape[0], dtype=bool)
        rows = max(1, CHECK_VALUES // (z.shape[1] * res.shape[1]))  # bounds aberth_rows' memory
        for lo in range(0, z.shape[0], rows):
            sl = slice(lo, lo + rows)
            lam[sl] = aberth_rows(z[sl], self.a, self.b, res[sl], F[sl], T[sl], live[sl], COMPLETE_SWEEPS)
            fine[sl] = roots_checked(lam[sl], self.a, self.b, self.omega, self.sigma, res[sl], F[sl], T[sl])
        return lam, fine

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
