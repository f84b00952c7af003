"""The structured closed-loop eigensolver against LAPACK on the dense matrix, and its fallback.

References: scipy.linalg.eig of A0 + b kᵀ written out here from the definitions (block
[[0, ω], [−ω, −2σ]] per mode, b = [0; v_q], k = −[F v_r/ω; T v_r]), and for the N = 200 design a
Newton refinement of the secular equation in extended precision (np.clongdouble).
"""
import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from beamavc_core import (
    Rayleigh,
    build_model,
    closed_loop,
    design_pd,
    modal_analysis,
    secular,
    stability,
    state,
)
from beamavc_core.damping import modal_decay
from beamavc_core.design import solve_gains

POLE_RTOL = 1e-10


def dense(omega, sigma, v_r, v_q, F, T):
    n = omega.size
    A = np.zeros((2 * n, 2 * n))
    i = np.arange(n)
    A[i, n + i], A[n + i, i], A[n + i, n + i] = omega, -omega, -2.0 * sigma
    b = np.concatenate([np.zeros(n), v_q])
    k = -np.concatenate([F * v_r / omega, T * v_r])
    return A + np.outer(b, k)


def matched(lam, ref):
    """lam reordered to match ref one-to-one (least total |Δ|)."""
    cost = np.abs(lam[:, None] - ref[None, :])
    i, j = linear_sum_assignment(cost)
    out = np.empty_like(ref)
    out[j] = lam[i]
    return out


def check_against_lapack(omega, sigma, v_r, v_q, F, T):
    """The structured result (must not fall back) agrees with LAPACK; returns λ."""
    lam, X, why = secular.loop_spectrum(omega, sigma, v_r, v_q, F, T)
    assert why is None, why
    A = dense(omega, sigma, v_r, v_q, F, T)
    ref = sla.eigvals(A)
    got = matched(lam, ref)
    # LAPACK's own error is about eps ‖A‖ per pole; that floor only matters for the smallest
    # poles of large, stiff models
    floor = 64 * np.finfo(float).eps * np.linalg.norm(A, 2)
    assert np.all(np.abs(got - ref) <= POLE_RTOL * np.abs(ref) + floor), np.max(np.abs(got - ref) / np.abs(ref))
    resid = np.linalg.norm(A @ X - X * lam, axis=0) / (np.linalg.norm(A, 2) * np.linalg.norm(X, axis=0))
    assert resid.max() < 1e-11
    np.testing.assert_allclose(np.linalg.norm(X, axis=0), 1.0, rtol=1e-12)
    upper = lam.imag > 0
    assert np.sum(upper) == np.sum(lam.imag < 0)  # exact conjugate pairs
    np.testing.assert_array_equal(np.sort_complex(lam[upper].conj()), np.sort_complex(lam[lam.imag < 0]))
    return lam


def beam(n, damped):
    md = modal_analysis(build_model(n=n))
    return md, md.omega_rad_s, modal_decay(md.omega_rad_s, Rayleigh() if damped else None)


@pytest.mark.parametrize("n", [1, 2, 5, 10, 30, 60, 120, 200])
@pytest.mark.parametrize("damped", [False, True])
def test_random_loops_match_lapack(n, damped):
    md, w, sigma = beam(n, damped)
    rng = np.random.default_rng(n + 1000 * damped)
    cases = 6 if n <= 60 else 2
    for k in range(cases):
        r = int(rng.integers(n))
        q = r if k % 2 == 0 else int(rng.integers(n))  # collocated and non-collocated
        F = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-1, 4))
        T = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-2, 2))
        check_against_lapack(w, sigma, md.shapes[r], md.shapes[q], F, T)


@pytest.mark.parametrize("n", [5, 30, 200])
def test_design_pole_is_more_accurate_than_lapack(n):
    """The designed pole against an extended-precision Newton refinement of 1 + (F+Ts)H(s) = 0."""
    md, w, sigma = beam(n, False)
    des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
    res = md.shapes[n - 1] * md.shapes[0]
    lam = check_against_lapack(w, sigma, md.shapes[n - 1], md.shapes[0], des.F, des.T)
    target = complex(-5.0, w[0])
    got = lam[np.argmin(np.abs(lam - target))]
    ld = np.clongdouble
    s = ld(got)
    for _ in range(4):
        P = s * s + (w.astype(ld)) ** 2
        f = 1 + (ld(des.F) + ld(des.T) * s) * np.sum(res.astype(ld) / P)
        df = (ld(des.T) * np.sum(res.astype(ld) / P)
              - (ld(des.F) + ld(des.T) * s) * np.sum(res.astype(ld) * 2 * s / P ** 2))
        s = s - f / df
    assert abs(got - complex(s)) <= 1e-14 * abs(s)
    assert abs(got - target) <= 1e-9 * abs(target)  # the design put it there


