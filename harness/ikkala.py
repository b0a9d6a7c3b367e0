"""`decalbench ikkala`: Ikkala et al., "Hierarchical Bitmask Implicit Grids for Efficient
Point-in-Volume Queries on the GPU" (GRAPP 2024), on Sponza (scenes/sponza.toml): a count sweep
for lights (uniformly in the atrium box, seed 0) and for decals (cast by camera rays onto the
visible surface, (1.5, 1, 0.2) x 0.3 boxes), every technique that runs, and the implicit grid in
the four variants of the paper's Table 2: bits unsorted (order = blend: bit i = item i) or
Morton-sorted (order = morton), each with and without the coarse level (hierarchy = true/false).

Times cannot be compared across devices: the table puts the paper's Table 2 (light culling) beside
ours only to compare ratios, which are dimensionless. The paper gives no such table for decals:
the decal section quotes its decal claims (build time, the TLAS comparison) and nothing else.
"""
from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np

SPEC_QUICK = "ikkala-lavapipe.toml"
SPEC_GPU = "ikkala-gpu.toml"
KINDS = ("lights", "decals")
TOTAL = "frame/total"
SHADE = "frame/shading"
# The implicit grid's variants as (order, hierarchy), in the order of the paper's Table 2 rows.
VARIANTS = (("blend", False), ("blend", True), ("morton", False), ("morton", True))
BASELINE = ("blend", True)  # the like-for-like denominator: unsorted, with hierarchy
# The paper's Table 2: light culling with ray tracing, 65,536 lights, ms, on the paper's own GPU
# (named in the paper; this repository records only these numbers). Build = the sum of its build
# steps (sort, range, bitmask, hierarchy; "N/A" steps count 0).
PAPER_LIGHTS = 65536
PAPER_DEVICE = "the paper's GPU (named in the paper, not here)"
PAPER_ROWS = {("blend", False): {"build": 0.012 + 0.098, "render": 25.2, "total": 25.3},
              ("blend", True): {"build": 0.012 + 0.096 + 0.023, "render": 30.2, "total": 30.3},
              ("morton", False): {"build": 0.071 + 0.010 + 0.097, "render": 28.4, "total": 28.6},
              ("morton", True): {"build": 0.076 + 0.010 + 0.102 + 0.023, "render": 8.9, "total": 9.1}}
# The paper's decal numbers (its abstract): the grid builds in 0.1-0.2 ms with tens of thousands
# of entries, ~2.9x faster than the decal TLAS it is compared with.
PAPER_DECALS = {"build_ms": "0.1–0.2", "tlas_over_grid_build": 2.9}
RENDER_NOTE = (f"Their \"Render\" is the time spent ray tracing the frame: primary visibility, the lookup "
               f"at each hit and its shading, one pass. Ours is the `{SHADE}` pass: the per-pixel lookup "
               "and shading of a rasterized G-buffer; primary visibility is the `frame/gbuffer` raster pass, "
               "in our total and not in our render. Work the same in every row (their ray traversal) "
               "pulls their render ratios toward 1 more than it does ours; our total ratios carry the "
               "G-buffer pass instead. Our Morton order is computed once on the host when the frame is set "
               "up, so our build has no sort step (theirs sorts every frame) and is one pass, "
               "`frame/<kind>/build`, where theirs is the sum of its steps.")


def variant(params) -> tuple[str, bool]:
    """(order, hierarchy) of an implicit-grid row's params column (defaults where absent)."""
    try:
        p = json.loads(params) if isinstance(params, str) and params else {}
    except json.JSONDecodeError:
        p = {}
    return p.get("order", "blend"), bool(p.get("hierarchy", True))


def label(v: tuple[str, bool]) -> str:
    return ("Morton-sorted" if v[0] == "morton" else "unsorted") + (", with hierarchy" if v[1] else ", without hierarchy")


def _pass(df, kind: str, tech: str, n: int, pass_: str, var: tuple[str, bool] | None = None) -> float:
    tcol, pcol = f"{kind[:-1]}_technique", f"{kind[:-1]}_params"
    d = df[(df[tcol] == tech) & (df[kind] == n) & (df["pass"] == pass_) & (df["status"] == "ok")]
    if var is not None:
        d = d[d[pcol].map(variant) == var]
    return float(d["median"].iloc[0]) if len(d) else float("nan")


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.3g}" if np.isfinite(a) and np.isfinite(b) and b > 0 else "—"


def _ms(v: float) -> str:
    return f"{v:.3g}" if np.isfinite(v) else "—"


