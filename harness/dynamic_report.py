"""`decalbench dynamic-report DIR... [--doc FILE]`: what following a moving scene costs, from
dynamic sweeps.

For every configuration, count and moving fraction of a sweep's results.csv: the frame
(frame/total), the update (what following the items costs the GPU: frame/upload with motion =
host, frame/motion with motion = gpu, plus the passes that rebuild a technique's structure from
the items: build, refit, binning, sort, boxes; not the passes that shade, such as light volumes'
proxies or deferred decals' boxes) and its parts, the host's work per frame (host/update) and its
share of the frame, and the error of the moving frame against brute force on that frame.
Where a sweep runs both motion paths, a second table puts them side by side at the largest
moving fraction. Writes dynamic.md beside results.csv and update-vs-moving.png /
time-vs-moving.png (the update and the frame against the moving fraction, one line per
configuration, at the largest count). --doc FILE writes the side-by-side tables of every folder
into FILE between the two DOC_MARKERS lines (docs/dynamic.md), so the measured part of the page
is regenerated with its results.
"""
from __future__ import annotations

from pathlib import Path

from harness import plots

# The passes, by the end of their name, that rebuild a technique's structure from the items.
UPDATE_PASSES = ("/build", "/refit", "/binning", "/sort", "/boxes")
# The passes that bring the frame's items to the GPU: the host's copies, or the motion pass.
FOLLOW_PASSES = ("frame/upload", "frame/motion")
# The update's parts shown on their own: column title -> the passes (by name end) it sums.
PARTS = {"upload": ("frame/upload",), "motion": ("frame/motion",), "sort": ("/sort",), "boxes": ("/boxes",)}
DOC_MARKERS = ("<!-- dynamic-report --doc: generated from results/dynamic/*/results.csv, not edited by hand -->",
               "<!-- end of dynamic-report --doc -->")


class ReportError(ValueError):
    """A --doc file without its markers: the message names the file and the marker lines."""


def _is_update(passes):
    return passes.isin(FOLLOW_PASSES) | passes.str.endswith(UPDATE_PASSES)


def with_update(df, samples):
    """The table with a derived pass, frame/update: per measured frame the sum of the point's
    update passes (samples.csv), then the same statistics as every pass (median, p5, p95, mean)."""
    import pandas as pd
    upd = samples[_is_update(samples["pass"])]
    per_frame = upd.groupby(["point_id", "round", "frame"])["ms"].sum().groupby("point_id")
    stats = pd.DataFrame({"median": per_frame.median(), "p5": per_frame.quantile(0.05),
                          "p95": per_frame.quantile(0.95), "mean": per_frame.mean()})
    d = plots.ok_rows(df)
    total = d[d["pass"] == "frame/total"].set_index("point_id")
    rows = total.drop(columns=list(stats.columns)).join(stats, how="left").fillna(
        {k: 0.0 for k in stats.columns}).reset_index()  # no update pass: a static frame of a GPU-side technique
    rows["pass"] = "frame/update"
    return pd.concat([df, rows[[c for c in df.columns if c in rows.columns]]], ignore_index=True)


def _kind(d) -> str:
    return "decals" if (d["decals"] > 0).any() else "lights"


def _ms(v) -> str:
    return "—" if v != v else f"{v:.3f}"


def _part(r, ends) -> float:
    """The sum of the medians of the row's passes whose names end with one of `ends` (nan: none)."""
    vals = [v for p, v in r.items() if isinstance(p, str) and p.endswith(ends) and v == v]
    return sum(vals) if vals else float("nan")


def table(df) -> str:
    d = plots.ok_rows(df)
    kind = _kind(d)
    keys = ["config", kind, "moving", "spawn_per_frame"]
    piv = d.pivot_table(index=keys, columns="pass", values="median", aggfunc="first")
    err = d[d["pass"] == "frame/total"].groupby(keys)["rmse"].first() if "rmse" in d else {}  # error = false: none
    parts = " | ".join(f"{p} ms" for p in PARTS)
    lines = [f"| configuration | {kind} | moving | re-placed / frame | frame ms | update ms | {parts} | host ms | "
             "host / frame | rmse |", "|---" * (9 + len(PARTS)) + "|"]
    for (cfg, n, mv, sp), r in piv.iterrows():
        host = r.get("host/update", float("nan"))
        share = host / r["frame/total"] if host == host else float("nan")
        cells = [cfg, n, f"{mv:g}", sp, _ms(r["frame/total"]), _ms(r.get("frame/update", 0.0)),
                 *(_ms(_part(r, ends)) for ends in PARTS.values()), _ms(host),
                 "—" if share != share else f"{share:.1%}", f"{err.get((cfg, n, mv, sp), float('nan')):.2e}"]
        lines.append("| " + " | ".join(map(str, cells)) + " |")
    return "\n".join(lines)


