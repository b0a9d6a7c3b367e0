"""`decalbench paper`: the poster's two experiments as sweeps, their tables, plots, and a
check of its three claims against our own numbers.

(a) decals with deferred shading: deferred-decals vs ray-query (plus clustered and brute
    force where registered and affordable) over decal counts and sizes;
(b) many small lights: ray-query vs brute-force vs clustered vs light-volumes.

Claims (Hansen & Peters, i3D 2021 poster):
  1. the ray-query method is slower overall than deferred decals;
  2. its overhead grows with decal / light size;
  3. it scales well to many small decals and lights.
"""
from __future__ import annotations

import argparse
import json
import time
import tomllib
from pathlib import Path

import numpy as np

from harness import sweep
from harness.scene.loader import resolve_scene_path
from harness.plots import prepare

EXPERIMENTS = ("decals", "lights", "real")
# What each experiment measures: the poster's two, and decals on a real level (the shared zdm2
# map beside the repository, when it is there), checked against the same claims.
KIND = {"decals": "decals", "lights": "lights", "real": "decals"}
TOTAL = "frame/total"
# Baselines the ray-query method is compared with, in order of preference.
BASELINES = {"decals": ("deferred-decals", "clustered", "brute-force"),
             "lights": ("light-volumes", "clustered", "brute-force")}
# The acceleration-structure method: its ray-query flavour (the paper's) where the device has ray
# queries, else its ray-tracing-pipeline flavour (e.g. the H100, which has no ray queries).
AS_FLAVOURS = ("ray-query", "ray-tracing-pipeline")
RQ = AS_FLAVOURS[0]


def _as_series(df, kind, blend_pref=("layered-wboit", "ordered")):
    """(series, mode, flavour name) of the first AS flavour with measurements."""
    for name in AS_FLAVOURS:
        s, mode = _series(df, kind, name, blend_pref) if df is not None else (None, None)
        if s is not None:
            return s, mode, name
    return None, None, RQ


# -- specs ---------------------------------------------------------------------------------------------
def paper_specs(quick: bool = False, resolution: str | None = None, frames: int | None = None,
                rounds: int | None = None) -> tuple[dict[str, sweep.Spec], list[str]]:
    """The experiments' sweeps; technique names not registered here are dropped (and listed), and
    so is the real-level experiment when its scene is not there. A scene path starting with
    ../shared is relative to the repository."""
    import techniques
    path = sweep.SPECS_DIR / ("paper-quick.toml" if quick else "paper.toml")
    data = tomllib.loads(path.read_text())
    specs, missing = {}, []
    for exp in EXPERIMENTS:
        if exp not in data:
            continue
        d = json.loads(json.dumps(data[exp]))
        scene = d["fixed"].get("scene", "floor")
        if scene.startswith("../shared/") and not resolve_scene_path(scene).exists():
            missing.append(f"{exp}: {scene} (not found beside the repository)")
            continue
        kind = KIND[exp]
        key = "decal_technique" if kind == "decals" else "light_technique"
        have = techniques.names(kind)
        wanted = d["axes"][key]
        d["axes"][key] = [t for t in wanted if t in have]
        missing += [f"{kind}/{t}" for t in wanted if t not in have]
        if resolution:
            d["fixed"]["resolution"] = resolution
        # A shorter protocol for a lent machine's time budget (same points, fewer samples).
        if frames is not None:  # 0 reaches the spec's check and its error
            d["protocol"]["frames"] = frames
        if rounds is not None:
            d["protocol"]["rounds"] = rounds
        specs[exp] = sweep.parse_spec(d, f"harness/specs/{path.name}[{exp}]")  # no machine path in run.json
    return specs, missing


# -- the numbers that decide -----------------------------------------------------------------------------
# A technique that dropped more than this share of the true overlaps did less work than the
# others: its time is not compared in the claims check (the tables show it with the share).
LOST_WORK_TOLERANCE = 1e-6


def _ok(df):
    d = df[(df["status"] == "ok") & (df["pass"] == TOTAL)]
    if "lost_work" in d:
        d = d[d["lost_work"] <= LOST_WORK_TOLERANCE]
    return d


def _series(df, kind: str, tech: str, blend_pref=("layered-wboit", "ordered")):
    """Median frame time of one technique by (size, count): (Series, mode used) or (None, None).
    On the deferred shading path where a sweep has several (every technique has that one)."""
    d = _ok(df)
    if "shading" in d and (d["shading"] == "deferred").any():
        d = d[d["shading"] == "deferred"]
    if kind == "decals":
        d = d[(d["decal_technique"] == tech) & (d["decals"] > 0)]
        for b in blend_pref:
            g = d[d["blend"] == b]
            if len(g):
                return g.groupby(["decal_size", "decals"])["median"].median(), b
        return None, None
    d = d[(d["light_technique"] == tech) & (d["lights"] > 0)]
    if not len(d):
        return None, None
    return d.groupby(["light_radius", "lights"])["median"].median(), str(d["falloff"].iloc[0])