def count_table(df, kind: str) -> str:
    """Markdown: rows = count, columns = technique (the grid by order, /flat without hierarchy),
    cells = frame/total median ms."""
    tcol, pcol = f"{kind[:-1]}_technique", f"{kind[:-1]}_params"
    ok = df[(df["pass"] == TOTAL) & (df["status"] == "ok")]
    cols = list(dict.fromkeys((t, variant(p) if t == "implicit-grid" else None) for t, p in zip(ok[tcol], ok[pcol])))
    head = [t if v is None else f"{t}/{v[0]}" + ("" if v[1] else "/flat") for t, v in cols]
    lines = [f"| {kind} | " + " | ".join(head) + " |", "|---|" + "---|" * len(cols)]
    for n in sorted(df[kind].unique()):
        cells = [_ms(_pass(df, kind, t, n, TOTAL, v)) for t, v in cols]
        lines.append(f"| {int(n)} | " + " | ".join(cells) + " |")
    skipped = df[(df["pass"] == TOTAL) & (df["status"] != "ok")] if "status" in df else df[:0]
    if len(skipped):
        lines.append("")
        lines += [f"- not run: {r[tcol]} at {int(r[kind])} {kind}: {r['status']}" for _, r in skipped.iterrows()]
    return "\n".join(lines)


def comparison(df, kind: str, device: str) -> str:
    """Our four implicit-grid rows at the largest count, with the paper's Table 2 and its ratios
    beside them (lights), or the paper's decal claims (decals)."""
    n = int(df[kind].max())
    build = f"frame/{kind}/build"
    ours = {v: {"build": _pass(df, kind, "implicit-grid", n, build, v),
                "render": _pass(df, kind, "implicit-grid", n, SHADE, v),
                "total": _pass(df, kind, "implicit-grid", n, TOTAL, v)} for v in VARIANTS}
    lights = kind == "lights"
    cols = ("build", "render", "total")
    if lights:
        L = [f"Paper: {PAPER_LIGHTS} lights on {PAPER_DEVICE}; ours: {n} lights on {device}.", "",
             "| Table 2 row | paper build | paper render | paper total | our build | our render | our total |",
             "|---|---|---|---|---|---|---|"]
        L += [f"| {label(v)} | " + " | ".join(f"{PAPER_ROWS[v][c]:.3g}" for c in cols) + " | "
              + " | ".join(_ms(ours[v][c]) for c in cols) + " |" for v in VARIANTS]
    else:
        L = [f"Ours: {n} decals on {device} (the paper has no per-row table for decals).", "",
             "| implicit grid | our build | our render | our total |", "|---|---|---|---|"]
        L += [f"| {label(v)} | " + " | ".join(_ms(ours[v][c]) for c in cols) + " |" for v in VARIANTS]
    # Each row over the like-for-like row, and the hierarchy's effect on the sorted grid (on the
    # unsorted one it is the inverse of the first ratio).
    pairs = [(v, BASELINE) for v in VARIANTS if v != BASELINE] + [(("morton", True), ("morton", False))]
    L += ["", "Absolute times cannot be compared across devices; ratios can:", ""]
    if lights:
        L += ["| ratio | paper render | our render | paper total | our total |", "|---|---|---|---|---|"]
    else:
        L += ["| ratio | our render | our total |", "|---|---|---|"]
    for a, b in pairs:
        name = f"{label(a)} / {label(b)}" + (" (like for like)" if lights and (a, b) == (("morton", True), BASELINE) else "")
        cells = []
        for c in ("render", "total"):
            if lights:
                cells.append(_ratio(PAPER_ROWS[a][c], PAPER_ROWS[b][c]))
            cells.append(_ratio(ours[a][c], ours[b][c]))
        L.append(f"| {name} | " + " | ".join(cells) + " |")
    if not lights:
        tlas = _pass(df, kind, "ray-query", n, build)
        L += ["", f"The paper's decal numbers: the grid builds in {PAPER_DECALS['build_ms']} ms with tens of "
              f"thousands of entries, ~{PAPER_DECALS['tlas_over_grid_build']}x faster than the decal TLAS. Ours "
              f"at {n} decals: the ray-query TLAS build takes {_ms(tlas)} ms, "
              f"{_ratio(tlas, ours[('morton', True)]['build'])}x the sorted grid's build and "
              f"{_ratio(tlas, ours[BASELINE]['build'])}x the unsorted one's."]
    if "llvmpipe" in device:
        L += ["", f"On {device} (a CPU driver) these ratios say nothing about a GPU."]
    L += ["", *([RENDER_NOTE] if lights else []), f"Build = `{build}`, render = `{SHADE}`, total = `{TOTAL}` (every pass of the "
          "frame), medians."]
    return "\n".join(L)


