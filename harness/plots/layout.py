"""Small multiples: a grid of panels from matplotlib's subplots (shared axes, constrained
layout), one legend for the whole figure outside every panel, a one-line title, a caption of how
to read it and the sweep's fixed settings, and atomic PNG + PDF writes. matplotlib rather than
seaborn: it is already a dependency, and the fixed per-technique identity is easier to hold with
explicit artists than through seaborn's hue mapping."""
from __future__ import annotations

import errno
import math
import textwrap
from pathlib import Path

import numpy as np

from harness import code_versions
from harness.plots import style
from harness.plots.table import PlotError, facet_text, mixed_code, ok_rows

PASS_NAMES = {"frame/total": "frame time", "frame/shading": "shading pass", "frame/gbuffer": "G-buffer pass",
              "frame/update": "update (upload + structure passes)", "frame/upload": "upload pass",
              "host/update": "host update"}


def pass_name(pass_: str) -> str:
    return PASS_NAMES.get(pass_, pass_.removeprefix("frame/").replace("/", " ") + " pass")


def plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot
    return pyplot


def grid(n: int, rows_hint: int = 1, sharex=True, sharey=True, panel_h: float = 1.75):
    """n panels: one row when they fit (up to 4), else rows of the hint's width; double-column
    width for several panels, single-column for one."""
    ncols = n if n <= 4 else (math.ceil(n / rows_hint) if rows_hint > 1 and math.ceil(n / rows_hint) <= 4 else 4)
    nrows = math.ceil(n / ncols)
    width = style.SINGLE_IN if n == 1 else style.DOUBLE_IN
    height = 1.05 + nrows * (panel_h if n > 1 else 2.2)
    fig, axes = plt().subplots(nrows, ncols, figsize=(width, height), dpi=style.DPI, squeeze=False,
                               sharex=sharex, sharey=sharey, layout="constrained")
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def label_outer(axes, xlabel: str, ylabel: str):
    """Axis labels on the bottom row and left column (the panels share their axes)."""
    visible = [a for a in axes if a.get_visible()]
    for ax in visible:
        ss = ax.get_subplotspec()
        below = [b for b in visible if b is not ax and b.get_subplotspec().rowspan.start > ss.rowspan.start
                 and b.get_subplotspec().colspan.start == ss.colspan.start]
        if not below:
            ax.set_xlabel(xlabel)
            ax.xaxis.set_tick_params(labelbottom=True)
        if ss.is_first_col():
            ax.set_ylabel(ylabel)


# Up to this many configurations of mixed code are named in a caption; more are counted: a dozen
# configurations with their parameters made a caption taller than the panels it explains.
MIXED_NAMED = 3


def fixed_settings(df, kind: str, extra=()) -> str:
    """The settings every row of the figure shares: scene, resolution, device, what else is in
    the frame, the fixed workload values and the number of timed frames per point; and a note
    naming the configurations whose rows different code measured."""
    d = ok_rows(df)
    parts = []

    def one(col):
        return col in d and d[col].nunique() == 1

    if one("scene"):
        parts.append("scene " + facet_text("scene", d["scene"].iloc[0]))
    if one("resolution"):
        parts.append(str(d["resolution"].iloc[0]))
    for col in (("decals", "decal_size", "layers") if kind == "decals" else ("lights", "light_radius", "light_height")):
        if one(col) and col not in extra:
            parts.append(facet_text(col, d[col].iloc[0]))
    other, tcol, mcol = (("lights", "light_technique", "falloff") if kind == "decals"
                         else ("decals", "decal_technique", "blend"))
    if other in d:
        n = d[other].fillna(0)
        if (n == 0).all():
            parts.append(f"no {other} in the frame")
        elif n.nunique() == 1:
            how = "/".join(str(d[c].iloc[0]) for c in (tcol, mcol) if one(c))
            parts.append(f"{int(n.iloc[0])} {other} in the frame" + (f" ({how})" if how else ""))
    if one("shading"):
        parts.append(f"{d['shading'].iloc[0]} shading")
    if one("device"):
        parts.append(str(d["device"].iloc[0]))
    if "count" in d and d["count"].nunique() == 1 and d["count"].notna().all():
        n = int(d["rounds"].iloc[0]) if one("rounds") and d["rounds"].notna().all() else None
        rounds = "" if n is None else f" in {n} round{'' if n == 1 else 's'}"
        parts.append(f"{int(d['count'].iloc[0])} timed frames per point{rounds}")
    found = mixed_code(d)  # the figure says it too, not only the terminal that drew it
    if len(found) > MIXED_NAMED:
        parts.append(f"note: rows from different code in {len(found)} configurations (results.csv: code_version; "
                     "`decalbench plot` names them)")
    elif found:
        parts.append(f"note: {code_versions.mixed_note(found)}")
    return " · ".join(parts)


CAPTION_GID = "caption"  # the caption's artist, found again by save() for the files' metadata


def make_caption(how: str, settings: str) -> str:
    """A figure's caption: how to read it, then the settings its rows share (a sentence of its own)."""
    return f"{how} {settings[:1].upper()}{settings[1:]}".strip()


