"""The certified count of a loop's poles right of a line Re s = α, against LAPACK's poles."""
import numpy as np
import pytest

from beamavc_core import Rayleigh, build_model, modal_analysis, placement, placement_map, secular, winding
from beamavc_core.damping import modal_decay
from beamavc_core.state import open_loop_matrix


def _loops(n, sigma):
    """(a, b, res, F, T, LAPACK's poles, the plan's lines) of every feasible pair of the map for
    mode 1 at σ."""
    md = modal_analysis(build_model(n=n))
    V, w = md.shapes, md.omega_rad_s
    a, b = secular.open_loop_roots(w, modal_decay(w, Rayleigh()))
    lines = secular.AbscissaPlan(w, modal_decay(w, Rayleigh())).lines
    pm = placement_map(md, Rayleigh(), mode=0, sigma_per_s=sigma)
    r, q = np.nonzero(np.triu(pm.feasible))
    F, T = pm.F[r, q], pm.T[r, q]
    kk = placement.feedback_rows(V, w, r, F, T)
    lam = np.linalg.eigvals(placement.loop_stack(open_loop_matrix(md, Rayleigh()), V, q, kk))
    return a, b, V[r] * V[q], F, T, lam, lines


@pytest.mark.parametrize("n,sigma", [(8, 5.0), (8, 500.0), (30, 5.0), (30, 500.0)])
def test_count_right_of_a_line_equals_lapacks(n, sigma):
    """On every line of the plan, for every loop of a map (gains up to the clamp's), the count is
    LAPACK's wherever it is certified, and it is certified for most loops."""
    a, b, res, F, T, lam, lines = _loops(n, sigma)
    assert len(lines) >= 3
    for alpha in lines:
        zeros, ok = winding.HalfPlane(alpha, a, b).count(res, F, T)
        truth = np.count_nonzero(lam.real > alpha, axis=1)
        np.testing.assert_array_equal(zeros[ok], truth[ok])
        assert ok.mean() >= 0.8


def test_root_beside_the_line_is_refused_not_miscounted():
    """Lines a hair's breadth left and right of a closed-loop pole (1e-9 |λ|): the samples of f are
    the same for both, so a count from the samples alone is wrong for one of them; the certified
    count refuses both (the bound fails at every refinement), and is right half |Re λ| away."""
    a, b, res, F, T, lam, _ = _loops(8, 5.0)
    i = 0
    z = lam[i][np.argmax(lam[i].real)]
    res, F, T = res[i:i + 1], F[i:i + 1], T[i:i + 1]
    naive = []
    for side in (-1.0, 1.0):
        line = winding.HalfPlane(z.real + side * 1e-9 * abs(z), a, b)
        zeros, ok = line.count(res, F, T)
        truth = np.count_nonzero(lam[i].real > line.alpha)
        assert not ok[0]
        k = line.s.size
        G = res @ line.values
        f = 1.0 + (F[:, None] + T[:, None] * line.s) * (G[:, :k] + 1j * G[:, k:])
        turns = (np.angle(f[0, -1]) - np.angle(f[0, 1:] / f[0, :-1]).sum()) / np.pi
        naive.append(line.open_right + int(np.round(turns)) == truth)
    assert not all(naive)
    far = winding.HalfPlane(z.real - 0.5 * abs(z.real), a, b)
    zeros, ok = far.count(res, F, T)
    assert ok[0] and zeros[0] == np.count_nonzero(lam[i].real > far.alpha)


def test_segment_distance_is_the_distance_to_the_segment():
    x = np.array([0.0, 3.0 + 4.0j, -1.0 + 1.0j, 1.0 - 2.0j])
    d = winding.segment_distance(x, np.array([0.0j]), np.array([2.0j]))
    np.testing.assert_allclose(d[0], [0.0, np.hypot(3.0, 2.0), 1.0, np.hypot(1.0, 2.0)])


def test_polygon_counts_lapacks_poles_inside_and_refuses_one_on_its_edge():
    """A 64-gon round a loop's rightmost pole (no open-loop root inside) holds the one pole LAPACK
    finds inside: f's certified winding number is 1; a square with that pole on an edge is refused."""
    a, b, res, F, T, lam, _ = _loops(8, 5.0)
    roots = np.concatenate([a, b])
    for i in range(0, lam.shape[0], 5):
        z = lam[i][np.argmax(lam[i].real)]
        radius = 0.45 * min(np.abs(lam[i][lam[i] != z] - z).min(), np.abs(roots - z).min())
        corners = z + radius * np.exp(2j * np.pi * np.arange(64) / 64)
        turns, ok = winding.Polygon(corners, a, b).winding(res[i:i + 1], F[i:i + 1], T[i:i + 1])
        assert ok[0] and turns[0] == np.count_nonzero(np.abs(lam[i] - z) < radius) == 1
        h = 0.5 * radius  # a square whose last edge, from z + ih down to z − ih, passes through z
        edge = winding.Polygon(z + h * np.array([-1j, 2.0 - 1j, 2.0 + 1j, 1j]), a, b)
        assert not edge.winding(res[i:i + 1], F[i:i + 1], T[i:i + 1])[1][0]
