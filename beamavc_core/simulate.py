"""Time responses: the exact solution and Newmark's average-acceleration method.

Newmark (β = 1/4, γ = 1/2) is exactly the trapezoidal map of ż = A z, so both methods are
evaluated in closed form in the eigen-coordinates of the scaled modal state matrix:
mode i advances by e^{λ h} (exact) or (1 + hλ/2)/(1 − hλ/2) (Newmark) per step h. With an
actuator force limit the loop is nonlinear and Newmark is stepped (`newmark_stepping`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import _validate as v
from . import defaults as D
from .damping import Rayleigh, modal_decay
from .modal import ModalResult
from .scenario import Scenario
from .state import feedback_vectors, force_input, initial_state, loop_eigensystem, loop_inputs, output_maps

METHODS, MAX_SAMPLES = D.METHODS, D.MAX_SAMPLES
_BLOCK = 4096
NEGLIGIBLE = 1e-200  # e^{λt} and output coefficients below this (relative) are 0: no subnormal numbers
_NEGLIGIBLE_LOG = math.log(NEGLIGIBLE)
BOUND_MARGIN = 1e-6  # `evaluate_grid(rows=…)`: bound_m·(1 + this) ≤ the limit covers the products' rounding


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """t_s [s] (n_t,), y_m [m] and v_m_s [m/s] (n_t, N, or the rows asked for), control_force_n [N] (n_t,);
    v_m_s is None when not asked for (ClosedFormResponse.evaluate_grid(…, velocities=False)).

    diverged: the response grew past the beam's length (the linear model's limit) and the
    arrays stop before that; message says why.
    """

    t_s: np.ndarray
    y_m: np.ndarray
    v_m_s: np.ndarray | None
    control_force_n: np.ndarray
    method: str
    avc: bool
    diverged: bool = False
    message: str = ""


def _truncate(t, y, vel, u, limit_m, method, avc, growth) -> SimulationResult:
    """The result up to the first sample where |y| exceeds limit_m or anything is not finite
    (diverged). A bounded response (the usual case) is told by y's extremes, without |y|."""
    with np.errstate(invalid="ignore", over="ignore"):
        if (y.size == 0 or (y.max() <= limit_m and y.min() >= -limit_m)) and np.isfinite(u).all() and (
                vel is None or np.isfinite(vel.sum())):
            return SimulationResult(t, y, vel, u, method, avc)
        peak = np.max(np.abs(y), axis=1, initial=0.0)
        bad = ~(peak <= limit_m) | ~np.isfinite(u)
        if vel is not None:
            bad |= ~np.isfinite(vel.sum(axis=1))
    if not bad.any():
        return SimulationResult(t, y, vel, u, method, avc)
    i = int(np.argmax(bad))
    rate = "" if growth is None else f" (fastest closed-loop growth rate {growth:+.4g} 1/s)"
    msg = (f"the response grows without bound{rate} and was stopped at t = {t[i]:.4g} s, "
           f"where a displacement exceeded {limit_m:g} m, the beam length, far beyond the "
           "linear model")
    return SimulationResult(t[:i], y[:i], None if vel is None else vel[:i], u[:i], method, avc, True, msg)


COORDINATE_TOL = 1e-13  # `coordinates`: ‖X ξ − z‖∞ against max(|X| |ξ|) before LAPACK takes over
REFINEMENTS = 8  # … after at most this many refinement steps


