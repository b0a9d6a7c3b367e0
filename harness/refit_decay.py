"""`decalbench refit-decay`: how a refit acceleration structure ages as its items move.

A refit keeps the tree of the last full build and only moves its boxes, so once items have
travelled, nodes overlap more and traversal visits more of them: the shading pass (where the
zero-length ray queries run) slows down, while the refit itself stays cheaper than a rebuild.
This runs one moving scene for `frames` frames with ray-query's `update = refit` and each
`rebuild_every` K (0: refit only) next to `update = rebuild`, and writes per frame: the
structure pass (build or refit), the shading pass and the whole frame (GPU ms, counters off), and
every `count_every` frames the candidates per true overlap (counters on, on that frame alone).

Candidates per true overlap cannot decay: a zero-length query reports exactly the boxes that
contain the point, whatever the tree (the counts are the same as a rebuild's; tests/test_dynamic.py
checks it). What decays is the work to find them, so the plot is of time.

Output: decay.csv (tidy: frame, update, rebuild_every, pass, ms), counts.csv, run.json, decay.png
and decay.pdf; --report-only draws the figure again from the first three.
"""
from __future__ import annotations

import json
from pathlib import Path


def run(ctx, scene, kind: str, frames: int, rebuild_every: list[int], count_every: int, params: dict,
        log=print) -> tuple[list[dict], list[dict]]:
    from harness.measure import renderer
    variants = [("rebuild", 0)] + [("refit", k) for k in rebuild_every]
    rows, counts = [], []
    for update, k in variants:
        p = dict(params, update=update, rebuild_every=k)
        cfg = dict(decals="ray-query" if kind == "decals" else "none",
                   lights="ray-query" if kind == "lights" else "none", blend="layered-wboit")
        cfg[f"{kind[:-1]}_params"] = p
        label = update if update == "rebuild" else f"refit, rebuild every {k}" if k else "refit only"
        log(f"  {label}: {frames} frames")
        with renderer(ctx, scene, **cfg, counters=False) as r:
            for f, t in enumerate(r.render(frames), start=1):
                struct = t.get(f"frame/{kind}/refit", 0.0) + t.get(f"frame/{kind}/build", 0.0)
                for name, ms in (("structure", struct), ("shading", t["frame/shading"]),
                                 ("total", t["frame/total"]), ("host", t.get("host/update", 0.0))):
                    rows.append({"frame": f, "update": label, "rebuild_every": k, "pass": name, "ms": ms})
        with renderer(ctx, scene, **cfg, counters=True) as r:
            for f in range(count_every, frames + 1, count_every):
                r.seek(f)
                r.render(1)
                c = r.counter_totals()
                cand, over = c[f"{kind[:-1]}_candidates"], c[f"{kind[:-1]}_overlaps"]
                counts.append({"frame": f, "update": label, "candidates": cand, "overlaps": over,
                               "candidates_per_overlap": cand / over if over else float("nan")})
    return rows, counts


def title_and_caption(info: dict, counts: "pd.DataFrame", window: int) -> tuple[str, str]:
    """The figure's one-line title and its caption (how to read it, then the run's settings),
    from run.json's record of the run, so a redraw from the folder says what the run said."""
    from harness.plots import layout
    from harness.plots.table import facet_text
    spec, kind = info.get("spec", {}), info["kind"]
    items = (kind, "decal_size") if kind == "decals" else (kind,)
    title = f"Ray-query {kind}: refit against rebuild over {info['frames']} frames of motion"
    every = int(counts["frame"].min()) if len(counts) else 0  # the first counted frame is --count-every
    how = (f"Lines: GPU time per frame (counters off), rolling median of {window} frames; right: candidates per "
           f"true overlap from exact counters on one frame every {every}, the same for every tree.")
    settings = [f"scene {facet_text('scene', spec['scene'])}" if spec.get("scene") else "",
                f"{spec['width']}x{spec['height']}" if spec.get("width") else "",
                *(facet_text(k, spec[k]) for k in items if spec.get(k)),
                *(facet_text(k, spec[k]) for k in ("moving", "travel", "spawn_per_frame") if k in spec),
                " ".join(f"{k}={v}" for k, v in info.get("params", {}).items()), str(info.get("device", ""))]
    return title, layout.make_caption(how, " · ".join(s for s in settings if s))


