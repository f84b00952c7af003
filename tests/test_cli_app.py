"""`python -m app` arguments: busy port, bad port, the all-interfaces warning."""
import socket
import subprocess
import sys

import pytest


def run_app(*args, timeout=120):  # a deadline for a loaded machine; these exit at once
    return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def busy_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


def test_busy_port_is_refused_not_moved(busy_port):
    proc = run_app("--port", str(busy_port))
    assert proc.returncode == 1
    assert f"port {busy_port}" in proc.stderr and "already in use" in proc.stderr
    assert "open http" not in proc.stdout


def test_all_interfaces_warns_before_anything(busy_port):
    proc = run_app("--host", "0.0.0.0", "--port", str(busy_port))
    assert "anyone on the network can connect" in proc.stderr
    assert proc.returncode == 1  # and the busy port is still refused


@pytest.mark.parametrize("port", ["0", "70000", "x"])
def test_bad_port_is_a_usage_error(port):
    proc = run_app("--port", port)
    assert proc.returncode == 2 and "--port" in proc.stderr