def coordinates(eig, modes: ModalResult, damping: Rayleigh | None, k: np.ndarray, z: np.ndarray) -> np.ndarray:
    """ξ with X ξ = z for the eigen-decomposition of A0 + b kᵀ in O(N²), checked (else eig's LU).

    Without feedback (k = 0) X is 2×2 blocks, solved by Cramer's rule. Else ξ_i = w_iᵀz / w_iᵀx_i
    with the left eigenvectors w_i = kᵀ(λ_i I − A0)⁻¹ (`_LeftVectors`), refined by
    ξ += Wᵀ(z − X ξ) until it fits (clustered roots' computed vectors are not quite biorthogonal)."""
    lam, X, n = eig.lam, eig.X, modes.n
    w, sig = modes.omega_rad_s, modal_decay(modes.omega_rad_s, damping)
    z = np.asarray(z, dtype=complex)
    with np.errstate(all="ignore"):
        if not np.any(k):
            i = np.arange(n)
            a, b, c, d = X[i, i], X[i, n + i], X[n + i, i], X[n + i, n + i]
            det = a * d - b * c
            xi = np.concatenate([(d * z[:n] - b * z[n:]) / det, (a * z[n:] - c * z[:n]) / det])
            return xi if _fits(z - X @ xi, eig.magnitude, xi) else eig.coordinates(z)
        left = _LeftVectors(lam, X, w, sig, k)
        xi = left.apply(z)
        for _ in range(REFINEMENTS):
            residual = z - X @ xi
            if _fits(residual, eig.magnitude, xi):
                return xi
            xi += left.apply(residual)
    return eig.coordinates(z)


def _span(idx: np.ndarray):
    """idx as a slice when it is a run of consecutive indices (a view, not a copy, of X's columns)."""
    return slice(int(idx[0]), int(idx[-1]) + 1) if idx.size and idx[-1] - idx[0] == idx.size - 1 else idx


class _LeftVectors:
    """The left eigenvectors of A0 + b kᵀ for `coordinates`, applied in O(N²) without forming them.

    w_i = kᵀ(λ_i I − A0)⁻¹ has mode n's entries (λ kx_n + e_n, λ kv_n + f_n) / P_n(λ) (e = 2σ kx −
    ω kv, f = ω kx), so w_iᵀv = λ_i Σ_n S_in α_n + Σ_n S_in β_n with α = kx v_x + kv v_v,
    β = e v_x + f v_v: only S_in = P_h(λ_i) / P_n(λ_i) is stored, (2N, N), each row scaled by its
    home mode's P_h (the smallest |P_n|) so that no term is infinite; the rows of real roots in
    real arithmetic (a quarter of the complex work)."""

    def __init__(self, lam, X, w, sig, k):
        n = w.size
        kx, kv = k[:n], k[n:]
        self.cx, self.cv = np.stack([kx, 2.0 * sig * kx - w * kv]), np.stack([kv, w * kx])  # [α; β] parts
        real = lam.imag == 0
        self.rows = [_span(np.nonzero(real)[0]), _span(np.nonzero(~real)[0])]
        self.lam = [lam[self.rows[0]].real, lam[self.rows[1]]]
        self.S = [self._factor(rl, w, sig) for rl in self.lam]
        self.norm = [self._norm(i, X) for i in (0, 1)]
        self.size = lam.size

    @staticmethod
    def _factor(lam, w, sig):
        """S_in = P_h(λ_i) / P_n(λ_i), exactly 1 at each row's home mode h."""
        P = np.multiply.outer(lam, 2.0 * sig)
        P += (lam * lam)[:, None]
        P += w * w
        rows, home = np.arange(lam.size), np.argmin(np.abs(P), axis=1)
        S = np.divide(P[rows, home][:, None], P, out=P)
        S[rows, home] = 1.0
        return S

    def _norm(self, part: int, X: np.ndarray) -> np.ndarray:
        """w_iᵀ x_i (before normalisation) of the real (part 0) or complex (1) roots' rows; a real
        root's vector is real (both solvers make it so; were it not, the check would fail)."""
        n = self.cx.shape[1]
        Xi = X[:, self.rows[part]]
        prod = (Xi.real if part == 0 else Xi).reshape(2, n, -1) * self.S[part].T
        a, b = self.cx @ prod[0] + self.cv @ prod[1]
        return self.lam[part] * a + b

    def apply(self, v: np.ndarray) -> np.ndarray:
        """W v for a complex state v (2N,): ξ's update."""
        n = self.cx.shape[1]
        ab = (self.cx * v[:n] + self.cv * v[n:]).T  # (N, 2): α, β
        out = np.empty(self.size, dtype=complex)
        sr = self.S[0] @ np.concatenate([ab.real, ab.imag], axis=1)  # real rows: a real product
        a, b = sr[:, 0] + 1j * sr[:, 2], sr[:, 1] + 1j * sr[:, 3]
        out[self.rows[0]] = (self.lam[0] * a + b) / self.norm[0]
        a, b = (self.S[1] @ ab).T
        out[self.rows[1]] = (self.lam[1] * a + b) / self.norm[1]
        return out


