"""The closed loop of eq. 28: every pole, per-mode labels, stability and spillover verdicts."""
import numpy as np
import pytest

from beamavc_core import build_model, closed_loop, modal_analysis

from .conftest import loop_matrices, physical_state_matrix


def test_zero_gain_loop_is_the_open_loop(paper5, damping):
    cl = closed_loop(paper5, damping, sensor=4, actuator=0, F=0.0, T=0.0)
    np.testing.assert_allclose(cl.damped.mode_poles, cl.open_loop_mode_poles, rtol=1e-12)
    np.testing.assert_allclose(cl.sigma_open, damping.sigma(paper5.omega_rad_s), rtol=1e-12)
    np.testing.assert_allclose(cl.undamped.mode_poles, 1j * paper5.omega_rad_s, rtol=1e-12)
    assert cl.stable and cl.worse_modes == ()


@pytest.mark.parametrize("n,r,q,F,T", [(5, 4, 0, 66.8, 20.7), (10, 9, 9, 500.0, 3.0), (40, 5, 30, -20.0, 1.0)])
def test_all_poles_equal_physical_eigenvalues(n, r, q, F, T, damping):
    md = modal_analysis(build_model(n=n))
    cl = closed_loop(md, damping, sensor=r, actuator=q, F=F, T=T)
    for damp, ours in ((damping, cl.poles), (None, cl.poles_undamped)):
        K, C = loop_matrices(md.model, damp, r, q, F, T)
        ref = np.linalg.eigvals(physical_state_matrix(md.model, K, C))
        assert len(ours) == 2 * n
        np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(ref), rtol=1e-7, atol=1e-9)
        assert np.all(np.diff(np.abs(ours)) >= -1e-9 * np.abs(ours[1:]))  # sorted by |s|


@pytest.mark.parametrize("n", [10, 40])
def test_zero_damping_skips_the_undamped_solve_with_the_same_poles(n, monkeypatch):
    """α = β = 0: the undamped loop is the damped one (one solve), its poles those of the undamped
    solve and of the physical eigenvalues; with damping both solves run."""
    import importlib

    from beamavc_core import Rayleigh, state

    cl_module = importlib.import_module("beamavc_core.closed_loop")

    md = modal_analysis(build_model(n=n))
    args = dict(sensor=n - 1, actuator=n - 1, F=30.0, T=2.0)
    state.loop_eigensystem.cache_clear()
    calls = []
    monkeypatch.setattr(cl_module, "loop_eigensystem",
                        lambda *a: calls.append(a[1]) or state.loop_eigensystem(*a))
    cl = closed_loop(md, Rayleigh(0.0, 0.0), **args)
    assert len(calls) == 1 and cl.undamped is cl.damped
    alone = cl_module.modal_poles(state.loop_eigensystem(md, None, n - 1, n - 1, 30.0, 2.0))
    np.testing.assert_array_equal(cl.undamped.mode_poles, alone.mode_poles)
    np.testing.assert_array_equal(cl.undamped.poles, alone.poles)
    K, _ = loop_matrices(md.model, None, n - 1, n - 1, 30.0, 2.0)
    _, C = loop_matrices(md.model, Rayleigh(0.0, 0.0), n - 1, n - 1, 30.0, 2.0)
    ref = np.linalg.eigvals(physical_state_matrix(md.model, K, C))
    np.testing.assert_allclose(np.sort_complex(cl.poles_undamped), np.sort_complex(ref), rtol=1e-7, atol=1e-9)
    calls.clear()
    assert closed_loop(md, Rayleigh(), **args).undamped is not None and calls == [Rayleigh(), None]


def test_paper_design_spillover(paper5, damping):
    """The paper's F = 66.8, T = 20.7: mode 2 grows even with Rayleigh damping; 2 and 4 without."""
    cl = closed_loop(paper5, damping, sensor=4, actuator=0, F=66.8, T=20.7)
    K, C = loop_matrices(paper5.model, damping, 4, 0, 66.8, 20.7)
    ref = np.linalg.eigvals(physical_state_matrix(paper5.model, K, C))
    assert not cl.stable and ref.real.max() > 0
    assert cl.unstable_modes == (1,)
    assert cl.unstable_modes_undamped == (1, 3)
    assert cl.worse_modes == (1, 3)
    assert cl.sigma_closed[0] == pytest.approx(5.55, abs=0.01)
    assert cl.spectral_abscissa == pytest.approx(ref.real.max(), rel=1e-9)
    # the unstable pole is mode 2's: the nearest open-loop frequency
    assert abs(cl.damped.mode_poles[1].imag - paper5.omega_rad_s[1]) < 0.05 * paper5.omega_rad_s[1]


