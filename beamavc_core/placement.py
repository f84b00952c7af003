"""Placement map: the PD design for mode d at every (sensor r, actuator q) pair at once.

H_rq(μ) for all pairs is V diag(g) Vᵀ; F, T follow from `design.solve_gains`. H_rq = H_qr,
so (r, q) and (q, r) share F, T and poles and only r ≤ q is computed. Feasibility is
design_pd's own criterion (gains within the limit, μ not a zero of H_rq, and the pole
continued from mode d's open-loop pole, alone of its rivals, ends at μ: `tracking.landing`),
with the continuation run for all pairs in lockstep.
"""
from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import _validate as v
from . import secular, stability, state, warmstart
from .damping import Rayleigh, modal_decay
from .defaults import DEFAULT_DESIGN_ON
from .design import design_target, gains_allowed, is_zero_of_h, solve_gains
from .modal import ModalResult
from .scenario import Scenario
from .simulate import time_grid
from .state import open_loop_matrix, state_from_physical
from .tracking import landing

BATCH_ENTRIES = 200_000  # loops per batch × (2N)²: bounds the memory of one batch
_CHUNK_SAMPLES = 2_000_000  # pairs per batch × 2N poles × time samples, with a scenario
WARM_CHAINS = 8  # chains of unsettled loops solved in lockstep (each chain's first loop by LAPACK)
WARM_MIN_N = 64  # below, AbscissaPlan's completion (then LAPACK) is quicker than warm starts for the unsettled loops
BATCHES_PER_WORKER = 4  # at least, for the balance of the threads
WARM_SHARE = 0.6  # of the progress bar for the batches; the rest for the unsettled loops


@dataclass(frozen=True, eq=False)
class PlacementMap:
    """Mode `mode`'s design at every pair; arrays are (N, N), indexed [sensor r, actuator q].

    feasible: design_pd would succeed. F [N/m], T [N s/m], spectral_abscissa (max Re of all
    closed-loop poles with the damping given, [1/s]) and peak_control_force_n [N] are 0
    where not feasible (use the mask). stable: feasible and no pole grows (`stability`).
    residue: v_rd v_qd [1/kg] everywhere.
    peak_control_force_n: max |u| in the scenario over the horizon, or None if not asked.
    """

    mode: int
    sigma_per_s: float
    omega_rad_s: float
    design_on: str
    feasible: np.ndarray
    F: np.ndarray
    T: np.ndarray
    residue: np.ndarray
    spectral_abscissa: np.ndarray
    stable: np.ndarray
    peak_control_force_n: np.ndarray | None

    @property
    def target(self) -> complex:
        return complex(-self.sigma_per_s, self.omega_rad_s)


def feedback_rows(V: np.ndarray, w: np.ndarray, r, F, T) -> np.ndarray:
    """The k of state.feedback_vectors for loops (r[i], F[i], T[i]), one a row."""
    return -np.concatenate([F[:, None] * V[r] / w, T[:, None] * V[r]], axis=1)


def loop_stack(A0: np.ndarray, V: np.ndarray, q, kk: np.ndarray) -> np.ndarray:
    """A0 + outer(b, k) for each loop, b = [0; V[q]] (state.closed_loop_matrix, batched)."""
    n = V.shape[0]
    A = np.repeat(A0[None], len(kk), axis=0)
    A[:, n:, :] += V[q][:, :, None] * kk[:, None, :]
    return A


