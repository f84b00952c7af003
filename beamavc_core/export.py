"""Files out and in: modal and simulation CSV, and a lab-state JSON that can be loaded back.

The JSON carries the paper's 1-based element and mode numbers; `load_lab_state` turns them
back into 0-based indices and validates everything, refusing anything malformed.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator

import numpy as np

from . import _validate as v
from .beam import STIFFNESS_CHOICES, Beam
from .closed_loop import closed_loop
from .damping import Rayleigh
from .design import MAX_RATE, MIN_RATE, PDDesign, design_pd
from .modal import modal_analysis
from .model import build_model
from .modal import ModalResult, euler_bernoulli_frequencies_hz
from .defaults import DESIGN_ON, MAX_ELEMENTS
from .numbering import from_paper, to_paper
from .scenario import SCENARIO_KINDS, Scenario
from .simulate import SimulationResult
from .state import gains

FORMAT, VERSION = "beamavc-lab-state", 1
MAX_TEXT = 1_000_000  # characters of a lab-state file
BEAM_FIELDS = tuple(f.name for f in dataclasses.fields(Beam))


CSV_ROWS = 512  # rows per piece of a CSV made in pieces (`simulation_csv_pieces`)


def _line(cells) -> str:
    """One CSV record as Python's csv.writer writes it: commas, CRLF (numbers and names need no quotes)."""
    return ",".join(cells) + "\r\n"


def _number(x) -> str:
    """Integers as such, floats as repr (they read back exactly)."""
    return str(x) if isinstance(x, (int, np.integer)) else repr(float(x))


def modal_csv(modes: ModalResult) -> str:
    """One row per mode: number, f [Hz], ω [rad/s], Euler–Bernoulli f [Hz], nodes, shape v_1..v_N."""
    if not isinstance(modes, ModalResult):
        raise v.ParameterTypeError(f"modes must be a ModalResult, got {type(modes).__name__}")
    n = modes.n
    header = (["mode", "f_hz", "omega_rad_s", "euler_bernoulli_hz", "nodes"]
              + [f"v{to_paper(i)}_per_sqrt_kg" for i in range(n)])
    eb = euler_bernoulli_frequencies_hz(modes.model.beam, n)
    rows = ([to_paper(k), modes.f_hz[k], modes.omega_rad_s[k], eb[k], modes.node_counts[k], *modes.shapes[:, k]]
            for k in range(n))
    return "".join([_line(header), *(_line(map(_number, row)) for row in rows)])


def simulation_csv_pieces(result: SimulationResult, rows: int | None = None) -> Iterator[str]:
    """`simulation_csv(result)` in pieces, made as they are taken: the header, then `rows` rows
    at a time (default CSV_ROWS; so a long file is never held whole). Joined, they are that text exactly."""
    if not isinstance(result, SimulationResult):
        raise v.ParameterTypeError(f"result must be a SimulationResult, got {type(result).__name__}")
    rows = CSV_ROWS if rows is None else v.integer("rows", rows, 1, len(result.t_s))
    return _simulation_pieces(result, rows)


def _simulation_pieces(result: SimulationResult, rows: int) -> Iterator[str]:
    yield _line(["t_s"] + [f"y{to_paper(i)}_m" for i in range(result.y_m.shape[1])] + ["control_force_newton"])
    for start in range(0, len(result.t_s), rows):
        part = slice(start, start + rows)
        block = np.column_stack([result.t_s[part], result.y_m[part], result.control_force_n[part]])
        yield "".join(_line(map(repr, row)) for row in block.tolist())


def simulation_csv(result: SimulationResult) -> str:
    """t_s, y1_m … yN_m, control_force_newton: one row per time sample."""
    return "".join(simulation_csv_pieces(result))


def complex_pairs(z) -> list[list[float]]:
    """[[re, im], ...] for JSON."""
    return [[float(p.real), float(p.imag)] for p in np.asarray(z)]