def write_report(out: Path, quick: bool) -> Path:
    from harness.plots import load
    from harness.plots.figures import plot_breakdown, plot_vs
    parts = [f"# Ikkala et al. 2024 on Sponza ({'quick, lavapipe spec' if quick else 'GPU spec'})", "",
             "Scene: Sponza Atrium by Frank Meinl, Crytek (2010), after the original by Marko Dabrovic (2002); "
             "version corrected by Morgan McGuire (2011), from the Computer Graphics Archive "
             "(https://casual-effects.com/data), licensed under CC BY 3.0 (https://creativecommons.org/licenses/by/3.0/). "
             "Converted to geometry-only glTF (scaled to metres, normals recomputed, UVs and materials removed) by "
             "the decalbench project. The plots here show timings, not images of the scene.", "",
             "Decals take the scene's extents (0.45 x 0.3 x 0.06 m, scenes/sponza.toml), not the rows' `decal_size` "
             "column (the knob's default, unused by a ray-cast recipe); lights take the rows' `light_intensity`.", ""]
    for kind in KINDS:
        f = out / kind / "results.csv"
        if not f.exists():
            parts += [f"## {kind}", "", "(not measured)", ""]
            continue
        df = load(f)
        device = str(df["device"].dropna().iloc[0]) if "device" in df and df["device"].notna().any() else "?"
        res = ", ".join(sorted({str(r) for r in df["resolution"].unique()}))
        n = int(df[kind].max())
        plot_vs(df, kind, path=out / f"{kind}-count.png")
        plot_breakdown(df, at={kind: n}, path=out / f"{kind}-breakdown-{n}.png")
        from harness import table_head
        head = table_head.head_lines(device, table_head.folder_completeness(out / kind))
        parts += [f"## {kind} ({device}, {res})", "", *(line + "\n" for line in head),
                  "frame/total, median ms:", "", count_table(df, kind), "",
                  comparison(df, kind, device), "",
                  f"Plots: `{kind}-count.png` (frame/total against the count), `{kind}-breakdown-{n}.png` "
                  f"(per-pass times at {n} {kind}).", ""]
    path = out / "table.md"
    from harness.files import atomic_write
    atomic_write(path, "\n".join(parts))  # a full disk or a stop leaves the last whole table
    return path


def specs(quick: bool, resolution: str | None = None, frames: int | None = None,
          rounds: int | None = None) -> dict:
    """{kind: Spec} of the lavapipe spec (quick) or the GPU spec, with the run's overrides."""
    from harness import sweep
    from harness.run_overrides import apply_overrides
    spec_path = sweep.SPECS_DIR / (SPEC_QUICK if quick else SPEC_GPU)
    data = tomllib.loads(spec_path.read_text())
    return {kind: sweep.parse_spec(apply_overrides(json.loads(json.dumps(data[kind])), resolution, frames, rounds),
                                   f"harness/specs/{spec_path.name}[{kind}]")  # no machine path in run.json
            for kind in KINDS}


def run(out: Path, quick: bool, resolution: str | None = None, frames: int | None = None,
        rounds: int | None = None, device: str | None = None, log=print) -> Path:
    from harness import gpu, sweep
    todo = specs(quick, resolution, frames, rounds)  # every spec checked before the device opens
    with gpu.Context(device=device) as ctx:  # one context for both sweeps: start-up is the slow part
        for kind, spec in todo.items():
            sweep.run_sweep(spec, out / kind, ctx=ctx, log=log)
    path = write_report(out, quick)
    log(f"wrote {path}")
    return path


def cmd_ikkala(a) -> int:
    from harness.files import check_output_path
    out = Path(a.out)
    check_output_path(out, "--out", folder=True)  # before the sweeps, not after the first of them
    if a.report_only:
        print(f"wrote {write_report(out, a.quick)}")
        return 0
    run(out, a.quick, resolution=a.resolution, frames=a.frames, rounds=a.rounds, device=a.device)
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    from harness import sweep
    from harness.run_overrides import add_run_overrides, describe
    full, quick = sweep.SPECS_DIR / SPEC_GPU, sweep.SPECS_DIR / SPEC_QUICK
    p = subparsers.add_parser("ikkala", help="Ikkala et al. 2024 on Sponza: count sweeps, Table 2 beside ours",
                              description="Ikkala et al. 2024 on Sponza: a light and a decal count sweep, the "
                                          "implicit grid's four Table 2 variants beside the paper's rows. Without "
                                          f"--quick it runs the GPU spec ({describe(full)}), meant for a GPU; "
                                          f"--quick runs the lavapipe spec ({describe(quick)}).")
    p.add_argument("--quick", action="store_true",
                   help=f"the lavapipe spec ({describe(quick)}, coarse counts) instead of the GPU spec "
                        f"({describe(full)})")
    p.add_argument("--out", default="out/ikkala", help="results folder (resumable)")
    add_run_overrides(p, full, quick)
    p.add_argument("--report-only", action="store_true", help="only rewrite table.md and plots from --out")
    p.set_defaults(fn=cmd_ikkala)
    return p
