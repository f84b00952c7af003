"""Property-based: valid inputs give finite designs whose closed loop has the asked-for pole (or a
refusal in words); invalid inputs a BeamAVCError naming the argument; simulations stay finite.

The strategies draw valid cases directly, so most examples reach the real assertions: each test
counts its outcomes (also as hypothesis events: `pytest --hypothesis-show-statistics`) and
requires that share. Measured on 2026-12-14: 95–100 % of design examples, all the others. The
examples are derandomized (the same every run): a random draw once left 78 % (2026-12-22), and a
share that depends on the draw would make the suite flaky.
"""
import math
from collections import Counter

import numpy as np
from hypothesis import event, given, settings
from hypothesis import strategies as st

from beamavc_core import BeamAVCError, DesignError, Rayleigh, build_model, closed_loop, design_pd, modal_analysis
from beamavc_core.scenario import Scenario
from beamavc_core.simulate import simulate

MIN_REACHED = 0.8  # share of examples that must reach the assertions after the design


def record(outcomes: Counter, outcome: str) -> None:
    outcomes[outcome] += 1
    event(outcome)


def assert_refused_naming(outcomes: Counter, name: str, call, **kwargs) -> None:
    """call(**kwargs) must raise a BeamAVCError whose message names the argument `name`."""
    try:
        call(**kwargs)
    except BeamAVCError as exc:
        record(outcomes, "reached")
        assert name in str(exc), str(exc)
        return
    raise AssertionError(f"{call.__name__} accepted {kwargs}")


def assert_mostly_reached(outcomes: Counter) -> None:
    share = outcomes["reached"] / max(sum(outcomes.values()), 1)
    print(f"{share:.0%} of the examples reached the assertions: {dict(outcomes)}")  # shown with -s
    assert share >= MIN_REACHED, f"only {share:.0%} of the examples reached the assertions: {dict(outcomes)}"


@st.composite
def design_cases(draw):
    """A valid design request: N, sensor, actuator (0-based), a mode among the first five, a decay
    rate from 0.1 s⁻¹ to 10 % of the mode's frequency, Ω = ω_d or within ±25 % of it."""
    n = draw(st.integers(1, 40))
    r, q = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
    d = draw(st.integers(0, min(n, 5) - 1))
    omega_d = float(modes_of(n).omega_rad_s[d])
    sigma = draw(st.floats(0.1, max(0.1 * omega_d, 0.2)))
    omega = draw(st.one_of(st.none(), st.floats(0.8 * omega_d, 1.25 * omega_d)))
    return n, r, q, d, sigma, omega


_MODES: dict = {}


def modes_of(n: int):
    if n not in _MODES:
        _MODES[n] = modal_analysis(build_model(n=n))
    return _MODES[n]


def test_valid_designs_place_their_pole():
    outcomes = Counter()

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(case=design_cases())
    def check(case):
        n, r, q, d, sigma, omega = case
        md = modes_of(n)
        try:
            des = design_pd(md, sensor=r, actuator=q, mode=d, sigma_per_s=sigma, omega_rad_s=omega)
        except DesignError as exc:  # e.g. r or q on a node of mode d: refused in words
            record(outcomes, "refused")
            assert f"mode {d + 1}" in str(exc)
            return
        record(outcomes, "reached")
        assert math.isfinite(des.F) and math.isfinite(des.T)
        assert des.target == complex(-sigma, omega if omega is not None else md.omega_rad_s[d])
        cl = closed_loop(md, Rayleigh(), sensor=r, actuator=q, F=des.F, T=des.T)
        assert np.all(np.isfinite(cl.poles)) and np.all(np.isfinite(cl.sigma_closed))
        assert np.min(np.abs(cl.poles_undamped - des.target)) <= 1e-6 * abs(des.target)

    check()
    assert_mostly_reached(outcomes)


# each argument with values outside what it allows (whatever the exact limits become)
BAD_DESIGN_ARGUMENTS = {
    "sensor": st.one_of(st.integers(-10**6, -1), st.integers(5, 10**6)),
    "actuator": st.one_of(st.integers(-10**6, -1), st.integers(5, 10**6)),
    "mode": st.one_of(st.integers(-10**6, -1), st.integers(5, 10**6)),
    "sigma_per_s": st.one_of(st.floats(max_value=0.0), st.floats(min_value=1e9), st.just(math.nan)),
    "omega_rad_s": st.one_of(st.floats(max_value=0.0), st.floats(min_value=1e9), st.just(math.nan)),
}


def test_invalid_design_arguments_are_named():
    outcomes = Counter()

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(name=st.sampled_from(sorted(BAD_DESIGN_ARGUMENTS)), data=st.data())
    def check(name, data):
        value = data.draw(BAD_DESIGN_ARGUMENTS[name], label=name)
        args = dict(sensor=4, actuator=0, mode=0, sigma_per_s=5.0) | {name: value}
        assert_refused_naming(outcomes, name, design_pd, modes=modes_of(5), **args)

    check()
    assert_mostly_reached(outcomes)


def test_invalid_n_is_named():
    outcomes = Counter()

    @settings(max_examples=30, deadline=None, derandomize=True)
    @given(n=st.one_of(st.integers(-10**6, 0), st.integers(201, 10**6),
                       st.floats(allow_nan=True).filter(lambda x: not float(x).is_integer())))
    def check(n):
        assert_refused_naming(outcomes, "n ", build_model, n=n)

    check()
    assert_mostly_reached(outcomes)


def test_simulation_finite_or_reported():
    outcomes = Counter()

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(F=st.floats(-1e4, 1e4), T=st.floats(-100, 100), alpha=st.floats(0, 5), beta=st.floats(0, 1e-4),
           kind=st.sampled_from(["release", "impulse", "step", "harmonic"]), freq=st.floats(0.5, 500),
           method=st.sampled_from(["exact", "newmark"]))
    def check(F, T, alpha, beta, kind, freq, method):
        md = modes_of(4)
        try:
            res = simulate(md, Rayleigh(alpha, beta),
                           Scenario(kind, force_n=1.0, frequency_hz=freq if kind == "harmonic" else None),
                           sensor=3, actuator=0, F=F, T=T, duration_s=2.0, dt_s=2e-3, method=method)
        except BeamAVCError as exc:
            record(outcomes, "refused")
            assert "frequency_hz" in str(exc)
            return
        record(outcomes, "reached")
        for arr in (res.y_m, res.v_m_s, res.control_force_n):
            assert np.all(np.isfinite(arr))
        assert res.diverged == (res.t_s.size < 1001)
        assert np.abs(res.y_m).max(initial=0) <= 0.5

    check()
    assert_mostly_reached(outcomes)
