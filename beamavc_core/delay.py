"""A loop delay τ: u(t) = −(F y_r(t − τ) + T ẏ_r(t − τ)) (sensor, DSP and actuator latency).

The characteristic equation is exact in receptance form (Ram, Singh & Mottershead, 2009):

    χ(s) = 1 + (F + T s) e^{−sτ} H_rq(s) = 0,

with H_rq the modal sum (the Rayleigh damping included or not). Design: χ(μ) = χ(μ̄) = 0
for μ = −σ + jΩ means F + T μ = g(μ) := −e^{μτ} / H_rq(μ) and its conjugate, so
T = Im g / Ω and F = Re g + σ T (τ = 0 gives the paper's Cramer solution). Poles: Newton
on χ from the eigenvalues of the loop with a Padé (k, k) delay, repeated at order k + 4 as
a convergence check. Critical delay: a root crosses the jω axis where |L₀(jω)| = 1,
L₀ = (F + T s) H_rq, at τ = arg(−L₀(jω)) / ω (mod 2π/ω).
"""
from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so

from . import _validate as v
from . import stability
from .closed_loop import closed_loop
from .damping import Rayleigh, modal_decay
from .defaults import DEFAULT_DESIGN_ON, DELAY_RANGE_S, DESIGN_ON, RATE_RANGE_PER_S
from .modal import ModalResult
from .receptance import frequency_grid
from .scenario import Scenario
from .simulate import SimulationResult, _truncate, coordinates, simulate, time_grid
from .state import (feedback_vectors, force_input, gains, initial_state, loop_eigensystem, open_loop_matrix,
                    output_maps)

PADE_ORDER = 6
MAX_PADE_ORDER = 18
RIGHTMOST_COUNT = 6
ROOT_RTOL = 1e-8  # the characteristic equation's relative residual a pole must reach


def delay(value) -> float:
    """A loop delay τ in DELAY_RANGE_S [s]."""
    return v.real("delay_s", value, low=DELAY_RANGE_S[0], high=DELAY_RANGE_S[1])


def _modal_terms(modes, damping, sensor, actuator):
    res = modes.residue(sensor, actuator)
    return res, 2.0 * modal_decay(modes.omega_rad_s, damping), modes.omega_rad_s ** 2


def characteristic(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                   F: float, T: float, delay_s: float, s):
    """(χ(s), χ'(s), |L(s)|) of the delayed PD loop at complex s (arrays)."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    return _characteristic(_modal_terms(modes, damping, sensor, actuator), F, T, delay_s, s)


def _characteristic(terms, F: float, T: float, delay_s: float, s):
    """`characteristic` from the loop's `_modal_terms` (validated once by the caller)."""
    res, c, w2 = terms
    s = np.asarray(s, dtype=complex)
    den = s[..., None] ** 2 + c * s[..., None] + w2
    H = np.sum(res / den, axis=-1)
    dH = -np.sum(res * (2.0 * s[..., None] + c) / den ** 2, axis=-1)
    R, e = F + T * s, np.exp(-s * delay_s)
    L = R * e * H
    return 1.0 + L, e * ((T - delay_s * R) * H + R * dH), np.abs(L)


def relative_residual(modes, damping, *, sensor, actuator, F, T, delay_s, s) -> np.ndarray:
    """|χ(s)| / (1 + |L(s)|): 0 at an exact pole, scale-free."""
    chi, _, mag = characteristic(modes, damping, sensor=sensor, actuator=actuator, F=F, T=T,
                                 delay_s=delay_s, s=s)
    return np.abs(chi) / (1.0 + mag)


@dataclass(frozen=True)
class DelayedPDDesign:
    """PD gains F [N/m], T [N s/m] that place μ = −σ + jΩ [1/s] in the loop with delay τ [s].

    residual: χ(μ)'s relative residual (the design's proof); design_on: which receptance.
    """

    sensor: int
    actuator: int
    mode: int
    sigma_per_s: float
    omega_rad_s: float
    delay_s: float
    F: float
    T: float
    residual: float
    design_on: str

    @property
    def target(self) -> complex:
        return complex(-self.sigma_per_s, self.omega_rad_s)


