"""Property tests of `python -m beamavc_core` (in process, through `beamavc_core.cli.main`).

Whatever the arguments, a call either exits 0 and prints JSON without NaN/Infinity, or exits
non-zero with exactly one line on stderr (naming the bad argument when one was bad): never an
uncaught exception, a traceback, a warning, or a hang. Durations are capped so that every valid
case stays cheap; the bad values (0, negatives, NaN, inf, huge, not-a-number) are all included.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import signal
import tempfile

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from beamavc_core.cli import main
from beamavc_core.defaults import BEAM_RANGES

SETTINGS = settings(max_examples=int(os.environ.get("CLI_EXAMPLES", "1000")), deadline=None,
                    derandomize=not os.environ.get("CLI_RANDOM"),
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
CALL_TIMEOUT_S = 20

# What a message must contain to name a CLI argument (the core's names or the flag itself).
NAMES = {
    "--n": (r"\bn\b", r"--n\b"), "--length": ("length",), "--width": ("width",),
    "--height": ("height",), "--E": ("youngs", r"--E\b"), "--rho": ("density", "--rho"),
    "--alpha": ("alpha",), "--beta": ("beta",), "--sigma": ("sigma",), "--omega": ("omega",),
    "--sensor": ("sensor",), "--actuator": ("actuator",), "--mode": (r"\bmode\b",),
    "--duration": ("duration",), "--dt": (r"\bdt\b", "dt_s"), "--force": (r"force\b", "force_n"),
    "--frequency": ("frequency",), "--element": ("element",),
    "--force-limit": ("force_limit", "force-limit"), "--F": (r"\bF\b", "--F"), "--T": (r"\bT\b", "--T"),
}

NOT_A_NUMBER = ["nan", "NaN", "-nan", "abc", "", "1,5", "0x10", "--"]
NON_FINITE = ["inf", "-inf", "Infinity", "1e999", "-1e999"]


def _fmt(x: float) -> str:
    return repr(float(x))


BAD_PERCENT = [0]  # per-argument chance of a bad value in the case being drawn (set by cli_case)


class Spec:
    """Good and bad (text, bad) strategies of one argument; calling it with draw picks one."""

    def __init__(self, good, bad):
        self.good, self.bad = good, bad

    def __call__(self, draw):
        return draw(self.bad if draw(st.integers(0, 99)) < BAD_PERCENT[0] else self.good)


def real(low: float, high: float, limits: tuple[float, float], *, low_ok: bool = True):
    """(text, bad) for a float argument: good values drawn in [low, high] (inside the core's
    limits, closed, or open at the low end if not low_ok); bad ones outside the limits."""
    lo, hi = limits
    good = st.floats(low, high, exclude_min=not low_ok and low == lo, allow_nan=False).map(lambda x: (_fmt(x), False))
    outside = [x for x in (hi * 1.5 + 1, hi * 1e6, 1e300, lo - 1.0, -1e300, lo / 2, 1e-300) if not lo <= x <= hi]
    outside += [] if low_ok else [lo]
    bad = st.sampled_from([_fmt(x) for x in outside] + NOT_A_NUMBER + NON_FINITE).map(lambda s: (s, True))
    return Spec(good, bad)


def integer(low: int, high: int, *, good_high: int | None = None):
    """(text, bad) for an int argument valid in [low, high]; good values drawn up to good_high."""
    good = st.integers(low, good_high or high).map(lambda i: (str(i), False))
    bad = st.sampled_from([str(low - 1), str(low - 1000), str(high + 1), str(10 ** 30), str(-10 ** 30),
                           "1.5", "nan", "inf", "", "x"]).map(lambda s: (s, True))
    return Spec(good, bad)


GEOMETRY = {"--length": real(0.05, 2.0, BEAM_RANGES["length_m"]),
            "--width": real(0.005, 0.2, BEAM_RANGES["width_m"]),
            "--height": real(0.001, 0.05, BEAM_RANGES["height_m"]),
            "--E": real(1e9, 4e11, BEAM_RANGES["youngs_modulus_pa"]),
            "--rho": real(500.0, 2e4, BEAM_RANGES["density_kg_m3"]), "--alpha": real(0.0, 10.0, (0.0, 1e4)),
            "--beta": real(0.0, 1e-3, (0.0, 1.0))}
RATE = real(0.1, 500.0, (1e-6, 1e7))


@st.composite
def optional_args(draw, table: dict) -> list[tuple[str, str, bool]]:
    """A random subset of the options in table, as (flag, text, bad)."""
    out = []
    for flag, strategy in table.items():
        if draw(st.booleans()):
            text, bad = strategy(draw)
            out.append((flag, text, bad))
    return out


@st.composite
def model_args(draw, n_good_high: int = 40):
    n_text, n_bad = integer(1, 200, good_high=n_good_high)(draw)
    args = [("--n", n_text, n_bad)] + draw(optional_args(GEOMETRY))
    if draw(st.booleans()):
        args.append(("--stiffness", draw(st.sampled_from(["paper", "consistent"])), False))
    n = int(n_text) if not n_bad else 5
    return args, n


@st.composite
def placement_args(draw, n: int):
    """--sensor, --actuator, --mode (valid 1..n), --sigma, optional --omega and --design-on."""
    args = []
    for flag in ("--sensor", "--actuator", "--mode"):
        if flag == "--mode" and draw(st.booleans()):
            continue
        args.append((flag, *integer(1, n)(draw)))
    args.append(("--sigma", *RATE(draw)))
    if draw(st.booleans()):
        args.append(("--omega", *real(1.0, 5000.0, (1e-6, 1e7))(draw)))
    if draw(st.booleans()):
        args.append(("--design-on", draw(st.sampled_from(["undamped", "damped"])), False))
    return args


SIMULATE_OPTIONS = {
    "--force": real(-1e3, 1e3, (-1e6, 1e6)), "--frequency": real(0.1, 500.0, (0.0, 1e6), low_ok=False),
    "--force-limit": real(0.1, 1e3, (0.0, 1e9), low_ok=False),
}


@st.composite
def cli_case(draw):
    """(argv, bad flags) for one of modes, design, simulate, sweep, report."""
    command = draw(st.sampled_from(["modes", "design", "simulate", "sweep", "report"]))
    BAD_PERCENT[0] = draw(st.sampled_from([0, 0, 5, 30]))
    if command == "sweep":  # N² designs: keep N small (the bad N values are still drawn)
        model, n = draw(model_args(n_good_high=8))
    elif command == "simulate":
        model, n = draw(model_args(n_good_high=20))
    else:
        model, n = draw(model_args())
    args = [a for a in model if a[0] not in ("--n", "--stiffness")] if command == "report" else list(model)
    if command == "modes" and draw(st.booleans()):
        args.append(("--force", *real(-1e5, 1e5, (-1e6, 1e6))(draw)))
    elif command == "design":
        args += draw(placement_args(n))
    elif command == "sweep":
        args.append(("--mode", *integer(1, n)(draw)))
        args.append(("--sigma", *RATE(draw)))
    elif command == "simulate":
        placement = draw(placement_args(n))
        if draw(st.booleans()):  # give the gains instead of σ
            placement = [a for a in placement if a[0] not in ("--sigma", "--omega", "--design-on", "--mode")]
            placement += [("--F", *real(-1e3, 1e4, (-1e12, 1e12))(draw)),
                          ("--T", *real(-10.0, 100.0, (-1e12, 1e12))(draw))]
        args += placement
        # cheap when valid: at most ~500 steps; bad values include 0, negatives, NaN, inf, huge
        duration = Spec(st.floats(0.001, 0.05).map(lambda x: (_fmt(x), False)),
                        st.sampled_from(["0", "-0.0", "-1", "nan", "inf", "1e6", "1e300", "abc"])
                        .map(lambda s: (s, True)))(draw)
        args.append(("--duration", *duration))
        dt_good = st.floats(1e-4, 1e-2).filter(
            lambda dt: duration[1] or (dt <= float(duration[0]) and float(duration[0]) / dt <= 500))
        dt = Spec(dt_good.map(lambda x: (_fmt(x), False)),
                  st.sampled_from(["0", "-1e-3", "nan", "inf", "-inf", "1e-300", "5e-324", "1e6"])
                  .map(lambda s: (s, True)))(draw)
        if not dt[1] and not duration[1] and float(dt[0]) > float(duration[0]):
            dt = (duration[0], False)
        args.append(("--dt", *dt))
        args.append(("--method", draw(st.sampled_from(["newmark", "exact"])), False))
        args.append(("--scenario", draw(st.sampled_from(["release", "impulse", "step", "harmonic"])), False))
        args.append(("--avc", draw(st.sampled_from(["on", "off"])), False))
        args += draw(optional_args(SIMULATE_OPTIONS))
        if draw(st.booleans()):
            args.append(("--element", *integer(1, n)(draw)))
    flags = {flag for flag, _, _ in args}
    if "--force-limit" in flags and ("--method", "exact", False) in args:  # a conflict: named on refusal
        args = [(f, t, True if f == "--force-limit" else b) for f, t, b in args]
    argv = [command]
    for flag, text, _ in draw(st.permutations(args)):
        argv.append(f"{flag}={text}")  # "=" so that values such as "-1" or "--" are values
    argv.append("--json")
    if ("--scenario", "harmonic", False) not in args:  # --frequency is refused for the others
        args = [(f, t, True if f == "--frequency" else b) for f, t, b in args]
    missing = {"--frequency"} if ("--scenario", "harmonic", False) in args and "--frequency" not in flags else set()
    return argv, {flag for flag, _, bad in args if bad} | missing


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


class Hang(Exception):
    pass


def _alarm(_signum, _frame):
    raise Hang()


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """main(argv) in process: (exit code, stdout, stderr); SystemExit counts as an exit."""
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CALL_TIMEOUT_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except Hang:
        raise AssertionError(f"no answer within {CALL_TIMEOUT_S} s: {argv}") from None
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return code, out.getvalue(), err.getvalue()


def _reject_constant(name):
    raise ValueError(f"non-finite JSON constant {name}")


# `report` prints the paper's fixed beam: it takes --n and the geometry but uses only α, β
# (see test_report_refuses_model_arguments_it_ignores).
REPORT_IGNORES: set[str] = set()  # report takes only the beam and the damping, and checks them


DESIGN_REFUSALS = r"cannot be moved|is a zero of H_rq|has no finite gains"


def check_contract(argv: list[str], bad: set[str]) -> dict | None:
    code, out, err = run_cli(argv)
    event(f"{argv[0]}: {'exit 0' if code == 0 else f'exit {code}'}{' (bad args)' if bad else ''}")
    if code == 0:
        must_refuse = bad - REPORT_IGNORES if argv[0] == "report" else bad
        assert not must_refuse, f"accepted bad {sorted(must_refuse)}: {argv}"
        assert err == "", f"stderr on success: {err!r} for {argv}"
        result = json.loads(out, parse_constant=_reject_constant)
        assert isinstance(result, dict)
        return result
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), f"not one line on stderr: {err!r} for {argv}"
    assert out == "", f"stdout on failure: {out!r} for {argv}"
    assert "Traceback" not in err and "error" in lines[0], lines[0]
    if bad:
        patterns = [p for flag in bad for p in NAMES.get(flag, (flag.lstrip("-"),))]
        design_refused = re.search(DESIGN_REFUSALS, lines[0])  # valid numbers, no design: said first
        assert design_refused or any(re.search(p, lines[0]) for p in patterns), \
            f"the message names none of {sorted(bad)}: {lines[0]!r} for {argv}"
    return None


def all_finite(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(all_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(all_finite(v) for v in value)
    return True


@SETTINGS
@given(cli_case())
def test_cli_answers_json_or_one_line_error(case):
    argv, bad = case
    result = check_contract(argv, bad)
    if result is not None:
        assert all_finite(result)


@SETTINGS
@given(st.sampled_from(["modes", "report", "sweep", "design"]),
       st.lists(st.sampled_from(["--n", "--length", "--E", "--rho", "--alpha", "--beta", "--sigma"]),
                min_size=1, max_size=3, unique=True),
       st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e308", "1e999", "-0"]))
def test_one_bad_number_is_named(command, flags, text):
    """Every listed argument set to the same bad value: refused, naming one of them."""
    argv = [command] if command == "report" else [command, "--n=4"]
    if command == "design":
        argv += ["--sensor=4", "--actuator=1"]
    if command in ("design", "sweep") and "--sigma" not in flags:
        argv.append("--sigma=5")
    if command in ("modes", "report"):
        flags = [f for f in flags if f != "--sigma" and not (command == "report" and f == "--n")] or ["--length"]
    bad = set()
    for flag in flags:
        argv.append(f"{flag}={text}")
        ok_zero = flag in ("--alpha", "--beta") and text in ("0", "-0")
        if not ok_zero:
            bad.add(flag)
    check_contract(argv + ["--json"], bad)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.one_of(st.text(max_size=200), st.binary(max_size=200).map(lambda b: b.decode("latin-1")),
                 st.dictionaries(st.sampled_from(["n", "stiffness", "sensor", "actuator", "mode", "sigma_per_s",
                                                  "omega_rad_s", "design_on", "F", "T", "version", "kind"]),
                                 st.one_of(st.integers(-10, 300), st.floats(allow_nan=True),
                                           st.text(max_size=10), st.none()), max_size=10)
                 .map(lambda d: json.dumps(d))))
def test_load_any_file_content(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "lab.json")
        with open(path, "w", encoding="utf-8", errors="surrogateescape") as fh:
            fh.write(text)
        check_contract(["load", path, "--json"], set())
        assert os.listdir(tmp) == ["lab.json"]


def test_export_into_missing_directory_is_one_line():
    with tempfile.TemporaryDirectory() as tmp:
        for argv in (["export-modes", "--n=3", f"--out={tmp}/no/such/dir/m.csv"],
                     ["export-design", "--n=3", "--sensor=3", "--actuator=1", "--sigma=5",
                      f"--out={tmp}/no/such/dir/d.json"]):
            code, out, err = run_cli(argv + ["--json"])
            assert code != 0 and len(err.splitlines()) == 1 and out == "", (argv, err)


def test_report_checks_the_geometry_it_uses_and_takes_no_n():
    code, _, err = run_cli(["report", "--length=nan", "--json"])
    assert code != 0 and "length" in err
    code, _, err = run_cli(["report", "--n=7"])
    assert code != 0 and "--n" in err


@pytest.mark.parametrize("beta", ["0", "5e-324"])
def test_design_without_damping_gives_json(beta):
    code, out, err = run_cli(["design", "--n=4", "--sensor=4", "--actuator=1", "--sigma=5",
                              "--alpha=0", f"--beta={beta}", "--json"])
    assert code == 0 and err == ""
    json.loads(out, parse_constant=_reject_constant)


@pytest.mark.parametrize("F", ["inf", "nan", "2e12"])
def test_saturating_simulation_checks_the_gains(F):
    code, out, err = run_cli(["simulate", "--n=3", "--sensor=3", "--actuator=1", f"--F={F}", "--T=1",
                              "--duration=0.01", "--dt=1e-3", "--force-limit=1", "--json"])
    assert code != 0 and out == "" and len(err.splitlines()) == 1 and "F =" in err
