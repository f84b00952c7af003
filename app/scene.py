"""3D scene: everything that moves in ONE batched mesh (one message per frame), the still ghost,
clamps and the projector layer's labels.

Each beam's skin is gap-free at any exaggeration: element i is a box along the chord between its
deflected end points (so neighbours meet at the shared node), lengthened by half the thickness
beyond each interior node. That overhang contains the square of side `thickness` around the node,
hence the disc of radius thickness/2 that the wedge between two tilted neighbours lies in — at
any angle between them. The tip element is not lengthened at the tip.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import numpy as np
from viser._messages import SceneNodeUpdateMessage

_CUBE_V = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)],
                   dtype=np.float32)
_CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
                   dtype=np.uint32)
_SQ = 0.5 ** 0.5
# Local box frame: x along the beam, y across its width, z through its thickness (= lateral).
_FRAMES = {  # (axis, lateral, base wxyz)
    False: (np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), (1.0, 0.0, 0.0, 0.0)),
    True: (np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), (0.0, _SQ, 0.0, _SQ)),
}
ON_COLORS = ((38, 110, 190), (62, 140, 215))
OFF_COLORS = ((150, 150, 150), (120, 120, 120))
SENSOR_COLOR = (20, 170, 60)
ARROW_COLOR = (225, 70, 20)
GHOST_COLOR = (200, 200, 200)
CAPTION_SCALE = 1.8  # viser: 12 CSS px per unit -> 22 px
MARKER_SCALE = 1.6  # 19 px
HEADLINE_SCALE = 2.3  # 28 px
ARROW_MIN, ARROW_MAX = 0.12, 0.3  # shaft length as a fraction of the beam length (|u| = 0 .. peak)
ARROW_BAR_M = 0.005  # shaft and barb thickness
BARB_RAD = 0.6  # barb angle from the shaft
W_LIMIT_M = 1e3  # drawn offsets are clipped here, so the float32 poses stay finite


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where one beam sits: root point and orientation (vertical or horizontal)."""

    root: tuple[float, float, float]
    vertical: bool

    @property
    def origin(self) -> np.ndarray:
        return np.array(self.root)

    @property
    def axis(self) -> np.ndarray:
        return _FRAMES[self.vertical][0]

    @property
    def lateral(self) -> np.ndarray:
        return _FRAMES[self.vertical][1]


def control_layouts(length_m: float) -> tuple[Layout, Layout]:
    """The vertical AVC-on and AVC-off beams of the control view, side by side."""
    return Layout((0.3 * length_m, 0.0, 0.04), True), Layout((-0.3 * length_m, 0.0, 0.04), True)


def finite(a, fallback: float = 0.0) -> np.ndarray:
    """a as floats with every NaN/inf replaced: nothing non-finite reaches a browser."""
    a = np.asarray(a, dtype=float)
    if np.isfinite(a).all():
        return a
    return np.nan_to_num(a, nan=fallback, posinf=fallback, neginf=fallback)


def same_arrays(a, b) -> bool:
    """Two sequences of arrays (or Nones) equal item by item (a NaN is never equal)."""
    return len(a) == len(b) and all(x is y if x is None or y is None else np.array_equal(x, y)
                                    for x, y in zip(a, b))


@dataclasses.dataclass(frozen=True)
class Poses:
    """Boxes of the batched mesh: centres [m], orientations (wxyz), sizes [m] (all (k, ·))."""

    positions: np.ndarray
    wxyzs: np.ndarray
    scales: np.ndarray


def tilted(lay: Layout, angle_rad) -> np.ndarray:
    """wxyz of boxes whose x axis is turned by angle_rad from the beam axis toward the lateral."""
    half = -0.5 * np.asarray(angle_rad, dtype=float)
    c, s = np.cos(half), np.sin(half)
    w1, x1, y1, z1 = _FRAMES[lay.vertical][2]
    out = np.empty(c.shape + (4,))
    out[..., 0], out[..., 1] = w1 * c - y1 * s, x1 * c - z1 * s
    out[..., 2], out[..., 3] = w1 * s + y1 * c, x1 * s + z1 * c
    return out


