"""Shared eigensystems are used from several threads at once (the dashboard's workers)."""
import threading

import numpy as np

import beamavc_core as core
from beamavc_core.state import loop_eigensystem


def test_one_cached_eigensystem_from_many_threads():
    """scipy 1.17's lu_solve mutates the pivots it is given; sharing them aborted the process."""
    modes = core.modal_analysis(core.build_model(n=120))
    eig = loop_eigensystem(modes, core.Rayleigh(), 119, 0, 50.0, 2.0)
    z = np.linspace(-1.0, 1.0, 2 * modes.n).astype(complex)
    ref = eig.coordinates(z)
    bad = []

    def work():
        for _ in range(300):
            if not np.allclose(eig.coordinates(z), ref, rtol=1e-12, atol=0):
                bad.append(1)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not bad
    np.testing.assert_allclose(eig.X @ ref, z, atol=1e-9)
