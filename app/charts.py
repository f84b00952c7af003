"""Plotly figures built from core results (pure functions, no viser), and the GUI handles for them.

Every number goes to the browser as a finite float or null. Wide ranges use a log-like axis
x ↦ sign(x)·log10(1 + |x|/c) whose tick labels are the real values. Element and mode
numbers are the paper's, 1-based (beamavc_core.numbering).
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass

import numpy as np

from beamavc_core import defaults as D
from beamavc_core.numbering import to_paper

from . import viserfix
from .lru import LRU
from .plots import pole_table_md

FONT_PX = 15
TICK_PX = 14
PAPER_GAINS = (D.PAPER_F_N_M, D.PAPER_T_N_S_M)  # the paper's F [N/m], T [N s/m]
UNSTABLE_FILL = "rgba(214, 39, 40, 0.10)"
SERIES = {  # name: (colour, marker symbol, filled)
    "open loop": ("#7f7f7f", "circle-open", False),
    "closed loop": ("#1f77b4", "circle", True),
    "no damping": ("#ff7f0e", "x-thin-open", False),
    "target μ": ("#000000", "cross-thin-open", False),
}
LONG_NAMES = {"no damping": "closed loop without the Rayleigh damping"}
MODE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")
MAP_VIEWS = {  # map field: (colour bar title, scale kind)
    "spectral_abscissa": ("worst decay −max Re s (1/s)", "diverging"),
    "F": ("|F| (N/m)", "log"),
    "T": ("|T| (N s/m)", "log"),
    "residue": ("residue v_rd·v_qd (1/kg)", "diverging"),
    "peak_control_force_n": ("peak |u| (N)", "log"),
}
_DIVERGING = ("#b2182b", "#f7f7f7", "#2166ac")  # unstable (growing) · 0 · stable (decaying)


def config(name: str) -> dict:
    """Plotly config: the modebar always shown, its camera button saves `name`.png at 3×."""
    return {"displayModeBar": True, "displaylogo": False, "responsive": True,
            "modeBarButtons": [["toImage", "resetScale2d"]],
            "toImageButtonOptions": {"format": "png", "filename": f"beamavc-{name}", "scale": 3}}


def fmt(x, digits: int = 4) -> str:
    """A number for a label: a real minus sign, never 'nan'."""
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:.{digits}g}".replace("-", "−")


def _fmts(values: np.ndarray) -> list[str]:
    """`fmt` of each value (one list comprehension: a pole map formats thousands)."""
    return [f"{x:.4g}".replace("-", "−") if math.isfinite(x) else "—" for x in values.tolist()]


def clean(a, digits: int | None = None) -> list:
    """Floats (nested lists) with NaN/inf → None, so no NaN or inf reaches the browser;
    `digits` significant digits keep a large figure's JSON small."""
    a = np.asarray(a, dtype=float)
    ok = np.isfinite(a)
    out = a.astype(object)
    if digits is not None:
        out[ok] = [float(f"{x:.{digits}g}") for x in a[ok]]
    out[~ok] = None
    return out.tolist()


@dataclass(frozen=True)
class LogAxis:
    """u = sign(x)·log10(1 + |x|/c) (symmetric) or log10(x) (positive only, c unused)."""

    c: float = 1.0
    symmetric: bool = True

    def forward(self, x):
        x = np.asarray(x, dtype=float)
        if self.symmetric:
            return np.sign(x) * np.log10(1.0 + np.abs(x) / self.c)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(x > 0, np.log10(np.where(x > 0, x, 1.0)), np.nan)

    def inverse(self, u):
        u = np.asarray(u, dtype=float)
        if self.symmetric:
            return np.sign(u) * self.c * (10.0 ** np.abs(u) - 1.0)
        return 10.0 ** u

    def ticks(self, lo: float, hi: float, most: int = 7, ends: bool = False) -> dict:
        """tickvals (axis units) and ticktext (real values) at 1, 10, 100, … inside [lo, hi]."""
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
            lo, hi = -1.0, 1.0
        values = []
        if self.symmetric:
            top = max(abs(self.inverse(lo)), abs(self.inverse(hi)), self.c)
            decades = 10.0 ** np.arange(math.floor(math.log10(self.c)), math.ceil(math.log10(top)) + 1)
            values = sorted({0.0, *decades, *(-decades)})
        else:
            values = list(10.0 ** np.arange(math.floor(lo), math.ceil(hi) + 1))
        if ends:  # the extremes too, to two digits, inside the range
            values += [float(f"{x:.2g}") for x in self.inverse([lo, hi]) if x != 0]
            values = sorted(set(values))
        values = [x for x in values if lo - 1e-9 <= float(self.forward(x)) <= hi + 1e-9]
        values = _spaced(values, self.forward, (hi - lo) / most)
        return {"tickmode": "array", "tickvals": [float(self.forward(x)) for x in values],
                "ticktext": [_tick_text(x) for x in values]}


