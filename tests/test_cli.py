"""`python -m beamavc_core`: JSON contract, CSV, report, and one-line errors."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from beamavc_core import Beam, Rayleigh, build_model, modal_analysis
from beamavc_core.cli import main

from .conftest import loop_matrices, physical_state_matrix
from .polling import DEADLINE_S
from .reference import (PAPER_SECTION5_F, PAPER_SECTION5_T, PAPER_TAB1_HZ, REGRESSION_RTOL,
                        REGRESSION_SECTION5_UNDAMPED_F, SECTION5_F_ABS, SECTION5_T_ABS, TAB1_RTOL_MODES_1_TO_6,
                        TAB1_RTOL_MODES_7_TO_10)

SECTION5_ARGS = ("design", "--n", "5", "--sensor", "5", "--actuator", "1", "--mode", "1", "--sigma", "5")


def euler_bernoulli_f1_hz(beam: Beam) -> float:
    """f₁ = (β₁L)² / (2π L²) √(EI / ρA), β₁L = 1.8751040687 (the textbook cantilever)."""
    ei = beam.youngs_modulus_pa * beam.width_m * beam.height_m ** 3 / 12
    rho_a = beam.density_kg_m3 * beam.width_m * beam.height_m
    return 1.8751040687 ** 2 / (2 * np.pi * beam.length_m ** 2) * np.sqrt(ei / rho_a)


def growing_modes(n, r, q, F, T, damping):
    """1-based modes whose closed-loop poles (eq. 28, physical coordinates) grow, each named by
    the open-loop frequency nearest to the growing pole's."""
    model = build_model(n=n)
    K, C = loop_matrices(model, damping, r, q, F, T)
    poles = np.linalg.eigvals(physical_state_matrix(model, K, C))
    omega = modal_analysis(model).omega_rad_s
    return sorted(int(np.argmin(np.abs(omega - p.imag))) + 1 for p in poles if p.real > 0 and p.imag > 0)


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_json(capsys):
    out = run_json(capsys, "modes", "--n", "10")
    assert len(out["frequencies_hz"]) == 10 and out["frequencies_hz"] == sorted(out["frequencies_hz"])
    assert out["frequencies_hz"][0] == pytest.approx(PAPER_TAB1_HZ[0], rel=TAB1_RTOL_MODES_1_TO_6)
    assert out["euler_bernoulli_hz"][0] == pytest.approx(euler_bernoulli_f1_hz(Beam()), rel=1e-9)
    assert out["static_tip_deflection_m"] < 0
    consistent = run_json(capsys, "modes", "--n", "10", "--stiffness", "consistent")
    assert consistent["frequencies_hz"][0] == pytest.approx(out["frequencies_hz"][0] / np.sqrt(3), rel=1e-9)


def test_design_json_is_one_based_and_proved(capsys):
    """Section 5 designed on the undamped receptance (the default): its T is the paper's; its F
    is a regression value (the paper's F belongs to the damped design, below)."""
    out = run_json(capsys, *SECTION5_ARGS)
    assert out["T"] == pytest.approx(PAPER_SECTION5_T, abs=SECTION5_T_ABS)
    assert out["F"] == pytest.approx(REGRESSION_SECTION5_UNDAMPED_F, rel=REGRESSION_RTOL)  # regression value
    omega_1 = modal_analysis(build_model(n=5)).omega_rad_s[0]
    assert out["target"] == [-5.0, pytest.approx(omega_1, rel=1e-12)]
    poles = np.array(out["closed_loop_poles_undamped"])
    assert poles.shape == (10, 2)
    assert np.min(np.hypot(poles[:, 0] + 5, poles[:, 1] - out["target"][1])) < 1e-6
    mags = np.hypot(*np.array(out["closed_loop_poles"]).T)
    assert np.all(np.diff(mags) >= -1e-9)
    assert out["stable"] is False
    assert out["unstable_modes"] == growing_modes(5, 4, 0, out["F"], out["T"], Rayleigh()) == [2]
    assert out["unstable_modes_undamped"] == growing_modes(5, 4, 0, out["F"], out["T"], None) == [2, 4]
    damped = run_json(capsys, *SECTION5_ARGS, "--design-on", "damped")
    assert damped["F"] == pytest.approx(PAPER_SECTION5_F, abs=SECTION5_F_ABS)


def test_simulate_csv(tmp_path, capsys):
    path = tmp_path / "sim.csv"
    out = run_json(capsys, "simulate", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "5",
                   "--design-on", "damped", "--duration", "0.1", "--dt", "1e-3", "--csv", str(path))
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0] == ["t_s", "y1_m", "y2_m", "y3_m", "y4_m", "y5_m", "control_force_newton"]
    assert len(rows) == 102 and out["samples"] == 101
    assert float(rows[1][5]) == pytest.approx(out["peak_tip_displacement_m"])  # released from the peak
    tip_ref_m = 9.81 * 0.5 ** 3 / (3 * 210e9 * 0.04 * 0.005 ** 3 / 12) / 3 * 1.2 * 1.1
    assert float(rows[1][5]) == pytest.approx(tip_ref_m, rel=1e-9)


def report_rows(text: str, header: str, width: int) -> list[list[float]]:
    """The numeric rows of `width` numbers that follow the line starting with `header`."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 1:]:
        try:
            row = [float(c) for c in line.split()]
        except ValueError:
            row = []
        if len(row) == width:
            rows.append(row)
        elif rows:
            break
    return rows


def test_report_shows_tab1_and_section5(capsys):
    """The report's numbers against the paper's (copied here from the paper, not from the report)
    and, for the paper's controller, against eq. 28's eigenvalues."""
    assert main(["report"]) == 0
    text = capsys.readouterr().out
    tab1 = np.array(report_rows(text, "Tab. 1", 4))
    np.testing.assert_array_equal(tab1[:, 0], np.arange(1, 11))
    np.testing.assert_allclose(tab1[:, 2], PAPER_TAB1_HZ, rtol=1e-12)  # the paper's column is the paper's
    np.testing.assert_allclose(tab1[:6, 1], PAPER_TAB1_HZ[:6], rtol=TAB1_RTOL_MODES_1_TO_6 + 0.0005)  # printed
    np.testing.assert_allclose(tab1[6:, 1], PAPER_TAB1_HZ[6:], rtol=TAB1_RTOL_MODES_7_TO_10 + 0.0005)  # to 0.1 Hz
    section5 = [line.split() for line in text.splitlines() if line.split()[:1] in (["undamped"], ["damped"])]
    (undamped, damped) = section5
    assert float(undamped[4]) == pytest.approx(PAPER_SECTION5_T, abs=SECTION5_T_ABS)
    assert float(damped[1]) == pytest.approx(PAPER_SECTION5_F, abs=SECTION5_F_ABS)
    growing = growing_modes(5, 4, 0, PAPER_SECTION5_F, PAPER_SECTION5_T, Rayleigh())
    assert growing == [2]  # the paper's controller: mode 2 grows even with the Rayleigh damping
    assert f"with Rayleigh damping: UNSTABLE, growing: mode {growing[0]}" in text
    without = growing_modes(5, 4, 0, PAPER_SECTION5_F, PAPER_SECTION5_T, None)
    assert f"without damping, growing (spillover): modes {', '.join(map(str, without))}" in text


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
    proc = subprocess.run([sys.executable, "-m", "beamavc_core", *argv], capture_output=True, text=True,
                          timeout=DEADLINE_S)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