def _baseline(df, kind):
    for b in BASELINES[kind]:
        s, mode = _series(df, kind, b, blend_pref=("ordered", "layered-wboit"))
        if s is not None:
            return b, s, mode
    return None, None, None


def _slope(counts, times) -> float:
    x, y = np.log(np.asarray(counts, float)), np.log(np.asarray(times, float))
    if len(x) < 2:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


def _gmean(v) -> float:
    v = np.asarray(v, float)
    return float(np.exp(np.mean(np.log(v))))


def check_claims(tables: dict, registered: dict | None = None) -> list[dict]:
    """tables: {'decals': df, 'lights': df} (results.csv tables; either may be missing).
    registered: {'decals': [...], 'lights': [...]} for 'not measured' reasons.
    Returns one dict per claim: claim, verdict (supported / not supported / not measured), evidence."""
    registered = registered or {}
    tables = {k: prepare(v) for k, v in tables.items() if v is not None and len(v)}
    out = []

    # 1. slower overall than deferred decals
    claim = "the ray-query method is slower overall than deferred decals"
    d = tables.get("decals")
    rq, rq_mode, rqn = _as_series(d, "decals")
    dd, _ = _series(d, "decals", "deferred-decals", ("ordered",)) if d is not None else (None, None)
    if rq is None or dd is None:
        miss = [t for t, s in (("/".join(AS_FLAVOURS), rq), ("deferred-decals", dd)) if s is None]
        out.append({"claim": claim, "verdict": "not measured",
                    "evidence": f"no measurements of {', '.join(miss)} (technique missing or could not run)"})
    else:
        j = (rq / dd).dropna()
        if not len(j):
            out.append({"claim": claim, "verdict": "not measured", "evidence": "no workload measured with both"})
        else:
            g = _gmean(j)
            slower = int((j > 1).sum())
            out.append({"claim": claim, "verdict": "supported" if g > 1 else "not supported",
                        "evidence": f"frame time {rqn} ({rq_mode}) / deferred-decals (ordered): geometric mean "
                                    f"{g:.2f}x over {len(j)} workloads (range {j.min():.2f}-{j.max():.2f}x); "
                                    f"{rqn} slower at {slower}/{len(j)}"})

    # 2. overhead grows with size
    claim = "its overhead grows with decal/light size"
    parts, verdicts = [], []
    for kind in ("decals", "lights"):
        t = tables.get(kind)
        if t is None:
            parts.append(f"{kind}: not measured")
            continue
        rq, _, rqn = _as_series(t, kind)
        bname, base, _ = _baseline(t, kind)
        if rq is None or base is None:
            parts.append(f"{kind}: not measured ({rqn if rq is None else 'no baseline'} missing)")
            continue
        ratio = (rq / base).dropna()
        sizes = sorted(ratio.index.get_level_values(0).unique())
        if len(sizes) < 2:
            parts.append(f"{kind}: not measured (one size only)")
            continue
        small, large = sizes[0], sizes[-1]
        counts = sorted(set(ratio.loc[small].index) & set(ratio.loc[large].index))
        if not counts:
            parts.append(f"{kind}: not measured (no count measured at both sizes)")
            continue
        rs = np.array([ratio.loc[(small, c)] for c in counts])
        rl = np.array([ratio.loc[(large, c)] for c in counts])
        grows = int((rl > rs).sum())
        ok = grows * 2 > len(counts)
        verdicts.append(ok)
        unit = "size" if kind == "decals" else "radius"
        parts.append(f"{kind}: {rqn}/{bname} time ratio {_gmean(rs):.2f}x at {unit} {small:.3g} -> "
                     f"{_gmean(rl):.2f}x at {unit} {large:.3g} (geometric mean over counts; grows at "
                     f"{grows}/{len(counts)} counts)")
    if not verdicts:
        out.append({"claim": claim, "verdict": "not measured", "evidence": "; ".join(parts)})
    else:
        out.append({"claim": claim, "verdict": "supported" if all(verdicts) else "not supported",
                    "evidence": "; ".join(parts)})

    # 3. scales well to many small decals and lights
    claim = "it scales well to many small decals and lights"
    parts, verdicts = [], []
    for kind in ("decals", "lights"):
        t = tables.get(kind)
        if t is None:
            parts.append(f"{kind}: not measured")
            continue
        rq, _, rqn = _as_series(t, kind)
        if rq is None:
            parts.append(f"{kind}: not measured ({rqn} missing)")
            continue
        small = sorted(rq.index.get_level_values(0).unique())[0]
        s = rq.loc[small].sort_index()
        if len(s) < 2:
            parts.append(f"{kind}: not measured (one count only)")
            continue
        slope_all = _slope(s.index, s.values)
        slope_top = _slope(s.index[-2:], s.values[-2:])
        txt = (f"{kind}: {rqn} time ~ count^{slope_top:.2f} over the largest counts "
               f"({s.index[-2]}->{s.index[-1]}; ^{slope_all:.2f} over {s.index[0]}-{s.index[-1]}) at "
               f"{'size' if kind == 'decals' else 'radius'} {small:.3g}")
        ok = slope_top < 1
        bf, _ = _series(t, kind, "brute-force", ("ordered", "layered-wboit"))
        if bf is not None and small in bf.index.get_level_values(0):
            b = bf.loc[small].sort_index()
            common = [c for c in s.index if c in b.index]
            if len(common) >= 2:
                bslope = _slope(common[-2:], b.loc[common[-2:]].values)
                txt += f"; brute-force ^{bslope:.2f} over {common[-2]}->{common[-1]}"
                ok = ok and slope_top <= bslope + 0.05
        verdicts.append(ok)
        parts.append(txt)
    if not verdicts:
        out.append({"claim": claim, "verdict": "not measured", "evidence": "; ".join(parts)})
    else:
        out.append({"claim": claim, "verdict": "supported" if all(verdicts) else "not supported",
                    "evidence": "; ".join(parts) + " (supported: sub-linear, and no steeper than brute force "
                                                   "where measured)"})
    return out