@dataclasses.dataclass(frozen=True)
class Frame:
    """What one frame draws. w_* are lateral element-end offsets [m], already exaggerated."""

    lay_on: Layout
    lay_off: Layout | None  # None: one beam (Static, Mode)
    size: tuple[float, float, float]  # length, width, thickness [m]
    w_on: np.ndarray
    w_off: np.ndarray | None
    sensor: int | None  # None: no markers
    actuator: int | None  # None: no arrow (no controller)
    force_fraction: float = 0.0  # control force / its peak, in [-1, 1]

    def same(self, other: Frame | None) -> bool:
        """Every field equal to other's: the same boxes would be drawn."""
        return other is not None and (self.lay_on, self.lay_off, self.size, self.sensor, self.actuator,
                                      self.force_fraction) == (other.lay_on, other.lay_off, other.size,
                                                               other.sensor, other.actuator,
                                                               other.force_fraction) \
            and same_arrays((self.w_on, self.w_off), (other.w_on, other.w_off))


@dataclasses.dataclass(frozen=True)
class Plan:
    """Which boxes the batched mesh holds, in order: the N elements of each beam (AVC on, then
    off); then the sensor band; then the arrow's shaft and two barbs."""

    n: int
    two: bool
    sensor: bool
    arrow: bool

    def colors(self) -> np.ndarray:
        def skin(pair):
            return [pair[i % 2] for i in range(self.n)]
        rows = skin(ON_COLORS) + (skin(OFF_COLORS) if self.two else [])
        rows += [SENSOR_COLOR] * self.sensor + [ARROW_COLOR] * (3 * self.arrow)
        return np.array(rows, dtype=np.uint8)


@dataclasses.dataclass(frozen=True)
class Skin:
    """The AVC-on beam as drawn: node offsets (N + 1, 0 at the clamp) and element chord tilts."""

    nodes_m: np.ndarray
    angles_rad: np.ndarray


@lru_cache(maxsize=64)
def _template(plan: Plan, lays: tuple[Layout, ...], size: tuple[float, float, float]):
    """Straight-beam centres and all constant sizes (read-only), the lateral column, h."""
    length, width, height = size
    n = plan.n
    h = length / n
    s = np.linspace(0.0, length, n + 1)
    beams = [lay.origin + np.outer(s[:-1] + h / 2, lay.axis) for lay in lays]
    skin = np.tile([h, width, height], (n, 1))
    extras = ([[min(0.6 * h, 0.03), width + 0.008, height + 0.008]] if plan.sensor else []) + \
        [[0.0, ARROW_BAR_M, ARROW_BAR_M], [0.035 * length, ARROW_BAR_M, ARROW_BAR_M],
         [0.035 * length, ARROW_BAR_M, ARROW_BAR_M]] * plan.arrow
    centres = np.concatenate(beams + [np.zeros((len(extras), 3))])
    scales = np.concatenate([skin] * len(lays) + [np.reshape(extras, (-1, 3))])
    for a in (centres, scales):
        a.setflags(write=False)
    return centres, scales, int(np.argmax(lays[0].lateral)), h


def _arrow(lay: Layout, size, centre, theta: float, fraction: float):
    """Centres, tilts and shaft length of an arrow pushing on the box at `centre` (tilt theta)
    along its normal; |fraction| ≤ 1 scales the shaft between ARROW_MIN and ARROW_MAX of the
    beam length, so it stays visible at zero force. Plain floats: three boxes."""
    length, _, height = size
    f = min(max(fraction, -1.0), 1.0) if math.isfinite(fraction) else 0.0
    point = theta + (math.pi / 2 if f >= 0 else -math.pi / 2)  # the direction the force pushes
    back = point + math.pi
    ax, lat = lay.axis.tolist(), lay.lateral.tolist()
    gap = height / 2 + 0.002
    tip = [c - gap * (math.cos(point) * a + math.sin(point) * b) for c, a, b in zip(centre, ax, lat)]
    shaft = length * (ARROW_MIN + (ARROW_MAX - ARROW_MIN) * abs(f))
    angles = (back, back + BARB_RAD, back - BARB_RAD)
    reach = (0.5 * shaft - ARROW_BAR_M / 2,) + (0.5 * 0.035 * length - ARROW_BAR_M / 2,) * 2
    centres = [[t + r * (math.cos(g) * a + math.sin(g) * b) for t, a, b in zip(tip, ax, lat)]
               for g, r in zip(angles, reach)]
    return centres, angles, shaft