def plot(rows, counts, path: Path, info: dict, window: int = 25):
    """The shading and structure passes per frame (rolling medians) and the candidates per true
    overlap, a line per update variant; the suite's figure conventions (harness.plots.layout):
    one-line title, one legend under the panels, the run's settings in a caption and in the
    PNG/PDF metadata. Returns the figure (closed once written when `path` is given)."""
    import pandas as pd
    from matplotlib.lines import Line2D

    from harness.plots import layout, style
    df, c = pd.DataFrame(rows), pd.DataFrame(counts)
    colours = {label: f"C{i}" for i, label in enumerate(df["update"].unique())}  # run order: rebuild first
    title, caption = title_and_caption(info, c, window)
    with style.paper_rc():
        fig, axes = layout.grid(3, sharex=True, sharey=False)
        for ax, name, what in zip(axes[:2], ("shading", "structure"), ("shading pass (the ray queries)",
                                                                       "structure pass (build or refit)")):
            for label, d in df[df["pass"] == name].groupby("update", sort=False):
                d = d.sort_values("frame")
                ax.plot(d["frame"], d["ms"].rolling(window, min_periods=1, center=True).median(),
                        color=colours[label], label=label)
            ax.set_ylabel(f"GPU time, rolling median of {window} (ms)")
            ax.set_title(what)
            ax.set_ylim(bottom=0)
        for label, d in c.groupby("update", sort=False):
            axes[2].plot(d["frame"], d["candidates_per_overlap"], marker="o", ms=2.5, color=colours[label],
                         label=label)
        axes[2].set_ylabel("candidates per true overlap (ratio)")
        axes[2].set_title("candidates per true overlap")
        # The ratio spans a few thousandths (the same boxes every frame): plain labels of three
        # digits would repeat (1.61, 1.61), so that axis keeps matplotlib's digits, without an offset.
        axes[2].ticklabel_format(axis="y", useOffset=False)
        for ax in axes[:2]:
            style.set_plain_ticks(ax, "y", False)
        for ax in axes:
            ax.set_xlabel("frame (index)")
            ax.grid(True, which="major")
        handles = [Line2D([], [], color=colour, label=label) for label, colour in colours.items()]
        layout.finish(fig, title, caption, handles)
        if path:
            layout.save(fig, path)
    return fig