def test_zero_gain_gives_the_open_loop_roots():
    md, w, sigma = beam(10, True)
    lam, _, why = secular.loop_spectrum(w, sigma, md.shapes[9], md.shapes[0], 0.0, 0.0)
    assert why is None
    a, b = secular.open_loop_roots(w, sigma)
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.concatenate([a, b])), rtol=1e-15)


def test_zero_residues_keep_their_open_loop_poles():
    """v_r2 = 0 (sensor at a node of mode 2) and v_q4 = 0 (actuator at a node of mode 4)."""
    md, w, sigma = beam(8, True)
    v_r, v_q = md.shapes[7].copy(), md.shapes[3].copy()
    v_r[2], v_q[4] = 0.0, 0.0
    lam = check_against_lapack(w, sigma, v_r, v_q, 3e3, 5.0)
    a, _ = secular.open_loop_roots(w, sigma)
    for mode in (2, 4):
        assert np.min(np.abs(lam - a[mode])) <= 1e-14 * abs(a[mode])


@pytest.mark.parametrize("n,T", [(1, 50.0), (2, 80.0), (5, 400.0), (60, 400.0), (200, 2000.0)])
def test_gains_that_make_poles_real(n, T):
    """A large collocated velocity gain overdamps the first mode: two real poles from a pair."""
    md, w, sigma = beam(n, False)
    lam = check_against_lapack(w, sigma, md.shapes[n - 1], md.shapes[n - 1], 0.0, T)
    real = lam[lam.imag == 0]
    assert real.size >= 2 and np.all(real < 0)


@pytest.mark.parametrize("gap", [1e-4, 1e-7, 1e-10])
def test_near_repeated_poles(gap):
    """Modes 1 and 2 (and 4, 5) `gap` apart in relative frequency."""
    md, w, _ = beam(6, True)
    close = w.copy()
    close[1], close[4] = close[0] * (1 + gap), close[3] * (1 - gap)
    sigma = modal_decay(close, Rayleigh())
    for r, q in [(5, 0), (5, 5), (2, 4)]:
        check_against_lapack(close, sigma, md.shapes[r], md.shapes[q], 20.0, 0.5)


@pytest.mark.parametrize("F,T", [(1e5, 1e3), (-1e5, -30.0), (5e6, -2e3)])
def test_large_non_collocated_gains(F, T):
    md, w, sigma = beam(20, True)
    *_, why = secular.loop_spectrum(w, sigma, md.shapes[19], md.shapes[2], F, T)
    if why is None:
        check_against_lapack(w, sigma, md.shapes[19], md.shapes[2], F, T)
    else:  # then the fallback must still give LAPACK's answer
        eig = state.structured_eigensystem(md, Rayleigh(), 19, 2, F, T)
        np.testing.assert_allclose(np.sort_complex(eig.lam),
                                   np.sort_complex(sla.eigvals(dense(w, sigma, md.shapes[19], md.shapes[2], F, T))))


def test_fallback_is_counted_and_exact(monkeypatch, damping):
    n = secular.DENSE_BELOW_N
    md = modal_analysis(build_model(n=n))
    before = secular.FALLBACKS
    monkeypatch.setattr(secular, "VECTOR_TOL", 0.0)  # every eigenvector check fails
    eig = state.structured_eigensystem(md, damping, n - 1, 0, 66.8, 20.7)
    assert secular.FALLBACKS == before + 1
    ref = sla.eig(state.closed_loop_matrix(md, damping, n - 1, 0, 66.8, 20.7))
    np.testing.assert_array_equal(eig.lam, ref[0])
    monkeypatch.setattr(secular, "VECTOR_TOL", 1.0)
    for dense, small in ((True, False), (False, True)):  # forced dense, or below the cutover: no attempt, no count
        monkeypatch.setattr(state, "DENSE", dense)
        monkeypatch.setattr(secular, "DENSE_BELOW_N", n + small)
        got = state.structured_eigensystem(md, damping, n - 1, 0, 66.8, 20.7)
        np.testing.assert_array_equal(got.lam, ref[0])
    assert secular.FALLBACKS == before + 1