def test_collocated_tip_velocity_feedback_damps_every_mode(damping):
    """Collocated D-feedback is passive: every oscillating mode's decay can only grow (no
    spillover). Modes 11-20 are overdamped by the Rayleigh β (σ > ω): more damping moves the
    slower of their two real poles, −σ + √(σ² − ω²) ≈ −ω²/2σ, towards 0, and each mode is
    shown by that slower (worst) pole."""
    md = modal_analysis(build_model(n=20))
    cl = closed_loop(md, damping, sensor=19, actuator=19, F=0.0, T=5.0)
    over = damping.sigma(md.omega_rad_s) > md.omega_rad_s
    assert np.nonzero(over)[0].tolist() == list(range(10, 20))
    assert cl.stable and cl.unstable_modes_undamped == () and cl.marginal_modes == ()
    assert set(cl.worse_modes) <= set(np.nonzero(over)[0].tolist())
    assert np.all(cl.sigma_closed[~over] >= cl.sigma_open[~over] - 1e-9)
    assert np.all(cl.damped.mode_poles[over].imag == 0) and np.all(cl.damped.mode_partner_poles[over].imag == 0)
    assert np.all(cl.damped.mode_poles[over].real >= cl.damped.mode_partner_poles[over].real)


def test_undamped_modes_are_attributed_when_first_read(paper5, damping, monkeypatch):
    """closed_loop attributes the undamped loop's poles at the first read of a mode, the same as
    modal_poles: its verdicts if stable (stable, unstable_modes) need none; if unstable, once."""
    import importlib

    from beamavc_core import state

    cl_module = importlib.import_module("beamavc_core.closed_loop")
    calls = []
    attribute = cl_module._attribute
    monkeypatch.setattr(cl_module, "_attribute", lambda eig: calls.append(eig) or attribute(eig))
    tip = closed_loop(paper5, damping, sensor=4, actuator=4, F=30.0, T=2.0)
    assert len(calls) == 1 and tip.stable_undamped and tip.unstable_modes_undamped == () and len(calls) == 1
    eager = cl_module.modal_poles(state.loop_eigensystem(paper5, None, 4, 4, 30.0, 2.0))
    assert len(calls) == 2 and tip.marginal_modes_undamped == () and len(calls) == 3
    for name in ("poles", "mode_poles", "mode_partner_poles", "sigma", "xi"):
        np.testing.assert_array_equal(getattr(tip.undamped, name), getattr(eager, name))
    assert len(calls) == 3
    paper = closed_loop(paper5, damping, sensor=4, actuator=0, F=66.8, T=20.7)
    assert paper.unstable_modes_undamped == (1, 3) and len(calls) == 5


def test_dominant_assignment_is_linear_sum_assignments_or_none():
    """The shortcut of modal_poles' assignment: where it answers, linear_sum_assignment agrees;
    a tie or two columns wanting one row leave it to linear_sum_assignment."""
    from scipy.optimize import linear_sum_assignment

    from beamavc_core.closed_loop import _dominant

    rng = np.random.default_rng(7)
    answered = 0
    for n, m in ((6, 6), (9, 5), (40, 40)):
        for _ in range(30):
            w = rng.random((n, m)) * 0.3
            w[rng.permutation(n)[:m], np.arange(m)] += rng.random(m) * 1.2
            rows, cols = _dominant(w)
            if rows is not None:
                answered += 1
                expected = linear_sum_assignment(-w)
                assert np.array_equal(rows, expected[0]) and np.array_equal(cols, expected[1])
    assert answered > 20
    tie = np.array([[1.0, 0.2], [1.0, 0.9]])
    assert _dominant(tie) == (None, None)
    crowded = np.array([[1.0, 0.9], [0.1, 0.2]])
    assert _dominant(crowded) == (None, None)


