"""3D scene: clamp, batched rigid elements, undeformed ghost, sensor and actuator markers."""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

_CUBE_V = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)],
                   dtype=np.float32)
_CUBE_F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
                   dtype=np.uint32)
_SQ = 0.5 ** 0.5
# Local element frame: x along the beam, y across its width, z through its thickness.
_FRAMES = {  # (axis, lateral, base wxyz)
    False: (np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), (1.0, 0.0, 0.0, 0.0)),
    True: (np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), (0.0, _SQ, 0.0, _SQ)),
}
ON_COLORS = ((38, 110, 190), (62, 140, 215))
OFF_COLORS = ((150, 150, 150), (120, 120, 120))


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


@lru_cache(maxsize=64)
def _straight(lay: Layout, length_m: float, n: int) -> np.ndarray:
    """Centres of the N elements of the undeformed beam (float32, read-only)."""
    h = length_m / n
    centres = (lay.origin + np.outer(np.arange(n) * h + h / 2, lay.axis)).astype(np.float32)
    centres.setflags(write=False)
    return centres


def element_poses(lay: Layout, length_m: float, w_m: np.ndarray):
    """Centres and orientations (wxyz), float32, of N rigid elements with lateral offsets w_m."""
    n = len(w_m)
    h = length_m / n
    w = np.empty(n + 1)
    w[0] = 0.0
    w[1:] = finite(w_m)
    dw = w[1:] - w[:-1]
    centres = _straight(lay, length_m, n) + np.outer(0.5 * (w[:-1] + w[1:]), lay.lateral).astype(np.float32)
    half = -0.5 * np.arctan2(dw, h)
    c, sn = np.cos(half), np.sin(half)
    w1, x1, y1, z1 = _FRAMES[lay.vertical][2]
    wxyz = np.empty((n, 4), dtype=np.float32)
    wxyz[:, 0], wxyz[:, 1] = w1 * c - y1 * sn, x1 * c - z1 * sn
    wxyz[:, 2], wxyz[:, 3] = w1 * sn + y1 * c, x1 * sn + z1 * c
    return centres, wxyz


class BeamDrawing:
    """One beam: all N elements in ONE batched mesh, plus its clamp and a caption."""

    def __init__(self, scene, name: str, colors, caption: str, opacity: float | None = None,
                 on_drag=None):
        self._scene, self._name, self._colors = scene, name, colors
        self._opacity, self._on_drag = opacity, on_drag
        self.mesh, self._mesh_key = None, None
        self.clamp = scene.add_box(f"{name}/clamp", color=(70, 70, 78), dimensions=(0.1, 0.1, 0.04))
        self.caption = scene.add_label(f"{name}/caption", caption, font_screen_scale=0.8)

    def _colors_for(self, n: int) -> np.ndarray:
        return np.array([self._colors[i % 2] for i in range(n)], dtype=np.uint8)

    def bend(self, lay: Layout, size: tuple[float, float, float], w_m: np.ndarray) -> np.ndarray:
        """Draw with lateral offsets w_m (already exaggerated); returns the element centres.

        The mesh is rebuilt only when N or the beam's size changes; per frame only positions
        and orientations are sent (an element's stretch under exaggeration is not drawn).
        """
        length, width, height = size
        pos, wxyz = element_poses(lay, length, w_m)
        key = (len(w_m), size)
        if self.mesh is None or key != self._mesh_key:
            if self.mesh is not None:
                self.mesh.remove()
            self._mesh_key = key
            scales = np.tile([length / len(w_m), width, height], (len(w_m), 1))
            self.mesh = self._scene.add_batched_meshes_simple(
                f"{self._name}/elements", _CUBE_V, _CUBE_F, batched_wxyzs=wxyz, batched_positions=pos,
                batched_scales=scales, batched_colors=self._colors_for(len(w_m)),
                opacity=self._opacity, lod="off", flat_shading=True)
            if self._on_drag is not None:
                self.mesh.on_drag(self._on_drag)
        else:
            self.mesh.batched_positions = pos
            self.mesh.batched_wxyzs = wxyz
        return pos

    def arrange(self, lay: Layout, size, visible: bool, caption: bool):
        """Clamp, caption and visibility: only when the layout changes."""
        length, width, _ = size
        horizontal = not lay.vertical
        self.clamp.dimensions = (0.03, width * 3, 0.3) if horizontal else (0.08, width * 2.5, 0.04)
        self.clamp.position = tuple(lay.origin - lay.axis * (0.015 if horizontal else 0.02))
        self.caption.position = tuple(lay.origin + lay.axis * (length + 0.04))
        self.mesh.visible = self.clamp.visible = visible
        self.caption.visible = visible and caption


