"""The real-beam, controller and delay functions follow the core's API: `modes, damping`
(and a scenario) first, the rest keyword-only, a bad `modes` or `damping` named."""
import inspect

import pytest

from beamavc_core import (
    ParameterTypeError,
    Rayleigh,
    Scenario,
    compare,
    controllers,
    delay,
    judge,
    robustness,
)

LOOP = {"sensor": 4, "actuator": 4, "F": 0.0, "T": 5.0}
C = controllers.dvf(5.0)


def entry_points(modes, damping):
    sc = Scenario()
    return {
        "compare_plants": lambda: judge.compare_plants(modes, damping, **LOOP),
        "design_pd_delayed": lambda: delay.design_pd_delayed(modes, damping, sensor=4, actuator=0, mode=0,
                                                             sigma_per_s=5.0, delay_s=1e-3),
        "delayed_poles": lambda: delay.delayed_poles(modes, damping, **LOOP, delay_s=1e-3),
        "delay_margin": lambda: delay.delay_margin(modes, damping, **LOOP),
        "simulate_delayed": lambda: delay.simulate_delayed(modes, damping, sc, **LOOP, delay_s=1e-3,
                                                           duration_s=0.01, dt_s=1e-4),
        "controller_loop": lambda: controllers.controller_loop(modes, damping, controller=C, sensor=4, actuator=4),
        "controller_response": lambda: controllers.controller_response(
            modes, damping, sc, controller=C, sensor=4, actuator=4, duration_s=0.01, dt_s=1e-3),
        "tuned": lambda: controllers.tuned(modes, damping, kind="dvf", sensor=4, actuator=4, mode=0),
        "default_controllers": lambda: compare.default_controllers(modes, damping, sensor=4, actuator=4, mode=0,
                                                                   sigma_per_s=5.0),
        "compare_controllers": lambda: compare.compare_controllers(modes, damping, controllers=(C,), sensor=4,
                                                                   actuator=4, duration_s=0.01),
        "robustness": lambda: robustness.robustness(modes, damping, **LOOP),
    }


@pytest.mark.parametrize("name", list(entry_points(None, None)))
def test_entry_point_names_a_bad_modes_or_damping(paper5, name):
    entry_points(paper5, Rayleigh())[name]()  # valid: runs
    with pytest.raises(ParameterTypeError, match="modes must be a ModalResult"):
        entry_points(None, Rayleigh())[name]()
    with pytest.raises(ParameterTypeError, match="damping must be a Rayleigh or None"):
        entry_points(paper5, [0.159, 4.11e-5])[name]()


@pytest.mark.parametrize("fn", [judge.compare_plants, delay.design_pd_delayed, delay.delayed_poles,
                                delay.delay_margin, delay.simulate_delayed, controllers.controller_loop,
                                controllers.controller_response, controllers.tuned, controllers.best_gain,
                                compare.default_controllers, compare.compare_controllers, robustness.robustness])
def test_options_are_keyword_only(fn):
    params = list(inspect.signature(fn).parameters.values())
    leading = [p.name for p in params if p.kind is not inspect.Parameter.KEYWORD_ONLY]
    assert leading in (["modes", "damping"], ["modes", "damping", "scenario"]), leading