def _spaced(values: list[float], forward, gap: float) -> list[float]:
    """Ticks at least `gap` apart on the axis, chosen outwards from the one nearest 0."""
    if not values:
        return values
    pos = [float(forward(x)) for x in values]
    start = min(range(len(values)), key=lambda i: abs(pos[i]))
    keep = [start]
    for step in (1, -1):
        last = pos[start]
        i = start + step
        while 0 <= i < len(values):
            if abs(pos[i] - last) >= gap * 0.999:
                keep.append(i)
                last = pos[i]
            i += step
    return [values[i] for i in sorted(keep)]


def _tick_text(x: float) -> str:
    """A tick's real value: 0.01 … 10000 as decimals, beyond as m×10ᵏ (a real minus sign)."""
    if x == 0:
        return "0"
    sign = "−" if x < 0 else ""
    a = abs(x)
    if 1e-3 <= a < 1e5:
        return sign + f"{a:.6g}"
    k = math.floor(math.log10(a) + 1e-9)
    m = float(f"{a / 10 ** k:.2g}")
    return f"{sign}{'' if m == 1 else f'{m:g}×'}10{_superscript(k)}"


def _superscript(k: int) -> str:
    return str(k).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))


def _layout(title: str, x_title: str, y_title: str, **extra) -> dict:
    axis = {"automargin": True, "showline": True, "linecolor": "#444", "mirror": True,
            "gridcolor": "#e5e5e5", "zeroline": False, "tickfont": {"size": TICK_PX},
            "ticks": "outside", "tickangle": 0}
    layout = {
        "template": "none", "plot_bgcolor": "#fff", "paper_bgcolor": "#fff", "colorway": list(MODE_COLOURS),
        "font": {"size": FONT_PX, "family": "Arial, sans-serif", "color": "#222"},
        "title": {"text": title, "font": {"size": FONT_PX + 1}, "x": 0.02, "xanchor": "left", "xref": "container",
                  "y": 0.99, "yanchor": "top", "yref": "container"},
        "margin": {"l": 10, "r": 12, "t": 34, "b": 10, "pad": 0}, "hoverlabel": {"font": {"size": FONT_PX}},
        "modebar": {"bgcolor": "rgba(255,255,255,0.8)", "color": "#555", "activecolor": "#1f77b4"},
        "xaxis": {**axis, "title": {"text": x_title, "standoff": 6}},
        "yaxis": {**axis, "title": {"text": y_title, "standoff": 6}},
        "legend": {"orientation": "h", "x": 0, "xanchor": "left", "y": 1.0, "yanchor": "bottom",
                   "font": {"size": TICK_PX}, "entrywidth": 0.5, "entrywidthmode": "fraction",
                   "itemwidth": 30},
    }
    layout.update(extra)
    return layout


TITLE_PX, LEGEND_ROW_PX = 32, 21
FRAME_MAX_N = 20  # beyond, the current cell also gets a ring


def _trace(kind: str, **props) -> dict:
    """A trace as a plain dict (plotly's per-property validation costs ~50 ms a figure;
    tests/test_charts.py validates every figure instead)."""
    return {"type": kind, **props}


@dataclass(frozen=True, eq=False)
class Figure:
    """A Plotly figure as plain dicts: what viser's handle needs (`to_json`) without plotly's
    Figure object, whose deep copies and per-property walk cost ~20 ms a figure at N = 200.
    plotly.graph_objects.Figure(fig.to_dict()) validates one (tests/test_charts.py does)."""

    data: list
    layout: dict

    def to_dict(self) -> dict:
        return {"data": self.data, "layout": self.layout}

    def to_json(self) -> str:
        """The JSON plotly.js reads; a NaN or inf that escaped `clean` becomes null, as plotly's own."""
        try:
            return json.dumps(self.to_dict(), allow_nan=False, separators=(",", ":"))
        except ValueError:
            import plotly.io as pio  # not on the fast path

            return pio.to_json(self.to_dict(), validate=False)


