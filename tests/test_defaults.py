"""One source of defaults and limits (beamavc_core/defaults.py), read by every layer."""
import dataclasses

import pytest

import beamavc_core as core
from app.params import Params, problems
from beamavc_core import defaults as D
from beamavc_core.cli import build_parser
from beamavc_core.export import BEAM_FIELDS


def test_paper_values_are_the_papers():
    """The values printed in the paper (Section 5 and the Rayleigh fit), not our outputs."""
    assert (D.ALPHA_PER_S, D.BETA_S) == (0.159, 4.11e-5)
    assert (D.PAPER_F_N_M, D.PAPER_T_N_S_M, D.PAPER_SIGMA_PER_S) == (66.8, 20.7, 5.0)
    assert (D.PAPER_N, D.PAPER_SENSOR + 1, D.PAPER_ACTUATOR + 1, D.PAPER_MODE + 1) == (5, 5, 1, 1)
    assert (D.MIN_ELEMENTS, D.MAX_ELEMENTS) == (1, 200)


def test_core_cli_and_params_share_the_defaults():
    assert core.Rayleigh() == core.Rayleigh(D.ALPHA_PER_S, D.BETA_S)
    p = Params()
    assert (p.alpha_per_s, p.beta_s, p.n, p.newmark_dt_s, p.method, p.duration_s, p.design_on) == (
        D.ALPHA_PER_S, D.BETA_S, D.DEFAULT_ELEMENTS, D.DT_S, D.DEFAULT_METHOD, D.DURATION_S, D.DEFAULT_DESIGN_ON)
    assert p.beam == tuple(getattr(core.Beam(), f) for f in BEAM_FIELDS)
    args = build_parser().parse_args(["simulate", "--sensor=1", "--actuator=1", "--sigma=1"])
    assert (args.alpha, args.beta, args.n, args.length, args.E, args.rho) == (
        D.ALPHA_PER_S, D.BETA_S, D.DEFAULT_ELEMENTS, D.LENGTH_M, D.YOUNGS_MODULUS_PA, D.DENSITY_KG_M3)


def test_panels_use_the_same_ranges_as_problems(lab):
    panels = lab.panels
    assert (panels.n.min, panels.n.max) == (D.MIN_ELEMENTS, D.MAX_ELEMENTS)
    assert (panels.duration.min, panels.duration.max) == D.DASHBOARD_DURATION_RANGE_S
    assert (panels.newmark_dt.min, panels.newmark_dt.max) == D.DASHBOARD_DT_RANGE_S
    lo, hi = D.DASHBOARD_DURATION_RANGE_S
    for duration, ok in ((lo, True), (hi, True), (lo * 0.99, False), (hi * 1.01, False)):
        assert (problems(dataclasses.replace(Params(), duration_s=duration)) == []) == ok, duration


@pytest.mark.parametrize("field,value", [("n", 0), ("n", 201), ("sigma_per_s", 0.0), ("design_on", "both"),
                                         ("newmark_dt_s", 1e-2), ("beam", (1e-300,) + Params().beam[1:])])
def test_problems_delegate_to_the_core(field, value):
    out = problems(dataclasses.replace(Params(), **{field: value}))
    assert out and ("allowed" in out[0] or "choose one of" in out[0]), out
