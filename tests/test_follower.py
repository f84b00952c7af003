"""The pole follower (tracking.py) behind design_pd and placement_map: adaptive steps with
error control, a uniqueness check, refusals that give the actual reason. References: the
dense eq. 28 eigenvalues followed as the gains grow (tests/test_attribution.py)."""
import numpy as np
import pytest

from beamavc_core import DesignError, Rayleigh, build_model, design_pd, modal_analysis, placement_map
from beamavc_core.design import solve_gains
from beamavc_core.receptance import receptance

from .test_attribution import followed_labels

# the reproductions, 0-based: (N, r, q, d, σ, Ω)
WRONG_MODE = (10, 8, 8, 2, 7.765199415148139, 7261.697312014585)  # mode 3 vs mode 4
NOT_A_NODE = (2, 1, 1, 1, 205.7357694466805, 409.48915511638825)  # residue the largest
HUGE_SIGMA = (2, 1, 1, 1, 1e7, None)


def formula_gains(md, r, q, d, sigma, omega):
    mu = complex(-sigma, omega)
    F, T = solve_gains(receptance(md, None, sensor=r, actuator=q, s=mu), mu)
    return mu, float(F.real), float(T.real)


def true_ends(md, r, q, F, T, steps):
    """Each mode's upper pole at full gain, by the dense homotopy (independent of tracking)."""
    lam, label = followed_labels(md, None, r, q, F, T, steps=steps)
    return np.array([lam[(label == m)][np.argmax(lam[label == m].imag)] for m in range(md.n)])


def test_design_for_the_wrong_mode_is_refused():
    """Issue: both mode 3 and mode 4 were said to end at μ; a 200 000-step follow says mode 3
    ends at −0.0488 + 5760.79j and mode 4 at μ."""
    n, r, q, d, sigma, omega = WRONG_MODE
    md = modal_analysis(build_model(n=n))
    mu, F, T = formula_gains(md, r, q, d, sigma, omega)
    ends = true_ends(md, r, q, F, T, steps=20000)
    assert abs(ends[3] - mu) <= 1e-6 * abs(mu)
    assert ends[2] == pytest.approx(-0.0488 + 5760.79j, abs=0.01)
    with pytest.raises(DesignError, match=r"mode 3 cannot be moved.*drag mode 4 onto μ while mode 3's pole ends at "
                                          r"-0\.0488\d*\+5761j") as exc:
        design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
    assert "node" not in str(exc.value).replace("no node is to blame", "")
    # mode 4 itself, asked for directly with the same target, is the design these gains make
    des = design_pd(md, sensor=r, actuator=q, mode=3, sigma_per_s=sigma, omega_rad_s=omega)
    assert (des.F, des.T) == pytest.approx((F, T), rel=1e-12)


def test_refusal_blames_a_node_only_near_a_node():
    n, r, q, d, sigma, omega = NOT_A_NODE
    md = modal_analysis(build_model(n=n))
    mu, F, T = formula_gains(md, r, q, d, sigma, omega)
    assert abs(true_ends(md, r, q, F, T, steps=5000)[0] - mu) <= 1e-6 * abs(mu)  # mode 1 goes to μ
    assert abs(md.residue(r, q)[d]) == np.max(np.abs(md.residue(r, q)))
    with pytest.raises(DesignError, match=r"μ lies on mode 1's path.*100 % of the largest, so no node is to blame"
                                          r".*drag mode 1 onto μ"):
        design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
    md68 = modal_analysis(build_model(n=68))  # element 34 on a node of mode 3
    with pytest.raises(DesignError, match=r"only 8\.7\d*e-08 % of the largest: r or q is near a node of mode 3"):
        design_pd(md68, sensor=33, actuator=33, mode=2, sigma_per_s=5.0)


def test_gains_beyond_the_limit_are_refused_without_nan():
    n, r, q, d, sigma, omega = HUGE_SIGMA
    md = modal_analysis(build_model(n=n))
    with pytest.raises(DesignError, match=r"no finite gains within ±1e\+12 \(F = 1\.138e\+13 N/m") as exc:
        design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
    assert "nan" not in str(exc.value).lower()