def _figure(traces: list[dict], layout: dict) -> Figure:
    """The figure with its top margin holding the title row and the legend's rows (two a row)."""
    shown = sum(1 for t in traces if t.get("showlegend", True) is not False and t.get("name"))
    rows = math.ceil(shown / 2) if layout.get("showlegend", True) and shown > 1 else 0
    layout["margin"] = {**layout["margin"], "t": TITLE_PX + LEGEND_ROW_PX * rows + (4 if rows else 0)}
    return Figure(traces, layout)


def _range(u: np.ndarray, pad: float = 0.06, include=()) -> tuple[float, float]:
    u = np.concatenate([np.asarray(u, dtype=float).ravel(), np.asarray(include, dtype=float)])
    u = u[np.isfinite(u)]
    if not u.size:
        return -1.0, 1.0
    lo, hi = float(u.min()), float(u.max())
    span = max(hi - lo, 1e-9)
    return lo - pad * span, hi + pad * span


# -- pole map ------------------------------------------------------------------
POLE_AXIS = LogAxis(1.0)  # Re s and Im s (c = 1/s)
_SETS = LRU(16)  # (chart, set name, values' bytes) -> its trace and points: the open-loop set stays
# while σ, r, q change, and laboratories showing one result share the rest


def _pole_set(name: str, poles) -> tuple[dict, np.ndarray, np.ndarray]:
    """One set's trace of the pole map and its points in axis units (built once per values)."""
    p = np.asarray(poles, dtype=complex).ravel()
    return _SETS.get(("poles", name, p.tobytes()), lambda _: _build_pole_set(name, p))


def _build_pole_set(name: str, p: np.ndarray) -> tuple[dict, np.ndarray, np.ndarray]:
    keep = np.isfinite(p)
    idx = np.nonzero(keep)[0]
    p = p[keep]
    x, y = POLE_AXIS.forward(p.real), POLE_AXIS.forward(np.abs(p.imag))
    colour, symbol, filled = SERIES[name]
    label = [name if name == "target μ" else f"mode {to_paper(k)}" for k in idx]
    text = [f"{mark}<br>s = {re} + {im} i (1/s)<br>{hz} Hz" for mark, re, im, hz in
            zip(label, _fmts(p.real), _fmts(np.abs(p.imag)), _fmts(np.abs(p.imag) / (2 * math.pi)))]
    trace = _trace("scatter",
        x=clean(x), y=clean(y), mode="markers", name=name, text=text,
        hovertemplate="%{text}<extra>" + LONG_NAMES.get(name, name) + "</extra>",
        marker={"symbol": symbol, "size": 13 if name == "target μ" else 11, "color": colour,
                "line": {"width": 2.5, "color": colour}, "opacity": 1.0 if filled else 0.95})
    return trace, x, y


def pole_map(open_loop, closed, undamped, target: complex | None) -> Figure:
    """The poles of each set (index = mode, 0-based) in the upper half-plane, unstable half shaded.

    Re s and Im s on log-like axes (c = 1/s); hover gives the mode, s and the frequency.
    """
    re_axis = im_axis = POLE_AXIS
    sets = {"open loop": open_loop, "closed loop": closed, "no damping": undamped,
            "target μ": [] if target is None else [target]}
    traces, all_x, all_y = [], [], []
    for name, poles in sets.items():
        trace, x, y = _pole_set(name, poles)
        traces.append(trace)
        all_x.append(x)
        all_y.append(y)
    x_lo, x_hi = _range(np.concatenate(all_x), include=(-0.5, 0.5))
    y_lo, y_hi = _range(np.concatenate(all_y), include=(0.0,))
    layout = _layout("Poles (upper half-plane)", "Re s (1/s)", "Im s (rad/s)")
    layout["xaxis"].update(range=[x_lo, x_hi], **re_axis.ticks(x_lo, x_hi, most=7))
    layout["yaxis"].update(range=[y_lo, y_hi], **im_axis.ticks(y_lo, y_hi, most=6))
    layout["shapes"] = [{"type": "rect", "xref": "x", "yref": "paper", "x0": 0, "x1": x_hi, "y0": 0, "y1": 1,
                         "fillcolor": UNSTABLE_FILL, "line": {"width": 0}, "layer": "below"},
                        {"type": "line", "xref": "x", "yref": "paper", "x0": 0, "x1": 0, "y0": 0, "y1": 1,
                         "line": {"color": "#d62728", "width": 1.5}}]
    layout["annotations"] = [{"text": "unstable", "xref": "x", "yref": "paper", "x": x_hi, "y": 1,
                              "xanchor": "right", "yanchor": "top", "showarrow": False,
                              "font": {"color": "#b2182b", "size": TICK_PX}}]
    return _figure(traces, layout)


