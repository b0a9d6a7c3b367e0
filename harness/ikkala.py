"""`decalbench ikkala`: Ikkala et al., "Hierarchical Bitmask Implicit Grids for Efficient
Point-in-Volume Queries on the GPU" (GRAPP 2024), on Sponza (scenes/sponza.toml): a count sweep
for lights (uniformly in the atrium box, seed 0) and for decals (cast by camera rays onto the
visible surface, (1.5, 1, 0.2) x 0.3 boxes), every technique that runs, the implicit grid with
its bits unsorted (order = blend: bit i = item i) and Morton-sorted (order = morton).

The grid here always has its coarse level (a bit per non-zero 32-item word, techniques/
implicit_grid.py): there is no switch to turn it off, so the paper's "without hierarchy" rows
have no counterpart; the comparison is sorted vs unsorted, both with the coarse level.

Times cannot be compared across devices: the table puts the paper's Table 2 beside ours only to
compare ratios that are dimensionless (sorted / unsorted render and total; grid build / ray-query
TLAS build, both the `frame/<kind>/build` pass of their technique, GPU timestamps around it).
Our grid builds in one pass; the paper reports four build stages, which it sums here.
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
# The paper's Table 2, 65,536 lights, ms (on the paper's own GPU: see the paper; this repository
# records only these numbers). Build stages summed: 0.076 + 0.010 + 0.102 + 0.023.
PAPER = {"device": "the paper's GPU (named in the paper, not here)", "items": 65536,
         "sorted_hier": {"build": 0.076 + 0.010 + 0.102 + 0.023, "render": 8.9, "total": 9.1},
         "unsorted_flat": {"render": 25.2, "total": 25.3},
         "tlas_over_grid_build": 2.9}  # "the grid builds ~2.9x faster than the decal TLAS"
TOTAL = "frame/total"


def _order(params) -> str:
    try:
        return json.loads(params).get("order", "blend") if isinstance(params, str) and params else "blend"
    except json.JSONDecodeError:
        return "blend"


def _pass(df, kind: str, tech: str, n: int, pass_: str, order: str | None = None) -> float:
    tcol, pcol = f"{kind[:-1]}_technique", f"{kind[:-1]}_params"
    d = df[(df[tcol] == tech) & (df[kind] == n) & (df["pass"] == pass_) & (df["status"] == "ok")]
    if order is not None:
        d = d[d[pcol].map(_order) == order]
    return float(d["median"].iloc[0]) if len(d) else float("nan")


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.3g}" if np.isfinite(a) and np.isfinite(b) and b > 0 else "—"


def _ms(v: float) -> str:
    return f"{v:.3g}" if np.isfinite(v) else "—"


def count_table(df, kind: str) -> str:
    """Markdown: rows = count, columns = technique (grid by order), cells = frame/total median ms."""
    tcol, pcol = f"{kind[:-1]}_technique", f"{kind[:-1]}_params"
    ok = df[(df["pass"] == TOTAL) & (df["status"] == "ok")]
    cols = list(dict.fromkeys((t, _order(p) if t == "implicit-grid" else None)
                              for t, p in zip(ok[tcol], ok[pcol])))
    head = ["/".join(x for x in c if x) for c in cols]
    lines = [f"| {kind} | " + " | ".join(head) + " |", "|---|" + "---|" * len(cols)]
    for n in sorted(df[kind].unique()):
        cells = [_ms(_pass(df, kind, t, n, TOTAL, o)) for t, o in cols]
        lines.append(f"| {int(n)} | " + " | ".join(cells) + " |")
    skipped = df[(df["pass"] == TOTAL) & (df["status"] != "ok")] if "status" in df else df[:0]
    if len(skipped):
        lines.append("")
        lines += [f"- not run: {r[tcol]} at {int(r[kind])} {kind}: {r['status']}" for _, r in skipped.iterrows()]
    return "\n".join(lines)


def comparison(df, kind: str, device: str) -> str:
    """The paper's Table 2 beside ours at the largest count, and the ratios both give."""
    n = int(df[kind].max())
    b = f"frame/{kind}/build"
    shade = "frame/shading"
    s_tot, u_tot = _pass(df, kind, "implicit-grid", n, TOTAL, "morton"), _pass(df, kind, "implicit-grid", n, TOTAL, "blend")
    s_sh, u_sh = _pass(df, kind, "implicit-grid", n, shade, "morton"), _pass(df, kind, "implicit-grid", n, shade, "blend")
    s_b, u_b = _pass(df, kind, "implicit-grid", n, b, "morton"), _pass(df, kind, "implicit-grid", n, b, "blend")
    tlas = _pass(df, kind, "ray-query", n, b)
    p = PAPER
    L = [f"| row | device | {kind} | build (ms) | render (ms) | total (ms) |", "|---|---|---|---|---|---|",
         f"| paper: sorted, with hierarchy | {p['device']} | {p['items']} lights | {p['sorted_hier']['build']:.3g} "
         f"| {p['sorted_hier']['render']} | {p['sorted_hier']['total']} |",
         f"| paper: unsorted, without hierarchy | {p['device']} | {p['items']} lights | — | {p['unsorted_flat']['render']} "
         f"| {p['unsorted_flat']['total']} |",
         f"| ours: Morton-sorted, with coarse level | {device} | {n} | {_ms(s_b)} | {_ms(s_sh)} | {_ms(s_tot)} |",
         f"| ours: unsorted, with coarse level | {device} | {n} | {_ms(u_b)} | {_ms(u_sh)} | {_ms(u_tot)} |",
         f"| ours: ray-query TLAS | {device} | {n} | {_ms(tlas)} | — | {_ms(_pass(df, kind, 'ray-query', n, TOTAL))} |",
         "",
         "Absolute times cannot be compared across devices; the ratios can be set side by side:",
         "",
         "| ratio | paper | ours |", "|---|---|---|",
         f"| sorted / unsorted, render | {p['sorted_hier']['render'] / p['unsorted_flat']['render']:.3g} "
         f"(with / without hierarchy too) | {_ratio(s_sh, u_sh)} (both with the coarse level) |",
         f"| sorted / unsorted, total | {p['sorted_hier']['total'] / p['unsorted_flat']['total']:.3g} | "
         f"{_ratio(s_tot, u_tot)} |",
         f"| TLAS build / grid build | ~{p['tlas_over_grid_build']} (decal TLAS, tens of thousands) | "
         f"{_ratio(tlas, s_b)} (sorted grid), {_ratio(tlas, u_b)} (unsorted) |",
         "",
         *([f"On {device} (a CPU driver) the ratios say nothing about a GPU: here the TLAS build pass takes "
            f"{_ms(tlas)} ms against the grid's {_ms(s_b)} ms.", ""] if "llvmpipe" in device else []),
         f"Render = our `{shade}` pass (the per-pixel lookup and shading; the G-buffer pass is apart), build = "
         f"`{b}`, total = `{TOTAL}` (every pass of the frame, G-buffer included), medians."]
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
             "The implicit grid has no switch for its coarse level (always on): the paper's \"without hierarchy\" "
             "rows have no counterpart here.", "",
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


def run(out: Path, quick: bool, log=print) -> Path:
    from harness import sweep
    spec_path = sweep.SPECS_DIR / (SPEC_QUICK if quick else SPEC_GPU)
    data = tomllib.loads(spec_path.read_text())
    for kind in KINDS:
        spec = sweep.parse_spec(json.loads(json.dumps(data[kind])), f"harness/specs/{spec_path.name}[{kind}]")
        sweep.run_sweep(spec, out / kind)
    path = write_report(out, quick)
    log(f"wrote {path}")
    return path


def cmd_ikkala(a) -> int:
    out = Path(a.out)
    if a.report_only:
        print(f"wrote {write_report(out, a.quick)}")
        return 0
    run(out, a.quick)
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("ikkala", help="Ikkala et al. 2024 on Sponza: count sweeps, Table 2 beside ours")
    p.add_argument("--quick", action="store_true", help="the lavapipe spec (coarse counts, 320x180)")
    p.add_argument("--out", default="out/ikkala", help="results folder (resumable)")
    p.add_argument("--report-only", action="store_true", help="only rewrite table.md and plots from --out")
    p.set_defaults(fn=cmd_ikkala)
    return p
