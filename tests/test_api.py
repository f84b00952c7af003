"""The core's API: `modes, damping` first, options keyword-only, one default per option,
one `design_on` spelling, validation at every entry point, one stability definition."""
import inspect

import numpy as np
import pytest

import beamavc_core as core
from beamavc_core import ParameterError, ParameterTypeError, defaults
from beamavc_core.cli import build_parser
from beamavc_core.simulate import newmark_stepping

from .conftest import loop_matrices, physical_state_matrix

LOOP = dict(sensor=4, actuator=0, F=66.8, T=20.7)


def entry_points(modes, damping):
    """name -> call with every argument valid, for one (modes, damping)."""
    sc = core.Scenario()
    return {
        "closed_loop": lambda: core.closed_loop(modes, damping, **LOOP),
        "loop_margins": lambda: core.loop_margins(modes, damping, **LOOP),
        "design_pd": lambda: core.design_pd(modes, damping, sensor=4, actuator=0, mode=0, sigma_per_s=5.0),
        "receptance": lambda: core.receptance(modes, damping, sensor=4, actuator=0, s=1j),
        "frequency_response": lambda: core.frequency_response(modes, damping, sensor=4, actuator=0,
                                                              omega_rad_s=[1.0, 2.0]),
        "simulate": lambda: core.simulate(modes, damping, sc, **LOOP, duration_s=0.01, dt_s=1e-3),
        "closed_form_response": lambda: core.closed_form_response(modes, damping, sc, **LOOP),
        "newmark_stepping": lambda: newmark_stepping(modes, damping, sc, **LOOP, duration_s=0.01, dt_s=1e-3),
        "placement_map": lambda: core.placement_map(modes, damping, mode=0, sigma_per_s=5.0),
        "stability_region": lambda: core.stability_region(modes, damping, sensor=4, actuator=0,
                                                          F_range=(0, 1), T_range=(0, 1), points=(2, 2)),
        "open_loop_ss": lambda: core.open_loop_ss(modes, damping),
        "closed_loop_ss": lambda: core.closed_loop_ss(modes, damping, **LOOP),
    }


@pytest.mark.parametrize("name", list(entry_points(None, None)))
def test_every_entry_point_names_a_bad_modes_or_damping(paper5, damping, name):
    entry_points(paper5, damping)[name]()  # valid: runs
    with pytest.raises(ParameterTypeError, match="modes must be a ModalResult"):
        entry_points(None, damping)[name]()
    with pytest.raises(ParameterTypeError, match="damping must be a Rayleigh or None"):
        entry_points(paper5, [0.159, 4.11e-5])[name]()


@pytest.mark.parametrize("name", ["closed_loop", "loop_margins", "design_pd", "receptance", "simulate",
                                  "closed_form_response", "placement_map", "stability_region", "closed_loop_ss"])
def test_options_are_keyword_only(paper5, damping, name):
    fn = getattr(core, name)
    params = list(inspect.signature(fn).parameters.values())
    leading = [p.name for p in params if p.kind is not inspect.Parameter.KEYWORD_ONLY]
    assert leading in (["modes", "damping"], ["modes", "damping", "scenario"]), leading


def test_zero_gain_loop_validates_its_indices(paper5, damping):
    """closed_loop(modes, damping, 99, -7, 0, 0) used to pass through the zero-gain cache path."""
    with pytest.raises(TypeError):
        core.closed_loop(paper5, damping, 99, -7, 0, 0)
    with pytest.raises(ParameterError, match=r"sensor = 99 .*allowed: 0 to 4"):
        core.closed_loop(paper5, damping, sensor=99, actuator=-7, F=0, T=0)
    with pytest.raises(ParameterError, match="actuator = -7"):
        core.closed_loop(paper5, damping, sensor=0, actuator=-7, F=0.0, T=0.0)


@pytest.mark.parametrize("call,match", [
    (lambda: core.Scenario(element="a"), "element must be an integer"),
    (lambda: core.Scenario(element=2.0), "element must be an integer"),
    (lambda: core.build_model(n=5.0), "n must be an integer"),
    (lambda: core.build_model(beam="steel"), "beam must be a Beam"),
    (lambda: core.modal_analysis("model"), "model must be a LumpedModel"),
    (lambda: core.self_weight_deflection(None), "model must be a LumpedModel"),
    (lambda: core.tip_force_deflection(None), "model must be a LumpedModel"),
    (lambda: core.euler_bernoulli_tip_deflection_m(None), "beam must be a Beam"),
])
def test_foreign_types_are_named(call, match):
    with pytest.raises(ParameterTypeError, match=match):
        call()