# -- per-mode decay ------------------------------------------------------------
def _decay_set(name: str, sigma) -> tuple[dict, np.ndarray]:
    """One set's trace of the decay chart and its points in axis units (built once per values)."""
    s = np.asarray(sigma, dtype=float).ravel()
    return _SETS.get(("decay", name, s.tobytes()), lambda _: _build_decay_set(name, s))


def _build_decay_set(name: str, s: np.ndarray) -> tuple[dict, np.ndarray]:
    u = POLE_AXIS.forward(s)
    colour, symbol, _ = SERIES[name]
    trace = _trace("scatter",
        x=[to_paper(k) for k in range(s.size)], y=clean(u), customdata=clean(s), name=name,
        mode="markers+lines" if s.size <= 40 else "lines", line={"color": colour, "width": 1},
        marker={"symbol": symbol, "size": 10, "color": colour, "line": {"width": 2, "color": colour}},
        hovertemplate="mode %{x}<br>σ = %{customdata:.4g} 1/s<extra>" + LONG_NAMES.get(name, name) + "</extra>")
    return trace, u


def decay(sigma_open, sigma_closed, sigma_undamped, target_sigma: float | None = None) -> Figure:
    """σ = −Re s per mode (1/s) for each set on a log-like axis; below 0 the mode grows."""
    axis = POLE_AXIS
    series = {"open loop": sigma_open, "closed loop": sigma_closed, "no damping": sigma_undamped}
    traces, all_u = [], []
    for name, sigma in series.items():
        if sigma is None:
            continue
        trace, u = _decay_set(name, sigma)
        traces.append(trace)
        all_u.append(u)
    n = max((len(t["x"]) for t in traces), default=1)  # before the target line joins
    lo, hi = _range(np.concatenate(all_u) if all_u else np.zeros(1), include=(-0.3, 0.3))
    layout = _layout("Decay rate per mode", "mode number", "σ = −Re s (1/s)")
    layout["yaxis"].update(range=[lo, hi], **axis.ticks(lo, hi, most=8))
    layout["xaxis"].update(range=[0.4, n + 0.6], dtick=1 if n <= 12 else None)
    layout["shapes"] = [{"type": "rect", "xref": "paper", "yref": "y", "x0": 0, "x1": 1, "y0": lo, "y1": 0,
                         "fillcolor": UNSTABLE_FILL, "line": {"width": 0}, "layer": "below"},
                        {"type": "line", "xref": "paper", "yref": "y", "x0": 0, "x1": 1, "y0": 0, "y1": 0,
                         "line": {"color": "#d62728", "width": 1.5}}]
    annotations = []
    if lo < 0:
        annotations.append({"text": "growing", "xref": "paper", "yref": "y", "x": 1, "y": lo, "xanchor": "right",
                            "yanchor": "bottom", "showarrow": False, "font": {"color": "#b2182b", "size": TICK_PX}})
    if target_sigma is not None and math.isfinite(target_sigma):
        u = float(axis.forward(target_sigma))
        traces.append(_trace("scatter", x=[0.4, n + 0.6], y=[u, u], mode="lines",
                             name=f"target σ = {fmt(target_sigma)}",
                             line={"color": "#000", "width": 1.5, "dash": "dash"}, hoverinfo="skip"))
    layout["annotations"] = annotations
    return _figure(traces, layout)


# -- colour scales -------------------------------------------------------------
def _colour(values: np.ndarray, valid: np.ndarray, kind: str,
            span: np.ndarray | None = None) -> tuple[np.ndarray, LogAxis, dict]:
    """(z in axis units, the axis, heatmap colour arguments with a colour bar in real values).

    span: the cells the log scale's range is taken from (others saturate at its ends)."""
    v = np.where(valid, np.asarray(values, dtype=float), np.nan)
    finite = v[np.isfinite(v)]
    if kind == "log":
        axis = LogAxis(symmetric=False)
        z = axis.forward(np.abs(v))
        zs = z[np.isfinite(z) & (True if span is None else span)]
        lo, hi = (float(zs.min()), float(zs.max())) if zs.size else (0.0, 1.0)
        if hi - lo < 1e-9:
            lo, hi = lo - 0.5, hi + 0.5
        ticks = axis.ticks(lo, hi, most=5, ends=True)
        return z, axis, {"colorscale": "Viridis", "zmin": lo, "zmax": hi, "ticks": ticks}
    scale = float(np.median(np.abs(finite))) if finite.size else 1.0
    axis = LogAxis(c=max(scale, 1e-12) / 10.0)
    z = axis.forward(v)
    zs = z[np.isfinite(z)]
    lo, hi = min(float(zs.min(initial=0.0)), 0.0), max(float(zs.max(initial=0.0)), 0.0)
    if hi - lo < 1e-12:
        lo, hi = -1.0, 1.0
    if lo >= 0:  # all decaying: white at 0 to blue
        stops = [[0, _DIVERGING[1]], [1, _DIVERGING[2]]]
    elif hi <= 0:
        stops = [[0, _DIVERGING[0]], [1, _DIVERGING[1]]]
    else:  # each side to its own extreme: a thin unstable band stays red
        mid = -lo / (hi - lo)
        stops = [[0, _DIVERGING[0]], [mid, _DIVERGING[1]], [1, _DIVERGING[2]]]
    return z, axis, {"colorscale": stops, "zmin": lo, "zmax": hi, "ticks": axis.ticks(lo, hi, most=6, ends=True)}


