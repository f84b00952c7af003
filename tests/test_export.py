"""Export and load: CSV and lab-state JSON read back exactly; hostile files are refused."""
import csv
import io
import json

import numpy as np
import pytest

from beamavc_core import (Beam, BeamAVCError, ParameterError, Rayleigh, build_model, closed_loop, design_pd,
                          design_to_json, lab_state, load_lab_state, modal_analysis, modal_csv,
                          simulate, simulation_csv, simulation_csv_pieces)
from beamavc_core.cli import main
from beamavc_core.scenario import Scenario

from .reference import REGRESSION_RTOL, REGRESSION_SECTION5_UNDAMPED_F


@pytest.fixture(scope="module")
def state_text():
    md = modal_analysis(build_model(Beam(length_m=0.7), 6, "consistent"))
    des = design_pd(md, Rayleigh(), sensor=5, actuator=1, mode=1, sigma_per_s=8.0, design_on="damped")
    return md, des, design_to_json(md, Rayleigh(), des, Scenario("impulse", 2, 0.01))


def test_lab_state_round_trip(state_text):
    md, des, text = state_text
    doc = json.loads(text)
    assert doc["format"] == "beamavc-lab-state" and doc["version"] == 1
    assert doc["design"]["sensor"] == 6 and doc["design"]["actuator"] == 2 and doc["design"]["mode"] == 2
    got = load_lab_state(text)
    assert got["beam"] == md.model.beam and got["n"] == 6 and got["stiffness"] == "consistent"
    assert got["damping"] == Rayleigh() and got["design_on"] == "damped"
    assert (got["sensor"], got["actuator"], got["mode"]) == (5, 1, 1)
    assert (got["sigma_per_s"], got["omega_rad_s"], got["F"], got["T"]) == (8.0, des.omega_rad_s, des.F, des.T)
    assert got["scenario"] == Scenario("impulse", 2, 0.01)
    poles = np.array(doc["closed_loop_poles"])
    cl = closed_loop(md, Rayleigh(), sensor=5, actuator=1, F=des.F, T=des.T)
    np.testing.assert_array_equal(poles[:, 0] + 1j * poles[:, 1], cl.poles)
    again = modal_analysis(build_model(got["beam"], got["n"], got["stiffness"]))
    redo = design_pd(again, got["damping"], sensor=got["sensor"], actuator=got["actuator"], mode=got["mode"],
                     sigma_per_s=got["sigma_per_s"], omega_rad_s=got["omega_rad_s"], design_on=got["design_on"])
    assert (redo.F, redo.T) == (des.F, des.T)


def test_lab_state_without_damping_or_scenario(paper5):
    des = design_pd(paper5, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    got = load_lab_state(json.dumps(lab_state(paper5, None, des)))
    assert got["damping"] is None and got["scenario"] is None and got["F"] == des.F


def _edit(text, path, value):
    doc = json.loads(text)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return json.dumps(doc)


@pytest.mark.parametrize("path,value,match", [
    (("format",), "other", "format"), (("version",), 2, "version"), (("version",), True, "version"),
    (("n",), 0, "n = 0"), (("n",), "10", "n"), (("n",), 1e9, "n"), (("design", "sensor"), 7, "design.sensor"),
    (("design", "sensor"), 0, "design.sensor"), (("design", "mode"), 1.5, "design.mode"),
    (("design", "F"), "1", "F"), (("design", "sigma_per_s"), -1.0, "sigma_per_s"),
    (("design", "design_on"), "maybe", "design_on"), (("design", "F"), KeyError, "missing keys \\['F'\\]"),
    (("design", "extra"), 1, "unknown keys"), (("beam", "length_m"), -0.5, "length_m"),
    (("beam",), [], "beam"), (("stiffness",), "soft", "stiffness"), (("damping", "beta_s"), 2.0, "beta_s"),
    (("scenario", "kind"), "earthquake", "kind"), (("scenario", "element"), 99, "scenario.element"),
    (("closed_loop_poles",), [[0.0, 1.0]] * 1000, "closed_loop_poles"),
    (("closed_loop_poles",), [["a", 1.0]], "closed_loop_poles"), (("hack",), 1, "unknown keys")])
def test_malformed_lab_states_are_refused(state_text, path, value, match):
    with pytest.raises((ParameterError, TypeError), match=match):
        load_lab_state(_edit(state_text[2], path, value))


@pytest.mark.parametrize("text,match", [
    ("", "not valid JSON"), ("{", "not valid JSON"), ("[1, 2]", "JSON object"), (42, "JSON text"),
    ('{"n": NaN}', "NaN"), ('{"n": Infinity}', "Infinity"), ("[" * 100_000 + "]" * 100_000, "recursion"),
    ("[" * 50_000 + "]" * 50_000, "JSON"), ('{"n": ' + "9" * 5000 + "}", "JSON"), (" " * 2_000_000, "characters")])
def test_hostile_text_is_refused(text, match):
    with pytest.raises((ParameterError, TypeError), match=match):
        load_lab_state(text)


def test_nan_number_in_file_is_refused(state_text):
    text = state_text[2].replace('"sigma_per_s": 8.0', '"sigma_per_s": NaN')
    with pytest.raises(ParameterError, match="NaN"):
        load_lab_state(text)


def test_modal_csv_round_trip(paper5, beam):
    from beamavc_core import euler_bernoulli_frequencies_hz
    rows = list(csv.reader(modal_csv(paper5).splitlines()))
    assert rows[0][:5] == ["mode", "f_hz", "omega_rad_s", "euler_bernoulli_hz", "nodes"]
    assert rows[0][5:] == [f"v{i}_per_sqrt_kg" for i in range(1, 6)]
    body = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(body[:, 0], np.arange(1, 6))
    np.testing.assert_array_equal(body[:, 1], paper5.f_hz)
    np.testing.assert_array_equal(body[:, 3], euler_bernoulli_frequencies_hz(beam, 5))
    np.testing.assert_array_equal(body[:, 4], paper5.node_counts)
    np.testing.assert_array_equal(body[:, 5:], paper5.shapes.T)
    assert rows[1][0] == "1" and rows[2][4] == "1"


def test_simulation_csv_round_trip_and_cli_uses_it(paper5, damping, tmp_path, capsys):
    res = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=66.8, T=20.7, duration_s=0.05, dt_s=1e-3)
    text = simulation_csv(res)
    rows = list(csv.reader(text.splitlines()))
    assert rows[0] == ["t_s", "y1_m", "y2_m", "y3_m", "y4_m", "y5_m", "control_force_newton"]
    body = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(body, np.column_stack([res.t_s, res.y_m, res.control_force_n]))
    path = tmp_path / "sim.csv"
    assert main(["simulate", "--n", "5", "--sensor", "5", "--actuator", "1", "--F", "66.8", "--T", "20.7",
                 "--duration", "0.05", "--dt", "1e-3", "--csv", str(path)]) == 0
    capsys.readouterr()
    assert path.read_bytes() == text.encode()  # the same bytes the CLI writes