def test_owners_of_real_poles_are_linear_sum_assignments_or_none():
    """Two real poles per free mode: where the shortcut answers, linear_sum_assignment of the
    rows repeated twice gives every column the same owner (also for those columns picked among
    others); three columns wanting one row: None."""
    from scipy.optimize import linear_sum_assignment

    from beamavc_core.closed_loop import _owners

    rng = np.random.default_rng(11)
    answered = 0
    for m in (2, 5, 30):
        for _ in range(30):
            w = rng.random((m, 2 * m)) * 0.3
            w[np.repeat(rng.permutation(m), 2), rng.permutation(2 * m)] += 0.5 + rng.random(2 * m)
            owner = _owners(w)
            wider = np.hstack([w, rng.random((m, 3))])[:, order := rng.permutation(2 * m + 3)]
            among = _owners(wider, np.argsort(order)[:2 * m])  # the same columns among others
            assert (among is None) == (owner is None) and (owner is None or np.array_equal(among, owner))
            if owner is not None:
                answered += 1
                rows, cols = linear_sum_assignment(-np.repeat(w, 2, axis=0))
                assert np.array_equal(owner[cols], rows // 2)
    assert answered > 20
    assert _owners(np.array([[1.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])) is None


def _reference_modal_poles(lam, X):
    """modal_poles by its definition, one step at a time: each upper pole's conjugate is the lower
    pole nearest its mirror image; the units are those pairs and the real poles two by two; the
    attribution maximises the summed participation |X|² (each column scaled to sum 1) one-to-one
    (linear_sum_assignment) — over every pairing of up to four pairs of real poles, else the
    complex pairs first and then two real poles per free mode."""
    from itertools import permutations

    from scipy.optimize import linear_sum_assignment

    n = lam.size // 2
    weight = np.abs(X[:n]) ** 2 + np.abs(X[n:]) ** 2
    weight = weight / weight.sum(axis=0)
    tol = 1e-12 * np.abs(lam)
    upper = [i for i in range(2 * n) if lam[i].imag > tol[i]]
    lower = [i for i in range(2 * n) if lam[i].imag < -tol[i]]
    pairs = [(i, min(lower, key=lambda j: abs(lam[j] - np.conj(lam[i])))) for i in upper]
    real = sorted((i for i in range(2 * n) if abs(lam[i].imag) <= tol[i]), key=lambda i: -lam[i].real)
    real = real[:len(real) // 2 * 2]

    def best(units):
        w = np.array([[weight[k, a] + weight[k, b] for a, b in units] for k in range(n)]).reshape(n, len(units))
        rows, cols = linear_sum_assignment(-w)
        return w[rows, cols].sum(), {int(r): units[c] for r, c in zip(rows, cols)}

    if len(real) <= 8:
        splits = {tuple(sorted(tuple(sorted(p[2 * i:2 * i + 2])) for i in range(len(p) // 2)))
                  for p in permutations(real)}
        owner = max((best(pairs + [tuple(u) for u in s]) for s in sorted(splits)), key=lambda t: t[0])[1]
    else:
        owner = best(pairs)[1] if pairs else {}
        free = [k for k in range(n) if k not in owner]
        rows, cols = linear_sum_assignment(-np.repeat(weight[np.ix_(free, real)], 2, axis=0))
        for k in free:
            owner[k] = tuple(real[c] for r, c in sorted(zip(rows, cols), key=lambda t: t[1]) if r // 2 == free.index(k))
    mode, partner = np.empty(n, complex), np.empty(n, complex)
    for k, (a, b) in owner.items():
        if abs(lam[a].imag) <= tol[a] and lam[b].real > lam[a].real:
            a, b = b, a
        mode[k], partner[k] = lam[a], lam[b]
    return mode, partner


@pytest.mark.parametrize("n", [5, 12, 45, 120])
@pytest.mark.parametrize("damped", [True, False])
def test_modal_poles_follow_their_definition(n, damped):
    """Random loops (both solvers: the structured one from N = 40, LAPACK below, and LAPACK's
    layout at every N; the poles nudged so that conjugates are not exact), high gains that split
    pairs onto the real axis: the same attribution as the one-by-one definition."""
    import scipy.linalg as sla

    from beamavc_core import Rayleigh, state
    from beamavc_core.closed_loop import modal_poles

    rng = np.random.default_rng(n)
    md = modal_analysis(build_model(__import__("beamavc_core").Beam(), n))
    damping = Rayleigh() if damped else None
    cases = [(n - 1, n - 1, 30.0, 2.0), (n - 1, n - 1, 5e3, 300.0)] + [
        (int(rng.integers(n)), int(rng.integers(n)), float(rng.normal() * 10 ** rng.uniform(-1, 4)),
         float(rng.normal() * 10 ** rng.uniform(-2, 2.5))) for _ in range(5)]
    split = 0
    for r, q, F, T in cases:
        exact = state.loop_eigensystem(md, damping, r, q, F, T)
        nudged = exact.lam * (1.0 + 1e-14 * rng.normal(size=exact.lam.size))  # inexact conjugates
        for eig in (exact, state.Eigensystem(nudged, exact.X),
                    state.Eigensystem(*sla.eig(state.closed_loop_matrix(md, damping, r, q, F, T)))):
            got = modal_poles(eig)
            mode, partner = _reference_modal_poles(eig.lam, eig.X)
            np.testing.assert_array_equal(got.mode_poles, mode)
            np.testing.assert_array_equal(got.mode_partner_poles, partner)
            np.testing.assert_array_equal(got.poles, eig.lam[np.lexsort((eig.lam.imag, np.abs(eig.lam)))])
            split += int(np.count_nonzero(mode.imag == 0))
    assert split > 0