def _fits(residual: np.ndarray, magnitude: np.ndarray, xi: np.ndarray) -> bool:
    """‖z − X ξ‖∞ ≤ COORDINATE_TOL · max(|X| |ξ|) (so ξ is as good as an LU solve's); magnitude = |X|."""
    with np.errstate(all="ignore"):
        return bool(np.max(np.abs(residual), initial=0.0) <= COORDINATE_TOL * np.max(magnitude @ np.abs(xi),
                                                                                    initial=0.0))


def _outputs(Y: np.ndarray, W: np.ndarray, ku: np.ndarray, velocities: bool = True):
    """Z ↦ [Y; W; kuᵀ] Z for complex Z (2N, K) (without the W rows unless `velocities`), using that
    Y = [V/ω, 0] and W = [0, V] (`state.output_maps`): real products with each half, a quarter of
    the complex product's work, and half that again for Z's real columns (real roots' vectors)."""
    n = Y.shape[0]
    maps = ((Y, slice(0, n)), (W, slice(n, 2 * n))) if velocities else ((Y, slice(0, n)),)

    def apply(Z: np.ndarray) -> np.ndarray:
        Z = np.asarray(Z, dtype=complex)
        real = ~Z.imag.any(axis=0)
        cols = [_span(np.nonzero(real)[0]), _span(np.nonzero(~real)[0])]
        Zr, Zc = np.ascontiguousarray(Z.real[:, cols[0]]), np.ascontiguousarray(Z[:, cols[1]])
        out = np.empty((len(maps) * n + 1, Z.shape[1]), dtype=complex)
        for i, (M, half) in enumerate(maps):
            rows = slice(i * n, (i + 1) * n)
            out[rows, cols[0]] = M[:, half] @ Zr[half]
            out[rows, cols[1]] = (M[:, half] @ Zc[half].view(float)).view(complex)
        out[-1] = ku @ Z
        return out
    return apply