def _heatmap(z, axis_info: dict, title: str, **kw) -> dict:
    ticks = axis_info.pop("ticks")
    return _trace("heatmap", z=clean(z, 5), **axis_info, hoverongaps=False,
                      colorbar={"title": {"text": title, "side": "top", "font": {"size": TICK_PX}},
                                "orientation": "h", "y": -0.3, "yanchor": "top", "x": 0.5, "xanchor": "center",
                                "tickfont": {"size": TICK_PX}, "thickness": 14, "len": 0.85,
                                "outlinewidth": 1, **ticks}, **kw)


def _frame(x: float, y: float, half_x: float, half_y: float) -> list[dict]:
    """A cell framed white inside black: visible on any colour."""
    return [{"type": "rect", "x0": x - half_x, "x1": x + half_x, "y0": y - half_y, "y1": y + half_y,
             "line": {"color": colour, "width": width}, "layer": "above"}
            for colour, width in (("#000", 5), ("#fff", 2))]


# -- placement map -------------------------------------------------------------
def placement_map(pmap, field: str, current: tuple[int, int] | None = None,
                  best: tuple[int, int] | None = None) -> Figure:
    """One field of a core PlacementMap over (actuator q → x, sensor r → y, 1 at the top).

    Cells without a design are empty (residue is shown everywhere). current: the framed
    (r, q), best: the starred (r, q) (0-based both).
    """
    title, kind = MAP_VIEWS[field]
    values = getattr(pmap, field)
    n = pmap.F.shape[0]
    valid = np.ones((n, n), bool) if field == "residue" else pmap.feasible.copy()
    shown = -np.asarray(pmap.spectral_abscissa) if field == "spectral_abscissa" else np.asarray(values)
    # a growing loop's peak force over the horizon is astronomical: the scale spans the stable cells
    span = pmap.stable if field == "peak_control_force_n" and pmap.stable.any() else None
    z, _, colour = _colour(shown, valid, kind, span)
    peak = pmap.peak_control_force_n
    parts = [pmap.F, pmap.T, -pmap.spectral_abscissa, pmap.residue] + ([] if peak is None else [peak])
    custom = np.stack([np.where(pmap.feasible | (i == 3), p, np.nan) for i, p in enumerate(parts)], axis=-1)
    hover = ("sensor r = %{y}, actuator q = %{x}<br>F = %{customdata[0]:.4g} N/m"
             "<br>T = %{customdata[1]:.4g} N s/m<br>worst decay %{customdata[2]:.4g} 1/s"
             "<br>residue %{customdata[3]:.3g} 1/kg")
    if peak is not None:
        hover += "<br>peak force %{customdata[4]:.4g} N"
    numbers = list(range(1, n + 1))
    traces = [_heatmap(z, colour, title, x=numbers, y=numbers, customdata=clean(custom, 5),
                       hovertemplate=hover + "<extra></extra>", xgap=1 if n <= 30 else 0,
                       ygap=1 if n <= 30 else 0)]
    if best is not None:
        traces.append(_trace("scatter", x=[to_paper(best[1])], y=[to_paper(best[0])], mode="markers",
                             name="ranked first",
                                 marker={"symbol": "star", "size": 16, "color": "#ffd700",
                                         "line": {"color": "#000", "width": 1.5}},
                                 hovertemplate="ranked first: r = %{y}, q = %{x}<extra></extra>"))
    layout = _layout(f"Placement map, mode {to_paper(pmap.mode)}", "actuator q (1 = clamp)",
                     "sensor r (1 = clamp)", showlegend=False)
    tick = {"dtick": 1} if n <= 12 else {}
    layout["xaxis"].update(range=[0.5, n + 0.5], showgrid=False, constrain="domain", **tick)
    layout["yaxis"].update(range=[n + 0.5, 0.5], showgrid=False, scaleanchor="x", constrain="domain", **tick)
    if current is not None and max(current) < n:
        layout["shapes"] = _frame(to_paper(current[1]), to_paper(current[0]), 0.5, 0.5)
        if n > FRAME_MAX_N:  # a cell is a few pixels: a ring of fixed size around it
            traces += [_trace("scatter", x=[to_paper(current[1])], y=[to_paper(current[0])], mode="markers",
                                  name="current r, q", hoverinfo="skip",
                                  marker={"symbol": "circle-open", "size": size, "color": colour,
                                          "line": {"width": width, "color": colour}})
                       for size, width, colour in ((18, 5, "#000"), (18, 2, "#fff"))]
    return _figure(traces, layout)


