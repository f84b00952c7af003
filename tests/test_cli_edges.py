"""The CLI's edges (issue 8): every one answered by exit 2 and one line on stderr naming the
flag, the value and what is allowed, or by a result; never a traceback, a warning or a hang."""
import json
import os
import subprocess
import sys
import time

import pytest

from beamavc_core import Rayleigh, build_model, design_pd, design_to_json, modal_analysis
from beamavc_core.cli import MAX_LOAD_BYTES

from .test_cli_properties import run_cli

DESIGN = ["design", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "5"]
SIM = ["simulate", "--n", "5", "--sensor", "5", "--actuator", "1"]


def refused(argv, *needles):
    code, out, err = run_cli([*argv, "--json"])
    assert code == 2 and out == "" and len(err.splitlines()) == 1 and err.endswith("\n"), (argv, err)
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


@pytest.mark.parametrize("argv,needles", [
    (["modes", "--n", "10", "--length", "1e-300"], ("--length", "1e-300", "allowed: [0.01, 100]")),
    (["modes", "--n", "10", "--height", "1e-300"], ("--height", "1e-300", "allowed: [0.0001, 1]")),
    (["modes", "--n", "10", "--rho", "1e-300"], ("--rho", "1e-300", "allowed: [1, 100000]")),
    (["modes", "--n", "10", "--E", "1e-300"], ("--E", "1e-300", "allowed: [1e+06, 1e+13]")),
    ([*DESIGN, "--length", "1e-8"], ("--length", "1e-08", "allowed")),
    (["modes", "--width", "20"], ("--width", "20", "allowed: [0.001, 10]")),
])
def test_beam_parameters_have_physical_ranges(argv, needles):
    refused(argv, *needles)


@pytest.mark.parametrize("extreme", [["--length", "0.01", "--height", "1", "--n", "200"],
                                     ["--length", "100", "--height", "1e-4", "--E", "1e6", "--rho", "1e5"],
                                     ["--E", "1e13", "--rho", "1", "--length", "0.01", "--n", "200"]])
def test_the_corners_of_the_ranges_give_finite_json(extreme):
    code, out, err = run_cli(["modes", *extreme, "--json"])
    assert code == 0 and err == "", err
    json.loads(out)


@pytest.mark.parametrize("argv,needle", [
    ([*SIM, "--F", "-1e3", "--T", "-1e12", "--duration", "0.01"], '"F": -1000.0'),
    ([*SIM, "--F", "-1e3", "--T", "-2.5E-1", "--duration", "0.01"], '"T": -0.25'),
    ([*SIM, "--F", "1e3", "--T", "-.5", "--duration", "0.01"], '"T": -0.5'),
])
def test_negative_e_notation_is_a_value(argv, needle):
    code, out, err = run_cli([*argv, "--json"])
    assert code == 0 and err == "" and needle in out, (out, err)


def test_negative_e_notation_out_of_range_is_named():
    refused([*DESIGN, "--beta", "-1e-5"], "--beta", "-1e-05", "allowed: [0, 1]")
    refused([*DESIGN, "--sigma", "-1e-5"], "--sigma", "allowed: [1e-06, 1e+07]")
    refused([*DESIGN, "--omega", "-inf"], "--omega", "not finite")


def test_one_based_numbers_are_answered_one_based():
    refused([*DESIGN[:3], "--sensor", "0", "--actuator", "1", "--sigma", "5"], "--sensor = 0", "elements 1 to 5")
    refused([*DESIGN, "--mode", "6"], "--mode = 6", "modes 1 to 5")
    refused([*SIM, "--F", "1", "--T", "1", "--element", "0"], "--element = 0", "elements 1 to 5")


def test_frequency_without_a_harmonic_load_is_refused():
    refused([*SIM, "--sigma", "5", "--scenario", "release", "--frequency", "-3"],
            "--frequency", "-3", "only for kind 'harmonic'")
    refused([*SIM, "--sigma", "5", "--scenario", "harmonic"], "frequency_hz is required")