def frame_poses(frame: Frame) -> tuple[Plan, Poses, Skin]:
    """Every box of one frame in float32, both beams in one vectorised pass (the whole frame
    costs about 30 numpy calls), and the AVC-on beam's skin."""
    two = frame.lay_off is not None
    n = len(frame.w_on)
    plan = Plan(n, two, frame.sensor is not None, frame.actuator is not None)
    lays = (frame.lay_on, frame.lay_off) if two else (frame.lay_on,)
    centres, scales0, lat, h = _template(plan, lays, tuple(frame.size))
    k = len(lays)
    w = np.zeros((k, n + 1))
    w[0, 1:] = frame.w_on
    if two:
        w[1, 1:] = frame.w_off
    w = np.clip(finite(w), -W_LIMIT_M, W_LIMIT_M)
    dw = w[:, 1:] - w[:, :-1]
    tilt = np.arctan2(dw, h)
    thickness = frame.size[2]
    positions = centres.copy()
    positions[:k * n, lat] += (0.5 * (w[:, :-1] + w[:, 1:])).ravel()
    scales = scales0.copy()
    chord = np.hypot(h, dw) + thickness  # half the thickness beyond each end...
    chord[:, -1] -= thickness / 2  # ...but not beyond the tip: that element moves back by a quarter
    scales[:k * n, 0] = chord.ravel()
    along = int(np.argmax(frame.lay_on.axis))
    for b, theta in enumerate(tilt[:, -1].tolist()):
        positions[b * n + n - 1, along] -= thickness / 4 * math.cos(theta)
        positions[b * n + n - 1, lat] -= thickness / 4 * math.sin(theta)
    angles = [tilt.ravel()]
    at = k * n
    if plan.sensor:
        positions[at] = positions[frame.sensor]
        angles.append(tilt[0, frame.sensor:frame.sensor + 1])
        at += 1
    if plan.arrow:
        q = frame.actuator
        arrow, arrow_angles, shaft = _arrow(frame.lay_on, frame.size, positions[q].tolist(), float(tilt[0, q]),
                                            float(frame.force_fraction))
        positions[at:at + 3] = arrow
        scales[at, 0] = shaft
        angles.append(arrow_angles)
    poses = Poses(positions.astype(np.float32), tilted(frame.lay_on, np.concatenate(angles)).astype(np.float32),
                  scales.astype(np.float32))
    return plan, poses, Skin(w[0], tilt[0])


def send_props(handle, **arrays) -> None:
    """Set several array properties of one scene node in ONE update message.

    viser 1.1.1 sends one message per assignment (after a cast, a comparison and two copies);
    here the fresh float32 arrays are stored and queued as they are (never mutated afterwards).
    """
    impl = handle._impl
    for name, value in arrays.items():
        setattr(impl.props, name, value)
    impl.api._queue_scene_message(SceneNodeUpdateMessage(impl.name, arrays))