# -- stability region ----------------------------------------------------------
def stability_region(reg, design: tuple[float, float] | None, pick: tuple[float, float] | None) -> Figure:
    """Worst decay −max Re s over (F → x, T → y), the target-met region outlined, the design,
    the paper's gains and the pick as markers."""
    fv, tv = np.asarray(reg.F_values), np.asarray(reg.T_values)
    z, _, colour = _colour(-np.asarray(reg.spectral_abscissa).T, np.ones((tv.size, fv.size), bool), "diverging")
    hover = "F = %{x:.4g} N/m<br>T = %{y:.4g} N s/m<br>worst decay %{customdata[0]:.4g} 1/s"
    custom = [-np.asarray(reg.spectral_abscissa).T]
    if reg.mode_decay_per_s is not None:
        hover += f"<br>mode {to_paper(reg.mode)} decay " + "%{customdata[1]:.4g} 1/s"
        custom.append(np.asarray(reg.mode_decay_per_s).T)
    traces = [_heatmap(z, colour, "worst decay −max Re s (1/s)", x=clean(fv), y=clean(tv),
                       customdata=clean(np.stack(custom, axis=-1), 5), hovertemplate=hover + "<extra></extra>")]
    if reg.meets_target is not None and (reg.meets_target & reg.stable).any():
        met = (reg.meets_target & reg.stable).T.astype(float)
        traces.append(_trace("contour", x=clean(fv), y=clean(tv), z=clean(met), showscale=False, name="target met",
                                 showlegend=True, hoverinfo="skip", zmin=0, zmax=1, contours={
                                     "start": 0.5, "end": 0.5, "size": 1, "coloring": "fill"},
                                 colorscale=[[0, "rgba(0,0,0,0)"], [1, "rgba(26,152,80,0.35)"]],
                                 line={"color": "#1a9850", "width": 3}))
    points = [("design", design, "square", "#000000", 13), ("paper's gains", PAPER_GAINS, "diamond", "#ff7f0e", 14),
              ("your pick", pick, "x", "#e7298a", 16)]
    for name, at, symbol, colour_, size in points:
        if at is None or not (fv[0] <= at[0] <= fv[-1] and tv[0] <= at[1] <= tv[-1]):
            continue
        traces.append(_trace("scatter", x=[at[0]], y=[at[1]], mode="markers", name=name,
                                 marker={"symbol": symbol, "size": size, "color": colour_,
                                         "line": {"color": "#fff", "width": 2}},
                                 hovertemplate=name + ": F = %{x:.4g} N/m, T = %{y:.4g} N s/m<extra></extra>"))
    layout = _layout(f"Stability region, r = {to_paper(reg.sensor)}, q = {to_paper(reg.actuator)}",
                     "F (N/m)", "T (N s/m)")
    layout["xaxis"].update(range=[float(fv[0]), float(fv[-1])], showgrid=False)
    layout["yaxis"].update(range=[float(tv[0]), float(tv[-1])], showgrid=False)
    return _figure(traces, layout)


