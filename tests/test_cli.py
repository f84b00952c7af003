"""`python -m beamavc_core`: JSON contract, CSV, report, and one-line errors."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from beamavc_core.cli import main


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_json(capsys):
    out = run_json(capsys, "modes", "--n", "10")
    assert len(out["frequencies_hz"]) == 10 and out["frequencies_hz"] == sorted(out["frequencies_hz"])
    assert out["frequencies_hz"][0] == pytest.approx(26.6, rel=0.01)
    assert out["euler_bernoulli_hz"][0] == pytest.approx(16.76, rel=0.001)
    assert out["static_tip_deflection_m"] < 0
    consistent = run_json(capsys, "modes", "--n", "10", "--stiffness", "consistent")
    assert consistent["frequencies_hz"][0] == pytest.approx(out["frequencies_hz"][0] / np.sqrt(3), rel=1e-9)


def test_design_json_is_one_based_and_proved(capsys):
    out = run_json(capsys, "design", "--n", "5", "--sensor", "5", "--actuator", "1", "--mode", "1", "--sigma", "5")
    assert out["F"] == pytest.approx(70.89, rel=1e-3) and out["T"] == pytest.approx(20.71, rel=1e-3)
    assert out["target"] == [-5.0, pytest.approx(151.92, rel=1e-4)]
    poles = np.array(out["closed_loop_poles_undamped"])
    assert poles.shape == (10, 2)
    assert np.min(np.hypot(poles[:, 0] + 5, poles[:, 1] - out["target"][1])) < 1e-6
    mags = np.hypot(*np.array(out["closed_loop_poles"]).T)
    assert np.all(np.diff(mags) >= -1e-9)
    assert out["stable"] is False and out["unstable_modes"] == [2]
    assert out["unstable_modes_undamped"] == [2, 4]
    damped = run_json(capsys, "design", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "5", "--design-on", "damped")
    assert damped["F"] == pytest.approx(66.8, rel=0.003)


def test_simulate_csv(tmp_path, capsys):
    path = tmp_path / "sim.csv"
    out = run_json(capsys, "simulate", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "5",
                   "--design-on", "damped", "--duration", "0.1", "--dt", "1e-3", "--csv", str(path))
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0] == ["t_s", "y1_m", "y2_m", "y3_m", "y4_m", "y5_m", "control_force_newton"]
    assert len(rows) == 102 and out["samples"] == 101
    assert float(rows[1][5]) == pytest.approx(out["peak_tip_displacement_m"])  # released from the peak
    assert float(rows[1][5]) == pytest.approx(9.81 * 0.5 ** 3 / (3 * 210e9 * 0.04 * 0.005 ** 3 / 12) / 3 * 1.2 * 1.1, rel=1e-9)


def test_report_shows_tab1_and_section5(capsys):
    assert main(["report"]) == 0
    text = capsys.readouterr().out
    assert "Tab. 1" in text and "26.6" in text and "66.8" in text and "UNSTABLE" in text


@pytest.mark.parametrize("argv,needle", [
    (["modes", "--n", "0"], "n = 0"), (["modes", "--n", "201"], "n = 201"),
    (["design", "--n", "5", "--sensor", "6", "--actuator", "1", "--sigma", "5"], "elements 1 to 5"),
    (["design", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "-1"], "sigma_per_s = -1"),
    (["design", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "nan"], "not finite"),
    (["design", "--n", "5", "--sensor", "five", "--actuator", "1", "--sigma", "5"], "--sensor"),
    (["simulate", "--n", "5", "--sensor", "5", "--actuator", "1"], "--F and --T"),
    (["simulate", "--n", "5", "--sensor", "5", "--actuator", "1", "--F", "1"], "--F and --T"),
    (["simulate", "--n", "5", "--sensor", "5", "--actuator", "1", "--F", "1", "--T", "1", "--dt", "0"], "dt_s"),
    (["modes", "--E", "-3"], "youngs_modulus_pa")])
def test_bad_arguments_one_line_no_traceback(argv, needle):
    proc = subprocess.run([sys.executable, "-m", "beamavc_core", *argv], capture_output=True, text=True)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