@pytest.mark.parametrize("case", [WRONG_MODE, NOT_A_NODE, HUGE_SIGMA, (10, 8, 8, 3) + WRONG_MODE[4:]])
def test_map_cells_equal_one_by_one_designs(case):
    n, _, _, d, sigma, omega = case
    md = modal_analysis(build_model(n=n))
    pm = placement_map(md, None, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
    for r in range(n):
        for q in range(n):
            try:
                des = design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
            except DesignError:
                assert not pm.feasible[r, q], (r, q)
                continue
            assert pm.feasible[r, q] and pm.F[r, q] == pytest.approx(des.F, rel=1e-9), (r, q)


def test_loops_followed_together_end_where_each_alone_ends(monkeypatch):
    """track_poles follows many loops in lockstep, each with its own accepted and rejected steps
    (the order of the active loops changes): on the batches of a map (N = 70, where a mix-up of
    rows once changed 312 cells) the ends do not depend on the loops' order, and a few equal the
    loop followed alone (test_map_cells_equal_one_by_one_designs checks against dense poles)."""
    from beamavc_core import placement, tracking

    md = modal_analysis(build_model(n=70))
    batches = []

    def landing(*args):
        batches.append(args)
        return tracking.landing(*args)

    monkeypatch.setattr(placement, "landing", landing)
    placement_map(md, Rayleigh(), mode=0, sigma_per_s=5.0, workers=1)
    for res, c, w2, F, T, *_ in batches:
        res, F, T = (np.repeat(x, 2, axis=0) for x in (res, F, T))  # each loop: mode 0 and its rival 1
        mode = np.arange(res.shape[0]) % 2
        ends = tracking.track_poles(res, c, w2, F, T, mode)
        back = tracking.track_poles(res[::-1], c, w2, F[::-1], T[::-1], mode[::-1])[::-1]
        np.testing.assert_allclose(back, ends, rtol=1e-12)
        for i in (0, 1, res.shape[0] - 1):
            alone = tracking.track_poles(res[i:i + 1], c, w2, F[i:i + 1], T[i:i + 1], mode[i])[0]
            assert alone == pytest.approx(ends[i], rel=1e-12)


def test_landing_is_right_where_coarse_steps_and_the_nearest_pole_are_wrong():
    """WRONG_MODE's gains: the coarse follow of modes 2 and 3 (1-based) jumps onto mode 4's path
    and the full-gain pole nearest each open-loop pole misnames modes 2–4, but the fine follow equals
    the dense homotopy for every mode, and `landing` gives μ to mode 4 alone (mode 3: rival 4)."""
    from beamavc_core import tracking
    from beamavc_core.state import closed_loop_matrix

    n, r, q, d, sigma, omega = WRONG_MODE
    md = modal_analysis(build_model(n=n))
    mu, F, T = formula_gains(md, r, q, d, sigma, omega)
    ends = true_ends(md, r, q, F, T, steps=20000)
    w, res = md.omega_rad_s, md.residue(r, q)
    loops = (np.repeat(res[None], n, axis=0), np.zeros(n), w ** 2, np.full(n, F), np.full(n, T), np.arange(n))
    coarse = tracking.track_poles(*loops)
    fine = tracking.track_poles(*loops, rtol=tracking.STRICT_RTOL, max_step=tracking.STRICT_MAX_STEP)
    wrong = lambda got: set(np.nonzero(np.abs(got - ends) > 1e-6 * np.abs(ends))[0].tolist())  # noqa: E731
    assert wrong(coarse) == {1, 2} and set(np.nonzero(tracking.lands_at(coarse, mu))[0]) == {1, 2, 3}
    lam = np.linalg.eigvals(closed_loop_matrix(md, None, r, q, F, T))
    assert wrong(np.array([lam[np.argmin(np.abs(lam - 1j * wn))] for wn in w])) == {1, 2, 3}
    np.testing.assert_allclose(fine, ends, rtol=1e-9)
    for mode, lands, rival in ((2, False, 3), (3, True, -1)):
        got = tracking.landing(res[None], np.zeros(n), w ** 2, np.array([F]), np.array([T]), mode, mu, w)
        assert got.lands[0] == lands and got.rival[0] == rival and not got.ambiguous[0]
        assert got.end[0] == pytest.approx(ends[mode], rel=1e-9)


@pytest.mark.parametrize("n", [2, 3, 10, 50])
def test_complex_and_real_forms_of_g_agree(n):
    """_g's two forms (complex operands, as track_poles passes for few loops; real for many) agree
    to rounding on random loops: complex and real s, every mode d, k in [0, 1] with 0 and 1."""
    from beamavc_core import tracking

    rng = np.random.default_rng(n)
    p = 4 * n
    res = rng.normal(size=(p, n)) * rng.uniform(0.1, 10.0, n)
    c, w2 = rng.uniform(0.0, 5.0, n), np.sort(rng.uniform(1.0, 1e4, n))
    s = rng.normal(scale=10.0, size=p) + 1j * rng.uniform(0.0, 120.0, p)
    s[:n] = s[:n].real  # real roots
    d, k = np.arange(p) % n, rng.uniform(0.0, 1.0, p)
    k[:2] = 0.0, 1.0
    F, T = rng.normal(scale=1e3, size=p), rng.normal(scale=10.0, size=p)
    cres = res * c
    at = np.arange(p) * n + d
    cx = [x.astype(complex) for x in (res, c, w2, F, T)]
    for a, b in zip(tracking._sums_real(s, at, res, cres, c, w2), tracking._sums_complex(s, at, *cx[:3])):
        np.testing.assert_allclose(b, a, rtol=1e-12)
    real, cplx = tracking._g(s, k, d, res, cres, c, w2, F, T), tracking._g(s, k, d, cx[0], cres, *cx[1:])
    for a, b in zip(real, cplx):
        np.testing.assert_allclose(b, a, rtol=1e-12)


@pytest.mark.parametrize("p", [1, 3, 2100])  # 2100 loops × 2 modes > SMALL: the real form
def test_zero_gain_loops_end_at_their_open_loop_poles(p):
    """With F = T = 0 every loop (N = 2, one mode overdamped: real roots) ends where it starts."""
    from beamavc_core import tracking

    rng = np.random.default_rng(p)
    c, w2 = np.array([0.4, 30.0]), np.array([4.0, 100.0])  # mode 2: c² > 4 ω², poles −10 and −20
    start = -c / 2.0 + 1j * np.sqrt((w2 - c ** 2 / 4.0).astype(complex))
    mode = np.arange(p) % 2
    ends = tracking.track_poles(rng.normal(size=(p, 2)), c, w2, np.zeros(p), np.zeros(p), mode)
    np.testing.assert_allclose(ends, start[mode], rtol=1e-12)
    assert tracking.SMALL < 2100 * 2
