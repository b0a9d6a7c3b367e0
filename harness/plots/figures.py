"""The figures: time against a workload axis, candidates per true overlap against a count,
the per-pass breakdown and speed against error. Each is small multiples (a panel per value of
the axes that are not on the plot, and per mode), styled from harness.plots.style."""
from __future__ import annotations

import itertools

import numpy as np
from matplotlib.colors import to_rgb

from harness.plots import layout, style
from harness.plots.table import (COUNT_KEYS, ERROR_LABELS, X_AXES, PlotError, _at, _fmt, _one_device, _varies,
                                 chosen_point, error_column, facet_text, identity, kind_of, ok_rows, pareto_front,
                                 workload_keys)


def _mode_col(kind):
    return "blend" if kind == "decals" else "falloff"


def _panels(d, facets, kind):
    """(title, rows) per panel: every combination of the facet columns that has rows, and one
    panel row per mode where the mode varies."""
    mcol = _mode_col(kind)
    modes = sorted(d[mcol].dropna().unique(), key=lambda m: (m != "ordered", m)) if _varies(d, mcol) else [None]
    combos = sorted({tuple(r) for r in d[facets].itertuples(index=False, name=None)}) if facets else [()]
    out = []
    for mode, combo in itertools.product(modes, combos):
        g = d if mode is None else d[d[mcol] == mode]
        for k, v in zip(facets, combo):
            g = g[g[k] == v]
        if len(g):
            title = " · ".join([facet_text(k, v) for k, v in zip(facets, combo)] + ([str(mode)] if mode else []))
            out.append((title, g, combo))
    return out, len(modes)


def _fills(ident):
    """A marker fill per variant, shared by the techniques that have the same variant text."""
    variants = sorted(v for v in ident["variant"].unique() if v)
    return {"": "full", **{v: style.FILLS[(i + 1) % len(style.FILLS)] for i, v in enumerate(variants)}}


def _series_handles(ident, fills, modes_in_legend: bool):
    """Technique entries (colour + marker), variant entries (marker fill), mode entries (line
    style): a factorised legend, a handful of entries however many lines there are."""
    hs = [layout.tech_handle(t) for t in sorted(ident["technique"].unique(), key=_tech_order)]
    variants = [v for v in sorted(ident["variant"].unique()) if v]
    if variants:
        hs += [layout.fill_handle(fills[v], v) for v in variants]
    if modes_in_legend:
        hs += [layout.mode_handle(m) for m in sorted(ident["mode"].unique()) if m and m != "nan"]
    return hs


def _tech_order(t):
    names = list(style.TECHNIQUES)
    return (names.index(t) if t in names else len(names), t)


def _draw_lines(ax, g, ident, fills, x, y, lo=None, hi=None, facet=""):
    for (tech, mode, var), s in g.groupby([ident.loc[g.index, "technique"], ident.loc[g.index, "mode"],
                                           ident.loc[g.index, "variant"]], sort=False):
        s = s.sort_values(x)
        colour, marker = style.technique_style(tech)
        label = " ".join(p for p in (tech, mode, var) if p) + (f" ({facet})" if facet else "")
        ax.plot(s[x], s[y], ls=style.mode_style(mode), marker=marker, color=colour, fillstyle=fills[var],
                mec=style.EDGE, mew=0.5, label=label, zorder=3)
        if lo is not None and lo in s and hi in s:
            rgb = to_rgb(colour)
            ax.fill_between(s[x].to_numpy(float), s[lo].to_numpy(float), s[hi].to_numpy(float),
                            facecolor=(*rgb, style.BAND_ALPHA), edgecolor=(*rgb, style.BAND_EDGE_ALPHA), lw=0.4,
                            zorder=2)