def summary(rows, counts, frames: int) -> list[str]:
    """The first frames against the last fifth, per variant and pass, and the counted ratios."""
    import pandas as pd
    df = pd.DataFrame(rows)
    late = df[df["frame"] > frames * 0.8].groupby(["update", "pass"], sort=False)["ms"].median().unstack()
    early = df[df["frame"] <= max(10, frames // 20)].groupby(["update", "pass"], sort=False)["ms"].median().unstack()
    lines = ["median GPU ms, first frames -> last fifth:"]
    for label in late.index:
        lines.append(f"  {label:28s} " + "   ".join(f"{p} {early.loc[label, p]:.3f} -> {late.loc[label, p]:.3f}"
                                                      for p in ("shading", "structure", "total")))
    cp = pd.DataFrame(counts).groupby("update", sort=False)["candidates_per_overlap"]
    lines.append("candidates per true overlap (min .. max over the counted frames): "
                 + "; ".join(f"{k} {v.min():.4f}..{v.max():.4f}" for k, v in cp))
    return lines


def report(out: Path, rows, counts, info: dict) -> Path:
    """decay.png (+ .pdf) and the summary on stdout, from the run's rows, counts and record."""
    path = out / "decay.png"
    plot(rows, counts, path, info)
    print("\n".join(summary(rows, counts, info["frames"])))
    return path


def report_only(out: Path) -> int:
    """The figure and summary again from a run's folder (decay.csv, counts.csv, run.json), with
    no device: a figure drawn by older code is redrawn from the data it shows."""
    import pandas as pd
    missing = [n for n in ("decay.csv", "counts.csv", "run.json") if not (out / n).is_file()]
    if missing:
        raise ValueError(f"--out {out}: no {', '.join(missing)}: not a refit-decay folder (run it first)")
    rows = pd.read_csv(out / "decay.csv").to_dict("records")
    counts = pd.read_csv(out / "counts.csv").to_dict("records")
    path = report(out, rows, counts, json.loads((out / "run.json").read_text()))
    print(f"wrote {path} (+ {path.with_suffix('.pdf').name})")
    return 0


def cmd_refit_decay(a) -> int:
    import pandas as pd

    from harness import gpu
    from harness.scene_args import scene_spec
    from harness.files import check_output_path
    from harness.config import parse_params
    out = check_output_path(a.out, "--out", folder=True)
    if a.report_only:
        return report_only(Path(out))
    try:
        ks = [int(v) for v in a.rebuild_every.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--rebuild-every {a.rebuild_every!r}: expected a comma list of whole frame counts, "
                         "e.g. 0,100") from None
    if any(k < 0 for k in ks):
        raise ValueError(f"--rebuild-every {a.rebuild_every}: frame counts must be >= 0")
    if not 1 <= a.count_every <= a.motion_frames:
        raise ValueError(f"--count-every {a.count_every}: must be in 1..{a.motion_frames} (--frames), "
                         "else no frame is counted")
    given = parse_params(a.param)
    other = [f"{k}.{t}" for k, t in given if (k, t) != (a.kind, "ray-query")]
    if other:  # only ray-query of --kind runs here: a parameter for anything else would be ignored
        raise ValueError(f"--param {', '.join(other)}: refit-decay runs {a.kind}.ray-query only")
    params = given.get((a.kind, "ray-query"), {})
    spec = scene_spec(a)
    if not (spec.moving or spec.spawn_per_frame):
        raise ValueError("refit-decay needs a moving scene: give --moving FRACTION and/or --spawn-per-frame N")
    if not (spec.decals if a.kind == "decals" else spec.lights) and not spec.scene.endswith((".gltf", ".glb", ".toml")):
        raise ValueError(f"refit-decay --kind {a.kind}: the scene has no {a.kind}: give --{a.kind} N")
    with gpu.Context(device=a.device) as ctx:
        from harness.workload import build_scene
        from techniques import get
        reason = get(a.kind, "ray-query").supports({}, ctx.info)
        if reason:
            raise gpu.UnsupportedError(reason)
        scene = build_scene(spec, ctx)
        items = scene.decals if a.kind == "decals" else scene.lights
        if not len(items):
            raise ValueError(f"refit-decay --kind {a.kind}: the scene has no {a.kind}: give --{a.kind} N")
        print(f"{ctx.info.name}: {scene.name} {spec.width}x{spec.height}, {len(scene.decals)} decals, "
              f"{len(scene.lights)} lights; {scene.motion.describe()}")
        rows, counts = run(ctx, scene, a.kind, a.motion_frames, ks, a.count_every, params)
        device = ctx.info.name
    out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(out / "decay.csv", index=False)
    pd.DataFrame(counts).to_csv(out / "counts.csv", index=False)
    info = {"device": device, "kind": a.kind, "frames": a.motion_frames, "rebuild_every": ks, "params": params,
            "spec": vars(spec)}
    (out / "run.json").write_text(json.dumps(info, indent=1, default=str) + "\n")
    path = report(out, rows, counts, json.loads(json.dumps(info, default=str)))  # as a redraw reads it back
    print(f"wrote {out / 'decay.csv'}, {out / 'counts.csv'}, {path} (+ {path.with_suffix('.pdf').name})")
    return 0


def add_cli(sub):
    from harness.scene_args import add_scene_args
    p = sub.add_parser("refit-decay", help="a refit acceleration structure over many frames of motion, "
                                           "against rebuilds (every K frames or every frame)")
    add_scene_args(p, frames="motion_frames")
    p.add_argument("--kind", choices=("decals", "lights"), default="decals",
                   help="the kind whose ray-query structure is refit (the other kind: none; default %(default)s)")
    p.add_argument("--rebuild-every", default="0,100",
                   help="comma list of K for refit with a full rebuild every K frames (0: refit only)")
    p.add_argument("--count-every", type=int, default=100, help="count candidates every N frames")
    p.add_argument("--out", default="out/refit-decay", help="output folder (default %(default)s)")
    p.add_argument("--report-only", action="store_true",
                   help="measure nothing: redraw decay.png (+ .pdf) and the summary from decay.csv, counts.csv "
                        "and run.json in --out")
    p.set_defaults(fn=cmd_refit_decay)
    return p