def delayed_gains(h_mu: complex, mu: complex, delay_s: float) -> tuple[float, float]:
    """Real (F, T) with 1 + (F + T μ) e^{−μτ} h_mu = 0 (and so at μ̄ too)."""
    g = -np.exp(mu * delay_s) / h_mu
    T = g.imag / mu.imag
    return float(g.real - mu.real * T), float(T)


def design_pd_delayed(modes: ModalResult, damping: Rayleigh | None = None, *, sensor: int,
                      actuator: int, mode: int, sigma_per_s: float, delay_s: float,
                      omega_rad_s: float | None = None, design_on: str = DEFAULT_DESIGN_ON) -> DelayedPDDesign:
    """Place mode `mode`'s pole pair at −σ ± jΩ (Ω default ω_d) with the delay compensated."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    design_on = v.choice("design_on", design_on, DESIGN_ON)
    r = v.index("sensor", sensor, modes.n)
    q = v.index("actuator", actuator, modes.n)
    d = v.index("mode", mode, modes.n, what="mode")
    tau = delay(delay_s)
    sigma = v.real("sigma_per_s", sigma_per_s, low=RATE_RANGE_PER_S[0], high=RATE_RANGE_PER_S[1])
    omega = float(modes.omega_rad_s[d]) if omega_rad_s is None else v.real(
        "omega_rad_s", omega_rad_s, low=RATE_RANGE_PER_S[0], high=RATE_RANGE_PER_S[1])
    mu = complex(-sigma, omega)
    damp = damping if design_on == "damped" else None
    res, c, w2 = _modal_terms(modes, damp, r, q)
    h = complex(np.sum(res / (mu * mu + c * mu + w2)))
    if not np.isfinite(h) or abs(h) < 1e-14 * np.max(np.abs(res)) / (abs(mu) ** 2 + w2[d]):
        raise v.DesignError(f"the target μ = {mu:.4g} is a zero of H_rq: no finite PD gains place it")
    F, T = delayed_gains(h, mu, tau)
    if not (np.isfinite(F) and np.isfinite(T)):
        raise v.DesignError(f"the delayed design for μ = {mu:.4g} has no finite gains")
    resid = float(relative_residual(modes, damp, sensor=r, actuator=q, F=F, T=T, delay_s=tau, s=mu))
    return DelayedPDDesign(sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega,
                           delay_s=tau, F=F, T=T, residual=resid, design_on=design_on)


def pade_coefficients(order: int) -> np.ndarray:
    """c_j of Q(x) = Σ c_j x^j (ascending), e^{−x} ≈ Q(−x) / Q(x)."""
    k = v.integer("pade_order", order, 1, 20)
    return np.array([factorial(2 * k - j) * factorial(k) / (factorial(2 * k) * factorial(j) * factorial(k - j))
                     for j in range(k + 1)])


def pade_loop_matrix(modes, damping, *, sensor, actuator, F, T, delay_s, order) -> np.ndarray:
    """The scaled-modal loop with the delay replaced by its Padé (k, k) realisation."""
    from scipy.signal import tf2ss
    b, k = feedback_vectors(modes, sensor, actuator, F, T)
    A0 = open_loop_matrix(modes, damping)
    if delay_s == 0.0:  # no delay: every order is exact
        return A0 + np.outer(b, k)
    q = pade_coefficients(order)
    num = (q * (-1.0) ** np.arange(q.size))[::-1]  # Q(−p), descending powers of p = sτ
    Ap, Bp, Cp, Dp = tf2ss(num, q[::-1])
    Ap, Bp = Ap / delay_s, Bp / delay_s
    top = np.hstack([A0 + Dp[0, 0] * np.outer(b, k), np.outer(b, Cp[0])])
    return np.vstack([top, np.hstack([np.outer(Bp[:, 0], k), Ap])])


def newton_roots(modes, damping, *, sensor, actuator, F, T, delay_s, seeds, steps=60):
    """Newton on χ from many seeds at once; (roots, converged mask)."""
    s = np.array(seeds, dtype=complex)
    kw = {"sensor": sensor, "actuator": actuator, "F": F, "T": T, "delay_s": delay_s}
    terms = _modal_terms(v.modal(modes), v.rayleigh(damping), sensor, actuator)
    active = np.arange(s.size)  # seeds still moving: a settled one (or a non-finite step) stops
    with np.errstate(all="ignore"):
        for _ in range(steps):
            z = s[active]
            chi, dchi, _ = _characteristic(terms, F, T, delay_s, z)
            step = chi / dchi
            limit = 0.5 * np.abs(z) + 1.0  # no jumps across the plane
            step = np.where(np.abs(step) > limit, step / np.abs(step) * limit, step)
            finite = np.isfinite(step)
            s[active] = z - np.where(finite, step, 0.0)
            active = active[finite & ~(np.abs(step) <= 1e-14 * np.abs(s[active]) + 1e-300)]
            if not active.size:
                break
        ok = np.isfinite(s) & (relative_residual(modes, damping, s=s, **kw) <= ROOT_RTOL)
    return s, ok


def _unique(roots: np.ndarray) -> np.ndarray:
    """The roots rightmost first, each one dropped that lies within 1e-7 (relative) of one kept."""
    roots = roots[np.argsort(-roots.real, kind="stable")]
    near = np.abs(roots[:, None] - roots[None, :]) <= 1e-7 * np.maximum(np.abs(roots), 1.0)[:, None]
    kept = np.zeros(roots.size, dtype=bool)
    for i in range(roots.size):
        kept[i] = not near[i, :i][kept[:i]].any()
    return roots[kept].astype(complex)


@dataclass(frozen=True, eq=False)
class DelayedPoles(stability.Verdict):
    """Poles (Im ≥ 0) of the delayed loop found on the exact χ, rightmost first [1/s].

    residual: each one's relative residual of χ (≤ ROOT_RTOL); pade_order: the last Padé
    order k used; converged: the `count` rightmost from orders k − 4 and k agree (1e-8
    relative). Orders rise from PADE_ORDER by 4 until they agree (at most MAX_PADE_ORDER).
    """

    poles: np.ndarray
    residual: np.ndarray
    delay_s: float
    pade_order: int
    converged: bool


def delayed_poles(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                  F: float, T: float, delay_s: float, pade_order: int = PADE_ORDER,
                  count: int | None = None) -> DelayedPoles:
    """The `count` rightmost poles (Im ≥ 0) of the delayed PD loop (default RIGHTMOST_COUNT).

    A delay adds infinitely many roots, 2π/τ apart along chains that bend left; Padé order k
    resolves those with |s|τ ≲ k, so Newton is also started at the gain crossovers (where
    roots cross the jω axis) and ±1, 2 delay periods from them. `converged` is False when
    the rightmost `count` of all roots found still change with the Padé order at MAX_PADE_ORDER.
    """
    modes, damping = v.modal(modes), v.rayleigh(damping)
    r = v.index("sensor", sensor, modes.n)
    q = v.index("actuator", actuator, modes.n)
    F, T = gains(F, T)
    tau = delay(delay_s)
    count = min(RIGHTMOST_COUNT, modes.n) if count is None else v.integer("count", count, 1, 4 * modes.n)
    kw = {"sensor": r, "actuator": q, "F": F, "T": T, "delay_s": tau}
    found, top, converged, order = [], None, False, pade_order
    # roots crossing the jω axis do so at the gain crossovers: seed there, and one and two
    # delay periods (2π/τ) on either side, so that long delays (beyond Padé's reach) are seen
    wc = gain_crossings(modes, damping, sensor=r, actuator=q, F=F, T=T) if tau > 0 else np.zeros(0)
    chain = (wc[:, None] + 2.0 * np.pi / tau * np.arange(-2, 3)[None, :]).ravel() if tau > 0 else wc
    extra = np.concatenate([modes.omega_rad_s, chain[chain > 0]]) * 1j
    while not converged and order <= MAX_PADE_ORDER:
        lam = sla.eigvals(pade_loop_matrix(modes, damping, order=order, **kw), check_finite=False)
        seeds = np.concatenate([lam[lam.imag >= 0], extra])
        roots, ok = newton_roots(modes, damping, seeds=seeds, **kw)
        found.append(_unique(np.where(roots[ok].imag < 0, np.conj(roots[ok]), roots[ok])))
        # every root Newton found is a root of the exact equation: the answer is the rightmost of
        # all of them, settled when a higher Padé order adds none (one order alone may miss a far
        # root of a long delay's chain that another order's seeds reach)
        a, top = top, _unique(np.concatenate(found))[:count]
        if tau == 0.0:  # no delay: the loop's eigenvalues, exact at any order
            converged = True
        elif a is not None:
            converged = a.size == top.size and all(np.min(np.abs(top - z)) <= ROOT_RTOL * abs(z) for z in a)
        order += 4
    poles = top
    resid = relative_residual(modes, damping, s=poles, **kw)
    return DelayedPoles(poles=poles, residual=resid, delay_s=tau, pade_order=order - 4,
                        converged=bool(converged))


@dataclass(frozen=True)
class DelayMargin:
    """The delays between which the PD loop is stable, around the delay it runs with.

    delay_s: the loop's own delay τ [s]; stable_at_delay: its verdict there;
    critical_delay_s: the smallest τ' ≥ τ at which a pole reaches the jω axis [s] (τ itself
    if the loop is unstable at τ; inf if no pole ever crosses); lower_delay_s: the largest
    crossing delay below τ (0 if none: stable down to no delay); crossing_rad_s: the
    frequency of the pole that crosses at critical_delay_s [rad/s] (nan if none).
    """

    delay_s: float
    stable_at_delay: bool
    critical_delay_s: float
    lower_delay_s: float
    crossing_rad_s: float


def gain_crossings(modes, damping, *, sensor, actuator, F, T) -> np.ndarray:
    """Every ω > 0 [rad/s] with |L₀(jω)| = 1, L₀ = (F + T s) H_rq."""
    res, c, w2 = _modal_terms(modes, damping, sensor, actuator)
    sig = c / 2.0
    band = (modes.omega_rad_s[:, None] + sig[:, None] * np.linspace(-20.0, 20.0, 81)[None, :]).ravel()
    grid = np.unique(np.concatenate([frequency_grid(modes), band[band > 0]]))

    def log_mag(w):
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(np.abs((F + T * s) * np.sum(res / (s[..., None] ** 2 + c * s[..., None] + w2), axis=-1)))
    vals = log_mag(grid)
    idx = np.nonzero(np.isfinite(vals[:-1]) & np.isfinite(vals[1:]) & (np.sign(vals[:-1]) * np.sign(vals[1:]) < 0))[0]
    return np.array([so.brentq(log_mag, grid[i], grid[i + 1], xtol=1e-14 * grid[i]) for i in idx])


def delay_margin(modes: ModalResult, damping: Rayleigh | None, *, sensor: int, actuator: int,
                 F: float, T: float, delay_s: float = 0.0) -> DelayMargin:
    """The critical delay of the PD loop running with delay τ (its stability at τ from the
    loop's eigenvalues at τ = 0, else from `delayed_poles`)."""
    modes, damping = v.modal(modes), v.rayleigh(damping)
    F, T = gains(F, T)
    tau = delay(delay_s)
    kw = {"sensor": sensor, "actuator": actuator, "F": F, "T": T}
    if tau == 0.0:
        stable = closed_loop(modes, damping, **kw).stable
    else:
        stable = delayed_poles(modes, damping, delay_s=tau, **kw).stable
    if not stable:
        return DelayMargin(tau, False, tau, tau, float("nan"))
    wc = gain_crossings(modes, damping, **kw)
    if not wc.size:
        return DelayMargin(tau, True, float("inf"), 0.0, float("nan"))
    res, c, w2 = _modal_terms(modes, damping, sensor, actuator)
    s = 1j * wc
    L0 = (F + T * s) * np.sum(res / (s[:, None] ** 2 + c * s[:, None] + w2), axis=1)
    first, period = np.remainder(np.angle(-L0), 2.0 * np.pi) / wc, 2.0 * np.pi / wc
    passed = np.floor((tau - first) / period)  # crossings at or below τ: passed + 1 of them
    upper = first + np.maximum(passed + 1, 0) * period
    lower = np.where(passed >= 0, first + passed * period, 0.0)
    i = int(np.argmin(upper))
    return DelayMargin(tau, True, float(upper[i]), float(np.max(lower)), float(wc[i]))


BLOCK_WORK = 2e5  # simulate_delayed: steps solved at once so that a block's sample table has about this many entries


def _lower_toeplitz(table: np.ndarray, rows: np.ndarray, size: int) -> np.ndarray:
    """P[a, l] = table[rows[a] − l] for l = 1 … size with l ≤ rows[a], else 0 (rows 1-based)."""
    k = rows[:, None] - np.arange(1, size + 1)[None, :]
    P = table[np.maximum(k, 0)]
    P[k < 0] = 0.0
    return P


def simulate_delayed(modes: ModalResult, damping: Rayleigh | None, scenario: Scenario, *,
                     sensor: int, actuator: int, F: float, T: float, delay_s: float,
                     avc: bool = True, duration_s: float = 1.0, dt_s: float = 1e-4,
                     every: int = 1) -> SimulationResult:
    """Newmark (β = 1/4, γ = 1/2) with the delayed force from the sensor's history, at every
    `every`-th step (0, every·dt_s, …).

    The force at step i is −(F y_r + T ẏ_r) at t_i − τ: exact (no interpolation) when τ is a
    whole number of steps, linearly interpolated otherwise; before t = 0 the history is the
    initial state (the controller saw the held beam). τ = 0 is the undelayed loop (`simulate`).

    Newmark is the trapezoidal rule of ż = A0 z + b u + f p in scaled modal coordinates, and A0's
    eigen-coordinates advance by ρ = (1 + hλ/2)/(1 − hλ/2) a step. A block of steps is taken at
    once (up to 256, fewer at large N: BLOCK_WORK): their forces depend on the history before the
    block and, when τ is shorter than the block, on the block's own readings: a unit
    lower-triangular system, the same for every block.
    """
    modes, damping = v.modal(modes), v.rayleigh(damping)
    scenario = v.instance("scenario", scenario, Scenario)
    tau = delay(delay_s)
    t = time_grid(duration_s, dt_s, modes.n)
    every = v.integer("every", every, 1, max(t.size - 1, 1))
    if tau == 0.0 or not avc:
        res = simulate(modes, damping, scenario, sensor=sensor, actuator=actuator, F=F, T=T,
                       avc=avc, duration_s=duration_s, dt_s=dt_s, method="newmark")
        return _every(res, every)
    r = v.index("sensor", sensor, modes.n)
    q = v.index("actuator", actuator, modes.n)
    F, T = gains(F, T)
    h, n = float(t[1] - t[0]), modes.n
    lag = tau / h
    whole = abs(lag - round(lag)) <= 1e-9 * max(lag, 1.0)
    m, frac = (round(lag), 0.0) if whole else (int(np.floor(lag)), lag - np.floor(lag))
    if m == 0:
        raise v.ParameterError(f"delay_s = {tau:g} is shorter than dt_s = {h:g}; use dt_s <= delay_s")
    eig = loop_eigensystem(modes, damping, r, q, 0.0, 0.0)  # A0's, analytic
    lam, X0, none = eig.lam, eig.X, np.zeros(2 * n)
    rho, gam = (1.0 + h * lam / 2.0) / (1.0 - h * lam / 2.0), (h / 2.0) / (1.0 - h * lam / 2.0)
    b, k = feedback_vectors(modes, r, q, F, T)
    bu = gam * coordinates(eig, modes, damping, none, b)
    bp = gam * coordinates(eig, modes, damping, none, force_input(modes, scenario.force_vector(modes)))
    xi = coordinates(eig, modes, damping, none, initial_state(modes, scenario))
    c = k @ X0  # the sensor reading kᵀz = −(F y_r + T ẏ_r) = c·ξ
    L = every * max(1, round(min(256.0, np.sqrt(BLOCK_WORK * every / (2 * n))) / every))
    steps = np.arange(1, L + 1)
    with np.errstate(all="ignore"):
        powers = np.cumprod(np.vstack([np.ones(2 * n), np.repeat(rho[None, :], L, axis=0)]), axis=0)  # ρ^k
        pw, ends = powers[steps], powers[L - steps]  # ρ^j (j = 1 … L) and ρ^(L − l): to the block's end
        Hu, Hp = (_lower_toeplitz((powers[:L] @ (c * g)).real, steps, L) for g in (bu, bp))  # readings per input
        shown = np.ascontiguousarray(  # ρ^(j − l) to the block's samples, (2N, samples, steps): a product each
            _lower_toeplitz(powers, steps[every - 1::every], L).transpose(2, 0, 1))
    # u_{B+j} = (1 − frac) s_{B+j−m} + frac s_{B+j−m−1}: the readings inside the block (j' ≥ 1)
    A = np.zeros((L, L))
    for shift, weight in ((m, 1.0 - frac), (m + 1, frac)):
        if weight and shift < L:
            A[np.arange(shift, L), np.arange(L - shift)] += weight
    D = np.eye(L) + np.eye(L, k=-1)  # W_l = u_{B+l−1} + u_{B+l}: D U + u_B e_1
    solve = np.linalg.inv(np.eye(L) - A @ Hu @ D) if A.any() else None
    p_time = scenario.force_at(np.concatenate([t, t[-1] + h * steps]))  # past the end: padding
    total = t.size - 1
    hist = np.empty(total + L + 1)  # the sensor readings s_i (real)
    hist[0] = (c @ xi).real
    u = np.full(total + L + 1, np.nan)
    u[0] = hist[0]  # before t = 0 the history is the initial state
    samples = [xi]
    with np.errstate(all="ignore"):
        for start in range(0, total, L):
            j = start + steps  # this block's steps
            past = np.maximum(j - m, 0), np.maximum(j - m - 1, 0)
            known = np.where(j - m <= start, (1.0 - frac) * hist[past[0]], 0.0) + np.where(
                j - m - 1 <= start, frac * hist[past[1]], 0.0)
            Q = p_time[j - 1] + p_time[j]
            free = (pw @ (c * xi)).real + Hp @ Q
            if solve is None:
                U = known
            else:
                U = solve @ (known + A @ (free + Hu[:, 0] * u[start]))
            W = np.concatenate([[u[start]], U[:-1]]) + U
            hist[j] = free + Hu @ W
            u[j] = U
            drive = bu[None, :] * W[:, None] + bp[None, :] * Q[:, None]
            samples.append(pw[every - 1::every] * xi + (shown @ drive.T[:, :, None])[:, :, 0].T)
            xi = powers[L] * xi + np.sum(ends * drive, axis=0)
            if not np.all(np.isfinite(xi)):
                break
    Z = np.vstack(samples)[: total // every + 1]
    Z = np.vstack([Z, np.full((total // every + 1 - len(Z), 2 * n), np.nan)])
    Y, Wm = output_maps(modes)
    with np.errstate(all="ignore"):
        y, vel = (Z @ (Y @ X0).T).real, (Z @ (Wm @ X0).T).real
    idx = np.arange(0, total + 1, every)
    return _truncate(t[idx], y, vel, u[idx], modes.model.beam.length_m, "newmark", True, None)


def _every(res: SimulationResult, every: int) -> SimulationResult:
    """A stepped result at every `every`-th step."""
    if every == 1:
        return res
    return SimulationResult(res.t_s[::every], res.y_m[::every], None if res.v_m_s is None else res.v_m_s[::every],
                            res.control_force_n[::every], res.method, res.avc, res.diverged, res.message)
