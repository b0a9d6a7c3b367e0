"""The suite's visual identity, defined once: a colour and a marker per technique, a line style
per mode, a colour per pass, print widths, fonts and tick labels. Every figure takes its look
from here, so a technique looks the same in every figure of every run.

Colours are the Okabe–Ito palette (Okabe & Ito 2008, "Color Universal Design"): its eight
colours stay apart under the common colour-vision deficiencies; the marker differs per
technique too, so a greyscale print still tells them apart.
"""
from __future__ import annotations

import contextlib
import math

# technique -> (colour, marker). Fixed by name, never by the order rows come in.
TECHNIQUES = {
    "brute-force": ("#000000", "o"),            # the reference: black
    "deferred-decals": ("#E69F00", "s"),        # orange
    "light-volumes": ("#CC79A7", "P"),          # reddish purple
    "clustered": ("#009E73", "^"),              # bluish green
    "ray-query": ("#0072B2", "D"),              # blue
    "ray-tracing-pipeline": ("#56B4E9", "v"),   # sky blue
    "implicit-grid": ("#D55E00", "X"),          # vermillion
    "z-binning": ("#F0E442", "h"),              # yellow (dark marker edges keep it visible on white)
}
UNKNOWN = ("#999999", "*")  # a technique registered after this table was written
EDGE = "#222222"

# mode (blend mode or light falloff) -> line style
MODES = {"ordered": "-", "layered-wboit": "--", "windowed": "-", "paper": "--", "physical": ":"}

# A technique measured with several parameter sets (k-buffer size, layout, update): the variants
# keep the technique's colour and marker and differ by marker fill.
FILLS = ("full", "none", "left", "bottom", "right", "top")

# pass (without "frame/" and the kind) -> colour; light tints of Paul Tol's schemes, each at least
# PASS_APART (CIE76 delta E) from every technique colour above, so that a pass is never read as
# a technique (the shading pass's mint was once within 13 of clustered's green).
PASSES = {"gbuffer": "#DDDDDD", "upload": "#CCDDAA", "build": "#EE8866", "refit": "#FFAABB",
          "binning": "#EEDD88", "sort": "#AAAA00", "draw": "#BBAADD", "normal_copy": "#BBCCEE",
          "volumes": "#BBAADD", "shading": "#CCBB99"}
PASS_APART = 20.0
# A line's p5-p95 band: a faint fill with a fainter edge, so that where the bands of several
# techniques overlap each stays readable instead of blending into one muddy area.
BAND_ALPHA, BAND_EDGE_ALPHA = 0.07, 0.35
PASS_FALLBACK = ("#AA4499", "#882255", "#999933", "#332288")

SINGLE_IN, DOUBLE_IN = 3.5, 7.0   # column widths of a two-column paper
DPI = 200                          # PNG: 700 / 1400 px wide
RC = {"font.size": 7, "axes.titlesize": 7, "axes.labelsize": 7, "xtick.labelsize": 6.5,
      "ytick.labelsize": 6.5, "legend.fontsize": 6.5, "figure.titlesize": 7.5, "lines.linewidth": 1.1,
      "lines.markersize": 3.5, "axes.linewidth": 0.6, "grid.linewidth": 0.4, "grid.alpha": 0.35,
      "legend.frameon": False, "pdf.fonttype": 42, "svg.fonttype": "none",
      "axes.formatter.use_mathtext": False}
CAPTION_SIZE = 6  # the caption under the legend: smaller than the labels it explains


def technique_style(name: str) -> tuple[str, str]:
    return TECHNIQUES.get(str(name), UNKNOWN)


def mode_style(mode) -> str:
    return MODES.get(str(mode), "-.")


def pass_colour(short: str, i: int = 0) -> str:
    leaf = short.rsplit("/", 1)[-1]
    return PASSES.get(leaf, PASS_FALLBACK[i % len(PASS_FALLBACK)])


@contextlib.contextmanager
def paper_rc():
    import matplotlib
    with matplotlib.rc_context(RC):
        yield


def plain(v: float, _pos=None) -> str:
    """A tick label as a plain number: 10, 100, 1k, 10k, 1M, 0.5, 0.01; below 0.001 as 1e-4
    (never mathtext such as 6×10¹)."""
    if v == 0 or not math.isfinite(v):
        return "0"
    a = abs(v)
    for div, suffix in ((1e6, "M"), (1e3, "k")):
        if a >= div:
            return f"{v / div:g}{suffix}"
    if a >= 1e-3:
        return f"{v:.3g}"
    m, e = f"{v:.0e}".split("e")
    return f"{m}e{int(e)}"


def set_plain_ticks(ax, axis: str, log: bool, vmin=None, vmax=None):
    """Plain labels on both scales; on a log axis spanning under two decades, 2 and 5 are
    labelled too so that every panel has at least a few labelled ticks."""
    from matplotlib import ticker
    a = ax.xaxis if axis == "x" else ax.yaxis
    if log:
        few = vmin is not None and vmax and vmin > 0 and vmax / vmin < 100
        a.set_major_locator(ticker.LogLocator(base=10, subs=(1, 2, 5) if few else (1.0,), numticks=15))
        a.set_minor_locator(ticker.LogLocator(base=10, subs=tuple(range(2, 10)) if not few else (3, 4, 6, 7, 8, 9), numticks=15))
        a.set_minor_formatter(ticker.NullFormatter())
    a.set_major_formatter(ticker.FuncFormatter(plain))


def fmt_value(v) -> str:
    """A setting as the spec would write it: 3 significant digits, τ-like fractions as n/256."""
    if isinstance(v, float) or hasattr(v, "dtype") and getattr(v.dtype, "kind", "") == "f":
        v = float(v)
        if v.is_integer():
            return str(int(v))
        return f"{v:.3g}"
    return str(v)


def fmt_tau(v: float) -> str:
    from fractions import Fraction
    f = Fraction(float(v)).limit_denominator(1024)
    return f"{f.numerator}/{f.denominator}" if abs(float(f) - v) < 1e-9 and f.denominator > 1 else fmt_value(v)
