"""The table side of the plots: reading results.csv and the stats the figures use from stats.csv
(with one-line errors for tables that are not a sweep's), derived columns, which columns vary,
what a line stands for, which workload a one-point figure shows, and which configurations' rows
come from different code. Nothing here draws."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from harness import code_versions
from harness.plots.style import fmt_tau, fmt_value

CONFIG_KEYS = ("decal_technique", "blend", "light_technique", "falloff")
# x axes: column -> (label with units, log scale: True / False / "auto")
X_AXES = {
    "decals": ("decals (count)", True),
    "decal_size": ("decal size (scene units)", "auto"),
    "rotation_deg": ("decal rotation (degrees)", False),
    "layers": ("blend layers (count)", False),
    "lights": ("lights (count)", True),
    "light_radius": ("light radius (scene units)", "auto"),
    "pixels": ("pixels (count)", True),
    "moving": ("moving fraction (0–1)", False),
    "spawn_per_frame": ("re-placed per frame (count)", "auto"),
}
# how a panel names a fixed value of an axis
FACET_NAMES = {"decals": "{} decals", "lights": "{} lights", "decal_size": "size {}", "light_radius": "radius {}",
               "rotation_deg": "rotation {}°", "layers": "blend layers {}", "pixels": "{} px", "moving": "moving {}",
               "spawn_per_frame": "{} re-placed/frame", "shading": "{}", "device": "{}", "scene": "{}",
               "seed": "seed {}", "light_height": "height {}", "travel": "travel {}", "depth_format": "{}",
               "tau": "τ={}", "resolution": "{}"}
WORKLOAD_KEYS = ("scene", "pixels", "decals", "decal_size", "rotation_deg", "layers", "lights", "light_radius",
                 "light_height", "seed", "moving", "spawn_per_frame", "travel")
COUNT_KEYS = ("decals", "lights", "pixels", "layers")
# Knobs that trade accuracy for speed: in speed-vs-error plots they make configurations, not workloads.
QUALITY_KEYS = ("depth_format", "tau", "shading")
REQUIRED = ("pass", "median")
# The stats (harness.point_stats) the figures and prepare() read: true overlaps for the work a
# row lost, candidates for candidates per true overlap.
PLOT_STATS = ("decal_candidates", "decal_overlaps", "light_candidates", "light_overlaps")


class PlotError(ValueError):
    """A table or request the plots cannot use; the message is one line naming the file/field/value."""


def load(path) -> "pd.DataFrame":
    """results.csv, or a folder holding one, with the PLOT_STATS of its points from the stats.csv
    beside it (or, in a folder of an older layout, from results.csv's own columns). Read only:
    nothing in the folder is changed."""
    import pandas as pd
    p = Path(path)
    if p.is_dir():
        p = p / "results.csv"
    if not p.exists():
        raise PlotError(f"{p}: no results.csv (run `decalbench sweep` first)")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise PlotError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if not raw.strip():
        raise PlotError(f"{p}: empty file, not a results table (no header, no rows)")
    if b"\0" in raw[:65536]:
        raise PlotError(f"{p}: binary data, not a CSV results table")
    from harness.files import FileError, whole_rows
    from harness.point_stats import attach
    try:
        df, left = whole_rows(p, dtype={"point_id": str})
    except FileError as exc:
        raise PlotError(str(exc)) from None
    if left:  # a damaged table is not shown as if whole
        print(f"warning: {p}: left out {'; '.join(left)}: not plotted; rerun the sweep (or merge) that wrote "
              "it to rebuild it from the samples", file=sys.stderr)
    check_columns(df, p)
    try:
        df = attach(df, p.parent, PLOT_STATS)
    except FileError as exc:
        raise PlotError(str(exc)) from None
    return prepare(df)


def check_columns(df, where="table"):
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing and "status" in df.columns and len(df) and not (df["status"] == "ok").any():
        # a sweep whose every point failed writes its status rows and no timing column: say that
        st = df["status"].astype(str)
        kinds = st.str.split(":").str[0].value_counts()
        first = df.iloc[0]
        raise PlotError(f"{where}: nothing to plot: none of its {df['point_id'].nunique() if 'point_id' in df else len(df)} "
                        f"point(s) was measured ({', '.join(f'{n} {k}' for k, n in kinds.items())}; first: point "
                        f"{first.get('point_id', '?')}: {' '.join(str(first['status']).split())[:160]}); rerun the "
                        "sweep once what its status says is fixed")
    if missing:
        raise PlotError(f"{where}: missing column{'s' * (len(missing) > 1)} {', '.join(missing)} "
                        f"(a sweep's results.csv has them; columns here: {', '.join(map(str, df.columns[:8]))}"
                        f"{', …' if len(df.columns) > 8 else ''})")
    if not len(df):
        raise PlotError(f"{where}: header only, no rows to plot")
    if not any(c in df.columns for c in ("decal_technique", "light_technique")):
        raise PlotError(f"{where}: missing columns decal_technique and light_technique (which technique each row is)")
    import pandas as pd
    med = df["median"]
    if not pd.api.types.is_numeric_dtype(med):
        bad = med[pd.to_numeric(med, errors="coerce").isna() & med.notna()]
        if len(bad):
            raise PlotError(f"{where}: column median holds {str(bad.iloc[0])!r}, not a number")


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
    for c in ("median", "p5", "p95"):
        if c in df:
            import pandas as pd
            df[c] = pd.to_numeric(df[c], errors="coerce")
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


def kind_of(df) -> str:
    """"decals" or "lights": which kind's techniques a table compares."""
    if "decal_technique" in df and _varies(df, "decal_technique"):
        return "decals"
    if "light_technique" in df and _varies(df, "light_technique"):
        return "lights"
    decals = "decals" in df and (df["decals"] > 0).any()
    return "decals" if decals or "light_technique" not in df else "lights"


def config_keys(df) -> list[str]:
    """The technique/mode columns that differ between rows (what a line in a plot stands for)."""
    keys = [k for k in CONFIG_KEYS if _varies(df, k)]
    if not keys:
        keys = ["light_technique"] if kind_of(df) == "lights" else ["decal_technique"]
    return [k for k in keys if k in df]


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
        # the motion path is a configuration too: host and gpu rows of one workload stay apart
        if "motion" in df and _varies(df, "motion"):
            parts.append(f"motion={r['motion']}")
        return " ".join(parts) or "default"
    if not len(df):
        return []
    return df.apply(lab, axis=1)


def identity(df, exclude=()) -> "pd.DataFrame":
    """Per row: technique (its colour and marker), mode (its line style) and variant (the
    technique's own parameters and accuracy knobs where they take several values for that
    technique, e.g. "k=4"), for the kind the table compares. `exclude`: knobs that are an axis
    of the figure (τ when the light radius is the x axis)."""
    import pandas as pd
    kind = kind_of(df)
    tcol, mcol, pcol = (("decal_technique", "blend", "decal_params") if kind == "decals"
                        else ("light_technique", "falloff", "light_params"))
    out = pd.DataFrame(index=df.index)
    out["technique"] = df[tcol].astype(str) if tcol in df else "default"
    out["mode"] = df[mcol].astype(str) if mcol in df else ""
    knobs = [k for k in ("depth_format", "tau") if k in df and k not in exclude]
    var = pd.Series("", index=df.index)
    for tech, g in df.groupby(out["technique"]):
        parts = []
        if pcol in g and g[pcol].nunique() > 1:
            parts.append(g[pcol].map(_params_text))
        for k in knobs:
            if g[k].nunique() > 1:
                parts.append(g[k].map(lambda v, k=k: (f"τ={fmt_tau(v)}" if k == "tau" else str(v))))
        if parts:
            s = parts[0]
            for p in parts[1:]:
                s = s.str.cat(p, sep=" ")
            var[g.index] = s.str.strip()
    out["variant"] = var
    return out


def _params_text(text) -> str:
    try:
        p = json.loads(text) if text else {}
    except (TypeError, ValueError):
        return str(text)
    return " ".join(f"{PARAM_SHORT.get(k, k)}={fmt_value(v)}" if PARAM_SHORT.get(k, k) else fmt_value(v)
                    for k, v in p.items())


# How a technique parameter reads in a label: "" shows the value alone (its values name themselves).
PARAM_SHORT = {"capacity": "cap", "position": "", "layout": "", "update": "", "k": "k"}


def workload_keys(df, exclude=()) -> list[str]:
    return [k for k in WORKLOAD_KEYS if k not in exclude and _varies(ok_rows(df), k)]


def _fmt(v):
    return fmt_value(v)


def facet_text(key, value) -> str:
    if key == "scene":
        value = Path(str(value)).stem
    return FACET_NAMES.get(key, key + " {}").format(fmt_value(value))


def _same(u, v) -> bool:
    """Does a table value u match a value v given on the command line (as the figures print it)?"""
    if isinstance(u, str) or isinstance(v, str):
        return str(u) == str(v) or Path(str(u)).stem == str(v)
    u, v = float(u), float(v)
    return math.isclose(u, v, rel_tol=1e-9, abs_tol=1e-12) or fmt_value(u) == fmt_value(v)


def chosen_point(df, at: dict | None = None, exclude=(), having: str | None = None) -> dict:
    """The workload the breakdown / error plots show: `at` where given, else the largest
    count every configuration reached (measured, skipped or refused: not still to be measured)
    and the first value of every other varying axis; with `having`, among the rows that
    have a value in that column (the error plot: the largest count the reference ran at, as a
    partial run or a reference skipped over its work limit leaves the largest without one).
    A value of `at` that is not in the table is a PlotError naming the values that are."""
    at = dict(at or {})
    d = ok_rows(df)
    for k, v in at.items():
        if k not in d:
            raise PlotError(f"--at {k}={v}: the table has no column {k!r}")
        vals = sorted(d[k].dropna().unique(), key=lambda u: (isinstance(u, str), u))
        if isinstance(v, float) and math.isnan(v) or not any(_same(u, v) for u in vals):
            raise PlotError(f"--at {k}={_fmt(v)}: not a value of the sweep; {k} takes "
                            f"{', '.join(_fmt(u) for u in vals) or 'no value'}")
    if having is not None and having in d and d[having].notna().any():
        d = d[d[having].notna()]
    # Every row but those still to be measured: a skipped or refused point was reached.
    every = df[df["status"].astype(str) != "pending"] if "status" in df else df
    out = {}
    for k in workload_keys(df, exclude):
        if k in at:
            out[k] = next(u for u in d[k].dropna().unique() if _same(u, at[k]))
        else:
            vals = sorted(d[k].dropna().unique())
            if k in COUNT_KEYS:
                # The largest count that every configuration reached: in a partial run the
                # largest may hold only the first few, which would make a poor comparison.
                reached = {v: _configurations(every[every[k] == v]) for v in vals}
                out[k] = max(vals, key=lambda v: (reached[v], v))
            else:
                out[k] = vals[0]
        d, every = d[d[k] == out[k]], every[every[k] == out[k]]
    if not len(d):
        raise PlotError("--at " + " ".join(f"{k}={_fmt(v)}" for k, v in at.items())
                        + ": no measured row has all of these values together")
    return out


def _configurations(df) -> int:
    """How many configurations (technique, mode and parameters of either kind) rows hold."""
    cols = [c for c in (*CONFIG_KEYS, "decal_params", "light_params") if c in df]
    return len(df[cols].astype(str).drop_duplicates()) if cols and len(df) else 0


def _at(df, point: dict):
    d = df
    for k, v in point.items():
        d = d[d[k] == v]
    return d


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
    """The error that measures what the compared technique changes. rmse_vs_exact is against
    the exact reference (ordered blending, physical falloff): for decal rows over lights (or
    light rows over decals) that includes the other kind's mode error, shared by every row, so
    there the same-mode column rmse (brute force with the same blend, lights and falloff) is
    the one that isolates the technique."""
    kind = kind_of(df)
    other = "lights" if kind == "decals" else "decals"
    shared = other in df and (df[other].fillna(0) > 0).any()
    for c in (("rmse",) if shared else ("rmse_vs_exact", "rmse")):
        if c in df and np.isfinite(df[c].astype(float)).any():
            return c
    return None


ERROR_LABELS = {"rmse_vs_exact": "RMSE vs the exact reference",
                "rmse": "RMSE vs brute force, same mode"}


def mixed_code(df) -> dict[str, set[str]]:
    """{configuration: code versions} of the measured rows' configurations that more than one
    version of the code measured (harness.code_versions); {} when the table records none."""
    d = ok_rows(df)
    if "code_version" not in d or not len(d):
        return {}
    cols = [c for c in ("decals", "decal_technique", "blend", "decal_params", "lights", "light_technique",
                        "falloff", "light_params", "shading", "motion", "code_version") if c in d]
    return code_versions.mixed(d[cols].drop_duplicates().to_dict("records"))


def _one_device(df, what: str):
    d = ok_rows(df)
    if _varies(d, "device"):
        devs = ", ".join(map(str, d["device"].unique()))
        raise PlotError(f"{what}: rows of {d['device'].nunique()} devices ({devs}): plot one device's rows "
                        "(make_plots draws one set of figures per device)")