def test_no_numpy_warning_reaches_stderr():
    """The issue's case: overflow warnings on stderr (now: a diverged result, said in words)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONWARNINGS="always")
    for method in ("exact", "newmark"):
        proc = subprocess.run([sys.executable, "-m", "beamavc_core", "simulate", "--n", "40", "--sensor", "40",
                               "--actuator", "1", "--F", "1e12", "--T=-1e12", "--duration", "1", "--method", method,
                               "--json"], capture_output=True, text=True, timeout=120, env=env)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr
        out = json.loads(proc.stdout)
        assert out["diverged"] and "grows without bound" in out["message"]


def test_saturated_runs_are_bounded_by_their_cost():
    err = refused([*SIM, "--F", "66.8", "--T", "20.7", "--force-limit", "1", "--duration", "100", "--dt", "1e-4"],
                  "Newmark steps", "would take about", "allowed: 10 s")
    assert "--duration" in err or "dt_s" in err
    code, out, err = run_cli([*SIM, "--F", "66.8", "--T", "20.7", "--force-limit", "1", "--duration", "0.05", "--json"])
    assert code == 0 and err == ""


# ------------------------------------------------------------------------- load
@pytest.fixture(scope="module")
def good_file(tmp_path_factory):
    md = modal_analysis(build_model(n=6))
    des = design_pd(md, Rayleigh(), sensor=5, actuator=1, mode=1, sigma_per_s=8.0, design_on="damped")
    path = tmp_path_factory.mktemp("lab") / "good.json"
    path.write_text(design_to_json(md, Rayleigh(), des))
    return path


def test_load_reads_a_good_file(good_file):
    code, out, err = run_cli(["load", str(good_file), "--json"])
    assert code == 0 and json.loads(out)["design_on"] == "damped"


def test_load_dev_zero_returns_promptly():
    t0 = time.monotonic()
    refused(["load", "/dev/zero"], f"larger than {MAX_LOAD_BYTES} bytes")
    assert time.monotonic() - t0 < 30  # it used to read forever (300 MB took 723 MB)


def test_load_caps_before_reading(tmp_path):
    big = tmp_path / "big.json"
    big.write_bytes(b" " * (MAX_LOAD_BYTES + 1))
    refused(["load", str(big)], "larger than")


def test_load_non_utf8_is_one_line(tmp_path):
    bad = tmp_path / "latin1.json"
    bad.write_bytes('{"format": "beamavc-lab-state", "note": "Größe"}'.encode("latin-1"))
    refused(["load", str(bad)], "not UTF-8", "0xf6")


def test_load_refuses_duplicate_keys(good_file, tmp_path):
    text = good_file.read_text().replace('"n": 6,', '"n": 6, "n": 7,', 1)
    assert text.count('"n":') == 2
    path = tmp_path / "twice.json"
    path.write_text(text)
    refused(["load", str(path)], "'n' twice")


@pytest.mark.parametrize("key,factor", [("F", 1.01), ("T", 0.5), ("sigma_per_s", 1.2)])
def test_load_refuses_gains_that_are_not_the_stated_design(good_file, tmp_path, key, factor):
    doc = json.loads(good_file.read_text())
    doc["design"][key] *= factor
    path = tmp_path / f"edited-{key}.json"
    path.write_text(json.dumps(doc))
    refused(["load", str(path)], "does not match the design of the stated mode, σ, Ω")


def test_design_names_the_static_divergence():
    """Issue 8: stable false with unstable_modes [] while a real pole sat at +616.4."""
    code, out, err = run_cli(["design", "--n", "8", "--sensor", "8", "--actuator", "4", "--mode", "4", "--sigma", "3",
                              "--design-on", "damped", "--json"])
    got = json.loads(out)
    assert code == 0 and got["stable"] is False and got["unstable_modes"] == [1] == got["static_divergence_modes"]
    assert got["modes"][0]["sigma_closed"] == pytest.approx(-got["spectral_abscissa"], rel=1e-12)
    assert got["spectral_abscissa"] == pytest.approx(616.42, abs=0.01)