def lab_state(modes: ModalResult, damping: Rayleigh | None, design: PDDesign,
              scenario: Scenario | None = None) -> dict:
    """A JSON-ready dict: beam, N, damping, the design (1-based numbers), all closed-loop poles."""
    if not isinstance(design, PDDesign):
        raise v.ParameterTypeError(f"design must be a PDDesign, got {type(design).__name__}")
    cl = closed_loop(modes, damping, sensor=design.sensor, actuator=design.actuator, F=design.F, T=design.T)
    model = modes.model
    out = {"format": FORMAT, "version": VERSION,
           "beam": {name: getattr(model.beam, name) for name in BEAM_FIELDS},
           "n": model.n, "stiffness": model.stiffness,
           "damping": None if damping is None else {"alpha_per_s": damping.alpha_per_s, "beta_s": damping.beta_s},
           "design": {"sensor": to_paper(design.sensor), "actuator": to_paper(design.actuator),
                      "mode": to_paper(design.mode), "sigma_per_s": design.sigma_per_s,
                      "omega_rad_s": design.omega_rad_s, "design_on": design.design_on,
                      "F": design.F, "T": design.T, "target": complex_pairs([design.target])[0]},
           "closed_loop_poles": complex_pairs(cl.poles), "stable": cl.stable}
    if scenario is not None:
        if not isinstance(scenario, Scenario):
            raise v.ParameterTypeError(f"scenario must be a Scenario or None, got {type(scenario).__name__}")
        out["scenario"] = {"kind": scenario.kind,
                           "element": None if scenario.element is None else to_paper(scenario.element),
                           "force_n": scenario.force_n, "frequency_hz": scenario.frequency_hz}
    return out


def design_to_json(modes, damping, design, scenario=None) -> str:
    """`lab_state` as JSON text (no NaN: strict JSON)."""
    return json.dumps(lab_state(modes, damping, design, scenario), allow_nan=False, indent=1)


