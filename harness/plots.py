"""Plots of a sweep's tidy table (results.csv). Every plot is a function of a pandas table;
nothing here needs a GPU. Only the plots whose x axis actually varies are drawn."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

CONFIG_KEYS = ("decal_technique", "blend", "light_technique", "falloff")
# x axes: column -> (label with units, log scale: True / False / "auto")
X_AXES = {
    "decals": ("decal count", True),
    "decal_size": ("decal size (footprint edge length, scene units)", "auto"),
    "rotation_deg": ("decal rotation (degrees)", False),
    "layers": ("decal blend layers", False),
    "lights": ("light count", True),
    "light_radius": ("light radius r = sqrt(I/τ) (scene units)", "auto"),
    "pixels": ("pixels (width × height)", True),
    "moving": ("moving fraction of the decals and lights", False),
    "spawn_per_frame": ("decals re-placed per frame", "auto"),
}
WORKLOAD_KEYS = ("scene", "pixels", "decals", "decal_size", "rotation_deg", "layers", "lights", "light_radius",
                 "light_height", "seed", "moving", "spawn_per_frame", "travel")
COUNT_KEYS = ("decals", "lights", "pixels", "layers")
# Knobs that trade accuracy for speed: in speed-vs-error plots they make configurations, not workloads.
QUALITY_KEYS = ("depth_format", "tau", "shading")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def load(path) -> "pd.DataFrame":
    """results.csv, or a folder holding one."""
    import pandas as pd
    p = Path(path)
    if p.is_dir():
        p = p / "results.csv"
    if not p.exists():
        raise ValueError(f"{p}: no results.csv (run `decalbench sweep` first)")
    return prepare(pd.read_csv(p, dtype={"point_id": str}))


def prepare(df):
    """Derived columns the plots use: pixels, light_radius, config (technique + mode label)."""
    df = df.copy()
    if "pixels" not in df and {"width", "height"} <= set(df.columns):
        df["pixels"] = df["width"] * df["height"]
    if "light_radius" not in df and {"light_intensity", "tau"} <= set(df.columns):
        df["light_radius"] = np.sqrt(df["light_intensity"] / df["tau"])
    if "rotation_deg" in df:
        df["rotation_deg"] = df["rotation_deg"].fillna(0.0)
    for c in ("decal_params", "light_params", "note"):
        if c in df:
            df[c] = df[c].astype("object").fillna("")
    df["config"] = config_labels(df)
    df["lost_work"] = lost_work(df)
    return df


# What makes two rows the same work for decals / for lights (technique and mode excluded).
_MOTION = ("moving", "spawn_per_frame", "travel")
_WORKLOAD = {"decal": ("scene", "resolution", "seed", "decals", "decal_size", "rotation_deg", "layers") + _MOTION,
             "light": ("scene", "resolution", "seed", "lights", "light_intensity", "light_height", "tau") + _MOTION}


def lost_work(df):
    """Share of the true decal/light overlaps a row missed: 1 - overlaps / the most any
    configuration found on the same workload (the counters count true overlaps exactly, so a
    lower count is work dropped, e.g. clustered lists past their capacity). 0 where not counted."""
    import pandas as pd
    out = pd.Series(0.0, index=df.index)
    for kind, keys in _WORKLOAD.items():
        col = f"{kind}_overlaps"
        keys = [k for k in keys if k in df]
        if col not in df or not keys:
            continue
        v = pd.to_numeric(df[col], errors="coerce")
        best = v.groupby([df[k] for k in keys], dropna=False).transform("max")
        lost = (1.0 - v / best).where(best > 0, 0.0).fillna(0.0).clip(lower=0.0)
        out = np.maximum(out, lost)
    return out


def ok_rows(df, pass_: str | None = None):
    d = df[(df.get("status", "ok") == "ok") & df["pass"].notna() & (df["pass"] != "")]
    if pass_ is not None:
        d = d[d["pass"] == pass_]
    return d


def _varies(df, col) -> bool:
    return col in df and df[col].nunique(dropna=False) > 1


def config_keys(df) -> list[str]:
    """The technique/mode columns that differ between rows (what a line in a plot stands for)."""
    keys = [k for k in CONFIG_KEYS if _varies(df, k)]
    if not keys:
        lights_only = "decals" in df and (df["decals"] == 0).all() and "lights" in df and (df["lights"] > 0).any()
        keys = ["light_technique"] if lights_only else ["decal_technique"]
    keys = [k for k in keys if k in df]
    # a mode only matters with its kind in the scene
    return keys


def config_labels(df):
    keys = config_keys(df)
    extra = [c for c in ("decal_params", "light_params") if _varies(df, c)]

    def lab(r):
        parts = []
        if "decal_technique" in keys or "blend" in keys:
            parts.append("/".join(str(r[k]) for k in ("decal_technique", "blend") if k in keys))
        if "light_technique" in keys or "falloff" in keys:
            parts.append("lights " + "/".join(str(r[k]) for k in ("light_technique", "falloff") if k in keys))
        parts += [str(r[c]) for c in extra if r[c]]
        # Accuracy knobs are part of a configuration (a speed-vs-error marker each).
        parts += [f"{c}={_fmt(r[c])}" for c in QUALITY_KEYS if c in df and _varies(df, c)]
        return " ".join(parts) or "default"
    if not len(df):
        return []
    return df.apply(lab, axis=1)


def workload_keys(df, exclude=()) -> list[str]:
    return [k for k in WORKLOAD_KEYS if k not in exclude and _varies(ok_rows(df), k)]


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return f"{v:g}"
    return str(v)


def _title(df, pass_, extra=""):
    parts = []
    for k in ("scene", "resolution"):
        if k in df and df[k].nunique() == 1:
            parts.append(str(df[k].iloc[0]))
    if "device" in df and df["device"].nunique() == 1:
        parts.append(str(df["device"].iloc[0]))
    t = " · ".join(parts)
    return f"{pass_}{' — ' + extra if extra else ''}\n{t}"


def _set_scale(ax, axis, values, mode):
    vals = np.asarray([v for v in values if np.isfinite(v)], float)
    log = mode is True or (mode == "auto" and len(vals) and vals.min() > 0 and vals.max() / vals.min() >= 10)
    if log and len(vals) and vals.min() > 0:
        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")


def plot_vs(df, x: str, pass_: str = "frame/total", path=None):
    """Time of one pass against one workload axis: one line per configuration (and per value of
    the other varying axes, by line style), p5-p95 bands."""
    plt = _plt()
    d = ok_rows(df, pass_)
    others = workload_keys(df, exclude=(x,))
    if _varies(d, "device"):  # a curve never joins two devices' points
        others.append("device")
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=110)
    configs = sorted(d["config"].unique())
    colors = {c: f"C{i % 10}" for i, c in enumerate(configs)}
    combos = sorted({tuple(r) for r in d[others].itertuples(index=False, name=None)}) if others else [()]
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D", "v", "P"]
    for ci, cfg in enumerate(configs):
        for si, combo in enumerate(combos):
            g = d[d["config"] == cfg]
            for k, v in zip(others, combo):
                g = g[g[k] == v]
            if not len(g):
                continue
            g = g.sort_values(x)
            lab = cfg + ("" if not others else " (" + ", ".join(f"{k}={_fmt(v)}" for k, v in zip(others, combo)) + ")")
            ax.plot(g[x], g["median"], styles[si % len(styles)], marker=markers[si % len(markers)], ms=4,
                    color=colors[cfg], label=lab)
            if "p5" in g and "p95" in g:
                ax.fill_between(g[x], g["p5"], g["p95"], color=colors[cfg], alpha=0.15, lw=0)
    label, mode = X_AXES.get(x, (x, False))
    _set_scale(ax, "x", d[x], mode)
    if mode is True or mode == "auto":
        _set_scale(ax, "y", d["median"], "auto" if mode == "auto" else True)
    ax.set_xlabel(label)
    ax.set_ylabel("GPU time (ms): median, band p5–p95")
    ax.set_title(_title(d, pass_), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    if path:
        fig.savefig(path)
        plt.close(fig)
    return fig


def chosen_point(df, at: dict | None = None, exclude=()) -> dict:
    """The workload the breakdown / error plots show: `at` where given, else the largest
    count and the first value of every other varying axis."""
    at = dict(at or {})
    d = ok_rows(df)
    out = {}
    for k in workload_keys(df, exclude):
        if k in at:
            v = at[k]
            vals = d[k].unique()
            try:
                v = type(vals[0])(v) if not isinstance(vals[0], str) else str(v)
                if isinstance(v, float):
                    v = float(min(vals, key=lambda u: abs(u - v)))
            except (TypeError, ValueError):
                pass
            out[k] = v
        else:
            vals = sorted(d[k].dropna().unique())
            out[k] = vals[-1] if k in COUNT_KEYS else vals[0]
        d = d[d[k] == out[k]]
    return out


def _at(df, point: dict):
    d = df
    for k, v in point.items():
        d = d[d[k] == v]
    return d


def plot_breakdown(df, at: dict | None = None, path=None):
    """Stacked per-pass GPU time (median) per configuration at one workload."""
    plt = _plt()
    _one_device(df, "the breakdown")
    point = chosen_point(df, at)
    d = _at(ok_rows(df), point)
    d = d[(d["pass"] != "frame/total") & d["pass"].str.startswith("frame/")]  # GPU passes (not host/)
    passes = list(dict.fromkeys(d["pass"]))  # first-seen order follows the frame
    configs = sorted(d["config"].unique())
    fig, ax = plt.subplots(figsize=(max(5.5, 1.1 * len(configs) + 2.5), 4.8), dpi=110)
    bottom = np.zeros(len(configs))
    for i, ps in enumerate(passes):
        vals = np.array([d[(d["config"] == c) & (d["pass"] == ps)]["median"].sum() for c in configs])
        ax.bar(range(len(configs)), vals, bottom=bottom, label=ps.removeprefix("frame/"), color=f"C{i % 10}")
        bottom += vals
    ax.set_xticks(range(len(configs)))
    ax.set_xticklabels(configs, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel("GPU time per pass (ms, median)")
    ax.set_xlabel("configuration")
    ax.set_title(_title(d, "per-pass breakdown", ", ".join(f"{k}={_fmt(v)}" for k, v in point.items())), fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    if path:
        fig.savefig(path)
        plt.close(fig)
    return fig


def pareto_front(points: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated (error, time) points, both minimised, sorted by error."""
    idx = np.lexsort((points[:, 1], points[:, 0]))
    front, best = [], math.inf
    for i in idx:
        if points[i, 1] < best:
            front.append(i)
            best = points[i, 1]
    return np.array(front, int)


