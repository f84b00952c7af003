"""The 3D view: captions against independent references, the gap-free skin, the markers, and
one scene message per frame."""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import time

import numpy as np
import pytest

import beamavc_core as core
from app import captions
from app.compute import compute
from app.params import PRESETS, Params, ViewParams
from app.scene import ARROW_MIN, Frame, LabScene, Layout, control_layouts, frame_poses

from .conftest import loop_matrices, physical_state_matrix
from .polling import wait_until

FIG7 = PRESETS["Paper Fig. 7 (N = 5, r = 5, q = 1)"]
BETA_L = (1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349)  # cantilever roots cos·cosh = −1


def numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text.replace("−", "-"))]


def after(text: str, key: str) -> float:
    return numbers(text.split(key, 1)[1])[0]


def until(condition):
    wait_until(condition, what="the scene condition", interval_s=0.01)  # 120 s deadline: loaded machines


# -- captions: what the core and the independent references say ------------------------------

@pytest.mark.parametrize("k", [0, 1, 3])
def test_mode_caption_is_the_modal_frequency_beside_euler_bernoulli(k):
    snap = compute(Params(n=10))
    text = captions.mode(snap, k, factor=50.0).headline
    beam = core.Beam()
    eb = BETA_L[k] ** 2 / (2 * math.pi * beam.length_m ** 2) * math.sqrt(
        beam.youngs_modulus_pa * beam.width_m * beam.height_m ** 3 / 12 /
        (beam.density_kg_m3 * beam.width_m * beam.height_m))
    f = core.modal_analysis(core.build_model(beam, 10)).f_hz[k]
    assert text.startswith(f"Mode {k + 1}:")
    assert after(text, "f =") == pytest.approx(f, rel=5e-4)  # 4 significant digits shown
    assert after(text, "Euler–Bernoulli") == pytest.approx(eb, rel=5e-4)


def test_static_caption_is_the_tip_deflection_beside_euler_bernoulli():
    snap = compute(Params(n=10))
    text = captions.static(snap, factor=100.0).headline
    beam = core.Beam()
    q = beam.density_kg_m3 * beam.width_m * beam.height_m * beam.gravity_m_s2
    ei = beam.youngs_modulus_pa * beam.width_m * beam.height_m ** 3 / 12
    assert after(text, "tip deflection") == pytest.approx(float(snap.static_y[-1]) * 1e3, rel=5e-4)
    assert after(text, "Euler–Bernoulli") == pytest.approx(-q * beam.length_m ** 4 / (8 * ei) * 1e3, rel=5e-4)


def test_the_actuator_caption_reads_zero_for_round_off_forces():
    snap = compute(FIG7)
    for force_n, shown in ((-1.5, "-1.5"), (6.3e-12, "0"), (-2e-6, "-2e-06"), (float("nan"), "—")):
        c = captions.control(snap, ViewParams(), t_s=1.0, playing=True, factor=1.0, force_n=force_n)
        assert c.actuator.endswith(f"u = {shown} N"), (force_n, c.actuator)


def test_control_caption_gives_time_gains_and_the_verdict_of_the_closed_loop():
    snap = compute(FIG7)
    view = ViewParams(speed=0.1)
    c = captions.control(snap, view, t_s=0.25, playing=True, factor=20.0, force_n=-1.5)
    modes = core.modal_analysis(core.build_model(core.Beam(), 5))
    design = core.design_pd(modes, sensor=4, actuator=0, mode=0, sigma_per_s=5.0)
    line_time, line_gains, line_verdict, line_scale = c.headline.split("\n")
    assert after(line_scale, "displacements ×") == 20.0
    assert after(line_time, "t =") == 0.25 and after(line_time, "of") == pytest.approx(snap.motion.end_s)
    assert after(line_time, "playback ×") == 0.1 and "playing" in line_time
    assert after(line_gains, "F =") == pytest.approx(design.F, rel=5e-4)
    assert after(line_gains, "T =") == pytest.approx(design.T, rel=5e-4)
    K, C = loop_matrices(modes.model, core.Rayleigh(), 4, 0, design.F, design.T)
    grows = np.linalg.eigvals(physical_state_matrix(modes.model, K, C)).real.max() > 0
    assert grows and line_verdict.startswith("UNSTABLE")
    assert numbers(line_verdict.split("·")[0]) == [k + 1 for k in snap.loop.unstable_modes]
    assert (c.on, c.off) == ("AVC on", "AVC off")
    assert c.sensor.endswith("sensor r = 5") and "q = 1" in c.actuator and after(c.actuator, "u =") == -1.5