# -- design on the model, judge on the real beam --------------------------------
def beam_map(smap, mode: int, current: tuple[int, str] | None = None) -> Figure:
    """A core BeamStabilityMap: the worst decay on the real beam, −max Re s of its loop,
    over the design model's N (x) and joint stiffness (y); a ring where the design is stable
    on the model too; empty: no design. current: the framed (N, stiffness); mode: 0-based."""
    n = [int(x) for x in smap.n_values]
    z, _, colour = _colour(-np.asarray(smap.beam_abscissa), smap.feasible, "diverging")
    word = {True: "stable", False: "UNSTABLE"}
    text = [[f"on the model {word[bool(m)]}, on the beam {word[bool(b)]}" if f else why
             for f, m, b, why in zip(*cols)]
            for cols in zip(smap.feasible, smap.stable_model, smap.stable_beam, smap.message)]
    custom = np.stack([-np.asarray(smap.beam_abscissa), smap.placed_sigma_beam, smap.f1_ratio], axis=-1)
    rows = list(range(len(smap.stiffness)))
    names = [STIFFNESS_LABELS.get(s, (s, ""))[0].replace(" ", "<br>") for s in smap.stiffness]
    hover = ("N = %{x}, joint stiffness %{y}<br>%{text}<br>worst decay on the beam %{customdata[0]:.4g} 1/s"
             f"<br>mode {to_paper(mode)} on the beam: σ = " + "%{customdata[1]:.4g} 1/s"
             "<br>f₁ model / beam = %{customdata[2]:.4f}<extra></extra>")
    heat = _heatmap(z, colour, "worst decay on the real beam (1/s)", x=n, y=[names[i] for i in rows],
                    text=text, customdata=clean(custom, 5), hovertemplate=hover, xgap=1, ygap=2)
    heat["colorbar"].update(y=-0.5)
    ok = smap.feasible & smap.stable_model
    i, j = np.nonzero(ok)
    traces = [heat, _trace("scatter", x=[n[k] for k in j], y=[names[k] for k in i], mode="markers",
                           name="○ stable on the design model", hoverinfo="skip",
                           marker={"symbol": "circle-open", "size": 7, "color": "#000", "line": {"width": 1.5}})]
    layout = _layout(f"Real beam, mode {to_paper(mode)} placed", "N of the design model", "joint stiffness")
    layout["xaxis"].update(range=[n[0] - 0.5, n[-1] + 0.5], showgrid=False)
    layout["yaxis"].update(type="category", categoryorder="array", categoryarray=names, showgrid=False)
    if current is not None and current[0] in n and current[1] in smap.stiffness:
        layout["shapes"] = _frame(current[0], smap.stiffness.index(current[1]), 0.5, 0.5)
    return _figure(traces, layout)


# -- model fidelity ------------------------------------------------------------
STIFFNESS_LABELS = {"paper": ("paper 3EI/ΔL", "dash"), "consistent": ("consistent EI/ΔL", "solid")}


def fidelity(curves) -> Figure:
    """f_n(N) / f_EB,n against N (log axis), one line per joint stiffness and mode."""
    n = np.asarray(curves.n_values, dtype=float)
    traces = []
    for kind, ratio in curves.ratio.items():
        label, dash = STIFFNESS_LABELS.get(kind, (kind, "dot"))
        for k in range(ratio.shape[1]):
            traces.append(_trace("scatter",
                x=clean(n), y=clean(ratio[:, k]), mode="lines", name=f"mode {to_paper(k)}", legendgroup=f"mode {k}",
                showlegend=kind == "consistent",
                line={"color": MODE_COLOURS[k % len(MODE_COLOURS)], "width": 2.5, "dash": dash},
                hovertemplate=f"{label}, mode {to_paper(k)}" + "<br>N = %{x}<br>f/f_EB = %{y:.4f}<extra></extra>"))
    layout = _layout("Frequency / Euler–Bernoulli", "N elements (log scale)", "f_n(N) / f_n,EB")
    ticks = [x for x in (1, 2, 3, 5, 10, 20, 50, 100, 200) if n.min() <= x <= n.max()]
    layout["xaxis"].update(type="log", tickmode="array", tickvals=ticks, ticktext=[str(x) for x in ticks])
    for kind, (label, dash) in STIFFNESS_LABELS.items():  # the line styles' key
        traces.append(_trace("scatter", x=[None], y=[None], mode="lines", name=label,
                             line={"color": "#333", "dash": dash, "width": 2.5}))
    layout["legend"].update(traceorder="normal")
    layout["shapes"] = [{"type": "line", "xref": "paper", "yref": "y", "x0": 0, "x1": 1, "y0": y, "y1": y,
                         "line": {"color": "#555", "width": 1, "dash": "dot"}} for y in (1.0, math.sqrt(3.0))]
    layout["annotations"] = [{"text": text, "xref": "paper", "yref": "y", "x": 1, "y": y, "xanchor": "right",
                              "yanchor": "bottom", "showarrow": False, "font": {"size": TICK_PX}}
                             for text, y in (("1", 1.0), ("√3", math.sqrt(3.0)))]
    return _figure(traces, layout)