# -- tables ---------------------------------------------------------------------------------------------------
def _cell(r):
    if r is None:
        return "—"
    if r["status"] != "ok":
        s = str(r["status"])
        return "skipped" if s.startswith("skipped") else ("n/a" if s.startswith("unsupported") else s.split(":")[0])
    if not np.isfinite(r["median"]):
        return "—"
    cell = f"{r['median']:.3g} ({r['p5']:.3g}–{r['p95']:.3g})"
    lost = r.get("lost_work", 0.0)
    if lost > LOST_WORK_TOLERANCE:
        cell += f" **lost {100 * lost:.3g}%**"
    return cell


def time_table(df, kind: str) -> str:
    """Markdown: rows = (size, count), columns = technique/mode, cells = median (p5–p95) ms."""
    df = prepare(df)
    if kind == "decals":
        df = df[df["decals"] > 0]
        size, count, cfg = "decal_size", "decals", ["decal_technique", "blend"]
        head = ["decal size", "decals"]
    else:
        df = df[df["lights"] > 0]
        size, count, cfg = "light_radius", "lights", ["light_technique", "falloff"]
        head = ["light radius", "lights"]
    if "shading" in df and df["shading"].nunique() > 1:
        cfg = cfg + ["shading"]
    rows = df[(df["pass"] == TOTAL) | (df["status"] != "ok")]
    configs = list(dict.fromkeys(tuple(x) for x in df[cfg].itertuples(index=False, name=None)))
    # drop configurations that never ran (e.g. unsupported blend) from the columns, note them instead
    def match(frame, c):
        m = frame[cfg[0]] == c[0]
        for k, v in zip(cfg[1:], c[1:]):
            m &= frame[k] == v
        return m
    ran = [c for c in configs if (match(rows, c) & (rows["status"] == "ok")).any()]
    lines = ["| " + " | ".join(head + ["/".join(c) for c in ran]) + " |",
             "|" + "---|" * (len(head) + len(ran))]
    for s in sorted(df[size].unique()):
        for n in sorted(df[count].unique()):
            cells = [f"{s:.3g}", str(int(n))]
            for c in ran:
                m = rows[(rows[size] == s) & (rows[count] == n) & match(rows, c)]
                cells.append(_cell(m.iloc[0]) if len(m) else "—")
            lines.append("| " + " | ".join(cells) + " |")
    never = [c for c in configs if c not in ran]
    text = "\n".join(lines)
    if never:
        reasons = []
        for c in never:
            st = df[match(df, c)]["status"]
            reasons.append(f"{'/'.join(c)}: {st.iloc[0] if len(st) else 'not run'}")
        text += "\n\nNot run: " + "; ".join(dict.fromkeys(reasons)) + "."
    return text