def test_closed_loop_on_the_structured_solver_agrees_with_dense(monkeypatch, damping):
    """Everything downstream (mode labels, decay rates) is unchanged by the solver."""
    n = secular.DENSE_BELOW_N + 10
    md = modal_analysis(build_model(n=n))
    des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
    state.loop_eigensystem.cache_clear()
    before = secular.FALLBACKS
    fast = closed_loop(md, damping, sensor=n - 1, actuator=0, F=des.F, T=des.T)
    assert secular.FALLBACKS == before  # the structured result, not LAPACK's
    state.loop_eigensystem.cache_clear()
    monkeypatch.setattr(state, "DENSE", True)
    slow = closed_loop(md, damping, sensor=n - 1, actuator=0, F=des.F, T=des.T)
    state.loop_eigensystem.cache_clear()
    np.testing.assert_allclose(fast.damped.mode_poles, slow.damped.mode_poles, rtol=1e-10)
    np.testing.assert_allclose(fast.undamped.mode_poles, slow.undamped.mode_poles, rtol=1e-10)
    assert fast.worse_modes == slow.worse_modes and fast.stable == slow.stable


def crowded(a, b):
    """Real open-loop roots closer to another root than 1e-5 of their size."""
    roots = np.concatenate([a, b])
    gap = np.abs(roots[:, None] - roots[None, :])
    np.fill_diagonal(gap, np.inf)
    return (roots.imag == 0) & (gap.min(axis=1) < 1e-5 * np.abs(roots))


@pytest.mark.parametrize("n", [100, 150, 200])
def test_crowded_overdamped_roots_are_solved_without_fallback(n):
    """Rayleigh damping: the slow roots of the overdamped modes crowd towards s = −1/β (dozens
    within 1e-5 relative of a neighbour at N = 100–200). Seeded loops — collocated, the tip/root
    design, and large non-collocated gains that pair neighbouring slow poles into complex roots —
    agree with LAPACK, and none falls back."""
    md, w, sigma = beam(n, True)
    a, b = secular.open_loop_roots(w, sigma)
    assert crowded(a, b).sum() >= 30
    assert np.all(np.abs(a[crowded(a, b)[:n]] + 1.0 / Rayleigh().beta_s) < 0.02 / Rayleigh().beta_s)
    des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
    rng = np.random.default_rng(n)
    loops = [(n - 1, 0, des.F, des.T), (n - 1, n - 1, 3e4, 40.0)]
    loops += [(int(rng.integers(n)), int(rng.integers(n)), float(rng.choice([-1, 1]) * 10 ** rng.uniform(2, 6)),
               float(rng.choice([-1, 1]) * 10 ** rng.uniform(0, 3))) for _ in range(3)]
    before = secular.FALLBACKS
    for r, q, F, T in loops:
        lam = check_against_lapack(w, sigma, md.shapes[r], md.shapes[q], F, T)
        eig = state.structured_eigensystem(md, Rayleigh(), r, q, F, T)
        np.testing.assert_array_equal(eig.lam, lam)
    assert secular.FALLBACKS == before


def test_a_root_frozen_early_is_polished_not_sent_to_lapack():
    """A random large non-collocated loop (N = 5) whose lightly moving root froze with a secular
    residual of 3e-12 (above RESIDUAL_TOL): one more Aberth step, no fallback."""
    md, w, sigma = beam(5, False)
    check_against_lapack(w, sigma, md.shapes[3], md.shapes[4], -190738.15872449562, -80.51514244999298)


def test_modes_that_barely_move_take_plain_newton_steps(monkeypatch):
    """All residues but mode 1's scaled by 1e-3: mode 1's pair moves far (to real poles), the
    others barely. The result agrees with LAPACK, and after the first sweep the iterates of the
    barely moving modes went on without the repulsion sums (Aberth's O(N) extra per iterate)."""
    md, w, sigma = beam(60, False)
    v_r, v_q = md.shapes[59].copy(), md.shapes[59].copy()
    v_q[1:] *= 1e-3
    rows = dict(newton=0, repulsion=0)
    for name in rows:
        inner = getattr(secular, f"_{name}")

        def counted(z, *args, name=name, inner=inner):
            rows[name] += z.size
            return inner(z, *args)
        monkeypatch.setattr(secular, f"_{name}", counted)
    lam = check_against_lapack(w, sigma, v_r, v_q, 0.0, 60.0)
    a, _ = secular.open_loop_roots(w, sigma)
    assert np.min(np.abs(lam - a[0])) > 0.5 * abs(a[0])  # mode 1 moved far
    assert np.all(np.min(np.abs(lam[:, None] - a[1:]), axis=0) < 1e-3 * np.abs(a[1:]))  # the others barely
    assert rows["repulsion"] - 60 < 0.1 * (rows["newton"] - 60)  # sweeps after the first