class ClosedFormResponse:
    """y(t), ẏ(t) and the control force at any times, exact or as Newmark's steps.

    For method="newmark", evaluating at t = k·dt_s gives Newmark's step k exactly.
    """

    def __init__(self, modes: ModalResult, damping: Rayleigh | None, scenario: Scenario, *,
                 sensor: int, actuator: int, F: float, T: float, avc: bool = True,
                 method: str = D.DEFAULT_METHOD, dt_s: float = D.DT_S):
        sensor, actuator, F, T = loop_inputs(modes, damping, sensor, actuator, F, T)
        v.instance("scenario", scenario, Scenario)
        self.method = v.choice("method", method, METHODS)
        self.avc = v.flag("avc", avc)
        self.limit_m = modes.model.beam.length_m
        _, k = feedback_vectors(modes, sensor, actuator, F, T)
        F, T = (float(F), float(T)) if self.avc else (0.0, 0.0)
        eig = loop_eigensystem(modes, damping, sensor, actuator, F, T)
        lam, X = eig.lam, eig.X
        self.growth_rate = float(np.max(lam.real))
        z0 = initial_state(modes, scenario)
        if self.method == "newmark":
            h = v.real("dt_s", dt_s, low=D.DT_RANGE_S[0], high=D.DT_RANGE_S[1])
            rho = (1.0 + h * lam / 2.0) / (1.0 - h * lam / 2.0)
            self._rate = np.log(rho.astype(complex)) / h
        else:
            self._rate = lam.astype(complex)
        Y, W = output_maps(modes)
        ku = k if self.avc else np.zeros_like(k)
        self._forcing = scenario.forcing()
        zp = np.zeros(len(lam), dtype=complex)
        if self._forcing is not None:
            a, sf = self._forcing
            fm = coordinates(eig, modes, damping, ku, force_input(modes, scenario.force_vector(modes))) * a
            if self.method == "newmark":
                e = np.exp(sf * h)
                gap = e - rho
                gain = (h / 2.0) / (1.0 - h * lam / 2.0) * (1.0 + e) / np.where(gap == 0, 1, gap)
            else:
                gap = sf - lam
                gain = 1.0 / np.where(gap == 0, 1, gap)
            if np.min(np.abs(gap)) <= 1e-10 * (abs(sf) + 1.0):
                raise v.ParameterError(
                    f"frequency_hz = {abs(sf) / (2 * np.pi):.6g} is a natural frequency of the "
                    "undamped loop: the response grows linearly forever; add damping or move it")
            zp = X @ (gain * fm)
        xi0 = coordinates(eig, modes, damping, ku, z0 - zp.real)
        keep = np.nonzero(lam.imag >= 0)[0]
        keep = keep[np.argsort(-self._rate.real[keep], kind="stable")]  # slowest decay first (`real_product`)
        wgt = np.where(lam.imag > 0, 2.0, 1.0)[keep] * xi0[keep]
        self._Xk, self._wgt, self._zp = X[:, keep], wgt, zp
        self._rate = self._rate[keep]
        self._maps, self._n = (Y, W, ku), modes.n
        self._coefs: dict[bool, tuple[np.ndarray, np.ndarray]] = {}
        self._sf = 0j if self._forcing is None else self._forcing[1]

    def _coefficients(self, velocities: bool) -> tuple[np.ndarray, np.ndarray]:
        """(coefficients of each kept eigen-coordinate, particular solution) of the output rows
        y (N), ẏ (N, only with `velocities`), u (1); made on first use."""
        if velocities not in self._coefs:
            outputs = _outputs(*self._maps, velocities=velocities)
            self._coefs[velocities] = (flush_negligible(outputs(self._Xk) * self._wgt),
                                       outputs(self._zp[:, None])[:, 0])
        return self._coefs[velocities]

    def _selected(self, velocities: bool, rows) -> tuple[np.ndarray, np.ndarray]:
        """`_coefficients` of every output row, or only of the coordinates `rows` (their velocities
        too with `velocities`) and the force."""
        coefs, part_out = self._coefficients(velocities)
        if rows is None:
            return coefs, part_out
        rows = np.asarray(rows, dtype=int).ravel()
        keep = np.concatenate([rows, self.n + rows if velocities else rows[:0], [coefs.shape[0] - 1]])
        return coefs[keep], part_out[keep]

    def _result(self, t: np.ndarray, fill, velocities: bool = True, rows: np.ndarray | None = None
                ) -> SimulationResult:
        """The outputs at t: fill(coefs, out) writes the eigen-coordinates' sums Re(coefs E)ᵀ
        into out (times × output rows); the particular solution is added here. Only the
        coordinates `rows` if given, and the velocity outputs only with `velocities`."""
        coefs, part_out = self._selected(velocities, rows)
        n = self.n if rows is None else rows.size
        out = np.empty((t.size, coefs.shape[0]))
        with np.errstate(over="ignore", invalid="ignore"):
            fill(coefs, out)
            if self._forcing is not None:
                part = np.exp(self._sf * t)
                out += np.outer(part.real, part_out.real) - np.outer(part.imag, part_out.imag)
        vel = out[:, n:2 * n] if velocities else None
        return _truncate(t, out[:, :n], vel, out[:, -1], self.limit_m, self.method, self.avc, self.growth_rate)

    @property
    def n(self) -> int:
        return self._n

    def evaluate(self, t_s) -> SimulationResult:
        """The response at any times t_s [s] (t ≥ 0); stops where it diverges."""
        t = v.finite_array("t_s", t_s).ravel()

        def fill(coefs, out):
            for i in range(0, t.size, _BLOCK):
                E = np.exp(np.outer(t[i:i + _BLOCK], self._rate)).T
                out[i:i + E.shape[1]] = real_product(E, coefs)
        return self._result(t, fill)

    def evaluate_grid(self, dt_s: float, count: int, velocities: bool = True, rows=None) -> SimulationResult:
        """The response at 0, dt, …, (count − 1)·dt: one block of exponentials, then scaling;
        without `velocities` v_m_s is None (half the work).

        rows: only these coordinates (0-based) in y_m and v_m_s, the work of rows.size outputs (fewer
        output rows than `grid_width`: `grid_sums`, without E). It stops where the whole response
        diverges, as without rows: when `bound_m` proves that no coordinate leaves the beam's
        length, else from the whole grid."""
        dt = v.positive("dt_s", dt_s, high=1e5)
        velocities = v.flag("velocities", velocities)
        if rows is not None:
            rows = np.asarray(rows, dtype=int).ravel()
            if rows.size and (rows.min() < 0 or rows.max() >= self.n):
                raise v.ParameterError(f"rows = {rows.tolist()} must be coordinates 0 … {self.n - 1}")
            if not self.bound_m(dt * max(count - 1, 0)) * (1.0 + BOUND_MARGIN) <= self.limit_m:
                whole = self.evaluate_grid(dt, count, velocities)
                return replace(whole, y_m=whole.y_m[:, rows],
                               v_m_s=None if whole.v_m_s is None else whole.v_m_s[:, rows])
        t = dt * np.arange(count)
        if rows is not None and (2 if velocities else 1) * rows.size + 1 < grid_width(count):
            def fill(coefs, out):  # few rows: without E
                out[:] = grid_sums(self._rate, dt, count, coefs)
            return self._result(t, fill, velocities, rows)
        size = min(_BLOCK, count)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging loop: _truncate stops it
            E0, live = grid_exponentials(self._rate, dt, size)
            jump = np.exp(self._rate * t[1] * size if count > 1 else 0)

        def fill(coefs, out):
            scale = np.ones_like(self._rate)
            for i in range(0, count, size):
                nb = min(size, count - i)
                out[i:i + nb] = real_product(E0[:, :nb], coefs * scale, np.minimum(live, nb))
                scale = scale * jump
        return self._result(t, fill, velocities, rows)

    def bound_m(self, end_s: float) -> float:
        """An upper bound of every |y| on [0, end_s] [m] (inf if y or the force may not be finite), in
        O(N²): max over the coordinates of Σ_i |c_i| max|e^{λ_i t}| + |particular| max|e^{s t}|."""
        coefs, part_out = self._coefficients(False)
        end = max(float(end_s), 0.0)
        with np.errstate(over="ignore", invalid="ignore"):
            size = np.abs(coefs) @ np.exp(np.maximum(self._rate.real, 0.0) * end)
            if self._forcing is not None:
                size = size + np.abs(part_out) * math.exp(min(max(self._sf.real, 0.0) * end, 700.0))
        return float(np.max(size[:-1], initial=0.0)) if np.all(np.isfinite(size)) else math.inf

    def positions(self, rows=None):
        """t ↦ (y at the coordinates `rows` (all if None) [m], control force [N]) at one time t ≥ 0
        [s], the same closed form as `evaluate`: exponentials of the rates not yet below NEGLIGIBLE
        (the others are 0, as in `grid_exponentials`) and one real matrix-vector product with their
        columns (O(N²) per call at most; the matrix is made here, once; the rates are kept slowest
        decay first)."""
        coefs, part_out = self._selected(False, rows)
        rate = self._rate
        osc = rate.imag != 0
        decay, oscillating = -rate.real, np.concatenate([[0], np.cumsum(osc)])  # … among the first k rates
        real_part, imag_part = np.ascontiguousarray(coefs.real), np.ascontiguousarray(-coefs.imag[:, osc])
        sf, forced = self._sf, self._forcing is not None

        def at(t_s: float) -> tuple[np.ndarray, float]:
            t = float(t_s)
            live = rate.size if t <= 0 else int(np.searchsorted(decay, -_NEGLIGIBLE_LOG / t, side="right"))
            with np.errstate(over="ignore", invalid="ignore"):
                e = np.exp(rate[:live] * t)
                out = real_part[:, :live] @ e.real + imag_part[:, :oscillating[live]] @ e.imag[osc[:live]]
                if forced:
                    f = np.exp(sf * t)
                    out += part_out.real * f.real - part_out.imag * f.imag
            return out[:-1], float(out[-1])
        return at