def error_table(df, kind: str) -> str:
    """Markdown: image error (rmse_vs_exact) per configuration at the largest count and smallest size."""
    df = prepare(df)
    d = df[(df["status"] == "ok") & (df["pass"] == TOTAL)]
    if not len(d) or "rmse_vs_exact" not in d:
        return "(no error measurements)"
    count = "decals" if kind == "decals" else "lights"
    size = "decal_size" if kind == "decals" else "light_radius"
    lines = [f"| configuration | {size} | {count} | rmse (same mode) | rmse vs exact | psnr vs exact (dB) |",
             "|---|---|---|---|---|---|"]
    for s in sorted(d[size].unique()):
        g = d[d[size] == s]
        g = g[g[count] == g[count].max()]
        for _, r in g.sort_values("config").iterrows():
            rm = r.get("rmse", float("nan"))
            lines.append(f"| {r['config']} | {s:.3g} | {int(r[count])} | {rm:.3g} | {r['rmse_vs_exact']:.3g} | "
                         f"{r.get('psnr_vs_exact', float('nan')):.1f} |")
    return "\n".join(lines)


def protocol_lines(tables: dict, run_info: dict) -> list[str]:
    """How the numbers were taken: warm-up convergence, set-up time per point, calibration."""
    L = []
    for kind, t in tables.items():
        if t is None or not len(t) or "warmup_rounds" not in t:
            continue
        pts = t[(t["status"] == "ok") & (t["pass"] == TOTAL)]
        if not len(pts):
            continue
        rounds, bad = int(pts["warmup_rounds"].sum()), int(pts["warmup_unconverged"].sum())
        setup = pts.get("build_s", 0) + pts.get("metrics_s", 0)
        tol = run_info.get("protocols", {}).get(kind, {}).get("warmup_tol", 0)
        if tol:
            warm = (f"warm-up until 4 frames agreed within {100 * tol:g} %: {rounds - bad} of {rounds} (point, "
                    f"round) measurements converged (at most {int(pts['warmup_frames_max'].max())} warm-up frames)")
        else:
            warm = f"a fixed warm-up of {int(pts['warmup_frames_max'].max())} frame(s) per (point, round)"
        L.append(f"- {kind}: {warm}; host set-up per point: median {float(np.median(setup)):.2f} s, max "
                 f"{float(np.max(setup)):.2f} s (renderer build + untimed counter/error render).")
    cal = run_info.get("calibration")
    if cal:
        from harness.calibrate import format_calibration
        L.append("- device " + format_calibration(cal).replace("\n", "\n  "))
    return (["Protocol:", ""] + L + [""]) if L else []