def test_an_exactly_repeated_mode_fails_the_checks_and_falls_back_counted():
    """Modes 1 and 2 at the same frequency: the loop keeps one copy of the double pole, which
    the secular factor of the home mode cannot resolve; the checks refuse the result and LAPACK
    answers, counted once."""
    md = modal_analysis(build_model(n=secular.DENSE_BELOW_N))
    w = md.omega_rad_s.copy()
    w[1] = w[0]
    twin = dataclasses.replace(md, omega_rad_s=w)
    n = twin.n
    *_, why = secular.loop_spectrum(w, w * 0.0, md.shapes[n - 1], md.shapes[0], 66.8, 20.7)
    assert why is not None
    before = secular.FALLBACKS
    eig = state.structured_eigensystem(twin, None, n - 1, 0, 66.8, 20.7)
    assert secular.FALLBACKS == before + 1
    ref = sla.eig(dense(w, w * 0.0, md.shapes[n - 1], md.shapes[0], 66.8, 20.7))[0]
    np.testing.assert_allclose(np.sort_complex(eig.lam), np.sort_complex(ref), rtol=1e-9, atol=1e-9)
    assert np.min(np.abs(eig.lam - 1j * w[0])) < 1e-6 * w[0]  # one copy of the double pole stays


@pytest.mark.parametrize("n", [3, 40])
def test_distinct_finds_a_root_found_twice(n):
    """`_distinct` (sorted moduli) against the all-pairs distances, on roots with a conjugate
    pair near the axis, a duplicate within and one outside DISTINCT_TOL."""
    rng = np.random.default_rng(n)
    up = rng.normal(size=n) + 1j * rng.uniform(1, 2, size=n)
    lam = np.concatenate([up, [-1.0, -2.0]])
    full = lambda lam: np.concatenate([lam, np.conj(lam[:n])])
    assert secular._distinct(lam, full(lam))
    for moved, partner in [(1, 0), (n + 1, n)]:  # a complex root next to root 0, the real −2 next to −1
        for gap, verdict in [(0.5e-11, False), (2e-11, True)]:
            twin = lam.copy()
            twin[moved] = lam[partner] * (1 + gap)
            assert secular._distinct(twin, full(twin)) is verdict
    near_axis = lam.copy()
    near_axis[0] = 3.0 + 1e-12j  # its conjugate is 2e-12 away
    assert not secular._distinct(near_axis, full(near_axis))
    assert not secular._distinct(lam, np.concatenate([full(lam), [np.nan]]))


def test_batched_aberth_and_its_checks_against_lapack():
    """aberth_rows from the open-loop roots (some held fixed where their mode has no residue)
    gives LAPACK's poles of the dense matrix, and roots_checked accepts them and refuses a set
    with one root moved, one found twice or a conjugate lost."""
    md = modal_analysis(build_model(n=12))
    w, sig = md.omega_rad_s, modal_decay(md.omega_rad_s, Rayleigh())
    a, b = secular.open_loop_roots(w, sig)
    rng = np.random.default_rng(3)
    pairs = [(11, 0, 30.0, 2.0), (5, 5, 800.0, 40.0), (2, 9, -50.0, 1.0)]
    res = np.array([md.shapes[r] * md.shapes[q] for r, q, _, _ in pairs])
    res[0, 4] = 0.0  # mode 5 keeps its open-loop roots exactly: held fixed
    F, T = np.array([p[2] for p in pairs]), np.array([p[3] for p in pairs])
    z = np.concatenate([a, b]) * (1.0 + 1e-3 * (rng.standard_normal((3, 24)) + 1j * rng.standard_normal((3, 24))))
    live = np.ones(z.shape, dtype=bool)
    z[0, [4, 16]] = a[4], b[4]
    live[0, [4, 16]] = False
    lam = secular.aberth_rows(z, a, b, res, F, T, live)
    assert lam[0, 4] == a[4] and lam[0, 16] == b[4]
    for k, (r, q, f, t) in enumerate(pairs):
        v_r, v_q = md.shapes[r].copy(), md.shapes[q].copy()
        if k == 0:
            v_r[4] = 0.0
        ref = sla.eigvals(dense(w, sig, v_r, v_q, f, t))
        i, j = linear_sum_assignment(np.abs(lam[k][:, None] - ref[None, :]))
        assert np.abs(lam[k][i] - ref[j]).max() <= POLE_RTOL * np.abs(ref).max()
    assert secular.roots_checked(lam, a, b, w, sig, res, F, T).all()
    moved, twice, lost = lam.copy(), lam.copy(), lam.copy()
    moved[0, 3] *= 1 + 1e-6
    twice[1, 1] = twice[1, 2]
    upper = np.nonzero(lost[2].imag > 0)[0][0]
    lost[2, upper] = lost[2, upper].real
    for bad in (moved, twice, lost):
        assert secular.roots_checked(bad, a, b, w, sig, res, F, T).sum() == 2


