"""Plots of a sweep's tidy table (results.csv): small multiples with one visual identity per
technique (harness.plots.style), printable at one or two columns, PNG and PDF. Every plot is a
function of a pandas table; nothing here needs a GPU, and nothing in the input folder changes
but the figure files. Only the plots whose x axis actually varies are drawn. Where one
configuration's rows come from different code (harness.code_versions), a warning on stderr and
each figure's caption name it.

  table.py    reading and checking the table, what varies, which workload a figure shows
  style.py    colours, markers, line styles, widths, fonts, tick labels
  layout.py   the panel grid, the figure legend, titles, atomic writes
  figures.py  the figures
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from harness import code_versions
from harness.plots.figures import (candidates_supported, plot_breakdown, plot_candidates, plot_speed_vs_error,
                                   plot_vs)
from harness.plots.table import (COUNT_KEYS, PLOT_STATS, QUALITY_KEYS, WORKLOAD_KEYS, X_AXES, PlotError, _at,
                                 _one_device, _varies, check_columns, chosen_point, config_keys, config_labels,
                                 error_column, identity, kind_of, load, lost_work, mixed_code, ok_rows, pareto_front,
                                 prepare, workload_keys)

__all__ = ["COUNT_KEYS", "PLOT_STATS", "QUALITY_KEYS", "WORKLOAD_KEYS", "X_AXES", "PlotError", "add_cli",
           "check_columns", "chosen_point", "config_keys", "config_labels", "error_column", "identity", "kind_of",
           "load", "lost_work", "make_plots", "mixed_code", "ok_rows", "pareto_front", "plot_breakdown",
           "plot_candidates", "plot_speed_vs_error", "plot_vs", "plots_after", "prepare", "workload_keys", "_at",
           "_one_device", "_varies"]


def _slug(text: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in str(text).lower()).split())[:40] or "device"


def _out_folder(out: Path, given: bool):
    """The folder the figures go to exists (made if --out names a new one) and can be written;
    a clear PlotError otherwise, before anything is drawn."""
    if out.exists() and not out.is_dir():
        raise PlotError(f"--out {out}: is a file, not a folder; name a folder for the figures")
    if given:
        from harness.files import check_output_path
        try:
            check_output_path(out, "--out", folder=True)
        except ValueError as exc:
            raise PlotError(str(exc)) from None
        out.mkdir(parents=True, exist_ok=True)
    elif not os.access(out, os.W_OK | os.X_OK):
        raise PlotError(f"{out}: the folder is not writable; pass --out with a writable folder for the figures")


def make_plots(source, out=None, pass_: str = "frame/total", at: dict | None = None) -> list[Path]:
    """Every plot that the table supports; PNGs (and PDFs beside them) next to results.csv (or
    in `out`); returns the PNGs. A table of several devices (merged shards) gets one set of
    figures per device, named NAME-DEVICE.png."""
    import pandas as pd
    if isinstance(source, pd.DataFrame):
        check_columns(source)
        df = prepare(source)
        out = Path(out or ".")
        given = True
    else:
        src = Path(source)
        df = load(src)
        given = out is not None
        out = Path(out) if out else (src if src.is_dir() else src.parent)
    d = ok_rows(df)
    if not len(d):
        raise PlotError(f"{source if not isinstance(source, pd.DataFrame) else 'table'}: no measured rows "
                        f"(status ok with a pass) to plot")
    if pass_ not in set(d["pass"]):
        raise PlotError(f"pass {pass_!r} is not in the table; passes: {', '.join(sorted(set(d['pass'])))}")
    if at:
        chosen_point(d, at)  # a value not in the sweep fails before any file is written
    _out_folder(out, given)
    found = mixed_code(d)
    if found:  # each figure's caption says it too (layout.fixed_settings)
        print(f"warning: {code_versions.mixed_line(found, 'results.csv: code_version')}", file=sys.stderr)
    if not _varies(d, "device"):
        return _plots_of(df, out, pass_, at)
    made, slugs = [], set()
    for dev in d["device"].unique():
        sub = prepare(df[df["device"] == dev])
        slug = _slug(dev)
        while slug in slugs:  # names alike in their first 40 characters
            slug += "-2"
        slugs.add(slug)
        if pass_ in set(ok_rows(sub)["pass"]):
            made += _plots_of(sub, out, pass_, at, suffix="-" + slug)
    return made


def failure(exc: Exception) -> str:
    """A failed figure in words: the suite's own errors (a file that cannot be written, a table
    that cannot be plotted) already are one line naming the file; anything else says its type."""
    return str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"


def plots_after(out, log=print) -> list[Path]:
    """make_plots(out) after a sweep or merge: the plots it made are logged, a failure is logged
    and swallowed (plots are a convenience; the tables are the result)."""
    try:
        made = make_plots(out)
    except Exception as exc:
        log(f"plots failed: {failure(exc)}; the tables are written: `decalbench plot {out}` makes the plots later")
        return []
    if made:
        log(f"plots: {', '.join(p.name for p in made)}")
    return made


def _plots_of(df, out: Path, pass_: str, at, suffix: str = "") -> list[Path]:
    d = ok_rows(df)
    made = []
    stem = "time" if pass_ == "frame/total" else pass_.removeprefix("frame/").replace("/", "-")
    for x in X_AXES:
        if _varies(d, x):
            p = out / f"{stem}-vs-{x.replace('_', '-')}{suffix}.png"
            plot_vs(df, x, pass_, p)
            made.append(p)
    if pass_ == "frame/total" and candidates_supported(df):
        p = out / f"candidates-vs-{kind_of(d)}{suffix}.png"
        plot_candidates(df, p)
        made.append(p)
    if d["config"].nunique() >= 1 and d["pass"].nunique() > 1 and "frame/total" in set(d["pass"]):
        p = out / f"breakdown{suffix}.png"
        plot_breakdown(df, at, p)
        made.append(p)
    ecol = error_column(d)
    if ecol and d["config"].nunique() > 1:
        p = out / f"speed-vs-error{suffix}.png"
        plot_speed_vs_error(df, at, pass_, p)
        made.append(p)
    return made


def _parse_at(items) -> dict:
    at, seen = {}, {}
    for it in items or []:
        if "=" not in it:
            raise PlotError(f"--at {it!r}: expected KEY=VALUE, e.g. decals=1000")
        k, v = it.split("=", 1)
        if k in seen:  # the last one winning silently hid the first
            raise PlotError(f"--at {it!r}: {k} is given twice ({seen[k]} and {it}): give each key once")
        seen[k] = it
        if k not in WORKLOAD_KEYS:
            raise PlotError(f"--at {it!r}: {k!r} is not a workload column ({', '.join(WORKLOAD_KEYS)})")
        if k == "scene":
            at[k] = v
            continue
        try:
            at[k] = float(v)
        except ValueError:
            raise PlotError(f"--at {it!r}: {v!r} is not a number") from None
        if not math.isfinite(at[k]):
            raise PlotError(f"--at {it!r}: {v!r} is not a finite number")
    return at


def cmd_plot(a) -> int:
    made = make_plots(a.dir, out=a.out, pass_=a.pass_, at=_parse_at(a.at))
    if not made:
        raise PlotError(f"{a.dir}: no plot applies (no axis varies and there is one configuration)")
    for p in made:
        print(f"wrote {p} (+ {p.with_suffix('.pdf').name})")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("plot", help="plots of a sweep's results.csv (no GPU needed)")
    p.add_argument("dir", help="sweep output folder (or its results.csv)")
    p.add_argument("--pass", dest="pass_", default="frame/total",
                   help="which pass to plot against the axes (e.g. frame/shading)")
    p.add_argument("--at", nargs="*", action="extend", default=[], metavar="KEY=VALUE",  # every --at, so a repeat is seen
                   help="workload for the breakdown and speed-vs-error plots (default: largest count)")
    p.add_argument("--out", default=None, help="folder for the figures (default: next to results.csv)")
    p.set_defaults(fn=cmd_plot)
    return p
