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
    placement_map,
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


def counting(newton, calls):
    """`newton` (secular._newton) that appends the number of iterates of each call to calls."""
    return lambda z, *args, **kw: calls.append(z.size) or newton(z, *args, **kw)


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


def refined(s, w, res, F, T, sigma=None, steps=4):
    """Newton on 1 + (F + T s) Σ res / ((s − a)(s − b)) = 0 from the roots s (M,), in extended
    precision; a, b = −σ ± √(σ² − ω²) there too (the slower real root as ω²/b: no cancellation
    next to the crowd of slow roots); σ = 0 unless given."""
    ld = np.clongdouble
    sigma = np.zeros_like(w) if sigma is None else sigma
    s, w2, sg, res, F, T = s.astype(ld), w.astype(ld) ** 2, sigma.astype(ld), res.astype(ld), ld(F), ld(T)
    root = np.sqrt((sg * sg - w2).astype(ld))
    b = -sg - root
    a = np.where(root.imag == 0, w2 / b, -sg + root)
    for _ in range(steps):
        P = (s[:, None] - a) * (s[:, None] - b)
        H, dH = (res / P).sum(axis=1), -(res * (2 * s[:, None] - a - b) / P ** 2).sum(axis=1)
        s = s - (1 + (F + T * s) * H) / (T * H + (F + T * s) * dH)
    return s.astype(complex)


@pytest.mark.parametrize("n", [5, 30, 200])
def test_design_pole_is_more_accurate_than_lapack(n):
    """The designed pole against an extended-precision Newton refinement of 1 + (F+Ts)H(s) = 0."""
    md, w, sigma = beam(n, False)
    des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
    res = md.shapes[n - 1] * md.shapes[0]
    lam = check_against_lapack(w, sigma, md.shapes[n - 1], md.shapes[0], des.F, des.T)
    target = complex(-5.0, w[0])
    got = lam[np.argmin(np.abs(lam - target))]
    s = refined(np.array([got]), w, res, des.F, des.T)[0]
    assert abs(got - s) <= 1e-14 * abs(s)
    assert abs(got - target) <= 1e-9 * abs(target)  # the design put it there


def test_zero_gain_gives_the_open_loop_roots():
    md, w, sigma = beam(10, True)
    lam, _, why = secular.loop_spectrum(w, sigma, md.shapes[9], md.shapes[0], 0.0, 0.0)
    assert why is None
    a, b = secular.open_loop_roots(w, sigma)
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.concatenate([a, b])), rtol=1e-15)


