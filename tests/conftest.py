"""Shared fixtures. BLAS is pinned to one thread here, before numpy is first imported.

Two test threads (or two laboratories' compute workers) each running a multithreaded OpenBLAS
on this 2-core machine fight for the cores: `test_placement.py::test_node_case_is_infeasible_as_design_pd`
took past 300 s that way and 26 s with one thread. Subprocesses started by tests inherit this.
"""
import os
import sys

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
if "numpy" in sys.modules and not any(v in os.environ for v in BLAS_THREAD_VARS):
    raise RuntimeError("numpy was imported before tests/conftest.py could pin BLAS to one thread; "
                       f"set {', '.join(BLAS_THREAD_VARS)} (e.g. to 1) in the environment")
for _var in BLAS_THREAD_VARS:
    os.environ.setdefault(_var, "1")

import socket  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import scipy.linalg as sla  # noqa: E402

from beamavc_core import Beam, Rayleigh, build_model, modal_analysis  # noqa: E402


@pytest.fixture(scope="session")
def beam():
    return Beam()


@pytest.fixture(scope="session")
def paper5():
    """The paper's Section 5 beam: N = 5, paper stiffness."""
    return modal_analysis(build_model(Beam(), 5))


@pytest.fixture(scope="session")
def damping():
    return Rayleigh()


def physical_state_matrix(model, K, C):
    """[[0, I], [−M⁻¹K, −M⁻¹C]] in physical coordinates (the independent reference)."""
    n = model.n
    Minv = np.linalg.inv(model.M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])


def loop_matrices(model, damping, r, q, F, T):
    """K + b Fᵀ and C + b Tᵀ of eq. 28, written out from the paper."""
    K = np.array(model.K)
    C = np.zeros_like(K) if damping is None else damping.alpha_per_s * model.M + damping.beta_s * model.K
    K[q, r] += F
    C[q, r] += T
    return K, C


def dense_fe_poles(fe, damping, r_node, q_node, F, T):
    """Every pole of the PD loop on the full FE beam (M, C, K with F, T at the deflection DOFs of
    nodes r_node, q_node): the generalised eigenproblem of the physical system."""
    K, M = np.array(fe.K), np.array(fe.M)
    C = damping.alpha_per_s * M + damping.beta_s * K
    r, q = fe.deflection_dof(r_node), fe.deflection_dof(q_node)
    K[q, r] += F
    C[q, r] += T
    n = K.shape[0]
    eye, zero = np.eye(n), np.zeros((n, n))
    lam = sla.eigvals(np.block([[zero, eye], [-K, -C]]), np.block([[eye, zero], [zero, M]]))
    return lam[np.isfinite(lam)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    """A real viser server in this process (as viser's own tests do)."""
    import viser

    srv = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture
def lab(server):
    """One shared laboratory on that server, closed after the test."""
    from app.server import Labs

    labs = Labs(server, shared=True)
    try:
        lab = labs.by_client[0]
        assert lab.wait_idle(timeout_s=90), "the laboratory's first computation did not finish in 90 s"
        yield lab
    finally:
        labs.close()


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium per test module (tests/browser.py); every test opens its pages in fresh
    contexts (`lab_page`, `new_page`), so nothing but the process is shared. Not per session: while
    Playwright's sync API is open its event loop runs in this thread, and `asyncio.run` (the scripted
    clients of other modules) refuses to start."""
    from .browser import chromium

    with chromium() as b:
        yield b


@pytest.fixture(scope="session")
def url():
    """One `python -m app` (a laboratory per browser) for every browser test that needs no
    special server: each page gets its own laboratory, closed when the page closes."""
    from .browser import running_app

    with running_app() as app:
        yield app.url