class LabScene:
    """Everything in one laboratory's 3D view; `show` updates it in place."""

    def __init__(self, scene, on_drag=None):
        """on_drag(event) receives drags of the controlled beam (its elements are instances)."""
        scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.05, section_size=0.25,
                       plane="xy", position=(0.0, 0.0, 0.0))
        self.ghost = BeamDrawing(scene, "/ghost", ((200, 200, 200), (200, 200, 200)), "", opacity=0.25)
        self.ghost.caption.visible = False
        self.on = BeamDrawing(scene, "/beam_on", ON_COLORS, "AVC on", on_drag=on_drag)
        self.off = BeamDrawing(scene, "/beam_off", OFF_COLORS, "AVC off")
        self.sensor = scene.add_icosphere("/sensor", radius=0.008, color=(40, 180, 80))
        self.sensor_label = scene.add_label("/sensor/label", "sensor r", font_screen_scale=0.7,
                                            position=(0.0, 0.0, 0.02))
        self.actuator = scene.add_arrows("/actuator", points=np.zeros((1, 2, 3)), colors=(200, 80, 40),
                                         shaft_radius=0.003, head_radius=0.008, head_length=0.015)
        self._key, self._sensor_at, self._heat = None, None, None

    def show(self, *, lay_on: Layout, lay_off: Layout | None, size, w_on, w_off,
             sensor: int, actuator: int, force_fraction: float | None):
        """Redraw: lateral offsets w_on/w_off (metres, exaggerated); force_fraction in [-1, 1]."""
        n = len(w_on)
        pos = self.on.bend(lay_on, size, w_on)
        key = (lay_on, lay_off, size, n, force_fraction is None)
        if lay_off is not None or key != self._key:
            self.off.bend(lay_off or lay_on, size, w_off if lay_off is not None else w_on)
        if key != self._key:
            self._key = key
            self.ghost.bend(lay_on, size, np.zeros(n))
            self.ghost.arrange(lay_on, size, True, False)
            self.on.arrange(lay_on, size, True, lay_off is not None)
            self.off.arrange(lay_off or lay_on, size, lay_off is not None, True)
            self.sensor.visible = self.sensor_label.visible = force_fraction is not None
            self.actuator.visible = force_fraction is not None
        if force_fraction is None:
            return
        sensor_at = tuple(float(x) for x in pos[sensor] - np.array([0.0, size[1] / 2 + 0.01, 0.0]))
        if sensor_at != self._sensor_at:  # a marker that did not move is not sent again
            self.sensor.position = self._sensor_at = sensor_at
        frac = float(np.clip(finite(force_fraction), -1.0, 1.0))
        sign = 1.0 if frac >= 0 else -1.0
        head = pos[actuator] - sign * lay_on.lateral * (size[2] / 2 + 0.002)
        tail = head - sign * lay_on.lateral * (0.02 + 0.1 * abs(frac))
        self.actuator.points = np.array([[tail, head]], dtype=np.float32)
        heat = round(abs(frac) * 8) / 8  # eight shades: the colour is sent only when it changes
        if heat != self._heat:
            self._heat = heat
            self.actuator.colors = np.array([int(120 + 115 * heat), int(120 - 60 * heat),
                                             int(120 - 90 * heat)], dtype=np.uint8)
