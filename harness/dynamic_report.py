"""`decalbench dynamic-report DIR...`: what following a moving scene costs, from dynamic sweeps.

For every configuration, count and moving fraction of a sweep's results.csv: the frame
(frame/total), the update (frame/upload plus the passes that rebuild a technique's structure
from the items: build, refit, binning, sort; not the passes that shade, such as light volumes'
proxies or deferred decals' boxes), the host's work per frame (host/update) and its share of
the frame, and the error of the moving frame against brute force on that frame. Writes
dynamic.md beside results.csv and update-vs-moving.png / time-vs-moving.png (the update and the
frame against the moving fraction, one line per configuration, at the largest count).
"""
from __future__ import annotations

from pathlib import Path

from harness import plots

UPDATE_PASSES = ("/build", "/refit", "/binning", "/sort")


def with_update(df, samples):
    """The table with a derived pass, frame/update: per measured frame the sum of the point's
    update passes (samples.csv), then the same statistics as every pass (median, p5, p95, mean)."""
    import pandas as pd
    upd = samples[(samples["pass"] == "frame/upload") | samples["pass"].str.endswith(UPDATE_PASSES)]
    per_frame = upd.groupby(["point_id", "round", "frame"])["ms"].sum().groupby("point_id")
    stats = pd.DataFrame({"median": per_frame.median(), "p5": per_frame.quantile(0.05),
                          "p95": per_frame.quantile(0.95), "mean": per_frame.mean()})
    d = plots.ok_rows(df)
    total = d[d["pass"] == "frame/total"].set_index("point_id")
    rows = total.drop(columns=list(stats.columns)).join(stats, how="left").fillna(
        {k: 0.0 for k in stats.columns}).reset_index()  # no update pass: a static frame of a GPU-side technique
    rows["pass"] = "frame/update"
    return pd.concat([df, rows[[c for c in df.columns if c in rows.columns]]], ignore_index=True)


def table(df) -> str:
    d = plots.ok_rows(df)
    kind = "decals" if (d["decals"] > 0).any() else "lights"
    piv = d.pivot_table(index=["config", kind, "moving", "spawn_per_frame"], columns="pass", values="median",
                        aggfunc="first")
    err = d[d["pass"] == "frame/total"].groupby(["config", kind, "moving", "spawn_per_frame"])["rmse"].first()
    lines = [f"| configuration | {kind} | moving | re-placed / frame | frame ms | update ms | host ms | host / frame | rmse |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (cfg, n, mv, sp), r in piv.iterrows():
        host = r.get("host/update", float("nan"))
        share = host / r["frame/total"] if host == host else float("nan")
        lines.append(f"| {cfg} | {n} | {mv:g} | {sp} | {r['frame/total']:.3f} | {r.get('frame/update', 0.0):.3f} | "
                     + ("—" if host != host else f"{host:.3f}") + " | "
                     + ("—" if share != share else f"{share:.1%}") + f" | {err.get((cfg, n, mv, sp), float('nan')):.2e} |")
    return "\n".join(lines)


def report(folder: Path) -> list[Path]:
    import pandas as pd

    from harness.files import atomic_write
    df = with_update(plots.load(folder), pd.read_csv(folder / "samples.csv", dtype={"point_id": str}))
    d = plots.ok_rows(df)
    kind = "decals" if (d["decals"] > 0).any() else "lights"
    made = []
    text = [f"# {folder.name}: the cost of following a moving scene", "",
            "Medians over every measured frame of every round (`results.csv`); `update` is frame/upload plus the "
            "technique's structure passes (build, refit, binning, sort), `host` the host's "
            "numpy work and ring writes per frame (host/update, not part of frame/total), rmse the moving frame "
            "against brute force on that frame (0 rows: static scenes, no upload).", "", table(df), ""]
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


def cmd_dynamic_report(a) -> int:
    for f in a.folders:
        for p in report(Path(f)):
            print(f"wrote {p}")
    return 0


def add_cli(sub):
    p = sub.add_parser("dynamic-report", help="update cost, frame time and host time per frame of dynamic sweeps")
    p.add_argument("folders", nargs="+", help="sweep output folders (results.csv)")
    p.set_defaults(fn=cmd_dynamic_report)
    return p