SEGMENTS = 8  # `real_product`: at most this many time segments, each without the rates already 0
_PRUNE_ABOVE = 1.5e6  # … only for more (times × rates × outputs) (below, the bookkeeping costs more)
_PRUNE_SAVING = 0.8  # … and only if that leaves less than this fraction of the work


def real_product(E: np.ndarray, coef: np.ndarray, live: np.ndarray | None = None) -> np.ndarray:
    """Re(coef E)ᵀ (times × outputs) for E (rates × times), coef (outputs × rates) as one real
    product of views, Re and Im side by side: E.T's (contiguous, as `grid_exponentials` makes it,
    else copied) by conj(coef)'s.

    live: how many leading samples of each rate may be nonzero (`grid_exponentials`: a fast
    decaying rate's e^{λt} is 0 after a few samples), non-increasing (the rates slowest decay
    first). Each of up to SEGMENTS time segments then multiplies only the leading rates still
    live (the terms left out are exact zeros)."""
    k, nb = E.shape
    Et = E.T if E.T.flags.c_contiguous else np.ascontiguousarray(E.T)
    Ev, D = Et.view(float), np.conj(coef).view(float).T
    if live is None or nb * k * coef.shape[0] < _PRUNE_ABOVE:
        return Ev @ D
    ends = np.unique(np.concatenate([[nb], live[(np.arange(1, SEGMENTS) * k) // SEGMENTS]]))
    ends = ends[(ends > 0) & (ends <= nb)]
    starts = np.concatenate([[0], ends[:-1]])
    rows = [int(np.count_nonzero(live > t0)) for t0 in starts]
    if sum((t1 - t0) * r for t0, t1, r in zip(starts, ends, rows)) >= _PRUNE_SAVING * nb * k:
        return Ev @ D
    out = np.empty((nb, coef.shape[0]))
    for t0, t1, r in zip(starts, ends, rows):
        out[t0:t1] = Ev[t0:t1, :2 * r] @ D[:2 * r]
    return out


def grid_width(count: int) -> int:
    """B of `grid_exponentials`' tables: about √count."""
    return max(1, math.isqrt(max(count - 1, 0)) + 1)


def live_samples(rate: np.ndarray, dt: float, count: int) -> np.ndarray:
    """The first sample k < count of each rate with Re(rate)·(k·dt) < log NEGLIGIBLE (count if
    none): from the quotient, then corrected to the comparison's own rounding (it is monotone in k)."""
    re = rate.real
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        guess = np.where(re < 0, np.ceil(np.minimum(_NEGLIGIBLE_LOG / (re * dt), count)), count)
        k = np.maximum(guess, 0).astype(int)
        while True:
            down = (k > 0) & (re * (dt * (k - 1)) < _NEGLIGIBLE_LOG)
            up = (k < count) & ~(re * (dt * k) < _NEGLIGIBLE_LOG)
            if not (down.any() or up.any()):
                return k
            k += up.astype(int) - down


def _tables(rate: np.ndarray, dt: float, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(fine, coarse) = e^{rate·j·dt}, e^{rate·i·B·dt} for j < B = grid_width(count), i B < count."""
    width = grid_width(count)
    fine = np.exp(np.outer(rate, dt * np.arange(width)))
    return fine, np.exp(np.outer(rate, dt * width * np.arange(-(-count // width))))


def grid_exponentials(rate: np.ndarray, dt: float, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(E, live): E = e^{rate·k·dt} for k = 0 … count − 1, (K, count), from two tables of about
    √count columns, e^{rate·i·B·dt} · e^{rate·j·dt} (k = i B + j), a product instead of an
    exponential per entry (about 15× faster; the same accuracy as the exponentials, whose
    arguments carry |rate·t|·ε); below NEGLIGIBLE it is 0, in each row from sample live[i] on."""
    fine, coarse = _tables(rate, dt, count)
    Et = (coarse.T[:, None, :] * fine.T[None, :, :]).reshape(-1, rate.size)[:count]  # E.T, contiguous
    live = live_samples(rate, dt, count)
    Et[np.arange(count)[:, None] >= live] = 0.0
    return Et.T, live


def grid_sums(rate: np.ndarray, dt: float, count: int, coef: np.ndarray) -> np.ndarray:
    """Re(coef E)ᵀ (count × outputs) for E = `grid_exponentials`(rate, dt, count)[0] without E:
    with k = i B + j, Σ_r coef_r e^{rate_r k dt} = Σ_r (coef_r coarse[r, i]) fine[r, j], one product
    of (outputs·count/B × K) by (K × B), for few outputs. The tables and the coefficients times
    coarse are 0 below NEGLIGIBLE (of the largest), so no subnormal number enters the product;
    the terms E leaves out on top of these (products of the tables below NEGLIGIBLE) are kept."""
    fine, coarse = _tables(rate, dt, count)
    for table, step in ((fine, dt), (coarse, dt * fine.shape[1])):
        table[np.arange(table.shape[1]) >= live_samples(rate, step, table.shape[1])[:, None]] = 0.0
    scaled = flush_negligible(coef[:, None, :] * coarse.T)  # (outputs, count/B, K)
    return (scaled.reshape(-1, rate.size) @ fine).real.reshape(coef.shape[0], -1)[:, :count].T


def flush_negligible(a: np.ndarray) -> np.ndarray:
    """a with entries below NEGLIGIBLE of its largest set to 0 (subnormal products would slow every
    product with it tenfold)."""
    size = np.abs(a)
    return np.where(size < NEGLIGIBLE * size.max(initial=0.0), 0.0, a)


def closed_form_response(modes, damping, scenario, *, sensor, actuator, F, T, avc=True,
                         method=D.DEFAULT_METHOD, dt_s=D.DT_S) -> ClosedFormResponse:
    """Set up the closed-form response once; evaluate it at any times."""
    return ClosedFormResponse(modes, damping, scenario, sensor=sensor, actuator=actuator, F=F, T=T,
                              avc=avc, method=method, dt_s=dt_s)


def time_grid(duration_s: float, dt_s: float, n: int) -> np.ndarray:
    """0, dt, …, duration (validated so the result fits in memory)."""
    duration = v.real("duration_s", duration_s, low=D.DURATION_RANGE_S[0], high=D.DURATION_RANGE_S[1])
    dt = v.real("dt_s", dt_s, low=D.DT_RANGE_S[0], high=min(D.DT_RANGE_S[1], duration))
    steps = int(round(duration / dt))
    if (steps + 1) * n > MAX_SAMPLES:
        raise v.ParameterError(
            f"duration_s / dt_s = {steps + 1} samples × {n} coordinates is more than "
            f"{MAX_SAMPLES:.0e}; use a shorter duration or a larger dt_s")
    return dt * np.arange(steps + 1)


def stepping_cost_s(n: int, steps: int) -> float:
    """An estimate of newmark_stepping's run time on a quiet machine [s]: a dozen small
    numpy operations per step (O(N) each), then two (steps × N) × (N × N) products."""
    return steps * (30e-6 + 2e-9 * n + 4e-9 * n * n)


def newmark_stepping(modes, damping, scenario, *, sensor, actuator, F, T, avc=True,
                     duration_s=D.DURATION_S, dt_s=D.DT_S, force_limit_n=None) -> SimulationResult:
    """Newmark's average-acceleration method stepped, O(N) per step, in modal coordinates.

    Newmark (β = 1/4, γ = 1/2) is the trapezoidal rule of ż = A0 z + b u + f in the scaled
    modal coordinates z = [ω∘η, η̇], where A0 is 2×2 blocks: each step solves N 2×2
    systems, and the scalar force u enters through one vector. With force_limit_n the
    actuator force saturates at ±limit [N]: a step whose linear force would exceed it is
    taken again with the force held at the limit. Runs whose estimated time
    (`stepping_cost_s`) exceeds defaults.STEPPING_BUDGET_S are refused.
    """
    r, q, F, T = loop_inputs(modes, damping, sensor, actuator, F, T)
    v.instance("scenario", scenario, Scenario)
    avc = v.flag("avc", avc)
    t = time_grid(duration_s, dt_s, modes.n)
    n, h, w, V = modes.n, float(dt_s), modes.omega_rad_s, modes.shapes
    cost = stepping_cost_s(n, t.size)
    if cost > D.STEPPING_BUDGET_S:
        raise v.ParameterError(
            f"duration_s / dt_s = {t.size - 1} Newmark steps at N = {n} would take about "
            f"{cost:.0f} s (allowed: {D.STEPPING_BUDGET_S:g} s); use a larger dt_s, a shorter "
            "duration or a smaller N")
    limit = None if force_limit_n is None else v.real(
        "force_limit_n", force_limit_n, low=D.FORCE_LIMIT_RANGE_N[0], high=D.FORCE_LIMIT_RANGE_N[1])
    _, k = feedback_vectors(modes, r, q, F, T) if avc else (None, np.zeros(2 * n))
    kx, kv = k[:n], k[n:]
    hw, hs = h * w / 2.0, h * modal_decay(w, damping)  # I − h/2 A0 = [[1, −hw], [hw, 1 + hs]]
    det = 1.0 + hs + hw * hw
    bq = V[q] * (h / 2.0)  # h/2 · b (the velocity half; the other half is 0)
    cx, cv = hw * bq / det, bq / det  # z1's response to u1 = 1
    gain = 1.0 - (kx @ cx + kv @ cv)
    fq, p_time = V.T @ scenario.force_vector(modes) * (h / 2.0), scenario.force_at(t)
    z0 = initial_state(modes, scenario)
    x, vel = z0[:n].copy(), z0[n:].copy()
    sat = (lambda u: u) if limit is None else (lambda u: min(max(u, -limit), limit))
    u = sat(float(kx @ x + kv @ vel))
    X, W, U = np.full((t.size, n), np.nan), np.full((t.size, n), np.nan), np.full(t.size, np.nan)
    X[0], W[0], U[0] = x, vel, u
    # |y| ≥ |η| / √λ_max(M) / √N (Vᵀ M V = I): past 10 beam lengths it has surely diverged
    stop = 10.0 * modes.model.beam.length_m * np.sqrt(n * np.linalg.eigvalsh(modes.model.M)[-1])
    with np.errstate(over="ignore", invalid="ignore"):
        for i in range(1, t.size):
            rx = x + hw * vel
            rv = (1.0 - hs) * vel - hw * x + bq * u + fq * (p_time[i - 1] + p_time[i])
            x, vel = ((1.0 + hs) * rx + hw * rv) / det, (rv - hw * rx) / det
            u_lin = (kx @ x + kv @ vel) / gain
            u = sat(u_lin)
            x, vel = x + cx * u, vel + cv * u
            X[i], W[i], U[i] = x, vel, u
            if not np.abs(x / w).max() <= stop:  # diverged (or NaN): _truncate says where
                break
        Y, Vel = (X / w) @ V.T, W @ V.T
    return _truncate(t, Y, Vel, U, modes.model.beam.length_m, "newmark", avc, None)


def simulate(modes, damping, scenario, *, sensor, actuator, F, T, avc=True,
             duration_s=D.DURATION_S, dt_s=D.DT_S, method=D.DEFAULT_METHOD,
             force_limit_n=None) -> SimulationResult:
    """Every coordinate's response on 0, dt, …, duration (closed form unless saturating)."""
    loop = dict(sensor=sensor, actuator=actuator, F=F, T=T, avc=v.flag("avc", avc))
    v.instance("scenario", scenario, Scenario)
    method = v.choice("method", method, METHODS)
    if force_limit_n is not None:
        if method != "newmark":
            raise v.ParameterError("force_limit_n needs method = 'newmark': a saturating "
                                   "actuator makes the loop nonlinear, with no exact solution")
        return newmark_stepping(modes, damping, scenario, **loop, duration_s=duration_s, dt_s=dt_s,
                                force_limit_n=force_limit_n)
    v.modal(modes)
    t = time_grid(duration_s, dt_s, modes.n)
    resp = ClosedFormResponse(modes, damping, scenario, **loop, method=method, dt_s=dt_s)
    return resp.evaluate_grid(dt_s, t.size)