def written_by_csv_module(rows) -> str:
    """The reference: Python's csv.writer with names and integers as str, floats as repr."""
    out = io.StringIO()
    w = csv.writer(out)
    for row in rows:
        w.writerow([str(x) if isinstance(x, (str, int, np.integer)) else repr(float(x)) for x in row])
    return out.getvalue()


def test_csv_files_are_the_csv_modules_text_and_pieces_join_to_it(paper5, damping):
    res = simulate(paper5, damping, Scenario(), sensor=4, actuator=0, F=66.8, T=20.7, duration_s=0.05, dt_s=1e-3)
    header = ["t_s", "y1_m", "y2_m", "y3_m", "y4_m", "y5_m", "control_force_newton"]
    want = written_by_csv_module([header, *np.column_stack([res.t_s, res.y_m, res.control_force_n])])
    assert simulation_csv(res) == want  # byte for byte
    samples = len(res.t_s)
    for rows in (1, 7, samples - 1, samples):
        pieces = list(simulation_csv_pieces(res, rows))
        assert "".join(pieces) == want
        assert len(pieces) == 1 + -(-samples // rows) and pieces[0] == want.split("\r\n")[0] + "\r\n"
        assert all(p.endswith("\r\n") and p.count("\r\n") <= rows for p in pieces)  # whole rows only
    for bad in (0, samples + 1, 2.0):
        with pytest.raises(BeamAVCError, match="rows"):
            simulation_csv_pieces(res, bad)
    from beamavc_core import euler_bernoulli_frequencies_hz
    eb = euler_bernoulli_frequencies_hz(paper5.model.beam, 5)
    modal_rows = [["mode", "f_hz", "omega_rad_s", "euler_bernoulli_hz", "nodes"]
                  + [f"v{i}_per_sqrt_kg" for i in range(1, 6)]]
    modal_rows += [[k + 1, paper5.f_hz[k], paper5.omega_rad_s[k], eb[k], paper5.node_counts[k], *paper5.shapes[:, k]]
                   for k in range(5)]
    assert modal_csv(paper5) == written_by_csv_module(modal_rows)


def test_cli_export_and_load(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["export-design", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "5",
                 "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    assert main(["load", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert (got["sensor"], got["actuator"], got["mode"], got["n"]) == (5, 1, 1, 5)
    assert got["F"] == pytest.approx(REGRESSION_SECTION5_UNDAMPED_F, rel=REGRESSION_RTOL)  # regression value
    modes = tmp_path / "m.csv"
    assert main(["export-modes", "--n", "4", "--out", str(modes)]) == 0
    assert len(modes.read_text().splitlines()) == 5
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "beamavc-lab-state"}')
    assert main(["load", str(bad)]) == 2
    assert "missing keys" in capsys.readouterr().err


def test_cli_sweep_json_has_nulls_not_nan(capsys):
    assert main(["sweep", "--n", "10", "--mode", "2", "--sigma", "5", "--omega", "600", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sensor"] == list(range(1, 11)) and out["actuator"] == list(range(1, 11))
    feas = np.array(out["feasible"])
    assert feas.shape == (10, 10) and not feas.all() and feas.any()
    for key in ("F", "T", "spectral_abscissa"):
        cells = out[key]
        assert all((cells[i][j] is None) == (not feas[i, j]) for i in range(10) for j in range(10))
    md = modal_analysis(build_model(n=10))
    i, j = map(int, np.argwhere(feas)[0])
    des = design_pd(md, sensor=i, actuator=j, mode=1, sigma_per_s=5.0, omega_rad_s=600.0)
    assert out["F"][i][j] == pytest.approx(des.F, rel=1e-9)