def error_column(df) -> str | None:
    for c in ("rmse_vs_exact", "rmse"):
        if c in df and np.isfinite(df[c].astype(float)).any():
            return c
    return None


def plot_speed_vs_error(df, at: dict | None = None, pass_: str = "frame/total", path=None):
    """Median time against image error, one marker per configuration at one workload; the
    Pareto front (nothing both faster and more accurate) drawn as a step line."""
    plt = _plt()
    _one_device(df, "speed vs error")
    ecol = error_column(df)
    # The light radius follows tau (r = sqrt(I/tau)): with tau a configuration, so is the radius.
    point = chosen_point(df, at, exclude=("light_radius",) if _varies(ok_rows(df), "tau") else ())
    d = _at(ok_rows(df, pass_), point).dropna(subset=[ecol])
    fig, ax = plt.subplots(figsize=(11, 5.2), dpi=110)
    pts = d[[ecol, "median"]].to_numpy(float)
    markers = "os^Dv<>P*Xh"
    for i, (cfg, g) in enumerate(d.groupby("config")):
        # Colour and marker cycle at different periods (10 and 11), so no two configurations share both.
        ax.scatter(g[ecol], g["median"], s=40, marker=markers[i % len(markers)], color=f"C{i % 10}", label=cfg,
                   zorder=3)
    if len(pts):
        f = pts[pareto_front(pts)]
        ax.step(f[:, 0], f[:, 1], where="post", color="k", lw=1, alpha=0.6, label="Pareto front", zorder=2)
    pos = pts[:, 0][pts[:, 0] > 0] if len(pts) else np.array([])
    if len(pos) and pos.max() / pos.min() > 100:
        ax.set_xscale("symlog", linthresh=float(pos.min()))
    else:
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 3))
    if len(pts) and pts[:, 1].min() > 0 and pts[:, 1].max() / pts[:, 1].min() > 10:
        ax.set_yscale("log")
    ax.set_xlabel(f"image error: {ecol} of display values (0–1; 0 = exact)")
    ax.set_ylabel(f"GPU time, {pass_} (ms, median)")
    ax.set_title(_title(d, "speed vs error", ", ".join(f"{k}={_fmt(v)}" for k, v in point.items())), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)  # beside, not over, the markers
    fig.tight_layout()
    if path:
        fig.savefig(path)
        plt.close(fig)
    return fig


