"""H_rq by modal sum against direct solves and python-control; margins against python-control."""
import control
import numpy as np
import pytest

from beamavc_core import (closed_loop, closed_loop_ss, frequency_response, loop_margins, open_loop_ss,
                          receptance)

from .conftest import loop_matrices


@pytest.mark.parametrize("damped", [False, True])
def test_modal_sum_equals_direct_inverse(paper5, damping, damped):
    """H(s) = [(M s² + C s + K)⁻¹]_rq, eq. 15, at complex points."""
    m = paper5.model
    d = damping if damped else None
    C = damping.matrix(m) if damped else np.zeros((5, 5))
    for s in [3j, -2 + 150j, 40 + 900j, 1.5]:
        direct = np.linalg.inv(m.M * s ** 2 + C * s + m.K)
        for r, q in [(4, 0), (2, 2), (0, 3)]:
            assert receptance(paper5, d, sensor=r, actuator=q, s=s) == pytest.approx(direct[r, q], rel=1e-10)


def test_frequency_response_matches_python_control(paper5, damping):
    w = np.geomspace(10, 2e4, 200)
    ours = frequency_response(paper5, damping, sensor=4, actuator=0, omega_rad_s=w)
    theirs = open_loop_ss(paper5, damping, inputs=0, outputs=4)(1j * w)
    np.testing.assert_allclose(ours, np.squeeze(theirs), rtol=1e-8)


@pytest.mark.parametrize("n_elems", [5, 20])
def test_statespace_poles_equal_closed_loop_poles(n_elems, damping):
    from beamavc_core import build_model, modal_analysis
    md = modal_analysis(build_model(n=n_elems))
    F, T = 50.0, 10.0
    cl = closed_loop(md, damping, sensor=n_elems - 1, actuator=0, F=F, T=T)
    ss = closed_loop_ss(md, damping, sensor=n_elems - 1, actuator=0, F=F, T=T)
    theirs = np.sort_complex(control.poles(ss))
    np.testing.assert_allclose(np.sort_complex(cl.poles), theirs, rtol=1e-7)
    assert control.poles(open_loop_ss(md, damping)).real.max() < 0


def test_closed_loop_ss_matrices_are_eq28(paper5, damping):
    K, C = loop_matrices(paper5.model, damping, 4, 0, 66.8, 20.7)
    ss = closed_loop_ss(paper5, damping, sensor=4, actuator=0, F=66.8, T=20.7)
    Minv = np.linalg.inv(paper5.model.M)
    np.testing.assert_allclose(ss.A[5:, :5], -Minv @ K)
    np.testing.assert_allclose(ss.A[5:, 5:], -Minv @ C)


def test_margins_match_python_control(paper5, damping):
    """python-control's own stability_margins works at N = 5 (not past N ≈ 20)."""
    for F, T in [(70.89, 20.71), (5.0, 0.5), (200.0, 2.0)]:
        L = control.ss2tf(open_loop_ss(paper5, damping, inputs=0, outputs=4)) * control.tf([T, F], [1])
        gm, pm, sm, wpc, wgc, _ = control.stability_margins(L)
        ours = loop_margins(paper5, damping, sensor=4, actuator=0, F=F, T=T)
        assert ours.gain_margin == pytest.approx(gm, rel=1e-6)
        assert ours.phase_margin_deg == pytest.approx(pm, rel=1e-6, abs=1e-6)
        assert ours.stability_margin == pytest.approx(sm, rel=5e-3)  # ours on a grid
        if np.isfinite(gm):
            assert ours.phase_crossover_rad_s == pytest.approx(wpc, rel=1e-6)