def test_collocated_design_is_captioned_stable_with_its_slowest_decay():
    snap = compute(PRESETS["Collocated at the tip"])
    verdict = captions.verdict(snap)
    model = snap.modes.model
    K, C = loop_matrices(model, core.Rayleigh(), 9, 9, snap.loop.F, snap.loop.T)
    slowest = -np.linalg.eigvals(physical_state_matrix(model, K, C)).real.max()
    assert verdict.startswith("STABLE") and after(verdict, "σ =") == pytest.approx(slowest, rel=5e-4)


def test_no_controller_is_said_and_the_arrow_is_hidden():
    snap = compute(Params(n=3, sensor=0, actuator=0, mode=0, sigma_per_s=500.0, load_element=2))
    assert snap.loop is None
    c = captions.control(snap, ViewParams(), t_s=0.0, playing=False, factor=1.0, force_n=0.0)
    assert c.on == captions.NO_CONTROLLER == "no controller — AVC off" and c.actuator is None
    assert "no controller" in c.headline


# -- geometry -------------------------------------------------------------------------------

def _rotation(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = wxyz / np.linalg.norm(wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _inside_any(points, positions, wxyzs, scales, tol=1e-7) -> np.ndarray:
    hit = np.zeros(len(points), bool)
    for c, q, s in zip(positions, wxyzs, scales):
        local = (points - c) @ _rotation(q.astype(float))
        hit |= np.all(np.abs(local) <= s / 2 + tol, axis=1)
    return hit


def _skin_samples(lay: Layout, length, nodes, radius, per=24) -> np.ndarray:
    """Points of the continuous skin in the bending plane: the centreline polyline thickened by
    `radius` (round at the joints), i.e. what a gap-free drawing must cover."""
    s = np.linspace(0.0, length, len(nodes))
    p = lay.origin + np.outer(s, lay.axis) + np.outer(nodes, lay.lateral)
    out = []
    for a, b in itertools.pairwise(p):
        t = (b - a) / np.linalg.norm(b - a)
        normal = np.cross(np.array([0.0, 1.0, 0.0]), t)
        for u in np.linspace(0.02, 0.98, per):
            for d in np.linspace(-radius, radius, 7):
                out.append(a + u * (b - a) + d * normal)
    for node in p[1:-1]:  # the wedges at the joints
        for ang in np.linspace(0, 2 * np.pi, 36, endpoint=False):
            for r in (0.5 * radius, radius):
                out.append(node + r * (np.cos(ang) * lay.axis + np.sin(ang) * lay.lateral))
    return np.array(out)


@pytest.mark.parametrize("vertical", [True, False])
def test_skin_has_no_gaps_at_huge_exaggeration(vertical):
    """A zig-zag of ±0.3 L per element (mode 4 at ×10⁵ looks like this): every point of the
    thickened centreline lies in some element box; boxes only as long as their chords (a comb
    at the joints) would leave points uncovered, so the test can fail."""
    size = (0.5, 0.04, 0.005)
    t = size[2]
    lay = Layout((0.1, 0.0, 0.04), vertical)
    n = 8
    w = 0.15 * np.array([1, -1, 1, 1, -1, 0.5, -1, 1.0])
    _, poses, skin = frame_poses(Frame(lay, None, size, w, None, None, None))
    pts = _skin_samples(lay, size[0], skin.nodes_m, 0.49 * t)
    inside = _inside_any(pts, poses.positions, poses.wxyzs, poses.scales, tol=1e-6)
    assert inside.all(), f"{(~inside).sum()} skin points uncovered"
    axes = np.array([_rotation(q) @ [1, 0, 0] for q in poses.wxyzs])
    chord_only = poses.scales.copy()
    chord_only[:, 0] -= t
    chord_only[-1, 0] += t / 2
    combed = poses.positions + np.where(np.arange(n)[:, None] == n - 1, t / 4, 0.0) * axes
    assert not _inside_any(pts, combed, poses.wxyzs, chord_only, tol=1e-6).all()
    # each interior node lies on both neighbours' axes, half a thickness inside both ends
    s = np.linspace(0.0, size[0], n + 1)
    nodes = lay.origin + np.outer(s, lay.axis) + np.outer(skin.nodes_m, lay.lateral)
    for i in range(n - 1):
        for j, sign in ((i, 1), (i + 1, -1)):
            end = poses.positions[j] + sign * poses.scales[j, 0] / 2 * axes[j]
            np.testing.assert_allclose(end - sign * t / 2 * axes[j], nodes[i + 1], atol=2e-6)
    tip = poses.positions[-1] + poses.scales[-1, 0] / 2 * axes[-1]
    np.testing.assert_allclose(tip, nodes[-1], atol=2e-6)  # not lengthened at the tip


def test_sensor_band_sits_on_its_element_and_arrow_touches_the_actuator():
    size = (0.5, 0.04, 0.005)
    lay_on, lay_off = control_layouts(size[0])
    n, r, q = 10, 6, 2
    w = 0.05 * np.sin(np.arange(1, n + 1))
    for fraction in (0.0, 1.0, -0.4):
        _, poses, _ = frame_poses(Frame(lay_on, lay_off, size, w, 0.5 * w, r, q, fraction))
        band = 2 * n
        np.testing.assert_array_equal(poses.positions[band], poses.positions[r])
        np.testing.assert_array_equal(poses.wxyzs[band], poses.wxyzs[r])
        assert poses.scales[band, 1] > size[1] and poses.scales[band, 2] > size[2]
        shaft = poses.scales[band + 1, 0]
        assert shaft >= ARROW_MIN * size[0] - 1e-6  # visible at zero force
        axis = _rotation(poses.wxyzs[band + 1]) @ [1, 0, 0]
        normal = _rotation(poses.wxyzs[q]) @ [0, 0, 1]
        assert abs(abs(axis @ normal) - 1) < 1e-5  # along the element's normal
        ends = [poses.positions[band + 1] + s * shaft / 2 * axis for s in (1, -1)]
        gap = min(abs((e - poses.positions[q]) @ normal) for e in ends)
        assert gap == pytest.approx(size[2] / 2 + 0.002 - 0.0025, abs=1e-4)  # head at the face
        pushes = (poses.positions[q] - poses.positions[band + 1]) @ normal
        assert np.sign(pushes) == (1 if fraction >= 0 else -1)


@pytest.mark.parametrize("w", [[np.nan], [np.inf, -np.inf, 1e300], [1e-320] * 4])
def test_poses_stay_finite_for_any_offsets(w):
    size = (0.5, 0.04, 0.005)
    lay_on, lay_off = control_layouts(size[0])
    w = np.array(w)
    for frame in (Frame(lay_on, lay_off, size, w, w, 0, len(w) - 1, float("nan")),
                  Frame(Layout((-0.25, 0.0, 0.3), False), None, size, w, None, None, None)):
        _, poses, _ = frame_poses(frame)
        assert all(np.isfinite(a).all() for a in (poses.positions, poses.wxyzs, poses.scales))


def test_a_frame_is_the_same_only_when_every_field_is_equal():
    """Frame.same (LabScene.show sends nothing for it): equal fields and arrays; a NaN never."""
    size = (0.5, 0.04, 0.005)
    lay_on, lay_off = control_layouts(size[0])
    w = np.linspace(0.0, 1e-3, 4)
    frame = Frame(lay_on, lay_off, size, w, -w, 0, 3, 0.25)
    assert frame.same(Frame(lay_on, lay_off, size, w.copy(), -w, 0, 3, 0.25)) and not frame.same(None)
    for other in (dataclasses.replace(frame, w_on=w + 1e-12), dataclasses.replace(frame, w_off=None),
                  dataclasses.replace(frame, w_on=w[:3]), dataclasses.replace(frame, actuator=None),
                  dataclasses.replace(frame, force_fraction=0.5), dataclasses.replace(frame, lay_off=None),
                  dataclasses.replace(frame, size=(0.6, 0.04, 0.005))):
        assert not frame.same(other) and not other.same(frame)
    nan = dataclasses.replace(frame, w_on=np.array([0.0, np.nan, 0.0, 0.0]))
    assert not nan.same(nan)
    one = Frame(Layout((-0.25, 0.0, 0.3), False), None, size, w, None, None, None)
    assert one.same(dataclasses.replace(one, w_on=w.copy()))


# -- the laboratory's scene -----------------------------------------------------------------

def _counting(lab, monkeypatch) -> list:
    sent = []
    api = lab.scene._scene
    original = api._queue_scene_message
    monkeypatch.setattr(api, "_queue_scene_message", lambda m: (sent.append(m), original(m)))
    return sent


def test_one_scene_message_per_frame_and_none_while_paused(lab, monkeypatch):
    lab.rewind()
    until(lambda: not lab._dirty)
    snap, view = lab.snapshot, dataclasses.replace(lab.view, tab="Simulate")  # the beams move with t
    lab.t_s = 0.5
    lab.draw(snap, view, time.monotonic(), traces=False)  # the Control view's mesh, ghost and labels
    sent = _counting(lab, monkeypatch)
    for k in range(5):
        lab.t_s = 0.01 * k
        lab.draw(snap, view, time.monotonic(), traces=False)
    assert len(sent) == 5
    for m in sent:
        assert m.name == LabScene.MOVING
        assert sorted(m.updates) == ["batched_positions", "batched_scales", "batched_wxyzs"]
        assert all(a.dtype == np.float32 for a in m.updates.values())
    sent.clear()
    lab.draw(snap, view, time.monotonic(), traces=False)  # the frame just drawn: nothing to send
    assert sent == []
    lab.draw(snap, lab.view, time.monotonic(), traces=False)  # back to the view the frame loop draws
    sent.clear()
    now = time.monotonic()
    for k in range(5):  # paused and nothing changed: the frame loop's ticks send nothing
        lab.tick(now + 0.04 * k)
    assert sent == []


def test_labels_follow_the_view_and_the_missing_controller(lab):
    p = lab.panels
    p.tab.value = "Simulate"  # AVC on beside off (the first screen is the Beam tab)
    p.n.value = 3
    p.sensor.value, p.actuator.value, p.mode.value = 1, 1, 1
    p.sigma.value = 500.0  # the design is impossible
    assert lab.wait_idle()
    until(lambda: lab.scene.labels["on"].text == "no controller — AVC off")
    assert not lab.scene.labels["actuator"].visible and lab.scene.labels["sensor"].visible
    until(lambda: len(lab.scene.mesh.batched_positions) == 2 * 3 + 1)  # two beams + band, no arrow
    p.sigma.value = 5.0
    assert lab.wait_idle()
    until(lambda: lab.scene.labels["on"].text == "AVC on" and lab.scene.labels["actuator"].visible)
    until(lambda: len(lab.scene.mesh.batched_positions) == 2 * 3 + 1 + 3)
    lab.view, lab._dirty = dataclasses.replace(lab.view, tab="Modes", shown_mode=1), True
    f = lab.snapshot.modes.f_hz[1]
    until(lambda: lab.scene.labels["headline"].text.startswith("Mode 2:"))
    assert after(lab.scene.labels["headline"].text, "f =") == pytest.approx(f, rel=5e-4)
    assert not any(lab.scene.labels[k].visible for k in ("on", "off", "sensor", "actuator"))


def test_static_view_at_a_million_times_is_gap_free(lab):
    lab.view = dataclasses.replace(lab.view, tab="Beam", auto_exaggeration=False, log10_exaggeration=6.0)
    lab._dirty = True
    until(lambda: lab.scene.skin is not None and abs(lab.scene.skin.nodes_m[-1]) > 0.1)
    skin, mesh = lab.scene.skin, lab.scene.mesh
    beam = lab.snapshot.modes.model.beam
    pts = _skin_samples(Layout((-beam.length_m / 2, 0.0, 0.3), False), beam.length_m, skin.nodes_m,
                        0.49 * beam.height_m)
    assert _inside_any(pts, mesh.batched_positions, mesh.batched_wxyzs, mesh.batched_scales, tol=1e-6).all()
