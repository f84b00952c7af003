"""CLI: --plant, --controller, --delay on design and simulate, and the realbeam report."""
import json

import numpy as np
import pytest

from beamavc_core import Beam
from beamavc_core.cli import main
from beamavc_core.modal import euler_bernoulli_frequencies_hz

PAPER = ["--n", "5", "--sensor", "5", "--actuator", "1"]


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_design_on_the_beam(capsys):
    out = run_json(capsys, "design", *PAPER, "--sigma", "5", "--plant", "beam")
    assert out["plant"] == "beam" and out["plant_points"] == 20
    eb1 = euler_bernoulli_frequencies_hz(Beam(), 1)[0]
    assert out["beam_f1_hz"] == pytest.approx(eb1, rel=1e-6)
    assert out["f1_ratio"] == pytest.approx(out["model_f1_hz"] / eb1, rel=1e-6)
    assert out["stable"] is False and out["unstable_modes"] == [2]
    assert out["F"] == pytest.approx(70.89, rel=1e-3)
    assert out["critical_delay_s"] == 0.0
    assert [s["factor"] for s in out["pole_shifts"]] == [0.95, 1.05, 0.95, 1.05]


def test_delayed_design_places_its_pole(capsys):
    out = run_json(capsys, "design", *PAPER, "--sigma", "5", "--delay", "0.001")
    target = complex(*out["target"])
    assert out["poles_converged"] and out["max_relative_residual"] < 1e-8
    # designed on the undamped receptance: the pole lands exactly in the undamped loop
    undamped = run_json(capsys, "design", *PAPER, "--sigma", "5", "--delay", "0.001", "--alpha", "0", "--beta", "0")
    poles = np.array([complex(*p) for p in undamped["rightmost_poles"]])
    assert np.min(np.abs(poles - target)) < 1e-8 * abs(target)
    assert undamped["modes"][0]["sigma_closed"] == pytest.approx(5.0, rel=1e-8)


@pytest.mark.parametrize("controller", ["dvf", "ppf"])
def test_dvf_and_ppf_designs(capsys, controller):
    out = run_json(capsys, "design", "--n", "5", "--sensor", "5", "--actuator", "5", "--controller", controller)
    assert out["controller"] == controller and out["gain"] > 0 and out["stable"] is True
    given = run_json(capsys, "design", "--n", "5", "--sensor", "5", "--actuator", "5", "--controller", controller,
                     "--gain", "10", "--plant", "beam")
    assert given["gain"] == 10.0 and given["plant"] == "beam"


@pytest.mark.parametrize("extra", [["--plant", "beam"], ["--delay", "5e-4"], ["--controller", "ppf"],
                                   ["--controller", "dvf", "--delay", "3e-4", "--plant", "beam"]])
def test_simulate_with_loop_options(capsys, extra):
    out = run_json(capsys, "simulate", "--n", "5", "--sensor", "5", "--actuator", "5", "--sigma", "5",
                   "--duration", "0.05", "--dt", "1e-4", *extra)
    assert out["samples"] == 501 and not out["diverged"]
    if "beam" in extra:  # released from the Euler–Bernoulli static tip deflection P L³ / 3EI
        static = 9.81 * 0.5 ** 3 / (3 * Beam().bending_stiffness_n_m2)
    else:
        static = run_json(capsys, "modes", "--n", "5")["tip_force_deflection_m"]
    assert out["peak_tip_displacement_m"] == pytest.approx(static, rel=1e-5)


def test_bad_loop_options_are_one_line_errors(capsys):
    assert main(["simulate", *PAPER, "--controller", "ppf", "--delay", "1e-3"]) == 2
    assert "--delay with --controller ppf" in capsys.readouterr().err
    assert main(["design", *PAPER, "--sigma", "5", "--delay", "-1"]) == 2
    assert "delay_s" in capsys.readouterr().err
    assert main(["design", *PAPER]) == 2
    assert "--sigma" in capsys.readouterr().err


def test_realbeam_report_json(capsys):
    out = run_json(capsys, "realbeam")
    err = np.array(out["fe_convergence"]["relative_error_modes_1_to_10"])
    assert np.max(np.abs(err[out["fe_convergence"]["elements"].index(120), :5])) < 1e-6
    assert out["section5_undamped_design"]["beam_stable"] is False
    rows = out["controllers_collocated_tip"]
    expected = {(p, c) for p in ("model", "beam") for c in ("pd", "dvf", "ppf")}
    assert {(r["plant"], r["controller"]) for r in rows} == expected


def test_simulate_on_the_beam_honours_method_and_avc_off(capsys):
    base = ["simulate", "--n", "5", "--sensor", "5", "--actuator", "5", "--sigma", "5", "--duration", "0.05",
            "--dt", "1e-4", "--plant", "beam"]
    exact = run_json(capsys, *base, "--method", "exact")
    newmark = run_json(capsys, *base)
    assert exact["method"] == "exact" and newmark["method"] == "newmark"
    assert exact["final_tip_displacement_m"] != newmark["final_tip_displacement_m"]
    off = run_json(capsys, *base, "--avc", "off", "--controller", "ppf")
    assert off["controller"] == "ppf" and off["peak_control_force_n"] == 0.0
