"""Warm-started chains (beamavc_core.warmstart): every pole of every loop against LAPACK's."""
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from beamavc_core import Rayleigh, build_model, design_pd, modal_analysis, state, warmstart
from beamavc_core.damping import modal_decay


def test_chains_give_every_pole_of_large_gain_loops():
    """Designs with r = 1 (at the clamp: tiny residues, large gains) along q at N = 30, where the
    slow overdamped roots crowd: two chains; LAPACK only for each chain's first loop."""
    md, damping = modal_analysis(build_model(n=30)), Rayleigh()
    V, w = md.shapes, md.omega_rad_s
    q = np.arange(30)
    designs = [design_pd(md, sensor=0, actuator=int(k), mode=0, sigma_per_s=5.0) for k in q]
    F, T = np.array([d.F for d in designs]), np.array([d.T for d in designs])
    assert np.abs(F).max() > 1e3  # large gains: the loops the abscissa plan leaves unsettled

    def lapack(k):
        return np.linalg.eigvals(state.closed_loop_matrix(md, damping, 0, int(q[k]), F[k], T[k]))

    asked = []

    def dense(idx):
        asked.extend(int(i) for i in idx)
        return np.array([lapack(i) for i in idx])

    chain = (q >= 15).astype(int)
    poles = warmstart.chain_poles(w, modal_decay(w, damping), V[0] * V[q], F, T, chain, dense)
    assert sorted(asked)[:2] == [0, 15] and len(asked) < 6
    for k in range(q.size):
        ref = lapack(k)
        i, j = linear_sum_assignment(np.abs(poles[k][:, None] - ref[None, :]))
        assert np.abs(poles[k][i] - ref[j]).max() <= 1e-9 * np.abs(ref).max()
        assert poles[k].real.max() == pytest.approx(ref.real.max(), rel=1e-9, abs=1e-9)