def plot_vs(df, x: str, pass_: str = "frame/total", path=None):
    """Time of one pass against one workload axis: a panel per value of the other varying axes
    (and per mode), a line per technique (and variant) with its p5–p95 band."""
    d = ok_rows(df, pass_)
    if not len(d):
        raise PlotError(f"pass {pass_!r}: no measured rows")
    kind = kind_of(d)
    facets = workload_keys(df, exclude=(x,))
    facets += [k for k in ("shading", "device") if _varies(d, k)]  # a curve never joins two devices' points
    ident = identity(d, exclude=("tau",) if x == "light_radius" else ())
    return _lines_figure(d, ident, x, "median", "p5", "p95", facets, kind,
                         f"{layout.pass_name(pass_)} (ms, GPU)",
                         f"{layout.pass_name(pass_).capitalize()} against {X_AXES.get(x, (x,))[0].split(' (')[0]}",
                         "Lines: the median of each point's timed frames; bands: p5–p95.", path,
                         log_y=X_AXES.get(x, (x, False))[1])


def _lines_figure(d, ident, x, y, lo, hi, facets, kind, ylabel, title, how, path, log_y):
    panels, nmodes = _panels(d, facets, kind)
    fills = _fills(ident)
    with style.paper_rc():
        fig, axes = layout.grid(len(panels), rows_hint=nmodes)
        for ax, (ptitle, g, combo) in zip(axes, panels):
            facet = ", ".join(f"{k}={v}" for k, v in zip(facets, combo))
            _draw_lines(ax, g, ident, fills, x, y, lo, hi, facet)
            ax.set_title(ptitle)
            ax.grid(True, which="major")
        label, mode = X_AXES.get(x, (x, False))
        layout.log_axis(axes[0], "x", d[x], mode)
        ys = np.concatenate([d[c].to_numpy(float) for c in (y, lo, hi) if c and c in d])
        layout.log_axis(axes[0], "y", ys[np.isfinite(ys)], "auto" if log_y is not True else True)
        layout.label_outer(axes, label, ylabel)
        layout.finish(fig, title, layout.make_caption(how, layout.fixed_settings(d, kind, extra=(x, *facets))),
                      _series_handles(ident.loc[d.index], fills, modes_in_legend=len(panels) and nmodes == 1
                                      and ident.loc[d.index, "mode"].nunique() > 1))
        if path:
            layout.save(fig, path)
    return fig


def candidates_supported(df) -> bool:
    d = ok_rows(df, "frame/total")
    kind = kind_of(d)
    k = kind[:-1]
    count = kind
    return (f"{k}_candidates" in d and f"{k}_overlaps" in d and _varies(d, count)
            and (d[f"{k}_overlaps"].fillna(0) > 0).any())


def plot_candidates(df, path=None):
    """Candidates tested per true overlap (1 = a lookup that tests only what overlaps) against
    the count: exact counters, one untimed frame per point, so there is no spread to draw."""
    d = ok_rows(df, "frame/total").copy()
    kind = kind_of(d)
    k = kind[:-1]
    d = d[d[f"{k}_overlaps"].fillna(0) > 0]
    if not len(d):
        raise PlotError(f"candidates per overlap: no row with {k}_overlaps > 0")
    d["cand_per_overlap"] = d[f"{k}_candidates"].astype(float) / d[f"{k}_overlaps"].astype(float)
    facets = workload_keys(d, exclude=(kind,)) + [c for c in ("shading",) if _varies(d, c)]
    ident = identity(d)
    return _lines_figure(d, ident, kind, "cand_per_overlap", None, None, facets, kind,
                         "candidates per true overlap (ratio)", f"{kind.capitalize()} tested per true overlap",
                         "Exact counters from one untimed frame per point; 1 = no false positives.", path,
                         log_y="auto")