def _peak_force(lam, X, kk: np.ndarray, z0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """max_t |kᵀ e^{A t} z0| for a stack of loops from A = X diag(λ) X⁻¹ (inf if it overflows)."""
    coef = np.einsum("pi,pij->pj", kk, X) * np.linalg.solve(X, np.broadcast_to(z0, lam.shape)[..., None])[..., 0]
    with np.errstate(over="ignore", invalid="ignore"):
        u = np.einsum("pj,pjt->pt", coef, np.exp(lam[:, :, None] * t)).real
        peak = np.max(np.abs(u), axis=1)
    return np.where(np.isnan(peak), np.inf, peak)


def free_vibration(modes: ModalResult, scenario, duration_s: float, dt_s: float, what: str):
    """(t [s], z0): the time grid and the start state of a release or kick, for peak forces."""
    if not isinstance(scenario, Scenario):
        raise v.ParameterTypeError(f"scenario must be a Scenario or None, got {type(scenario).__name__}")
    if scenario.forcing() is not None:
        raise v.ParameterError(f"scenario kind {scenario.kind!r} is forced; {what} needs free "
                               "vibration: release or impulse")
    t = time_grid(duration_s, dt_s, modes.n ** 2)
    return t, state_from_physical(modes, *scenario.initial_state(modes))


def warm(modes: ModalResult, damping, A0: np.ndarray, pairs, F_all, T_all, progress, done: float,
         workers: int = 1):
    """(spectral abscissa, stable) of the loops `pairs` = (r, q) with the gains F_all, T_all [r, q]:
    all their poles by `warmstart.chain_poles`, chained along the rows in a snake (row r ascending
    in q, row r + 1 descending: each cell beside the last) cut into WARM_CHAINS chains; for
    N < WARM_MIN_N by LAPACK (counted). One worker: progress(fraction) from `done` to 1 after each
    lockstep; more: the chains are shared out, progress after each worker's share (an exception
    from it propagates once the running shares end)."""
    r, q = pairs
    order = np.lexsort((np.where(r % 2 == 0, q, -q), r))
    r, q = r[order], q[order]
    chain = np.minimum(np.arange(r.size) * WARM_CHAINS // r.size, WARM_CHAINS - 1)
    V, w = modes.shapes, modes.omega_rad_s
    F, T = F_all[r, q], T_all[r, q]

    def dense(idx):
        return np.linalg.eigvals(loop_stack(A0, V, q[idx], feedback_rows(V, w, r[idx], F[idx], T[idx])))

    step = None if progress is None else (lambda f: progress(done + (1.0 - done) * f))
    if modes.n < WARM_MIN_N:
        secular.count_fallback(r.size)
        size = max(1, BATCH_ENTRIES // (4 * modes.n ** 2))
        lam = np.concatenate([dense(np.arange(i, min(i + size, r.size))) for i in range(0, r.size, size)])
    elif workers == 1:
        lam = warmstart.chain_poles(w, modal_decay(w, damping), V[r] * V[q], F, T, chain, dense, step)
    else:
        lam = np.empty((r.size, 2 * modes.n), dtype=complex)
        shares = [np.nonzero(chain % workers == k)[0] for k in range(min(workers, WARM_CHAINS))]

        def share(idx):
            return idx, warmstart.chain_poles(w, modal_decay(w, damping), V[r[idx]] * V[q[idx]], F[idx], T[idx],
                                              chain[idx], lambda i: dense(idx[i]))

        with ThreadPoolExecutor(len(shares)) as pool:
            for k, (idx, part) in enumerate(pool.map(share, shares)):
                lam[idx] = part
                if step is not None:
                    step((k + 1) / len(shares))
    back = np.empty_like(order)
    back[order] = np.arange(order.size)
    return lam.real.max(axis=1)[back], stability.stable(lam)[back]


def placement_map(modes: ModalResult, damping: Rayleigh | None, *, mode: int, sigma_per_s: float,
                  omega_rad_s: float | None = None, design_on: str = DEFAULT_DESIGN_ON,
                  scenario: Scenario | None = None, duration_s: float = 0.5, dt_s: float = 1e-3,
                  progress: Callable[[float], None] | None = None, workers: int = 2) -> PlacementMap:
    """design_pd(modes, damping, sensor=r, actuator=q, mode=…, design_on=…) for every pair.

    With a free-vibration `scenario` (release or impulse) also the peak control force on
    0, dt, …, duration (exact closed form, AVC on). `progress(fraction)` after each batch,
    in the calling thread; `workers` threads share the batches. An exception raised by
    `progress` cancels the batches not yet started and propagates once the running ones end
    (no worker thread outlives the call). Without a scenario the spectral abscissa comes from
    `secular.AbscissaPlan` (where the local roots do not settle: from the roots outside the
    counted crowd of slow roots, else, below WARM_MIN_N modes, from all 2N); the loops left
    are solved by `warm`.
    """
    d, sigma, omega, design_damping = design_target(modes, damping, mode, sigma_per_s, omega_rad_s,
                                                    design_on)
    n, V, w = modes.n, modes.shapes, modes.omega_rad_s
    A0 = open_loop_matrix(modes, damping)
    c = 2.0 * modal_decay(w, design_damping)
    workers = v.integer("workers", workers, 1, 64)
    if progress is not None and not callable(progress):
        raise v.ParameterTypeError(f"progress must be callable or None, got {progress!r}")
    if scenario is not None:
        t, z0 = free_vibration(modes, scenario, duration_s, dt_s, "the peak-force map")

    mu = complex(-sigma, omega)
    H = (V / (mu * mu + c * mu + w ** 2)) @ V.T
    res_d = np.outer(V[:, d], V[:, d])
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        F_all, T_all = solve_gains(H, mu)
    F_all, T_all = F_all.real, T_all.real
    r, q = np.triu_indices(n)
    maxres = np.max(np.abs(V[r] * V[q]), axis=1)
    candidate = ~is_zero_of_h(H[r, q], maxres, mu, w[d]) & gains_allowed(F_all[r, q], T_all[r, q])

    structured = scenario is None and not state.DENSE
    if structured:
        plan = secular.AbscissaPlan(w, modal_decay(w, damping))
        chunk = plan.batch
    elif scenario is None:
        chunk = BATCH_ENTRIES // (4 * n * n)
    else:
        chunk = min(BATCH_ENTRIES // (4 * n * n), _CHUNK_SAMPLES // (4 * n * t.size))
    # at least BATCHES_PER_WORKER batches a worker, each pair k of nb batches in batch k mod nb:
    # the costly loops (near the clamp, the first rows) are shared out evenly
    chunk = max(1, min(chunk, -(-r.size // (BATCHES_PER_WORKER * workers))))
    nb = -(-r.size // chunk)
    order = np.argsort(np.arange(r.size) % nb, kind="stable")
    r, q, maxres, candidate = r[order], q[order], maxres[order], candidate[order]

    def batch(start):
        """(r, q, spectral abscissa) of the feasible pairs in one batch, and their peak forces."""
        sl = slice(start, start + chunk)
        rc, qc = r[sl][candidate[sl]], q[sl][candidate[sl]]
        Fc, Tc = F_all[rc, qc], T_all[rc, qc]
        ok = landing(V[rc] * V[qc], c, w ** 2, Fc, Tc, d, mu, w).lands
        rc, qc, Fc, Tc = rc[ok], qc[ok], Fc[ok], Tc[ok]
        if scenario is None and not structured:
            kk = feedback_rows(V, w, rc, Fc, Tc)
            lam = np.linalg.eigvals(loop_stack(A0, V, qc, kk))
            return rc, qc, lam.real.max(axis=1), stability.stable(lam), None
        if scenario is None:  # where the local roots do not settle: `warm`, after every batch
            sa, st, ok = plan.abscissa(V[rc] * V[qc], Fc, Tc, complete=n < WARM_MIN_N)
            return rc, qc, sa, st, ~ok
        # u = kᵀ z is not symmetric in (r, q): both orders
        r2, q2, F2, T2 = (np.concatenate([x, y]) for x, y in ((rc, qc), (qc, rc), (Fc, Fc), (Tc, Tc)))
        kk = feedback_rows(V, w, r2, F2, T2)
        lam, X = np.linalg.eig(loop_stack(A0, V, q2, kk))
        own = lam[:rc.size]
        return rc, qc, own.real.max(axis=1), stability.stable(own), _peak_force(lam, X, kk, z0, t)

    feasible = np.zeros((n, n), dtype=bool)
    stable = np.zeros((n, n), dtype=bool)
    abscissa = np.zeros((n, n))
    peak = None if scenario is None else np.zeros((n, n))
    starts = range(0, r.size, chunk)
    unsettled = np.zeros((n, n), dtype=bool)
    share = WARM_SHARE if structured else 1.0  # of the progress bar: the rest is `warm`'s
    pool = ThreadPoolExecutor(workers)  # BLAS and LAPACK release the GIL
    try:
        for i, (rc, qc, sa, st, pk) in enumerate(pool.map(batch, starts)):
            feasible[rc, qc] = feasible[qc, rc] = True
            stable[rc, qc] = stable[qc, rc] = st
            abscissa[rc, qc] = abscissa[qc, rc] = sa
            if structured:
                unsettled[rc[pk], qc[pk]] = True
            elif pk is not None:
                peak[np.concatenate([rc, qc]), np.concatenate([qc, rc])] = pk
            if progress is not None:
                progress(share * (i + 1) / len(starts))  # may raise to cancel: the queue is dropped
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    if unsettled.any():
        ru, qu = np.nonzero(unsettled)
        sa, st = warm(modes, damping, A0, (ru, qu), F_all, T_all, progress, share, workers)
        abscissa[ru, qu] = abscissa[qu, ru] = sa
        stable[ru, qu] = stable[qu, ru] = st
    if structured and progress is not None:
        progress(1.0)
    F_map, T_map = np.zeros((n, n)), np.zeros((n, n))
    for full, tri in ((F_map, F_all[r, q]), (T_map, T_all[r, q])):  # exactly symmetric
        full[r, q] = full[q, r] = np.where(feasible[r, q], tri, 0.0)
    return PlacementMap(mode=d, sigma_per_s=sigma, omega_rad_s=omega, design_on=design_on,
                        feasible=feasible, F=F_map, T=T_map, residue=res_d,
                        spectral_abscissa=abscissa, stable=stable, peak_control_force_n=peak)