def motion_table(df) -> str | None:
    """Host against GPU motion, side by side, at the largest moving fraction: per configuration
    (less its motion) and count, host/update, the update and the frame of both paths. None where
    the sweep ran one path."""
    d = plots.ok_rows(df)
    if "motion" not in d or d["motion"].nunique() < 2:
        return None
    kind = _kind(d)
    d = d[d["moving"] == d["moving"].max()].copy()
    d["config"] = plots.table.config_labels(d.drop(columns="motion"))
    both = d.groupby("config")["motion"].nunique()
    d = d[d["config"].isin(both[both > 1].index)]
    piv = d.pivot_table(index=["config", kind, "motion"], columns="pass", values="median", aggfunc="first")
    lines = [f"| configuration | {kind} | host/update ms: host | gpu | update ms: host | gpu | "
             "frame ms: host | gpu |", "|---" * 8 + "|"]
    for (cfg, n), g in piv.groupby(level=[0, 1]):
        r = {m: g.xs(m, level="motion").iloc[0] if m in g.index.get_level_values("motion") else None
             for m in ("host", "gpu")}

        def cell(m, p):
            return "—" if r[m] is None else _ms(r[m].get(p, float("nan")))
        lines.append(f"| {cfg} | {n} | " + " | ".join(cell(m, p) for p in ("host/update", "frame/update", "frame/total")
                                                      for m in ("host", "gpu")) + " |")
    return f"moving {d['moving'].max():g}:\n\n" + "\n".join(lines)


def _load(folder: Path):
    import pandas as pd
    return with_update(plots.load(folder), pd.read_csv(folder / "samples.csv", dtype={"point_id": str}))


def report(folder: Path) -> list[Path]:
    from harness.files import atomic_write
    df = _load(folder)
    d = plots.ok_rows(df)
    kind = _kind(d)
    made = []
    from harness import table_head
    device = str(d["device"].iloc[0]) if "device" in d and len(d) else ""
    head = table_head.head_lines(device, table_head.folder_completeness(folder))
    text = [f"# {folder.name}: the cost of following a moving scene", "", *(line + "\n" for line in head),
            "Medians over every measured frame of every round (`results.csv`); `update` is what following the "
            "items costs the GPU: frame/upload (motion host) or frame/motion (motion gpu) plus the technique's "
            "structure passes (build, refit, binning, sort, boxes), of which upload, motion, sort and boxes are "
            "shown on their own; `host` the host's work and writes per frame (host/update, not part of "
            "frame/total); rmse the moving frame against brute force on that frame (0 rows: static scenes, "
            "no upload).", "", table(df), ""]
    side = motion_table(df)
    if side:
        text += ["## Host against GPU motion", "", side, ""]
    out = folder / "dynamic.md"
    atomic_write(out, "\n".join(text))
    made.append(out)
    if plots._varies(d, "moving"):
        top = {kind: int(d[kind].max())}
        for pass_, stem in (("frame/update", "update"), ("frame/total", "time")):
            p = folder / f"{stem}-vs-moving.png"
            plots.plot_vs(plots._at(df, top), "moving", pass_, p)
            made.append(p)
    if plots._varies(d, "spawn_per_frame"):
        for pass_, stem in (("frame/update", "update"), ("frame/total", "time")):
            p = folder / f"{stem}-vs-spawn-per-frame.png"
            plots.plot_vs(df, "spawn_per_frame", pass_, p)
            made.append(p)
    return made


def write_doc(doc: Path, folders: list[Path]) -> Path:
    """The side-by-side motion tables of `folders` into `doc`, between its DOC_MARKERS lines."""
    from harness.files import atomic_write
    text = doc.read_text()
    begin, end = DOC_MARKERS
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise ReportError(f"{doc}: needs the line {begin!r} once, then {end!r}, around the generated tables")
    parts = []
    for f in folders:
        side = motion_table(_load(f))
        if side:
            parts.append(f"`{f.as_posix()}`, {side}")
    body = "\n\n".join(parts) if parts else "(no folder ran both motion paths)"
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    atomic_write(doc, f"{head}{begin}\n{body}\n{end}{tail}")
    return doc


def cmd_dynamic_report(a) -> int:
    folders = [Path(f) for f in a.folders]
    for f in folders:
        for p in report(f):
            print(f"wrote {p}")
    if a.doc:
        print(f"wrote {write_doc(Path(a.doc), folders)}")
    return 0


def add_cli(sub):
    p = sub.add_parser("dynamic-report", help="update cost, frame time and host time per frame of dynamic sweeps")
    p.add_argument("folders", nargs="+", help="sweep output folders (results.csv)")
    p.add_argument("--doc", help="also write the host-against-gpu motion tables into this page, between its "
                                 "dynamic-report markers (docs/dynamic.md)")
    p.set_defaults(fn=cmd_dynamic_report)
    return p
