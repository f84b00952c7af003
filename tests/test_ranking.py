"""Placement ranking against an independent brute force: design_pd, closed_loop and simulate
one pair at a time, sorted by the documented criteria."""
import numpy as np
import pytest

from beamavc_core import (DesignError, ParameterError, Rayleigh, Scenario, build_model, closed_loop,
                          design_pd, modal_analysis, placement_map, simulate)
from beamavc_core.ranking import RANK_DIGITS, rank_placements

DURATION_S, DT_S = 0.5, 1e-3


def brute_force(modes, damping, scenario, mode, sigma):
    """Every ordered stable pair: (key, r, q, numbers) from the one-by-one core functions."""
    rows = []
    for r in range(modes.n):
        for q in range(modes.n):
            try:
                d = design_pd(modes, sensor=r, actuator=q, mode=mode, sigma_per_s=sigma)
            except DesignError:
                continue
            cl = closed_loop(modes, damping, sensor=r, actuator=q, F=d.F, T=d.T)
            if not cl.stable:
                continue
            sim = simulate(modes, damping, scenario, sensor=r, actuator=q, F=d.F, T=d.T,
                           duration_s=DURATION_S, dt_s=DT_S, method="exact")
            peak = float(np.abs(sim.control_force_n).max())
            second = float(np.sort(cl.sigma_closed)[1])
            meets = bool(cl.sigma_closed[mode] >= sigma * (1 - 1e-9))
            key = (not meets, float(f"{peak:.{RANK_DIGITS}g}"), -float(f"{second:.{RANK_DIGITS}g}"))
            rows.append((key, r, q, dict(F=d.F, T=d.T, peak=peak, second=second, meets=meets,
                                         worst=-cl.spectral_abscissa, mode=cl.sigma_closed[mode])))
    return sorted(rows, key=lambda row: row[:3])


@pytest.mark.parametrize("n, element, with_map_peak", [(5, None, True), (6, 2, False), (10, None, True)])
def test_ranking_equals_the_brute_force(n, element, with_map_peak):
    modes = modal_analysis(build_model(n=n))
    damping, scenario = Rayleigh(), Scenario(kind="release", element=element, force_n=9.81)
    pm = placement_map(modes, damping, mode=0, sigma_per_s=5.0, scenario=scenario if with_map_peak else None,
                       duration_s=DURATION_S, dt_s=DT_S)
    ranked = rank_placements(pm, modes, damping, scenario=scenario, duration_s=DURATION_S, dt_s=DT_S,
                             limit=200)
    ref = brute_force(modes, damping, scenario, 0, 5.0)
    # one entry per group of equal keys, in the brute force's order, ties named
    groups = {}
    for key, r, q, _ in ref:
        groups.setdefault(key, []).append((r, q))
    assert [(e.sensor, e.actuator) for e in ranked] == [pairs[0] for pairs in groups.values()]
    assert [e.ties for e in ranked] == [tuple(pairs[1:]) for pairs in groups.values()]
    numbers = {(r, q): x for _, r, q, x in ref}
    for e in ranked:
        x = numbers[(e.sensor, e.actuator)]
        assert e.F == pytest.approx(x["F"], rel=1e-9) and e.T == pytest.approx(x["T"], rel=1e-9)
        assert e.peak_control_force_n == pytest.approx(x["peak"], rel=1e-7)
        assert e.second_slowest_decay_per_s == pytest.approx(x["second"], rel=1e-7)
        assert e.worst_decay_per_s == pytest.approx(x["worst"], rel=1e-7)
        assert e.mode_decay_per_s == pytest.approx(x["mode"], rel=1e-7)
        assert e.meets_target == x["meets"]


def test_ties_are_one_entry():
    """Without a load case two mirrored pairs (r, q), (q, r) share every criterion: one entry."""
    modes = modal_analysis(build_model(n=6))
    pm = placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0)
    ranked = rank_placements(pm, modes, Rayleigh(), limit=50)
    keys = [e.key() for e in ranked]
    assert len(set(keys)) == len(keys)
    off_diagonal = [e for e in ranked if e.sensor != e.actuator]
    assert off_diagonal and all(e.ties == ((e.actuator, e.sensor),) for e in off_diagonal)
    assert all(e.peak_control_force_n is None for e in ranked)


def test_the_clamp_is_no_longer_recommended_for_the_paper_case():
    """Issue 9: r = q = 1 (at the clamp) was listed first with F = −1072 N/m; effort now decides."""
    modes = modal_analysis(build_model(n=10))
    pm = placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0, scenario=Scenario())
    ranked = rank_placements(pm, modes, Rayleigh(), limit=8)
    assert all(e.meets_target for e in ranked)
    assert all(0 not in (e.sensor, e.actuator) for e in ranked)
    peaks = [e.peak_control_force_n for e in ranked]
    assert peaks == sorted(peaks)
    clamp = rank_placements(pm, modes, Rayleigh(), limit=10_000)
    assert any((e.sensor, e.actuator) == (0, 0) or (0, 0) in e.ties for e in clamp)


def test_bad_input_is_named():
    modes = modal_analysis(build_model(n=4))
    pm = placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0)
    with pytest.raises(ParameterError, match="limit"):
        rank_placements(pm, modes, Rayleigh(), limit=0)
    with pytest.raises(ParameterError, match="N = 4"):
        rank_placements(pm, modal_analysis(build_model(n=5)), Rayleigh())
    with pytest.raises(ParameterError, match="forced"):
        rank_placements(pm, modes, Rayleigh(), scenario=Scenario(kind="step"))


@pytest.mark.parametrize("n, first, second", [(5, (4, 5), (5, 5)), (10, (8, 10), (9, 10))])
def test_cli_sweep_ranks_the_paper_case(n, first, second, capsys):
    """The README's finding (regression values, 1-based; the order itself is proven by the brute
    force above): the actuator at the tip with the sensor a little inboard needs the least force."""
    import json

    from beamavc_core.cli import main

    assert main(["sweep", "--n", str(n), "--sigma", "5", "--rank", "3", "--json"]) == 0
    ranked = json.loads(capsys.readouterr().out)["ranked"]
    modes = modal_analysis(build_model(n=n))
    ref = rank_placements(placement_map(modes, Rayleigh(), mode=0, sigma_per_s=5.0, scenario=Scenario()),
                          modes, Rayleigh(), limit=3)
    assert [(e["sensor"], e["actuator"]) for e in ranked] == [(e.sensor + 1, e.actuator + 1) for e in ref]
    assert (ranked[0]["sensor"], ranked[0]["actuator"]) == first
    assert (ranked[1]["sensor"], ranked[1]["actuator"]) == second
    assert all(e["meets_target"] and e["ties"] == [] for e in ranked)
    assert main(["sweep", "--n", "4", "--sigma", "5", "--rank", "-1"]) == 2
    assert "--rank = -1" in capsys.readouterr().err
