"""Pure functions: a grid of numbers → an RGB image (uint8) for the GUI, marks drawn as frames."""

from __future__ import annotations

import numpy as np

INVALID = (225, 225, 225)
HIGHLIGHT = (40, 170, 70)
_SEQUENTIAL = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float)
_BLUE, _RED, _WHITE = np.array([33, 102, 172.0]), np.array([178, 24, 43.0]), np.array([247, 247, 247.0])
IMAGE_PX = 320


def _ramp(anchors: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Piecewise-linear colours for x in [0, 1]."""
    pos = np.clip(x, 0.0, 1.0) * (len(anchors) - 1)
    i = np.minimum(pos.astype(int), len(anchors) - 2)
    f = (pos - i)[..., None]
    return anchors[i] * (1 - f) + anchors[i + 1] * f


def colours(values: np.ndarray, valid: np.ndarray, diverging: bool) -> np.ndarray:
    """Diverging: blue below 0 (stable decay), red above, asinh-scaled; else viridis of log10|v|."""
    v = np.where(valid, np.nan_to_num(values), 0.0)
    out = np.empty(v.shape + (3,))
    out[:] = INVALID
    if not valid.any():
        return out
    if diverging:  # each sign scaled to its own extreme, so a thin stable band still shows
        mags = np.abs(v[valid])
        scale = max(float(np.median(mags)), 1e-12)
        x = np.arcsinh(np.abs(v) / scale)
        for side in (v < 0, v >= 0):
            top = float(x[side & valid].max(initial=0.0))
            x[side] /= max(top, 1e-12)
        rgb = np.where((v < 0)[..., None], _WHITE + (_BLUE - _WHITE) * x[..., None],
                       _WHITE + (_RED - _WHITE) * x[..., None])
    else:
        logs = np.log10(np.maximum(np.abs(v), 1e-300))
        lo, hi = float(logs[valid].min()), float(logs[valid].max())
        rgb = _ramp(_SEQUENTIAL, (logs - lo) / (hi - lo) if hi > lo else np.full(v.shape, 0.5))
    out[valid] = rgb[valid]
    return out


def grid_image(values: np.ndarray, valid: np.ndarray, diverging: bool = True,
               marks: tuple[tuple[int, int, tuple[int, int, int]], ...] = (),
               highlight: np.ndarray | None = None) -> np.ndarray:
    """values[row, col] drawn row 0 at the top, each cell a square; marks frame (row, col) cells;
    highlight (a mask) tints its cells green."""
    rows, cols = values.shape
    cell = max(2, IMAGE_PX // max(rows, cols))
    rgb = colours(values, valid, diverging)
    if highlight is not None:
        rgb[highlight] = 0.45 * rgb[highlight] + 0.55 * np.array(HIGHLIGHT, float)
    img = np.repeat(np.repeat(rgb, cell, axis=0), cell, axis=1)
    edge = max(1, cell // 5)
    for row, col, rgb in marks:
        if 0 <= row < rows and 0 <= col < cols:
            y0, x0, y1, x1 = row * cell, col * cell, (row + 1) * cell, (col + 1) * cell
            for sl in ((slice(y0, y0 + edge), slice(x0, x1)), (slice(y1 - edge, y1), slice(x0, x1)),
                       (slice(y0, y1), slice(x0, x0 + edge)), (slice(y0, y1), slice(x1 - edge, x1))):
                img[sl] = rgb
    return np.ascontiguousarray(img.astype(np.uint8))
