"""A pole map drawn as an image: Re s on a symmetric-log axis, Im s on a log axis (upper half)."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw, ImageFont

W, H = 420, 330
LEFT, RIGHT, TOP, BOTTOM = 52, 12, 12, 58
SETS = (  # label, outline colour, fill colour, marker
    ("open loop", (120, 120, 120), None, "o"),
    ("closed loop", (31, 111, 192), (31, 111, 192), "o"),
    ("closed, no damping", (208, 80, 30), None, "x"),
    ("target", (0, 0, 0), None, "+"),
)


def _symlog(x):
    return np.sign(x) * np.log10(1.0 + np.abs(x))


def _font(size: int):
    return ImageFont.load_default(size=size)


def pole_map(open_loop: np.ndarray, closed: np.ndarray, undamped: np.ndarray,
             target: complex | None) -> np.ndarray:
    """RGB image of the upper-half-plane poles of each set; the unstable half is shaded."""
    sets = [np.asarray(p, complex) for p in (open_loop, closed, undamped)]
    sets.append(np.array([] if target is None else [target], complex))
    sets = [p[np.isfinite(p) & (p.imag >= -1e-9 * (np.abs(p) + 1))] for p in sets]
    allp = np.concatenate(sets)
    re = _symlog(allp.real) if allp.size else np.array([-1.0, 1.0])
    x_lo, x_hi = min(float(re.min()), -1.0), max(float(re.max()), 1.0)
    im = allp.imag[allp.imag > 0]
    y_lo = math.floor(math.log10(im.min())) if im.size else 0
    y_hi = math.ceil(math.log10(im.max())) if im.size else 1
    y_hi = max(y_hi, y_lo + 1)
    pad = 0.06 * (x_hi - x_lo)
    x_lo, x_hi = x_lo - pad, x_hi + pad
    px = lambda u: LEFT + (u - x_lo) / (x_hi - x_lo) * (W - LEFT - RIGHT)  # noqa: E731
    py = lambda v: H - BOTTOM - (v - y_lo) / (y_hi - y_lo) * (H - TOP - BOTTOM)  # noqa: E731
    img = Image.new("RGB", (W, H), (255, 255, 255))
    d = ImageDraw.Draw(img)
    small = _font(10)
    d.rectangle([px(0), TOP, W - RIGHT, H - BOTTOM], fill=(252, 228, 228))
    d.text((px(0) + 4, TOP + 2), "unstable", fill=(178, 24, 43), font=small)
    for k in range(0, int(max(abs(x_lo), abs(x_hi))) + 1):  # ticks at 0, ±10^k − 1 ≈ ±10^k
        for sgn in ((1,) if k == 0 else (-1, 1)):
            u = sgn * k
            if x_lo <= u <= x_hi:
                label = "0" if k == 0 else f"{'-' if sgn < 0 else ''}1e{k}"  # the font has no U+2212
                d.line([px(u), TOP, px(u), H - BOTTOM], fill=(225, 225, 225))
                d.text((px(u), H - BOTTOM + 3), label, fill=(80, 80, 80), font=small, anchor="ma")
    for e in range(y_lo, y_hi + 1):
        d.line([LEFT, py(e), W - RIGHT, py(e)], fill=(225, 225, 225))
        d.text((LEFT - 4, py(e)), f"1e{e}", fill=(80, 80, 80), font=small, anchor="rm")
    d.line([px(0), TOP, px(0), H - BOTTOM], fill=(60, 60, 60))
    d.rectangle([LEFT, TOP, W - RIGHT, H - BOTTOM], outline=(60, 60, 60))
    d.text(((LEFT + W - RIGHT) / 2, H - BOTTOM + 16), "Re s (1/s, symmetric log)", fill=(40, 40, 40),
           font=small, anchor="ma")
    d.text((4, TOP), "Im s", fill=(40, 40, 40), font=small)
    for (_, outline, fill, marker), poles in zip(SETS, sets):
        for p in poles:
            x = px(float(_symlog(p.real)))
            y = py(math.log10(p.imag)) if p.imag > 0 else H - BOTTOM
            _marker(d, marker, x, y, outline, fill)
    x = LEFT
    for label, outline, fill, marker in SETS:  # legend
        _marker(d, marker, x + 4, H - 14, outline, fill)
        d.text((x + 12, H - 14), label, fill=(40, 40, 40), font=small, anchor="lm")
        x += 14 + d.textlength(label, font=small) + 10
    return np.asarray(img, dtype=np.uint8)


def _marker(d: ImageDraw.ImageDraw, kind: str, x: float, y: float, outline, fill) -> None:
    r = 4
    if kind == "o":
        d.ellipse([x - r, y - r, x + r, y + r], outline=outline, fill=fill, width=2)
    elif kind == "x":
        d.line([x - r, y - r, x + r, y + r], fill=outline, width=2)
        d.line([x - r, y + r, x + r, y - r], fill=outline, width=2)
    else:
        d.line([x - r - 2, y, x + r + 2, y], fill=outline, width=2)
        d.line([x, y - r - 2, x, y + r + 2], fill=outline, width=2)