def _object(name: str, value, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    if not isinstance(value, dict):
        raise v.ParameterTypeError(f"{name} must be a JSON object, got {type(value).__name__}")
    missing = [k for k in required if k not in value]
    extra = [k for k in value if k not in required + optional]
    if missing or extra:
        raise v.ParameterError(f"{name}: missing keys {missing}, unknown keys {extra}"
                               f"; allowed: {', '.join(required + optional)}")
    return value


def _reject_constant(token):
    raise v.ParameterError(f"{token} is not a number JSON allows; every value must be finite")


def _unique_keys(pairs):
    """A JSON object that names no key twice (json.loads would keep the last silently)."""
    keys = [k for k, _ in pairs]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise v.ParameterError(f"the lab state names {', '.join(map(repr, twice))} twice; each key once")
    return dict(pairs)


GAINS_RTOL = 1e-6  # F, T in a file must equal the design its σ, Ω, mode and design_on make


def _check_gains(out: dict) -> None:
    """Recompute the stated design and compare its gains with the file's F and T."""
    modes = modal_analysis(build_model(out["beam"], out["n"], out["stiffness"]))
    try:
        des = design_pd(modes, out["damping"], sensor=out["sensor"], actuator=out["actuator"],
                        mode=out["mode"], sigma_per_s=out["sigma_per_s"],
                        omega_rad_s=out["omega_rad_s"], design_on=out["design_on"])
    except v.BeamAVCError as exc:
        raise v.ParameterError(f"the design the lab state states cannot be made: {exc}") from None
    for name, got, want in (("F", out["F"], des.F), ("T", out["T"], des.T)):
        if not abs(got - want) <= GAINS_RTOL * max(abs(want), 1e-12):
            raise v.ParameterError(
                f"design.{name} = {got:.10g} does not match the design of the stated mode, σ, Ω "
                f"and design_on ({name} = {want:.10g}; allowed: within {GAINS_RTOL:g} relative)")


def load_lab_state(text) -> dict:
    """Validated parameters from a lab-state file: beam (Beam), n, stiffness, damping (Rayleigh
    or None), sensor, actuator, mode (0-based), sigma_per_s, omega_rad_s, design_on, F, T,
    scenario (Scenario or None). Refused (ParameterError/ParameterTypeError): not UTF-8,
    not JSON, a key named twice, any value out of range, or F, T that are not the design of
    the stated mode, σ, Ω and design_on (recomputed, GAINS_RTOL)."""
    if isinstance(text, (bytes, bytearray)):
        if len(text) > 4 * MAX_TEXT:
            raise v.ParameterError(f"the lab state has {len(text)} bytes; at most {MAX_TEXT} characters are read")
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise v.ParameterError(f"the lab state is not UTF-8 text (byte {exc.object[exc.start]:#04x} "
                                   f"at position {exc.start}); allowed: UTF-8 JSON") from None
    if not isinstance(text, str):
        raise v.ParameterTypeError(f"a lab state is JSON text, got {type(text).__name__}")
    if len(text) > MAX_TEXT:
        raise v.ParameterError(f"the lab state has {len(text)} characters; at most {MAX_TEXT} are read")
    try:
        doc = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except (ValueError, RecursionError) as exc:
        if isinstance(exc, v.BeamAVCError):
            raise
        raise v.ParameterError(f"the lab state is not valid JSON: {str(exc)[:200]}") from None
    doc = _object("lab state", doc, ("format", "version", "beam", "n", "stiffness", "damping", "design"),
                  ("closed_loop_poles", "stable", "scenario"))
    if doc["format"] != FORMAT or doc["version"] != VERSION or isinstance(doc["version"], bool):
        raise v.ParameterError(f"format/version = {doc['format']!r}/{doc['version']!r}; "
                               f"this reads {FORMAT!r} version {VERSION}")
    beam_doc = _object("beam", doc["beam"], BEAM_FIELDS)
    beam = Beam(**{k: v.real(f"beam.{k}", x) for k, x in beam_doc.items()})
    n = v.integer("n", doc["n"], 1, MAX_ELEMENTS)
    stiffness = v.choice("stiffness", doc["stiffness"], STIFFNESS_CHOICES)
    damping = None
    if doc["damping"] is not None:
        dd = _object("damping", doc["damping"], ("alpha_per_s", "beta_s"))
        damping = Rayleigh(v.real("damping.alpha_per_s", dd["alpha_per_s"]), v.real("damping.beta_s", dd["beta_s"]))
    des = _object("design", doc["design"], ("sensor", "actuator", "mode", "sigma_per_s", "omega_rad_s",
                                             "design_on", "F", "T"), ("target",))
    number = lambda key: from_paper(v.integer(f"design.{key}", des[key], 1, n))
    F, T = gains(des["F"], des["T"])
    out = {"beam": beam, "n": n, "stiffness": stiffness, "damping": damping,
           "sensor": number("sensor"), "actuator": number("actuator"), "mode": number("mode"),
           "sigma_per_s": v.real("design.sigma_per_s", des["sigma_per_s"], low=MIN_RATE, high=MAX_RATE),
           "omega_rad_s": v.real("design.omega_rad_s", des["omega_rad_s"], low=MIN_RATE, high=MAX_RATE),
           "design_on": v.choice("design.design_on", des["design_on"], DESIGN_ON), "F": F, "T": T,
           "scenario": None}
    poles = doc.get("closed_loop_poles", [])
    if not isinstance(poles, list) or len(poles) > 2 * n or any(
            not isinstance(p, list) or len(p) != 2 for p in poles):
        raise v.ParameterError(f"closed_loop_poles must be at most 2N = {2 * n} pairs [re, im]")
    v.finite_array("closed_loop_poles", [[v.real("closed_loop_poles[i]", x) for x in p] for p in poles])
    if doc.get("scenario") is not None:
        sc = _object("scenario", doc["scenario"], ("kind", "element", "force_n", "frequency_hz"))
        element = None if sc["element"] is None else from_paper(v.integer("scenario.element", sc["element"], 1, n))
        freq = None if sc["frequency_hz"] is None else v.real("scenario.frequency_hz", sc["frequency_hz"])
        out["scenario"] = Scenario(v.choice("scenario.kind", sc["kind"], SCENARIO_KINDS), element,
                                   v.real("scenario.force_n", sc["force_n"]), freq)
    _check_gains(out)
    return out