def _one_device(df, what: str):
    d = ok_rows(df)
    if _varies(d, "device"):
        devs = ", ".join(map(str, d["device"].unique()))
        raise ValueError(f"{what}: rows of {d['device'].nunique()} devices ({devs}): plot one device's rows "
                         "(make_plots draws one set of figures per device)")


def _slug(text: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in str(text).lower()).split())[:40] or "device"


def make_plots(source, out=None, pass_: str = "frame/total", at: dict | None = None) -> list[Path]:
    """Every plot that the table supports; PNGs next to results.csv (or in `out`). A table of
    several devices (merged shards) gets one set of figures per device, named NAME-DEVICE.png."""
    import pandas as pd
    if isinstance(source, pd.DataFrame):
        df = prepare(source)
        out = Path(out or ".")
    else:
        src = Path(source)
        df = load(src)
        out = Path(out) if out else (src if src.is_dir() else src.parent)
    out.mkdir(parents=True, exist_ok=True)
    d = ok_rows(df)
    if not len(d):
        return []
    if pass_ not in set(d["pass"]):
        raise ValueError(f"pass {pass_!r} is not in the table; passes: {', '.join(sorted(set(d['pass'])))}")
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


def plots_after(out, log=print) -> list[Path]:
    """make_plots(out) after a sweep or merge: the plots it made are logged, a failure is logged
    and swallowed (plots are a convenience; the tables are the result)."""
    try:
        made = make_plots(out)
    except Exception as exc:
        log(f"plots failed: {type(exc).__name__}: {exc}")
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
    if d["config"].nunique() >= 1 and d["pass"].nunique() > 1:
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
    at = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"--at {it!r}: expected KEY=VALUE, e.g. decals=1000")
        k, v = it.split("=", 1)
        if k not in WORKLOAD_KEYS:
            raise ValueError(f"--at {it!r}: {k!r} is not a workload column ({', '.join(WORKLOAD_KEYS)})")
        try:
            at[k] = float(v) if k != "scene" else v
        except ValueError:
            raise ValueError(f"--at {it!r}: {v!r} is not a number") from None
    return at


def cmd_plot(a) -> int:
    made = make_plots(a.dir, out=a.out, pass_=a.pass_, at=_parse_at(a.at))
    if not made:
        print(f"{a.dir}: no measured rows to plot")
        return 1
    for p in made:
        print(f"wrote {p}")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("plot", help="plots of a sweep's results.csv (no GPU needed)")
    p.add_argument("dir", help="sweep output folder (or its results.csv)")
    p.add_argument("--pass", dest="pass_", default="frame/total",
                   help="which pass to plot against the axes (e.g. frame/shading)")
    p.add_argument("--at", nargs="*", default=[], metavar="KEY=VALUE",
                   help="workload for the breakdown and speed-vs-error plots (default: largest count)")
    p.add_argument("--out", default=None, help="folder for the PNGs (default: next to results.csv)")
    p.set_defaults(fn=cmd_plot)
    return p