def plot_breakdown(df, at: dict | None = None, path=None):
    """Median GPU time per pass, stacked, per technique at one workload; a whisker on each
    stack is the frame's p5–p95 (frame/total), and the marker the frame's median."""
    _one_device(df, "the breakdown")
    point = chosen_point(df, at)
    d = _at(ok_rows(df), point)
    kind = kind_of(d)
    total = d[d["pass"] == "frame/total"]
    parts = d[(d["pass"] != "frame/total") & d["pass"].str.startswith("frame/")]  # GPU passes (not host/)
    passes = list(dict.fromkeys(parts["pass"]))  # first-seen order follows the frame
    colours = {ps: style.pass_colour(ps, i) for i, ps in enumerate(passes)}
    drawn: set[str] = set()
    ident = identity(d)
    mcol = _mode_col(kind)
    modes = sorted(d[mcol].dropna().unique(), key=lambda m: (m != "ordered", m)) if _varies(d, mcol) else [None]
    fills = _fills(ident)
    with style.paper_rc():
        fig, axes = layout.grid(len(modes), sharex=False, sharey=True, panel_h=2.3)
        top = 0.0
        for ax, mode in zip(axes, modes):
            t = total if mode is None else total[total[mcol] == mode]
            keys = sorted({(ident.at[i, "technique"], ident.at[i, "variant"]) for i in t.index},
                          key=lambda kv: (_tech_order(kv[0]), kv[1]))
            bottom = np.zeros(len(keys))
            for ps in passes:
                vals = []
                for tech, var in keys:
                    sel = parts[(parts["pass"] == ps) & (ident.loc[parts.index, "technique"] == tech)
                                & (ident.loc[parts.index, "variant"] == var)]
                    if mode is not None:
                        sel = sel[sel[mcol] == mode]
                    vals.append(sel["median"].sum())
                vals = np.asarray(vals)
                if (vals > 0).any():  # a pass of no time here draws no bar, so it gets no legend entry
                    drawn.add(ps)
                    ax.bar(range(len(keys)), vals, bottom=bottom, width=0.7, color=colours[ps],
                           edgecolor="white", lw=0.3, label=ps.removeprefix("frame/"))
                bottom += vals
            for i, (tech, var) in enumerate(keys):
                r = t[(ident.loc[t.index, "technique"] == tech) & (ident.loc[t.index, "variant"] == var)].iloc[0]
                colour, marker = style.technique_style(tech)
                ax.errorbar([i], [r["median"]], yerr=[[r["median"] - r["p5"]], [r["p95"] - r["median"]]],
                            fmt=marker, color=colour, mec=style.EDGE, mew=0.5, ecolor="#222222", elinewidth=0.8,
                            capsize=2, fillstyle=fills[var], zorder=4, label=" ".join(p for p in (tech, var) if p))
                top = max(top, r["p95"], bottom[i], r["median"])
            ax.set_xticks(range(len(keys)))
            ax.set_xticklabels([f"{tch}\n{v}" if v else tch for tch, v in keys], rotation=35, ha="right",
                               rotation_mode="anchor")
            ax.set_title(str(mode) if mode else "")
            ax.grid(True, axis="y")
            style.set_plain_ticks(ax, "y", False)
        axes[0].set_ylim(0, top * 1.08)  # the whiskers and the tallest stack inside the panel
        axes[0].set_ylabel("GPU time (ms)")
        for ax in axes:
            ax.set_xlabel("technique (one bar each)")
        from matplotlib.patches import Patch
        handles = [Patch(color=colours[ps], label=ps.removeprefix("frame/")) for ps in passes if ps in drawn]
        from matplotlib.lines import Line2D
        handles.append(Line2D([], [], color="#222222", marker="o", mfc="#888888", lw=0.8,
                              label="frame: median, p5–p95"))
        where = ", ".join(facet_text(k, v) for k, v in point.items())
        layout.finish(fig, "Per-pass GPU time" + (f" at {where}" if where else ""),
                      layout.make_caption("Bars: the median of each pass, stacked; marker and whisker: the frame's "
                                     "median and p5–p95.", layout.fixed_settings(d, kind, extra=tuple(point))),
                      handles)
        if path:
            layout.save(fig, path)
    return fig


