"""Startup: `import beamavc_core` and the CLI's `modes` and `design` never import python-control
or scipy.signal (2-3 s each); `modes` not even scipy.optimize. Checked in a fresh interpreter."""
import json
import os
import subprocess
import sys

import pytest

HEAVY = ("control", "scipy.signal")
PROBE = """
import json, sys
from beamavc_core.cli import main
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()):
    code = main({argv!r}) if {argv!r} else 0
print(json.dumps({{"code": code, "loaded": sorted(m for m in {names!r} if m in sys.modules)}}))
"""


def loaded_after(argv: list[str], names=HEAVY + ("scipy.optimize",)) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv, names=names)], capture_output=True,
                         text=True, timeout=120, env=env, check=True)
    return json.loads(out.stdout.splitlines()[-1])


@pytest.mark.parametrize("argv,also_absent", [
    ([], ("scipy.optimize",)),
    (["modes", "--n", "10", "--json"], ("scipy.optimize",)),
    (["design", "--n", "5", "--sensor", "5", "--actuator", "1", "--sigma", "5", "--json"], ()),
])
def test_no_heavy_imports(argv, also_absent):
    got = loaded_after(argv)
    assert got["code"] == 0
    assert not set(got["loaded"]) & set(HEAVY + also_absent), got["loaded"]


def test_state_space_users_still_get_python_control(paper5):
    import beamavc_core as core
    ss = core.open_loop_ss(paper5, None, inputs=0, outputs=4)
    assert type(ss).__module__.startswith("control") and "control" in sys.modules
