"""Robustness: the pole shifts against exact scaling laws, margins and the delay margin on both plants."""
import numpy as np
import pytest

from beamavc_core import Beam, Rayleigh
from beamavc_core.closed_loop import closed_loop
from beamavc_core.delay import delay_margin, relative_residual
from beamavc_core.modal import modal_analysis
from beamavc_core.model import build_model
from beamavc_core.plant import plant_for
from beamavc_core.robustness import robustness

MODES5 = modal_analysis(build_model(Beam(), 5))


def _pole(F, T, mode=0):
    return complex(closed_loop(MODES5, None, sensor=4, actuator=0, F=F, T=T).damped.mode_poles[mode])


def test_pole_shifts_follow_the_scaling_laws():
    """Undamped: ρ(1+ε) is the nominal loop with T/√(1+ε), poles /√(1+ε); E(1+ε) is the
    nominal loop with F/(1+ε), T/√(1+ε), poles ·√(1+ε) (substitute s' = s√(1+ε))."""
    F, T = 70.9, 20.7
    rob = robustness(MODES5, None, sensor=4, actuator=0, F=F, T=T, mode=0)
    assert rob.nominal_pole == pytest.approx(_pole(F, T), rel=1e-12)
    for s in rob.shifts:
        k = s.factor
        if s.parameter == "density_kg_m3":
            ref = _pole(F, T / np.sqrt(k)) / np.sqrt(k)
        else:
            ref = _pole(F / k, T / np.sqrt(k)) * np.sqrt(k)
        assert s.pole == pytest.approx(ref, rel=1e-9)
    assert [s.factor for s in rob.shifts] == [0.95, 1.05, 0.95, 1.05]


@pytest.mark.parametrize("plant", ["model", "beam"])
def test_robustness_on_both_plants(plant):
    rob = robustness(MODES5, Rayleigh(), sensor=4, actuator=4, F=0.0, T=5.0, plant=plant)
    r = 4 if plant == "model" else 19
    ref = delay_margin(plant_for(MODES5, plant=plant).modes, Rayleigh(), sensor=r, actuator=r, F=0.0, T=5.0)
    assert rob.delay.critical_delay_s == pytest.approx(ref.critical_delay_s, rel=1e-12)
    assert np.isfinite(rob.margins.stability_margin) and all(s.stable for s in rob.shifts)
    assert all(0 < s.shift_per_s < 0.2 * abs(rob.nominal_pole) for s in rob.shifts)


def test_delayed_pole_shifts_are_roots_of_the_delayed_loop():
    rob = robustness(MODES5, Rayleigh(), sensor=4, actuator=4, F=0.0, T=5.0, delay_s=2e-3)
    assert rob.delay.delay_s == 2e-3 and rob.delay.stable_at_delay
    assert relative_residual(MODES5, Rayleigh(), sensor=4, actuator=4, F=0.0, T=5.0, delay_s=2e-3,
                             s=rob.nominal_pole) < 1e-8
    assert all(0 < s.shift_per_s < 0.2 * abs(rob.nominal_pole) for s in rob.shifts)