def finish(fig, title: str, caption: str, handles: list, ncol: int | None = None):
    """A one-line title above the panels; under them the figure's one legend (outside every
    data area) and the caption: how to read the figure and the settings every row shares, which
    a title of several lines would bury. The caption also goes into the PNG and PDF metadata
    (save), where a figure pasted elsewhere keeps it."""
    fig.suptitle(title, fontsize=style.RC["figure.titlesize"])
    legend = None
    if handles:
        # columns as wide as the longest entry (about 0.55 em a character) that fit the width
        longest = max(len(h.get_label()) for h in handles)
        per_row = max(1, int(fig.get_figwidth() / (0.075 + longest * 0.052 + 0.45)))
        ncol = ncol or math.ceil(len(handles) / math.ceil(len(handles) / per_row))
        legend = fig.legend(handles=handles, loc="outside lower center", ncol=ncol, handlelength=2.2,
                            columnspacing=1.2, borderaxespad=0.2)
    if not caption:
        return
    text = "\n".join(textwrap.wrap(caption, int(fig.get_figwidth() * 21)))  # at the caption's font
    # The caption takes a strip of its own at the bottom, the figure growing by as much, and the
    # legend sits on it. Constrained layout keeps the panels above the rect's bottom; it makes
    # room for an "outside" legend only at the figure's edge, so the legend's height is part of
    # the strip, measured here (it does not depend on the layout).
    lines = text.count("\n") + 1
    cap_h = lines * style.CAPTION_SIZE * 1.25 / 72 + 0.06
    leg_h = legend.get_window_extent(fig.canvas.get_renderer()).height / fig.dpi + 0.04 if legend else 0.0
    fig.set_figheight(fig.get_figheight() + cap_h)
    height = fig.get_figheight()
    fig.get_layout_engine().set(rect=(0, (cap_h + leg_h) / height, 1, 1 - (cap_h + leg_h) / height))
    if legend:
        legend.set_bbox_to_anchor((0.5, cap_h / height), transform=fig.transFigure)
        legend.set_loc("lower center")  # on the top of the caption's strip
    fig.text(0.5, 0.03 / height, text, ha="center", va="bottom", fontsize=style.CAPTION_SIZE,
             color="#444444", gid=CAPTION_GID)


def place_labels(ax, items, fontsize=5.5):
    """Text beside markers without two labels overlapping: each label takes the first of a few
    offsets around its point whose box is free (boxes estimated from the string length)."""
    ax.figure.canvas.draw_idle()
    taken = []
    px = ax.figure.dpi / 72.0
    offsets = [(3, 2, "left"), (3, -8, "left"), (-3, 2, "right"), (-3, -8, "right"), (3, 9, "left"),
               (3, -15, "left"), (-3, 9, "right"), (-3, -15, "right")]
    for x, y, text in sorted(items, key=lambda t: (t[1], t[0])):
        X, Y = ax.transData.transform((x, y))
        w, h = len(text) * fontsize * 0.55 * px, fontsize * 1.1 * px
        for dx, dy, ha in offsets:
            x0 = X + dx * px - (w if ha == "right" else 0)
            box = (x0, Y + dy * px, x0 + w, Y + dy * px + h)
            if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in taken):
                break
        taken.append(box)
        ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points", ha=ha, fontsize=fontsize,
                    color="#333333", zorder=5)


def tech_handle(technique: str, fill: str = "full", label: str | None = None, line: bool = True):
    from matplotlib.lines import Line2D
    colour, marker = style.technique_style(technique)
    return Line2D([], [], color=colour, marker=marker, fillstyle=fill, mec=style.EDGE, mew=0.5,
                  ls="-" if line else "none", label=label or technique)


def mode_handle(mode: str, label: str | None = None):
    from matplotlib.lines import Line2D
    return Line2D([], [], color="#555555", ls=style.mode_style(mode), label=label or mode)


def fill_handle(fill: str, label: str):
    from matplotlib.lines import Line2D
    return Line2D([], [], color="#555555", marker="o", fillstyle=fill, mec="#555555", ls="none", label=label)


def caption_text(fig) -> str:
    """The caption finish() gave the figure ("" where none)."""
    return next((t.get_text() for t in fig.texts if t.get_gid() == CAPTION_GID), "")


def save(fig, path) -> Path:
    """PNG and PDF of the figure, each whole or absent (harness.files.save_figure: written to a
    temporary name beside it and renamed; no other file in the folder is touched)."""
    from harness.files import WriteError, save_figure
    path = Path(path)
    title = fig._suptitle.get_text() if fig._suptitle is not None else ""
    caption = " ".join(caption_text(fig).split())
    try:
        for p in (path, path.with_suffix(".pdf")):
            meta = ({"Title": title, "Subject": caption} if p.suffix == ".pdf"
                    else {"Title": title, "Description": caption})
            save_figure(fig, p, dpi=style.DPI, metadata=meta)
    except WriteError as exc:
        hint = "free some space or pass --out with another folder" if exc.errno in (errno.ENOSPC, errno.EDQUOT) \
            else "pass --out with a writable folder"
        raise PlotError(f"{exc.path}: cannot be written ({exc.strerror}); {hint}") from None
    finally:
        plt().close(fig)
    return path


def log_axis(ax, axis: str, values, mode) -> bool:
    """A log scale where the mode asks for it (or, for "auto", the values span a decade)."""
    vals = np.asarray([v for v in values if np.isfinite(v)], float)
    pos = vals[vals > 0]
    log = len(pos) and len(pos) == len(vals) and (mode is True or (mode == "auto" and pos.max() / pos.min() >= 10))
    if log:
        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
    style.set_plain_ticks(ax, axis, bool(log), pos.min() if len(pos) else None, pos.max() if len(pos) else None)
    return bool(log)
