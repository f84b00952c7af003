"""Every closed-loop pole belongs to one mode, real poles included (issue 8: a real unstable
pole was attributed to no mode). Checked against the dense physical eq. 28 matrix: its
eigenvalues, and which mode each comes from by following them as the gains grow from 0."""
import numpy as np
import pytest

from beamavc_core import Rayleigh, build_model, closed_loop, design_pd, modal_analysis

from .conftest import loop_matrices, physical_state_matrix

# (N, sensor, actuator, mode, σ, design_on): 0-based; the two CLI reproductions
REAL_POLE_CASES = [(8, 7, 3, 3, 3.0, "damped"), (39, 30, 13, 3, 24.119333453543053, "undamped")]


def dense_poles(md, damping, r, q, F, T):
    return np.linalg.eigvals(physical_state_matrix(md.model, *loop_matrices(md.model, damping, r, q, F, T)))


def followed_labels(md, damping, r, q, F, T, steps=2000):
    """Where each mode's two poles go: the dense eq. 28 eigenvalues at gains k·(F, T), k from
    0 (the open-loop poles, labelled by mode) to 1, each step matched to the previous one."""
    from scipy.optimize import linear_sum_assignment

    w = md.omega_rad_s
    sig = np.zeros_like(w) if damping is None else damping.sigma(w)
    root = 1j * np.sqrt((w ** 2 - sig ** 2).astype(complex))
    prev = np.concatenate([-sig + root, -sig - root])
    for k in np.linspace(0.0, 1.0, steps + 1)[1:]:
        lam = dense_poles(md, damping, r, q, k * F, k * T)
        rows, cols = linear_sum_assignment(np.abs(prev[:, None] - lam[None, :]))
        prev = prev.copy()
        prev[rows] = lam[cols]
    return prev, np.concatenate([np.arange(md.n), np.arange(md.n)])


@pytest.mark.parametrize("n,r,q,d,sigma,design_on", REAL_POLE_CASES)
def test_real_unstable_pole_is_attributed_to_its_mode(n, r, q, d, sigma, design_on):
    """The issue's reproductions: a real pole at +616.4 (+302.5) with unstable_modes = [] and
    mode 1 shown at σ = 402 (its other real pole). Now mode 1, where the homotopy ends it."""
    md = modal_analysis(build_model(n=n))
    damping = Rayleigh()
    des = design_pd(md, damping, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, design_on=design_on)
    cl = closed_loop(md, damping, sensor=r, actuator=q, F=des.F, T=des.T)
    lam, label = followed_labels(md, damping, r, q, des.F, des.T)
    worst = int(np.argmax(lam.real))
    assert abs(lam[worst].imag) < 1e-9 * abs(lam[worst]) and lam[worst].real > 0  # real, growing
    m = int(label[worst])
    assert not cl.stable and cl.unstable_modes == (m,) == (0,) == cl.static_divergence_modes
    # the mode is shown by its worst pole; its partner is the other pole the homotopy gives it
    mine = lam[label == m]
    assert np.all(np.abs(mine.imag) < 1e-9 * np.abs(mine))
    assert cl.damped.mode_poles[m] == pytest.approx(mine.real.max(), rel=1e-8)
    assert cl.damped.mode_partner_poles[m] == pytest.approx(mine.real.min(), rel=1e-8)
    assert cl.sigma_closed[m] == pytest.approx(-lam[worst].real, rel=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_every_pole_is_owned_once(seed, damping):
    """Random loops: the 2N poles are exactly the modes' pairs; each growing pole is an
    unstable mode's; a mode's shown pole is its rightmost."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(3, 15))
    md = modal_analysis(build_model(n=n))
    for _ in range(25):
        r, q = (int(x) for x in rng.integers(0, n, 2))
        F, T = float(rng.normal(0, 1e4)), float(rng.normal(0, 50))
        cl = closed_loop(md, damping, sensor=r, actuator=q, F=F, T=T)
        ours = np.concatenate([cl.damped.mode_poles, cl.damped.mode_partner_poles])
        lam = dense_poles(md, damping, r, q, F, T)
        np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(lam), rtol=1e-6, atol=1e-6)
        assert np.all(cl.damped.mode_poles.real >= cl.damped.mode_partner_poles.real)
        growing = {i for i in range(n) if max(cl.damped.mode_poles[i].real, cl.damped.mode_partner_poles[i].real)
                   > 1e-9 * abs(cl.damped.mode_poles[i])}
        assert set(cl.unstable_modes) == growing and bool(growing) == (not cl.stable)
        assert set(cl.static_divergence_modes) <= growing