def empty(title: str, message: str) -> Figure:
    """A placeholder figure with a message (before anything is computed)."""
    layout = _layout(title, "", "")
    layout["xaxis"].update(visible=False)
    layout["yaxis"].update(visible=False)
    layout["annotations"] = [{"text": message, "x": 0.5, "y": 0.5, "xref": "paper", "yref": "paper",
                              "showarrow": False, "font": {"size": FONT_PX}}]
    return Figure([], layout)


# -- GUI handles (the only viser calls) ----------------------------------------
ASPECT = {"pole-map": 0.72, "decay": 0.72, "placement-map": 1.15, "stability-region": 1.2, "fidelity": 1.2,
          "beam-map": 0.62}


def add(gui, name: str, figure: Figure | None = None, *, visible: bool = True):
    """A Plotly chart in the panel; viser's aspect is height / width; the modebar saves name.png."""
    figure = empty("", "computing…") if figure is None else figure
    return gui.add_plotly(figure, config=config(name), aspect=ASPECT.get(name, 1.0), visible=visible)


def add_pole_map(gui):
    return add(gui, "pole-map")


def add_decay_plot(gui):
    return add(gui, "decay")


_LOOP_KEPT = 8  # snapshots whose loop charts are remembered (laboratories showing one result share them)
_loop_figures = LRU(_LOOP_KEPT)  # Params -> (snapshot, pole map, decay chart)


def loop_figures(snap) -> tuple[Figure, Figure]:
    """The pole map and decay chart of one snapshot (app.compute.Snapshot), built once per snapshot."""
    hit = _loop_figures.peek(snap.params)
    if hit is not None and hit[0] is snap:
        return hit[1], hit[2]
    cl, judged = snap.loop, getattr(snap, "judged", None)
    design = snap.design if snap.design is not None or judged is None else judged.design  # τ > 0: delayed
    target = design.target if design is not None else None
    if cl is None:
        from beamavc_core.closed_loop import open_loop_poles

        p = open_loop_poles(snap.modes, snap.damping)
        figures = pole_map(p, [], [], None), decay(-p.real, None, None)
    else:
        figures = (pole_map(cl.open_loop_mode_poles, cl.damped.mode_poles, cl.undamped.mode_poles, target),
                   decay(cl.sigma_open, cl.sigma_closed, cl.sigma_closed_undamped,
                         None if design is None else design.sigma_per_s))
    _loop_figures.put(snap.params, (snap, *figures))
    return figures


LOOP_TAB = "Control"  # the tab holding the pole map, the decay chart and the pole table


class LoopCharts:
    """One laboratory's pole map, decay chart and pole table (a markdown handle). While their tab
    is hidden a snapshot is only remembered (`show`); back on it, `follow_tab` (a GUI callback: it
    only records) says a drawing is due and `draw_due` (the laboratory's worker) draws the newest one."""

    def __init__(self, pole_handle, decay_handle, table_handle):
        self._handles = (pole_handle, decay_handle, table_handle)
        self._lock = threading.Lock()  # the flags: held briefly, never while drawing
        self._draw_lock = threading.Lock()  # one drawing at a time, in the order asked
        self._shown, self._due = True, None  # tab shown; newest snapshot not drawn (or None)

    def show(self, snap) -> None:
        """All three from one laboratory snapshot (app.compute.Snapshot), or remembered if hidden."""
        with self._draw_lock:
            with self._lock:
                shown = self._shown
                self._due = None if shown else snap
            if shown:
                _draw_loop(*self._handles, snap)

    def follow_tab(self, tab: str) -> bool:
        """The laboratory shows `tab`; True if a drawing is now due (`draw_due`)."""
        with self._lock:
            self._shown = tab == LOOP_TAB
            return self._shown and self._due is not None

    def draw_due(self) -> None:
        """Draw the snapshot remembered while hidden, if the tab is shown."""
        with self._draw_lock:
            with self._lock:
                snap = self._due if self._shown else None
                if snap is not None:
                    self._due = None
            if snap is not None:
                _draw_loop(*self._handles, snap)


def _draw_loop(pole_handle, decay_handle, table_handle, snap) -> None:
    pole, decay_chart = loop_figures(snap)
    viserfix.set_figure(pole_handle, pole)
    viserfix.set_figure(decay_handle, decay_chart)
    table_handle.content = pole_table_md(snap)