class LabScene:
    """Everything in one laboratory's 3D view; `show` draws a Frame, `caption` sets the labels."""

    MOVING = "/beams/elements"

    def __init__(self, scene, on_drag=None):
        """on_drag(event) receives drags of the moving mesh (instance i < N: AVC-on element i)."""
        self._scene, self._on_drag = scene, on_drag
        scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.05, section_size=0.25,
                       plane="xy", position=(0.0, 0.0, 0.0))
        self.mesh, self.ghost = None, None
        self.clamps = [scene.add_box(f"/clamp_{k}", color=(70, 70, 78), dimensions=(0.1, 0.1, 0.04))
                       for k in range(2)]
        self.labels = {name: scene.add_label(f"/captions/{name}", "", font_screen_scale=scale,
                                             anchor=anchor, visible=False)
                       for name, scale, anchor in (("headline", HEADLINE_SCALE, "bottom-center"),
                                                   ("on", CAPTION_SCALE, "bottom-center"),
                                                   ("off", CAPTION_SCALE, "bottom-center"),
                                                   ("sensor", MARKER_SCALE, "center-left"),
                                                   ("actuator", MARKER_SCALE, "center-left"))}
        self._plan, self._layout_key, self._texts = None, None, {}
        self.skin: Skin | None = None  # the AVC-on beam as last drawn
        self._frame: Frame | None = None  # the frame last drawn

    def show(self, frame: Frame) -> None:
        """One frame: one update message for every moving box (the mesh is rebuilt when its
        plan changes: N, view, markers); ghost, clamps and label places only on a new layout.
        A frame equal to the last one drawn sends nothing (e.g. the Beam tab's self-weight after σ)."""
        if frame.same(self._frame):
            return
        plan, poses, self.skin = frame_poses(frame)
        if plan != self._plan:
            self._rebuild(plan, poses)
        else:
            send_props(self.mesh, batched_positions=poses.positions, batched_wxyzs=poses.wxyzs,
                       batched_scales=poses.scales)
        key = (frame.lay_on, frame.lay_off, frame.size, plan, frame.sensor, frame.actuator)
        if key != self._layout_key:
            self._layout_key = key
            self._arrange(frame, plan)
        self._frame = frame

    def caption(self, texts: dict[str, str | None]) -> None:
        """Label texts by name (None hides the label); only changed ones are sent."""
        for name, text in texts.items():
            if self._texts.get(name, "") == text:
                continue
            self._texts[name] = text
            label = self.labels[name]
            if text is not None:
                label.text = text
            if label.visible != (text is not None):  # viser sends every visibility assignment
                label.visible = text is not None

    def _rebuild(self, plan: Plan, poses: Poses) -> None:
        if self.mesh is not None:
            self.mesh.remove()
        self._plan = plan
        self.mesh = self._scene.add_batched_meshes_simple(
            self.MOVING, _CUBE_V, _CUBE_F, batched_wxyzs=poses.wxyzs, batched_positions=poses.positions,
            batched_scales=poses.scales, batched_colors=plan.colors(), lod="off", flat_shading=True)
        if self._on_drag is not None:
            self.mesh.on_drag(self._on_drag)

    def _arrange(self, frame: Frame, plan: Plan) -> None:
        length, width, _ = frame.size
        lay = frame.lay_on
        if self.ghost is not None:
            self.ghost.remove()
        _, still, _ = frame_poses(Frame(lay, None, frame.size, np.zeros(plan.n), None, None, None))
        self.ghost = self._scene.add_batched_meshes_simple(
            "/ghost", _CUBE_V, _CUBE_F, batched_wxyzs=still.wxyzs, batched_positions=still.positions,
            batched_scales=still.scales,
            batched_colors=np.array(GHOST_COLOR, dtype=np.uint8), opacity=0.25, lod="off", flat_shading=True)
        for clamp, beam in zip(self.clamps, (lay, frame.lay_off)):
            clamp.visible = beam is not None
            if beam is None:
                continue
            horizontal = not beam.vertical
            clamp.dimensions = (0.03, width * 3, 0.3) if horizontal else (0.08, width * 2.5, 0.04)
            clamp.position = tuple(beam.origin - beam.axis * (0.015 if horizontal else 0.02))
        top = lay.axis * (length + 0.03)
        self.labels["on"].position = tuple(lay.origin + top)
        if frame.lay_off is not None:
            self.labels["off"].position = tuple(frame.lay_off.origin + top)
            centre = 0.5 * (lay.origin + frame.lay_off.origin)
        else:
            centre = lay.origin + lay.axis * (length / 2 if not lay.vertical else 0.0)
        above = lay.axis * (length + 0.1) if lay.vertical else np.array([0.0, 0.0, 0.22])  # over the clamp
        self.labels["headline"].position = tuple(centre + above)
        side = lay.lateral * (0.17 * length)  # beside the beam, beyond its auto-exaggerated swing
        h = length / plan.n
        for name, element in (("sensor", frame.sensor), ("actuator", frame.actuator)):
            if element is not None:
                self.labels[name].position = tuple(lay.origin + lay.axis * (h * (element + 0.5)) + side)
        if frame.sensor is not None and frame.actuator is not None and abs(frame.sensor - frame.actuator) * h < 0.08:
            at = h * (frame.actuator + 0.5)
            at += 0.08 if at < length / 2 else -0.08  # two lines apart, toward the middle
            self.labels["actuator"].position = tuple(lay.origin + lay.axis * at + side)