@pytest.mark.parametrize("avc", ["off", "on", 0, 1, None])
def test_avc_must_be_a_bool(paper5, damping, avc):
    """simulate(..., avc='off') ran with AVC on."""
    with pytest.raises(ParameterTypeError, match="avc must be True or False"):
        core.simulate(paper5, damping, core.Scenario(), **LOOP, avc=avc, duration_s=0.01, dt_s=1e-3)
    off = core.simulate(paper5, damping, core.Scenario(), **LOOP, avc=False, duration_s=0.01, dt_s=1e-3)
    assert not off.avc and np.all(off.control_force_n == 0)


def test_one_design_on_spelling(paper5, damping):
    args = dict(sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    for design_on in defaults.DESIGN_ON:
        d = core.design_pd(paper5, damping, **args, design_on=design_on)
        assert d.design_on == design_on
        pm = core.placement_map(paper5, damping, mode=0, sigma_per_s=5.0, design_on=design_on)
        assert pm.design_on == design_on and pm.F[4, 0] == pytest.approx(d.F, rel=1e-9)
    for bad in ("yes", True, "Damped"):
        with pytest.raises(ParameterError, match="design_on"):
            core.design_pd(paper5, damping, **args, design_on=bad)
    with pytest.raises(ParameterError, match="design_on = 'damped' needs a damping"):
        core.design_pd(paper5, None, **args, design_on="damped")
    assert build_parser().parse_args(["design", "--sensor=1", "--actuator=1", "--sigma=1"]).design_on == "undamped"


def test_one_default_dt_and_method():
    for fn in (core.simulate, core.closed_form_response, core.ClosedFormResponse, newmark_stepping):
        params = inspect.signature(fn).parameters
        assert params["dt_s"].default == defaults.DT_S
        if "method" in params:
            assert params["method"].default == defaults.DEFAULT_METHOD
    args = build_parser().parse_args(["simulate", "--sensor=1", "--actuator=1", "--sigma=1"])
    assert (args.dt, args.method, args.duration) == (defaults.DT_S, defaults.DEFAULT_METHOD, defaults.DURATION_S)


def test_undamped_loop_without_control_is_marginally_stable(paper5):
    """Poles on the jω axis: stable (nothing grows), marginal in every mode, none unstable."""
    cl = core.closed_loop(paper5, None, sensor=4, actuator=0, F=0.0, T=0.0)
    np.testing.assert_allclose(cl.poles.real, 0.0, atol=0)
    assert cl.stable and cl.stable_undamped and cl.unstable_modes == ()
    assert cl.marginal_modes == tuple(range(5)) == cl.marginal_modes_undamped
    damped = core.closed_loop(paper5, core.Rayleigh(), sensor=4, actuator=0, F=0.0, T=0.0)
    assert damped.stable and damped.marginal_modes == () and damped.marginal_modes_undamped == tuple(range(5))


@pytest.mark.parametrize("seed", range(6))
def test_unstable_modes_nonempty_exactly_when_a_pole_grows(damping, seed):
    """Against the eigenvalues of the dense physical eq. 28 matrix, random loops both sides."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    md = core.modal_analysis(core.build_model(n=n))
    for _ in range(20):
        r, q = (int(x) for x in rng.integers(0, n, 2))
        F, T = float(rng.normal(0, 3e3)), float(rng.normal(0, 30))
        for damp in (damping, None):
            cl = core.closed_loop(md, damp, sensor=r, actuator=q, F=F, T=T)
            ref = np.linalg.eigvals(physical_state_matrix(md.model, *loop_matrices(md.model, damp, r, q, F, T)))
            grows = ref.real.max() > 1e-7 * np.abs(ref).max()
            if abs(ref.real.max()) > 1e-6 * np.abs(ref).max():  # clear of the rounding band
                assert cl.damped.stable == (not grows)
            assert bool(cl.damped.unstable_modes()) == (not cl.damped.stable)
