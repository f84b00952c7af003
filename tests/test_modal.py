"""Modal analysis against the paper's Tab. 1 and Euler–Bernoulli theory."""
import numpy as np
import pytest

from beamavc_core import build_model, euler_bernoulli_frequencies_hz, modal_analysis
from beamavc_core.modal import cantilever_roots

from .reference import PAPER_TAB1_HZ, TAB1_RTOL_MODES_1_TO_6, TAB1_RTOL_MODES_7_TO_10


@pytest.mark.parametrize("n", [1, 2, 10, 60, 200])
def test_mass_normalised_eigenvectors(n):
    md = modal_analysis(build_model(n=n))
    V, M, K = md.shapes, md.model.M, md.model.K
    np.testing.assert_allclose(V.T @ M @ V, np.eye(n), atol=1e-9)
    scale = np.abs(K @ V).max()
    np.testing.assert_allclose(K @ V, M @ V @ np.diag(md.omega_rad_s ** 2), atol=1e-9 * scale)
    assert np.all(np.diff(md.omega_rad_s) > 0)
    assert np.all(md.shapes[-1] >= 0)


def test_tab1_reproduced():
    """Steel (the paper omits E, ρ) against the paper's printed Tab. 1: modes 1–6 within 0.8 %,
    7–10 within 3.22 % (the README's claims; measured 0.787 % and 3.213 %)."""
    f = modal_analysis(build_model(n=10)).f_hz
    np.testing.assert_allclose(f[:6], PAPER_TAB1_HZ[:6], rtol=TAB1_RTOL_MODES_1_TO_6)
    np.testing.assert_allclose(f[6:], PAPER_TAB1_HZ[6:], rtol=TAB1_RTOL_MODES_7_TO_10)


def test_node_counts_are_mode_number_minus_one():
    md = modal_analysis(build_model(n=30))
    np.testing.assert_array_equal(md.node_counts, np.arange(30))


def test_cantilever_roots_match_the_literature():
    np.testing.assert_allclose(cantilever_roots(4), [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349],
                               rtol=1e-9)
    assert cantilever_roots(12)[-1] == pytest.approx(11.5 * np.pi, rel=1e-9)


def test_consistent_model_converges_to_euler_bernoulli(beam):
    """Ratio f_n/f_EB → 1 like 1 − 1/N; the paper's K_δ = 3EI/ΔL tends to √3 × EB instead."""
    eb = euler_bernoulli_frequencies_hz(beam, 3)
    prev = None
    for n in (10, 50, 200):
        ratio = modal_analysis(build_model(beam, n, "consistent")).f_hz[:3] / eb
        assert np.all(np.abs(ratio - 1) < 1.1 / n)
        if prev is not None:
            assert np.all(np.abs(ratio - 1) < np.abs(prev - 1))
        prev = ratio
    paper = modal_analysis(build_model(beam, 200, "paper")).f_hz[:3] / eb
    # K is ill-conditioned (cond ~ N⁴ ≈ 2e9 at N = 200): ω_1 is good to ~1e-7 relative
    np.testing.assert_allclose(paper, np.sqrt(3) * prev, rtol=1e-6)


def test_residue_is_product_of_shape_entries():
    md = modal_analysis(build_model(n=10))
    np.testing.assert_allclose(md.residue(9, 0), md.shapes[9] * md.shapes[0])
    assert md.residue(9, 0)[0] == pytest.approx(0.146, abs=0.002)  # the paper's Tab. 2, mode 1