@pytest.mark.parametrize("damped", [False, True])
def test_open_loop_roots_solve_their_quadratics(damped):
    """Each root of s² + 2σs + ω², evaluated in extended precision, to a few eps of its terms'
    size — the slow roots of strongly overdamped modes (σ/ω up to 130 at N = 200) too."""
    _, w, sigma = beam(200, damped)
    a, b = secular.open_loop_roots(w, sigma)
    ld = np.clongdouble
    for s in (a, b):
        x = s.astype(ld)
        P = x * x + 2 * sigma.astype(ld) * x + (w.astype(ld)) ** 2
        size = np.abs(x) ** 2 + 2 * sigma * np.abs(x) + w ** 2
        assert np.all(np.abs(P).astype(float) <= 4 * np.finfo(float).eps * size)
    assert np.all(a.imag >= 0) and np.all(np.abs(a) <= np.abs(b))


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
    others barely. The result agrees with LAPACK, and from the open-loop roots (START_CAP = 0)
    after the first sweep the iterates of the barely moving modes went on without the repulsion
    sums (Aberth's O(N) extra per iterate); from their first-order starts fewer Newton rows yet."""
    md, w, sigma = beam(60, False)
    v_r, v_q = md.shapes[59].copy(), md.shapes[59].copy()
    v_q[1:] *= 1e-3
    newton_rows = {}
    for cap in (0.0, secular.START_CAP):
        monkeypatch.setattr(secular, "START_CAP", cap)
        rows = dict(newton=0, repulsion=0)
        for name in rows:
            inner = getattr(secular, f"_{name}")

            def counted(z, *args, name=name, inner=inner, rows=rows):
                rows[name] += z.size
                return inner(z, *args)
            monkeypatch.setattr(secular, f"_{name}", counted)
        lam = check_against_lapack(w, sigma, v_r, v_q, 0.0, 60.0)
        monkeypatch.undo()
        a, _ = secular.open_loop_roots(w, sigma)
        assert np.min(np.abs(lam - a[0])) > 0.5 * abs(a[0])  # mode 1 moved far
        assert np.all(np.min(np.abs(lam[:, None] - a[1:]), axis=0) < 1e-3 * np.abs(a[1:]))  # the others barely
        if cap == 0.0:
            assert rows["repulsion"] - 60 < 0.1 * (rows["newton"] - 60)  # sweeps after the first
        newton_rows[cap] = rows["newton"]
    assert newton_rows[secular.START_CAP] < newton_rows[0.0]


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


def test_traces_agree_per_loop():
    """`_traces_agree` on several loops at once: LAPACK's poles of each dense matrix pass, a row
    with one pole moved by 1e-8 relative fails alone, and so does a row paired with another
    loop's gains."""
    md, w, sigma = beam(8, True)
    loops = [(7, 0, 30.0, 2.0), (3, 3, 800.0, 40.0), (2, 6, -50.0, 1.0)]
    res = np.array([md.shapes[r] * md.shapes[q] for r, q, _, _ in loops])
    F, T = np.array([lp[2] for lp in loops]), np.array([lp[3] for lp in loops])
    lam = np.array([sla.eigvals(dense(w, sigma, md.shapes[r], md.shapes[q], f, t)) for r, q, f, t in loops])
    assert secular._traces_agree(lam, w, sigma, res, F, T).all()
    moved = lam.copy()
    moved[1, 0] *= 1 + 1e-8
    np.testing.assert_array_equal(secular._traces_agree(moved, w, sigma, res, F, T), [True, False, True])
    swapped = lam[[0, 2, 1]]
    np.testing.assert_array_equal(secular._traces_agree(swapped, w, sigma, res, F, T), [True, False, False])


@pytest.mark.parametrize("n,damped", [(5, False), (30, True), (120, False), (200, True)])
def test_vector_residual_bound_holds(n, damped):
    """`eigenvectors`' O(1) bound on ‖A_cl x − λx‖ / (‖A_cl‖ ‖x‖) is at least the residual of the
    returned unit vectors against the dense matrix (in extended precision) — at the roots
    (collocated, non-collocated, large gains, a sensor on a node of one mode) and at points 1e-6
    off them, where both grow."""
    md, w, sigma = beam(n, damped)
    rng = np.random.default_rng(7 * n + damped)
    loops = [(n - 1, 0, 66.8, 20.7), (n // 2, n // 2, 3e4, 40.0),
             (int(rng.integers(n)), int(rng.integers(n)), 1e5, -30.0)]
    for k, (r, q, F, T) in enumerate(loops):
        v_r, v_q = md.shapes[r].copy(), md.shapes[q].copy()
        if k == 0 and n > 2:
            v_r[1] = 0.0  # mode 2 unobserved: its roots need scaling A or keep e_h
        lam, _, why = secular.loop_spectrum(w, sigma, v_r, v_q, F, T)
        assert why is None, why
        A = dense(w, sigma, v_r, v_q, F, T)
        norm_a = (np.sqrt(2.0 * w ** 2 + 4.0 * sigma ** 2).max()
                  + np.linalg.norm(v_q) * np.hypot(np.linalg.norm(F * v_r / w), np.linalg.norm(T * v_r)))
        a, b = secular.open_loop_roots(w, sigma)
        for at, small in ((lam, True), (lam * (1 + 1e-6), False)):
            X, bound, _ = secular.eigenvectors(at, w, sigma, v_r, v_q, F, T, a, b)
            np.testing.assert_allclose(np.linalg.norm(X, axis=0), 1.0, rtol=1e-12)
            ld = np.clongdouble  # the residual of the stored vectors, not of its own rounding
            resid = np.abs(A.astype(np.longdouble) @ X.astype(ld) - X.astype(ld) * at.astype(ld))
            resid = np.sqrt(np.sum(resid ** 2, axis=0)).astype(float) / norm_a
            assert np.all(resid <= bound)
            assert bool(bound.max() <= secular.VECTOR_TOL) is small


def test_first_order_starts_are_one_halley_step_and_save_a_sweep(monkeypatch):
    """`_first_order` at the open-loop roots is a Halley step of `_terms`' factor g_h there: where
    Newton's step g_h / g_h' (from `_terms`) leaves an error of second order against LAPACK's
    poles, it leaves one of third order for the fast real roots of overdamped modes (Rayleigh,
    N = 200), and less where the other modes' moves dominate (undamped, every mode moving ~0.3 of
    its gap). From it the tip/root design (N = 200, undamped) takes fewer sweeps than from the
    open-loop roots, with the same poles."""
    for damped in (True, False):
        md, w, sigma = beam(200, damped)
        des = design_pd(md, sensor=199, actuator=0, mode=0, sigma_per_s=5.0)
        res = md.shapes[199] * md.shapes[0]
        a, b = secular.open_loop_roots(w, sigma)
        fast = b.imag == 0 if damped else np.ones(200, dtype=bool)  # the fast real roots, or all
        p, mode = (b[fast].real if damped else a), np.arange(200)[fast]
        kind, terms = ("real_terms", secular._terms_real) if damped else ("terms", secular._terms)
        delta = secular._first_order(p, mode, a, b, res, des.F, des.T, secular._work(kind, p.size, 200))
        home, Ph, dPh, S, dS, *_ = terms(p, a, b, res, secular._work(kind, p.size, 200))
        assert np.all(home == mode)
        R = des.F + des.T * p
        g = Ph + R * (res[mode] + Ph * S)
        dg = dPh + des.T * (res[mode] + Ph * S) + R * (dPh * S + Ph * dS)
        newton = -g / dg
        poles = sla.eigvals(dense(w, sigma, md.shapes[199], md.shapes[0], des.F, des.T))
        target = poles[np.argmin(np.abs(p[:, None] + newton[:, None] - poles[None, :]), axis=1)]
        moved = np.abs(newton) > 1e-9 * np.abs(p)  # the roots that move beyond rounding
        e_newton, e_halley = np.abs(p + newton - target)[moved], np.abs(p + delta - target)[moved]
        assert moved.sum() >= 150
        if damped:  # the fast real roots: Halley's error ~2e-4 of Newton's (median); ties at rounding
            assert np.median(e_halley / e_newton) < 1e-2
            assert np.all(e_halley <= e_newton + 1e-14 * np.abs(target[moved]))
        else:  # every mode moves ~0.3 of its gap: the other modes' moves, not g_h's curvature, remain
            assert np.max(e_halley / e_newton) < 0.5  # 0.18 median, 0.31 at most
    md, w, sigma = beam(200, False)
    des = design_pd(md, sensor=199, actuator=0, mode=0, sigma_per_s=5.0)
    v_r, v_q = md.shapes[199], md.shapes[0]
    sweeps = {}
    for cap in (0.0, secular.START_CAP):
        monkeypatch.setattr(secular, "START_CAP", cap)
        calls = []
        inner = secular._newton
        monkeypatch.setattr(secular, "_newton", counting(inner, calls))
        check_against_lapack(w, sigma, v_r, v_q, des.F, des.T)
        monkeypatch.setattr(secular, "_newton", inner)
        sweeps[cap] = len(calls)
    assert sweeps[secular.START_CAP] < sweeps[0.0]


@pytest.mark.parametrize("n,r,q,F,T", [(5, 1, 4, 601982.1873500169, -273.741915353028),
                                       (30, 2, 6, -1148213.9791091979, 5770.739652776136)])
def test_roots_from_first_order_starts_freeze_converged(n, r, q, F, T):
    """Large gains (bench_eigen's random loops) where a root started at its first-order move
    converged while its neighbours were still far off and, frozen by FREEZE, stayed 6e-13 and
    2e-12 from its pole: the freeze on Newton's error left keeps all poles within 1e-14 of an
    extended-precision refinement."""
    md, w, sigma = beam(n, False)
    lam = check_against_lapack(w, sigma, md.shapes[r], md.shapes[q], F, T)
    best = refined(lam, w, md.shapes[r] * md.shapes[q], F, T)
    assert np.max(np.abs(lam - best) / np.abs(best)) <= 1e-14


def crowd_case():
    """Rayleigh damping, the tip/root design at N = 200: (ω, σ, v_r, v_q, design, a, b, and
    `_crowd_pairs`' starts, modes and moving starts: the overdamped modes' roots, the slow ones
    moving)."""
    n = 200
    md, w, sigma = beam(n, True)
    des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
    a, b = secular.open_loop_roots(w, sigma)
    over = a.imag == 0
    start = np.concatenate([a[over], b[over]])
    mode = np.concatenate([np.nonzero(over)[0]] * 2)
    moves = np.zeros(start.size, dtype=bool)
    moves[:over.sum()] = True  # the slow roots
    return w, sigma, md.shapes[n - 1], md.shapes[0], des, a, b, start, mode, moves


def test_crowd_pairs_start_near_their_conjugate_pairs(monkeypatch):
    """Rayleigh damping, the tip/root design at N = 200: the slow roots crowding towards −1/β
    merge pairwise into conjugate pairs; `_crowd_pairs` finds those pairs from the 2-pole model,
    each start nearer a closed-loop pole than its two poles' gap (at the dense end 0.15 of it;
    a REAL_SHIFT start was 1–1.5 gaps off), and from those starts
    the loop takes fewer sweeps than from REAL_SHIFT starts (6 before), with the same poles
    (LAPACK), all within 1e-13 of an extended-precision refinement."""
    w, sigma, v_r, v_q, des, a, b, start, mode, moves = crowd_case()
    res = v_r * v_q
    i, j, t = secular._crowd_pairs(start, mode, moves, a, b, res, des.F, des.T)
    assert i.size >= 80 and np.intersect1d(i, j).size == 0 and np.unique(i).size == i.size
    sweeps, lam = {}, {}
    for paired in (True, False):
        if not paired:
            monkeypatch.setattr(secular, "_crowd_pairs", lambda *args: (np.zeros(0, int), np.zeros(0, int),
                                                                         np.zeros(0, complex)))
        calls = []
        inner = secular._newton
        monkeypatch.setattr(secular, "_newton", counting(inner, calls))
        lam[paired] = check_against_lapack(w, sigma, v_r, v_q, des.F, des.T)
        monkeypatch.setattr(secular, "_newton", inner)
        sweeps[paired] = len(calls)
    assert sweeps[True] < sweeps[False]
    np.testing.assert_allclose(np.sort_complex(lam[True]), np.sort_complex(lam[False]), rtol=1e-13)
    got = start[i] + t
    near = np.abs(got[:, None] - lam[True][None, :]).min(axis=1)
    assert np.all(near < np.abs(start[j] - start[i]))  # 0.94 at most
    best = refined(lam[True], w, res, des.F, des.T, sigma)
    assert np.max(np.abs(lam[True] - best) / np.abs(best)) <= 1e-13


def test_crowd_model_starts_the_crowd_two_sweeps_from_its_roots(monkeypatch):
    """Rayleigh damping, the tip/root design at N = 200 (94 pairs): the wider model
    (`_crowd_model`, CROWD_WINDOW poles each side) starts each pair within 0.03 of the distance
    from its closed-loop pole to the nearest other one, where the 2-pole model is 0.42 off (median);
    the crowd's iterates then freeze after 2 sweeps (a 3rd and 4th hold 11 and 2 iterates, 96 and
    83 without), with the same poles (LAPACK), all within 1e-13 of an extended-precision refinement."""
    w, sigma, v_r, v_q, des, a, b, start, mode, moves = crowd_case()
    res = v_r * v_q
    lam = check_against_lapack(w, sigma, v_r, v_q, des.F, des.T)
    off, rows = {}, {}
    for pairs in (secular.CROWD_PAIRS, np.inf):
        monkeypatch.setattr(secular, "CROWD_PAIRS", pairs)
        i, j, t = secular._crowd_pairs(start, mode, moves, a, b, res, des.F, des.T)
        assert i.size == 94
        got = start[i] + t
        near = np.argmin(np.abs(got[:, None] - lam[None, :]), axis=1)
        apart = np.sort(np.abs(lam[near][:, None] - lam[None, :]), axis=1)[:, 1]  # to the nearest other pole
        off[pairs] = np.abs(got - lam[near]) / apart
        calls = []
        monkeypatch.setattr(secular, "_newton", counting(secular._newton, calls))
        rows[pairs] = calls
        np.testing.assert_allclose(np.sort_complex(check_against_lapack(w, sigma, v_r, v_q, des.F, des.T)),
                                   np.sort_complex(lam), rtol=1e-13)
        monkeypatch.undo()
    assert off[secular.CROWD_PAIRS].max() < 0.03 and np.median(off[np.inf]) > 0.3  # 0.016 and 0.42
    late = {pairs: sum(calls[3:]) for pairs, calls in rows.items()}  # sweeps 3 on (sweep 1: 2 calls, 2: 1)
    assert late[secular.CROWD_PAIRS] < 20 and late[np.inf] > 150  # 13 and 179
    best = refined(lam, w, res, des.F, des.T, sigma)
    assert np.max(np.abs(lam - best) / np.abs(best)) <= 1e-13


def test_apart_on_axis_bounds_the_distance_to_the_nearest_other_root():
    """`_apart_on_axis` is the gap from each real point to the nearest other root's real part
    (brute force), so at most the distance to the nearest other root; 0 where another root shares
    the real part."""
    rng = np.random.default_rng(3)
    roots = np.concatenate([rng.normal(size=40), rng.normal(size=30) + 1j * rng.normal(size=30)])
    x = roots[:40].real
    d = secular._apart_on_axis(x, roots)
    dist, gap = np.abs(x[:, None] - roots[None, :]), np.abs(x[:, None] - roots.real[None, :])
    dist[np.arange(40), np.arange(40)] = gap[np.arange(40), np.arange(40)] = np.inf
    np.testing.assert_array_equal(d, gap.min(axis=1))
    assert np.all(d <= dist.min(axis=1)) and np.any(d < dist.min(axis=1))
    twin = np.concatenate([roots, [x[0] + 0.5j]])  # a root with x[0]'s real part
    assert secular._apart_on_axis(x[:1], twin)[0] == 0.0


def test_real_roots_alone_from_the_start_freeze_by_newtons_error_constant(monkeypatch):
    """Real iterates declared alone before any repulsion sum (the bound of `_apart_on_axis`, N ≥
    50 with many fast real roots) go on with Newton steps; their error left is step² × Newton's
    error constant Σ_j 1/(ζ_i − ζ_j), which for a fast root with all other roots on one side is
    ~50× 1/distance: freezing by 1/distance alone left poles 5.5e-14 off (a large non-collocated
    loop, N = 200, Rayleigh), freezing by `_newton`'s bend 6e-16."""
    n, r, q, F, T = 200, 166, 32, 102548.31894777513, -54.59636433880371
    md, w, sigma = beam(n, True)
    v_r, v_q = md.shapes[r], md.shapes[q]
    calls = []
    inner = secular._repulsion
    monkeypatch.setattr(secular, "_repulsion", lambda zl, *args: calls.append(zl.size) or inner(zl, *args))
    lam = check_against_lapack(w, sigma, v_r, v_q, F, T)
    found = secular.aberth(*secular.open_loop_roots(w, sigma), v_r * v_q, F, T)
    assert calls[0] < found[0].size - 100  # over 100 iterates without a repulsion sum in sweep 1
    best = refined(lam, w, v_r * v_q, F, T, sigma)
    assert np.max(np.abs(lam - best) / np.abs(best)) <= 2e-15
    newton = secular._newton

    def flat(z, *args, bend=False):  # the bend replaced by 0: close2 falls back to 1/distance²
        if not bend:
            return newton(z, *args)
        step, curve = newton(z, *args, bend=True)
        return step, np.zeros_like(curve)

    monkeypatch.setattr(secular, "_newton", flat)
    lam = check_against_lapack(w, sigma, v_r, v_q, F, T)
    best = refined(lam, w, v_r * v_q, F, T, sigma)
    assert np.max(np.abs(lam - best) / np.abs(best)) > 1e-14


def test_crowd_pairs_none_where_the_model_has_real_roots(monkeypatch):
    """Neighbouring real poles with residues of one sign keep a real root between them (the
    2-pole model's discriminant is positive): no pair; zero gain: no pair either; nor where the
    model's root lies more than PAIR_REACH gaps from the pair."""
    a = np.array([-1.0, -1.001, -1.002])
    b = np.array([-50.0, -60.0, -70.0])
    start, mode, moves = a.copy(), np.arange(3), np.ones(3, dtype=bool)
    for size in (1e-3, 0.05):  # residues r = R K / (p − b) of 2e-5 and 1e-3 against gaps of 1e-3
        res = np.full(3, size)
        for F, T in ((1.0, 0.0), (0.0, 0.0)):
            assert secular._crowd_pairs(start, mode, moves, a, b, res, F, T)[0].size == 0
    alternating = np.array([1.0, -1.0, 1.0])
    assert secular._crowd_pairs(start, mode, moves, a, b, 1e-3 * alternating, 1.0, 0.0)[0].size == 0  # too weak
    i, j, t = secular._crowd_pairs(start, mode, moves, a, b, 0.05 * alternating, 1.0, 0.0)
    assert i.size == 1 and (i[0], j[0]) == (0, 1)  # greedy from the right: (−1, −1.001), −1.002 left alone
    # the pair's start solves the 2-pole model: A + r_0/(s − p_0) + r_1/(s − p_1) = 0
    s0, r = start[0] + t[0], 0.05 * alternating[:2] / (a[:2] - b[:2])
    A = 1.0 + 0.05 / ((0.5 * (a[0] + a[1]) - a[2]) * (0.5 * (a[0] + a[1]) - b[2]))
    assert abs(A + r[0] / (s0 - a[0]) + r[1] / (s0 - a[1])) <= 1e-12 * abs(r[0] / (s0 - a[0]))
    res = np.array([0.05, -0.05, 0.0])
    assert secular._crowd_pairs(start, mode, moves, a, b, res, 10.0, 0.0)[0].size == 0
    monkeypatch.setattr(secular, "PAIR_REACH", np.inf)
    i, j, t = secular._crowd_pairs(start, mode, moves, a, b, res, 10.0, 0.0)
    assert i.size == 1 and np.abs(t[0]) > 3.0 * np.abs(a[1] - a[0])  # 3.2 gaps away


def test_roots_outside_the_crowd_give_lapacks_abscissa(monkeypatch):
    """Loops whose local roots do not settle but whose crowd of slow roots is counted (1 + RH's
    certified winding number round the polygon; N = 100, mode 2's designs near the clamp) get their abscissa from
    the roots outside the circle alone: it equals the rightmost of LAPACK's poles and of the
    single-loop solver's; the check refuses a set with one root moved, one found twice or one
    inside the circle. The lines' counts (`_right_of_line`, tried first) are off here."""
    md = modal_analysis(build_model(n=100))
    w, sig = md.omega_rad_s, modal_decay(md.omega_rad_s, Rayleigh())
    V = md.shapes
    mu = complex(-20.0, w[1])
    H = (V / (mu * mu + 2.0 * sig * mu + w ** 2)) @ V.T
    F, T = (x.real for x in solve_gains(H, mu))
    r, q = np.repeat(np.arange(10), 50), np.tile(np.arange(0, 100, 2), 10)
    plan = secular.AbscissaPlan(w, sig)
    plan.lines = []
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
    turns, counted = plan.circle[2].winding((V[r] * V[q])[rows], F[r[rows], q[rows]], T[r[rows], q[rows]])
    assert counted.all() and not turns.any()  # the polygon's certified count: no root in or out
    j = rows[0]
    lam_in = sla.eigvals(dense(w, sig, V[r[j]], V[q[j]], F[r[j], q[j]], T[r[j], q[j]]))
    a, b = secular.open_loop_roots(w, sig)
    disc = np.abs(np.concatenate([a, b]) - plan.circle[0]) < plan.circle[1]
    assert np.count_nonzero(np.abs(lam_in - plan.circle[0]) < plan.circle[1]) == np.count_nonzero(disc)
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


def test_counted_right_of_a_line_equals_lapack(monkeypatch):
    """N = 8, σ = 500/s: loops whose local roots do not all settle get their abscissa from the
    roots right of a line (`_right_of_line`, the line's count `winding.HalfPlane`): it equals
    LAPACK's, with the stability verdict. There Newton from several unsettled slots ends on the
    same pole (or its conjugate): the kept roots are refused as not distinct, where counting them
    would match the line's count with a wrong abscissa."""
    md = modal_analysis(build_model(n=8))
    w, sig, V = md.omega_rad_s, modal_decay(md.omega_rad_s, Rayleigh()), md.shapes
    pm = placement_map(md, Rayleigh(), mode=0, sigma_per_s=500.0)
    r, q = np.nonzero(np.triu(pm.feasible))
    res, F, T = V[r] * V[q], pm.F[r, q], pm.T[r, q]
    plan = secular.AbscissaPlan(w, sig)
    seen, refused = [], []
    line, distinct = secular.AbscissaPlan._right_of_line, secular.AbscissaPlan._distinct_rows

    def spy(self, *args):
        out = line(self, *args)
        seen.append(out[2])
        return out

    def spy_distinct(roots, weight):
        out = distinct(roots, weight)
        refused.append(np.count_nonzero(~out))
        return out

    monkeypatch.setattr(secular.AbscissaPlan, "_right_of_line", spy)
    monkeypatch.setattr(secular.AbscissaPlan, "_distinct_rows", staticmethod(spy_distinct))
    sa, st, ok = plan.abscissa(res, F, T, complete=False)
    assert seen and seen[0].sum() >= 3 and sum(refused) >= 1
    for i in np.nonzero(ok)[0]:
        ref = sla.eigvals(dense(w, sig, V[r[i]], V[q[i]], F[i], T[i]))
        assert sa[i] == pytest.approx(ref.real.max(), abs=100 * np.finfo(float).eps * np.abs(ref).max())
        assert st[i] == (not stability.growing(ref).any())
    z = np.array([[-1.0 + 2.0j, -3.0 + 0.0j, -1.0 - 2.0j]])
    assert distinct(z, np.array([[2, 1, 0]]))[0] and not distinct(z, np.array([[2, 1, 2]]))[0]


def test_real_terms_equal_the_complex_ones_at_real_points():
    """`_terms_real` at real points (the slow crowd, the fast overdamped roots, between
    underdamped modes, N = 200 Rayleigh) gives `_terms`' values: same home modes, P_h, P_h', S_h,
    S_h', Σ P_m'/P_m, 1/P_m (conjugated there) and 1/|P_m|², to rounding; without Σ P_m'/P_m
    (log_derivative=False) the same values."""
    md, w, sigma = beam(200, True)
    a, b = secular.open_loop_roots(w, sigma)
    res = md.shapes[199] * md.shapes[0]
    rng = np.random.default_rng(3)
    x = np.concatenate([b.real[a.imag == 0], a.real[a.imag == 0], -sigma[:5]])
    x *= 1 + 1e-6 * rng.standard_normal(x.size)
    got = secular._terms_real(x, a, b, res, secular._work("real_terms", x.size, 200))
    want = secular._terms(x.astype(complex), a, b, res, secular._work("terms", x.size, 200))
    np.testing.assert_array_equal(got[0], want[0])
    inv, inv2 = np.abs(got[6]), got[7]
    # the sums S_h, S_h', Σ P_m'/P_m to rounding of their terms' sizes; the rest elementwise
    dP = np.abs(2 * x[:, None] - a.real - b.real)  # |P_m'(x)|
    scale = [None, None, inv @ np.abs(res), (inv2 * dP) @ np.abs(res), (inv * dP).sum(axis=1), None, None]
    for g, c, size in zip(got[1:], want[1:], scale):  # the complex products' imaginary parts: rounding only
        size = np.abs(c) if size is None else size
        assert np.all(np.abs(g - c.real) <= 1e-13 * size)
        assert np.all(np.abs(c.imag) <= 1e-13 * size)
    # without the log derivative (`_vectors`): the same values, L None
    for terms, points, kind, full in ((secular._terms_real, x, "real_terms", got),
                                      (secular._terms, x.astype(complex), "terms", want)):
        part = terms(points, a, b, res, secular._work(kind, x.size, 200), False)
        assert part[5] is None
        for u, v in zip(part[:5], full[:5]):
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("n,damped", [(50, True), (200, True), (120, False)])
def test_real_arithmetic_paths_give_the_same_spectrum(monkeypatch, n, damped):
    """The real-arithmetic paths (iterates kept on the axis, their first-order starts and
    repulsion sums, eigenvectors of real roots) taken everywhere (REAL_APART = 0), nowhere, and
    with the real iterates sent off the axis after one sweep (ON_AXIS = 1): each agrees with
    LAPACK (`check_against_lapack`: poles, vectors' residuals) from the first (symmetric) try,
    the real roots' vectors are real and every run gives the same poles to 1e-13."""
    md, w, sigma = beam(n, damped)
    des = design_pd(md, sensor=n - 1, actuator=0, mode=0, sigma_per_s=5.0)
    loops = [(n - 1, 0, des.F, des.T), (n // 3, n // 2, -2e4, 30.0)]
    for r, q, F, T in loops:
        runs = []
        for apart, on_axis in ((0, secular.ON_AXIS), (10 ** 18, secular.ON_AXIS), (0, 1)):
            monkeypatch.setattr(secular, "REAL_APART", apart)
            monkeypatch.setattr(secular, "ON_AXIS", on_axis)
            lam = check_against_lapack(w, sigma, md.shapes[r], md.shapes[q], F, T)
            a, b = secular.open_loop_roots(w, sigma)
            found = secular.aberth(a, b, md.shapes[r] * md.shapes[q], F, T)  # the first try, no second
            assert secular._checked(*found, w, sigma, md.shapes[r], md.shapes[q], F, T, a, b)[2] is None
            _, X, _ = secular.loop_spectrum(w, sigma, md.shapes[r], md.shapes[q], F, T)
            np.testing.assert_array_equal(X[:, lam.imag == 0].imag, 0.0)
            runs.append(lam)
        for lam in runs[1:]:
            got = matched(lam, runs[0])
            assert np.all(np.abs(got - runs[0]) <= 1e-13 * np.abs(runs[0]))
