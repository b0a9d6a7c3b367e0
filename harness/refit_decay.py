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

Output: decay.csv (tidy: frame, update, rebuild_every, pass, ms), counts.csv, decay.png.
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


def plot(rows: list[dict], counts: list[dict], path: Path, title: str, window: int = 25):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd
    df = pd.DataFrame(rows)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), dpi=110)
    for ax, name, what in zip(axes[:2], ("shading", "structure"), ("shading pass (the ray queries)",
                                                                   "structure pass (build or refit)")):
        for i, (label, d) in enumerate(df[df["pass"] == name].groupby("update", sort=False)):
            ms = d.sort_values("frame")["ms"].rolling(window, min_periods=1, center=True).median()
            ax.plot(d.sort_values("frame")["frame"], ms, label=label, color=f"C{i}")
        ax.set_xlabel("frame")
        ax.set_ylabel(f"GPU ms, rolling median of {window}")
        ax.set_title(what, fontsize=9)
        ax.set_ylim(bottom=0)
    axes[0].legend(fontsize=7)
    c = pd.DataFrame(counts)
    for i, (label, d) in enumerate(c.groupby("update", sort=False)):
        axes[2].plot(d["frame"], d["candidates_per_overlap"], marker="o", ms=3, label=label, color=f"C{i}")
    axes[2].set_xlabel("frame")
    axes[2].set_ylabel("candidates per true overlap")
    axes[2].set_title("candidates per true overlap (tree-independent)", fontsize=9)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    from harness.files import save_figure
    try:
        save_figure(fig, path)
    finally:
        plt.close(fig)


def cmd_refit_decay(a) -> int:
    import pandas as pd

    from harness import gpu
    from harness.scene_args import scene_spec
    from harness.files import check_output_path
    from harness.config import parse_params
    out = check_output_path(a.out, "--out", folder=True)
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
    (out / "run.json").write_text(json.dumps({"device": device, "kind": a.kind, "frames": a.motion_frames,
                                              "rebuild_every": ks, "params": params,
                                              "spec": vars(spec)}, indent=1, default=str) + "\n")
    title = (f"{a.kind}/ray-query on {device}: {spec.scene} {spec.width}x{spec.height}, "
             f"{spec.decals or spec.lights} {a.kind}, moving {spec.moving:g}, travel {spec.travel:g}, "
             f"{spec.spawn_per_frame} re-placed a frame")
    plot(rows, counts, out / "decay.png", title)
    df = pd.DataFrame(rows)
    n = a.motion_frames
    late = df[df["frame"] > n * 0.8].groupby(["update", "pass"], sort=False)["ms"].median().unstack()
    early = df[df["frame"] <= max(10, n // 20)].groupby(["update", "pass"], sort=False)["ms"].median().unstack()
    print("median GPU ms, first frames -> last fifth:")
    for label in late.index:
        print(f"  {label:28s} shading {early.loc[label, 'shading']:.3f} -> {late.loc[label, 'shading']:.3f}   "
              f"structure {early.loc[label, 'structure']:.3f} -> {late.loc[label, 'structure']:.3f}   "
              f"total {early.loc[label, 'total']:.3f} -> {late.loc[label, 'total']:.3f}")
    cp = pd.DataFrame(counts).groupby("update", sort=False)["candidates_per_overlap"]
    print("candidates per true overlap (min .. max over the counted frames): "
          + "; ".join(f"{k} {v.min():.4f}..{v.max():.4f}" for k, v in cp))
    print(f"wrote {out / 'decay.csv'}, {out / 'counts.csv'}, {out / 'decay.png'}")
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
    p.set_defaults(fn=cmd_refit_decay)
    return p