def test_roots_outside_the_crowd_give_lapacks_abscissa(monkeypatch):
    """Loops whose local roots do not settle but whose crowd of slow roots is counted (Rouché, or
    1 + RH's winding number; N = 100, mode 2's designs near the clamp) get their abscissa from
    the roots outside the circle alone: it equals the rightmost of LAPACK's poles and of the
    single-loop solver's; the check refuses a set with one root moved, one found twice or one
    inside the circle."""
    md = modal_analysis(build_model(n=100))
    w, sig = md.omega_rad_s, modal_decay(md.omega_rad_s, Rayleigh())
    V = md.shapes
    mu = complex(-20.0, w[1])
    H = (V / (mu * mu + 2.0 * sig * mu + w ** 2)) @ V.T
    F, T = (x.real for x in solve_gains(H, mu))
    r, q = np.repeat(np.arange(10), 50), np.tile(np.arange(0, 100, 2), 10)
    plan = secular.AbscissaPlan(w, sig)
    seen = []
    outside = secular.AbscissaPlan._outside

    def spy(self, settled, roots, res, F, T):
        lam, fine = outside(self, settled, roots, res, F, T)
        seen.append((res, F, T, lam, fine))
        return lam, fine

    monkeypatch.setattr(secular.AbscissaPlan, "_outside", spy)
    sa, st, ok = plan.abscissa(V[r] * V[q], F[r, q], T[r, q], complete=False)
    assert len(seen) == 1 and seen[0][4].sum() >= 5
    res, Fo, To, lam, fine = seen[0]
    rows = [np.nonzero(np.all(V[r] * V[q] == x, axis=1))[0][0] for x in res[fine][:20]]
    assert ok[rows].all()
    centre, radius, s, invP = plan.circle
    RH = (F[r[rows], q[rows]][:, None] + T[r[rows], q[rows]][:, None] * s) * ((V[r] * V[q])[rows] @ invP.T)
    assert np.abs(RH).max(axis=1).max() > secular.ROUCHE_MAX  # counted by the winding number, not Rouché
    for i in rows:
        ref = sla.eigvals(dense(w, sig, V[r[i]], V[q[i]], F[r[i], q[i]], T[r[i], q[i]]))
        # LAPACK's poles are good to rounding of the largest (|λ| ~ 3e8 here: ~1e-8 absolute)
        assert sa[i] == pytest.approx(ref.real.max(), abs=100 * np.finfo(float).eps * np.abs(ref).max())
        assert st[i] == (not stability.growing(ref).any())
        eig = state.structured_eigensystem(md, Rayleigh(), r[i], q[i], F[r[i], q[i]], T[r[i], q[i]])
        assert sa[i] == pytest.approx(eig.lam.real.max(), rel=1e-12)  # the checked single-loop solver
    lam0, res0, Fo, To = lam[fine][:1], res[fine][:1], Fo[fine], To[fine]
    live = np.ones(lam0.shape, dtype=bool) & ~plan.inside_cols
    assert plan._outside_checked(lam0, live, res0, Fo[:1], To[:1]).all()
    moved, twice, inside = lam0.copy(), lam0.copy(), lam0.copy()
    col = np.nonzero(~plan.inside_cols)[0]
    moved[0, col[0]] *= 1 + 1e-6
    twice[0, col[0]] = twice[0, col[1]]
    inside[0, col[0]] = plan.circle[0]
    for bad in (moved, twice, inside):
        assert not plan._outside_checked(bad, live, res0, Fo[:1], To[:1]).any()