def plot_speed_vs_error(df, at: dict | None = None, pass_: str = "frame/total", path=None):
    """Median time (p5–p95 bar) against image error, a panel per mode, one marker per technique
    and variant at one workload; the Pareto front (nothing both faster and more accurate) drawn
    in each panel; variants are labelled at their marker."""
    _one_device(df, "speed vs error")
    ecol = error_column(ok_rows(df))
    if ecol is None:
        raise PlotError("speed vs error: no error column with values (rmse_vs_exact, rmse)")
    # The light radius follows tau (r = sqrt(I/tau)): with tau a configuration, so is the radius.
    point = chosen_point(df, at, exclude=("light_radius",) if _varies(ok_rows(df), "tau") else (), having=ecol)
    d = _at(ok_rows(df, pass_), point).dropna(subset=[ecol])
    if not len(d):
        raise PlotError(f"speed vs error: no row with {ecol} at " + ", ".join(f"{k}={_fmt(v)}" for k, v in point.items()))
    kind = kind_of(d)
    ident = identity(d)
    fills = _fills(ident)
    mcol = _mode_col(kind)
    modes = sorted(d[mcol].dropna().unique(), key=lambda m: (m != "ordered", m)) if _varies(d, mcol) else [None]
    err = d[ecol].astype(float).clip(lower=0)
    pos = err[err > 0]
    # Exact rows (error 0) sit on a floor a decade under the smallest error, ticked "0 (exact)".
    floor = 10 ** (np.floor(np.log10(pos.min())) - 1) if len(pos) else 1e-9
    ex = err.where(err > 0, floor)
    from matplotlib.lines import Line2D
    with style.paper_rc():
        fig, axes = layout.grid(len(modes), panel_h=2.4)
        labels = {}
        for ax, mode in zip(axes, modes):
            g = d if mode is None else d[d[mcol] == mode]
            for i, r in g.iterrows():
                tech, var = ident.at[i, "technique"], ident.at[i, "variant"]
                colour, marker = style.technique_style(tech)
                ax.errorbar([ex[i]], [r["median"]], yerr=[[r["median"] - r["p5"]], [r["p95"] - r["median"]]],
                            fmt=marker, color=colour, mec=style.EDGE, mew=0.5, ms=4.5, fillstyle=fills[var],
                            elinewidth=0.6, capsize=1.5, zorder=4, label=" ".join(p for p in (tech, var) if p))
                if var:
                    labels.setdefault(id(ax), (ax, []))[1].append((ex[i], r["median"], var))
            pts = np.column_stack([ex[g.index].to_numpy(float), g["median"].to_numpy(float)])
            f = pts[pareto_front(pts)]
            ax.step(f[:, 0], f[:, 1], where="post", color="#222222", lw=0.8, alpha=0.7, zorder=3)
            ax.plot(f[:, 0], f[:, 1], "o", ms=8, mfc="none", mec="#222222", mew=0.6, zorder=3)
            ax.set_title(str(mode) if mode else "")
            ax.grid(True, which="major")
        ax0 = axes[0]
        ax0.set_xscale("log")
        exact = bool((err == 0).any())
        lo = floor if exact else float(pos.min())
        ax0.set_xlim(lo / 2, max(float(ex.max()), lo * 10) * 2)
        style.set_plain_ticks(ax0, "x", True, lo / 2, float(ex.max()) * 2)
        if exact:
            from matplotlib import ticker
            ax0.xaxis.set_major_locator(ticker.FixedLocator(
                [floor] + [t for t in ax0.xaxis.get_major_locator().tick_values(floor * 5, ex.max() * 2) if t > floor * 5]))
            ax0.xaxis.set_major_formatter(ticker.FuncFormatter(
                lambda v, p: "0" if np.isclose(v, floor) else style.plain(v)))
        ys = np.concatenate([d[c].to_numpy(float) for c in ("median", "p5", "p95")])
        layout.log_axis(ax0, "y", ys[np.isfinite(ys)], "auto")
        layout.label_outer(axes, f"image error: {ERROR_LABELS.get(ecol, ecol)} (display values 0–1)",
                           f"{layout.pass_name(pass_)} (ms, GPU)")
        for ax, items in labels.values():  # after the scales: offsets are in display space
            layout.place_labels(ax, items)
        handles = [layout.tech_handle(t, line=False) for t in sorted(ident["technique"].unique(), key=_tech_order)]
        handles.append(Line2D([], [], color="#222222", lw=0.8, marker="o", ms=8, mfc="none", mew=0.6,
                              label="Pareto front"))
        where = ", ".join(facet_text(k, v) for k, v in point.items())
        note = "0 = identical to the reference" + ("" if ecol == "rmse_vs_exact" else
                                                   "; the other kind's falloff/blend error left out")
        layout.finish(fig, f"Speed against image error{' at ' + where if where else ''}",
                      layout.make_caption(f"Markers: the median frame time; bars: p5–p95; {note}.",
                                     layout.fixed_settings(d, kind, extra=tuple(point))), handles)
        if path:
            layout.save(fig, path)
    return fig