def write_report(out: Path, tables: dict, run_info: dict, missing: list[str], plots: dict, quick: bool,
                 registered: dict) -> Path:
    claims = check_claims(tables, registered)
    dev = run_info.get("device", "unknown device")
    drv = run_info.get("driver", "unknown driver")
    res = ", ".join(run_info.get("resolutions", []))
    L = [f"# The poster's experiments reproduced{' (quick)' if quick else ''}", "",
         f"Device **{dev}**, driver {drv}, Vulkan {run_info.get('vulkan', '?')}; resolution {res}; "
         f"commit {run_info.get('commit', 'unknown')}; {run_info.get('date', '')}.", "",
         "GPU time per frame (`frame/total`, ms): median (p5–p95) over all measured frames of every round. "
         "n/a: the technique does not support that mode; skipped: brute force over the work limit. "
         "**lost x%**: the configuration found x% fewer true overlaps than the others on that workload "
         "(e.g. clustered lists past their capacity); it did less work, so the claims check leaves it out.",
         ""]
    if missing:
        L += [f"Not registered in this build (not measured): {', '.join(missing)}.", ""]
    L += protocol_lines(tables, run_info)
    titles = {"decals": "(a) Decals with deferred shading", "lights": "(b) Many lights",
              "real": "(c) Decals on a real level"}
    for n, (exp, title) in enumerate(titles.items(), 1):
        t = tables.get(exp)
        L += [f"## {title}", ""]
        if t is None or not len(t):
            L += ["Not measured.", ""]
            continue
        kind = KIND[exp]
        if exp == "real":
            scene = Path(str(t["scene"].iloc[0])).name
            L += [f"Scene {scene}, placed on what the camera sees at its measured scale (harness/placement.py); "
                  "sizes in the built-in scenes' units.", ""]
        L += [f"Table {n}: frame time (ms) on {dev} ({drv}).", "",
              time_table(t, kind), "", f"Image error at the largest count on {dev}:", "", error_table(t, kind), ""]
        for p in plots.get(exp, []):
            L.append(f"![{p.stem}]({p.relative_to(out).as_posix()})")
        L.append("")
    L += ["## Claims check", "", "| # | claim | verdict | deciding numbers |", "|---|---|---|---|"]
    for i, c in enumerate(claims, 1):
        L.append(f"| {i} | {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
    L.append("")
    if tables.get("real") is not None and len(tables["real"]):
        real = check_claims({"decals": tables["real"]}, registered)
        L += ["Claims on the real level (decals):", "", "| # | claim | verdict | deciding numbers |",
              "|---|---|---|---|"]
        for i, c in enumerate(real[:2], 1):
            L.append(f"| {i} | {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
        L.append("")
    path = out / "table.md"
    path.write_text("\n".join(L))
    (out / "claims.json").write_text(json.dumps(claims, indent=1))
    return path


def run_paper(out, quick: bool = False, resolution: str | None = None, device: str | None = None,
              progress: bool = True, only: tuple[str, ...] = EXPERIMENTS, log=print,
              frames: int | None = None, rounds: int | None = None, report_only: bool = False) -> Path:
    import pandas as pd
    import techniques
    from harness import gpu
    from harness import plots as plotmod
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs, missing = paper_specs(quick, resolution, frames, rounds)
    registered = {k: techniques.names(k) for k in ("decals", "lights")}
    tables, plots, run_info, protocols = {}, {}, {}, {}
    if report_only:  # tables and plots from the folders as they are (e.g. a run copied back)
        for exp in only:
            path = out / exp / "results.csv"
            if not path.exists():
                continue
            tables[exp] = pd.read_csv(path, dtype={"point_id": str})
            plots[exp] = plotmod.make_plots(out / exp)
            info = json.loads((out / exp / "run.json").read_text())
            protocols[exp] = info.get("spec", {}).get("protocol", {})
            run_info = {**info, "protocols": protocols}
        if not tables:
            raise sweep.SweepError(f"{out}: no results.csv under {', '.join(only)}: nothing to report")
        run_info["resolutions"] = sorted({r for t in tables.values() for r in t["resolution"].unique()})
        return write_report(out, tables, run_info, missing, plots, quick, registered)
    with gpu.Context(device=device) as ctx:
        for exp in only:
            if exp not in specs:
                log(f"{exp}: not measured ({'; '.join(m for m in missing if m.startswith(exp + ':'))})")
                continue
            spec = specs[exp]
            path = sweep.run_sweep(spec, out / exp, ctx=ctx, progress=progress, make_plots=False, log=log)
            tables[exp] = pd.read_csv(path, dtype={"point_id": str})
            try:
                plots[exp] = plotmod.make_plots(out / exp)
            except Exception as exc:
                log(f"plots for {exp} failed: {type(exc).__name__}: {exc}")
            info = json.loads((out / exp / "run.json").read_text())
            protocols[exp] = info.get("spec", {}).get("protocol", {})
            run_info = {**info, "protocols": protocols}
    resolutions = sorted({r for t in tables.values() for r in t["resolution"].unique()})
    run_info["resolutions"] = resolutions
    return write_report(out, tables, run_info, missing, plots, quick, registered)


def cmd_paper(a) -> int:
    from harness.run import check_output_path
    check_output_path(a.out, "--out", folder=True)
    t0 = time.perf_counter()
    only = tuple(a.only) if a.only else EXPERIMENTS
    path = run_paper(a.out, quick=a.quick, resolution=a.resolution, device=a.device,
                     progress=not a.no_progress, only=only, frames=a.frames, rounds=a.rounds,
                     report_only=a.report_only)
    print(path.read_text().split("## Claims check", 1)[-1].strip())
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("paper", help="reproduce the poster's two experiments; tables, plots, claims check")
    p.add_argument("--quick", action="store_true", help="small version (320x180, fewer counts) for a CPU device")
    p.add_argument("--out", default="out/paper", help="output folder (resumable: rerun to continue)")
    p.add_argument("--resolution", default=None, help="override the resolution (default 1920x1017; quick 320x180)")
    p.add_argument("--only", nargs="*", choices=EXPERIMENTS, default=None, help="run only these experiments")
    from harness import config
    from harness.cli import add_checked
    add_checked(p, "--frames", config.as_int, config.at_least(1),
                help="override the measured frames per point and round")
    add_checked(p, "--rounds", config.as_int, config.at_least(1), help="override the number of interleaved rounds")
    p.add_argument("--device", default=None, help="substring of the Vulkan device name to use")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--report-only", action="store_true",
                   help="measure nothing: write table.md, claims and plots from the results in --out")
    p.set_defaults(fn=cmd_paper)
    return p
