"""Model fidelity: lumped frequencies against the Euler–Bernoulli cantilever."""
import numpy as np
import pytest

from beamavc_core import ParameterError, euler_bernoulli_frequencies_hz, fidelity_curves


def test_consistent_converges_and_paper_is_sqrt3(beam):
    fc = fidelity_curves(beam, range(3, 201), modes=3)
    n = fc.n_values[:, None]
    assert fc.ratio["consistent"].shape == (198, 3)
    assert np.all(np.abs(fc.ratio["consistent"] - 1) < 1.1 / n)
    np.testing.assert_allclose(fc.ratio["paper"], np.sqrt(3) * fc.ratio["consistent"], rtol=1e-6)
    np.testing.assert_allclose(fc.euler_bernoulli_hz, euler_bernoulli_frequencies_hz(beam, 3))


def test_matches_modal_analysis_at_n10(beam):
    from beamavc_core import build_model, modal_analysis
    fc = fidelity_curves(beam, [10], modes=2)
    f = modal_analysis(build_model(beam, 10)).f_hz[:2]
    np.testing.assert_allclose(fc.ratio["paper"][0], f / fc.euler_bernoulli_hz, rtol=1e-9)


@pytest.mark.parametrize("n_values,modes", [([2, 5], 3), ([], 1), ([201], 1), ([5.5], 1), ([5], 0)])
def test_bad_fidelity_inputs(beam, n_values, modes):
    with pytest.raises((ParameterError, TypeError)):
        fidelity_curves(beam, n_values, modes)
