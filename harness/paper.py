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
import sys
import time
import tomllib
from pathlib import Path

import numpy as np


from harness import claims as claims_mod
from harness import paper_rounds, provenance, sweep, table_head
from harness.claims import LOST_WORK_TOLERANCE, check_claims  # noqa: F401  (check_claims: paper's API)
from harness.constants import SPREAD_MARK, WARMUP_WINDOW
from harness.scene.loader import resolve_scene_path
from harness.run_overrides import apply_overrides
from harness.plots import PLOT_STATS, prepare
from harness.point_stats import attach

EXPERIMENTS = ("decals", "lights", "real")
# What each experiment measures: the poster's two, and decals on a real level (the shared zdm2
# map beside the repository, when it is there), checked against the same claims.
KIND = {"decals": "decals", "lights": "lights", "real": "decals"}
TOTAL = "frame/total"
# A GPU run keeps each experiment as a folder of its device folder (results/gpu/DEVICE/paper-decals,
# scripts/gpu_session.sh); `--report-only --out results/gpu/DEVICE` reads those.
GPU_PREFIX = "paper-"


def experiment_folder(out: Path, exp: str) -> Path:
    """Where an experiment's sweep folder is: OUT/EXPERIMENT, or OUT/paper-EXPERIMENT in a GPU run's
    device folder."""
    own, gpu = Path(out) / exp, Path(out) / f"{GPU_PREFIX}{exp}"
    return gpu if not (own / "results.csv").exists() and (gpu / "results.csv").exists() else own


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
        apply_overrides(d, resolution, frames, rounds)
        specs[exp] = sweep.parse_spec(d, f"harness/specs/{path.name}[{exp}]")  # no machine path in run.json
    return specs, missing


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
    if r["median"] > 0 and r["p95"] / r["median"] > SPREAD_MARK:
        cell += " †"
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


def protocol(tables: dict, rounds: dict, infos: dict, record: dict) -> dict:
    """How the numbers were taken, per experiment (frames, rounds, added rounds, warm-up,
    resolution, seeds, commits) and for the run (working tree, the bootstrap's seed)."""
    exps = {}
    for exp, t in tables.items():
        if t is None or not len(t):
            continue
        info = infos.get(exp, {})
        proto = info.get("spec", {}).get("protocol", {})
        pts = t[(t["status"] == "ok") & (t["pass"] == TOTAL)]
        per = [len(v) for v in rounds.get(exp, {}).values()]
        frames = sorted({len(f) for v in rounds.get(exp, {}).values() for f in v.values()})
        e = {"frames_per_round": proto.get("frames"), "frames_seen": frames, "rounds": proto.get("rounds"),
             "rounds_per_point": [min(per), max(per)] if per else [0, 0],
             "added_rounds": record.get("added_rounds", {}).get(exp, []),
             "warmup_frames": proto.get("warmup"), "warmup_tol": proto.get("warmup_tol", 0),
             "resolution": sorted({str(r) for r in t["resolution"].unique()}),
             "seed": sorted({int(v) for v in t["seed"].dropna().unique()}) if "seed" in t else [],
             "commits": sorted({r.get("commit", "unknown") for r in info.get("runs", [])} or {info.get("commit", "?")})}
        if len(pts) and "warmup_rounds" in pts:
            e["warmup_measurements"] = int(pts["warmup_rounds"].sum())
            e["warmup_unconverged"] = int(pts["warmup_unconverged"].sum())
            e["warmup_frames_max"] = int(pts["warmup_frames_max"].max())
            setup = pts.get("build_s", 0) + pts.get("metrics_s", 0)
            e["setup_s_median"], e["setup_s_max"] = float(np.median(setup)), float(np.max(setup))
        exps[exp] = e
    runs = record.get("runs", [])
    return {"experiments": exps, "bootstrap_seed": claims_mod.SEED, "resampling": claims_mod.RESAMPLING,
            "max_rounds": record.get("max_rounds"), "measured_by": runs}


def protocol_lines(proto: dict, calibration: dict | None = None) -> list[str]:
    L = ["Protocol:", ""]
    for exp, e in proto["experiments"].items():
        lo, hi = e["rounds_per_point"]
        added = sum(len(a["rounds"]) for a in e["added_rounds"])
        rounds = f"{e['rounds']} round(s)" + (f", {added} added for the points of undecided claims (each point "
                                              f"{lo}–{hi} rounds)" if added else "")
        if e.get("warmup_tol"):
            warm = (f"warm-up until {WARMUP_WINDOW} frames agreed within {100 * e['warmup_tol']:g} % (at least "
                    f"{e['warmup_frames']} frame(s)): {e['warmup_measurements'] - e['warmup_unconverged']} of "
                    f"{e['warmup_measurements']} (point, round)s converged")
        else:
            warm = f"a fixed warm-up of {e['warmup_frames']} frame(s) per (point, round), convergence not checked"
        frames = f"{e['frames_per_round']} frames per round" + (
            f" (rounds with {', '.join(map(str, e['frames_seen']))} frames present)" if len(e["frames_seen"]) > 1 else "")
        setup = (f"; host set-up per point median {e['setup_s_median']:.2f} s, max {e['setup_s_max']:.2f} s"
                 if "setup_s_median" in e else "")
        L.append(f"- {exp}: {frames}, {rounds}; {warm}; resolution {', '.join(e['resolution'])}; placement seed "
                 f"{', '.join(map(str, e['seed'])) or '?'}; measured at commit {', '.join(e['commits'])}{setup}.")
    runs = proto["measured_by"]
    if runs:
        dirty = [r for r in runs if r.get("dirty")]
        unknown = [r for r in runs if r.get("dirty") is None]
        if dirty:
            state = f"DIRTY in {len(dirty)} of {len(runs)} run(s): " + ", ".join(dirty[-1].get("changed", [])[:8])
        elif unknown:
            state = f"not known for {len(unknown)} of {len(runs)} run(s) (not run from a git checkout)"
        else:
            state = ("clean (no change to tracked files, no untracked files under "
                     f"{', '.join(provenance.CODE_DIRS)})")
        L.append(f"- working tree of the {len(runs)} measuring run(s) of `decalbench paper`: {state}.")
    else:
        L.append("- working tree: not recorded (a `-dirty` suffix on the commit marks changed tracked files; "
                 "untracked files were not checked).")
    cap = f"; undecided claims get rounds up to {proto['max_rounds']} per point" if proto.get("max_rounds") else ""
    L.append(f"- verdicts: {proto['resampling']}{cap}.")
    if calibration:
        from harness.calibrate import format_calibration
        L.append("- device " + format_calibration(calibration).replace("\n", "\n  "))
    return L + [""]


def claims_lines(claim_list: list[dict], title: str, numbers: tuple[int, ...] = (1, 2, 3)) -> list[str]:
    L = [title, "", "| # | claim | verdict | deciding numbers: estimate [95 % interval] |", "|---|---|---|---|"]
    for i, c in zip(numbers, claim_list):
        L.append(f"| {i} | {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
    L.append("")
    for i, c in zip(numbers, claim_list):
        left = "; ".join(c["left_out"]) or "nothing"
        L.append(f"- Rule {i}: {c['rule']} Left out: {left}.")
    return L + [""]


def write_report(out: Path, tables: dict, run_info: dict, missing: list[str], plots: dict, quick: bool,
                 registered: dict, rounds: dict | None = None, infos: dict | None = None,
                 record: dict | None = None) -> Path:
    """rounds: {experiment: {point_id: {round: frame/total times}}}; infos: {experiment: run.json};
    record: the folder's paper.json."""
    rounds, infos, record = rounds or {}, infos or {}, record or {}
    claims = check_claims(tables, {"decals": rounds.get("decals", {}), "lights": rounds.get("lights", {})},
                          registered)
    proto = protocol(tables, rounds, infos, record)
    dev = run_info.get("device", "unknown device")
    drv = run_info.get("driver", "unknown driver")
    res = ", ".join(run_info.get("resolutions", []))
    L = [f"# The poster's experiments reproduced{' (quick)' if quick else ''}", "",
         f"Device **{dev}**, driver {drv}, Vulkan {run_info.get('vulkan', '?')}; resolution {res}; "
         f"commit {run_info.get('commit', 'unknown')}; {run_info.get('date', '')}.", ""]
    hosts = dict.fromkeys(provenance.machine_lines(r["machine"])[0] for info in infos.values()
                          for r in info.get("runs", []) if r.get("machine"))
    if hosts:  # what measured it beside the device: one line per distinct host set-up
        L += [f"- {h}" for h in hosts] + [""]
    for exp, t in tables.items():  # how much of each experiment the numbers are
        if t is not None and len(t):
            planned = infos.get(exp, {}).get("spec", {}).get("protocol", {}).get("rounds")
            done = table_head.table_completeness(t, rounds.get(exp, {}), planned, experiment_folder(out, exp))
            L += table_head.head_lines("", done, f"- {exp}")
    L += [""] + [line + "\n" for line in table_head.device_notes(dev)]
    L += protocol_lines(proto, run_info.get("calibration"))
    L += ["GPU time per frame (`frame/total`, ms): median (p5–p95) over all measured frames of every round. "
          f"†: p95 more than {SPREAD_MARK:.2f}x the median (frames that disagree). "
          "n/a: the technique does not support that mode; skipped: brute force over the work limit. "
          "**lost x%**: the configuration found x% fewer true overlaps than the others on that workload "
          "(e.g. clustered lists past their capacity); it did less work, so the claims check leaves it out.",
          ""]
    if missing:
        L += [f"Not registered in this build (not measured): {', '.join(missing)}.", ""]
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
    L += claims_lines(claims, "## Claims check")
    doc = {"protocol": proto, "claims": claims}
    if tables.get("real") is not None and len(tables["real"]):
        real = check_claims({"decals": tables["real"]}, {"decals": rounds.get("real", {})}, registered)[:2]
        L += claims_lines(real, "Claims on the real level (decals):", (1, 2))
        doc["real_level_claims"] = real
    path = out / "table.md"
    from harness.files import atomic_write
    atomic_write(path, "\n".join(L))  # a full disk leaves the last whole report, never half of one
    atomic_write(out / "claims.json", json.dumps(doc, indent=1, default=str))
    return path


def read_table(folder: Path):
    """An experiment's results.csv with the stats the claims and figures read (their true overlaps
    decide the work a row lost) from its stats.csv."""
    from harness.files import whole_rows
    path = Path(folder) / "results.csv"
    table, left = whole_rows(path, dtype={"point_id": str})
    if left:  # a damaged table is not reported as if whole
        print(f"warning: {path}: left out {'; '.join(left)}; rerun the experiment to rebuild it from the samples",
              file=sys.stderr)
    return attach(table, folder, PLOT_STATS)


def _claims_now(out: Path, tables: dict, only) -> list:
    """For the sequential rounds: the claims of the folders as they are now, with which experiment
    each kind of each claims table is."""
    from harness.plots import prepare
    fresh = {e: prepare(read_table(out / e)) for e in tables}
    rounds = {e: paper_rounds.load_rounds(out / e) for e in tables}
    res = []
    main = {k: fresh[k] for k in ("decals", "lights") if k in fresh}
    if main:
        res.append((check_claims(main, {k: rounds[k] for k in main}), {k: k for k in main}))
    if "real" in fresh:
        res.append((check_claims({"decals": fresh["real"]}, {"decals": rounds["real"]})[:2], {"decals": "real"}))
    return res


def run_paper(out, quick: bool = False, resolution: str | None = None, device: str | None = None,
              progress: bool = True, only: tuple[str, ...] = EXPERIMENTS, log=print,
              frames: int | None = None, rounds: int | None = None, report_only: bool = False,
              max_rounds: int = paper_rounds.MAX_ROUNDS) -> Path:
    """Measure (or resume) the experiments, add rounds where a claim is undecided (up to max_rounds
    per point; 0 adds none), then write table.md and claims.json. A finished folder is measured no
    further: its report is written again from its samples (report_only: without opening a device)."""
    import techniques
    from harness import gpu
    from harness import plots as plotmod
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs, missing = paper_specs(quick, resolution, frames, rounds)
    registered = {k: techniques.names(k) for k in ("decals", "lights")}
    tables, plots, infos, failed = {}, {}, {}, {}
    if not report_only:
        record = paper_rounds.note_run(out, {"quick": quick, "resolution": resolution, "frames": frames,
                                             "rounds": rounds, "only": list(only), "max_rounds": max_rounds})
        with gpu.Context(device=device) as ctx:
            ran = {}
            for exp in only:
                if exp not in specs:
                    log(f"{exp}: not measured ({'; '.join(m for m in missing if m.startswith(exp + ':'))})")
                    continue
                sweep.run_sweep(specs[exp], out / exp, ctx=ctx, progress=progress, make_plots=False, log=log)
                ran[exp] = specs[exp]
            if max_rounds and ran:
                record["max_rounds"] = max(record.get("max_rounds") or 0, max_rounds)
                paper_rounds.write_record(out, {**paper_rounds.read_record(out), "max_rounds": record["max_rounds"]})
                paper_rounds.settle(ctx, ran, out, lambda: _claims_now(out, ran, only), cap=max_rounds, log=log)
    for exp in only:
        folder = experiment_folder(out, exp)
        if not (folder / "results.csv").exists():
            continue
        tables[exp] = read_table(folder)
        try:
            plots[exp] = plotmod.make_plots(folder)
        except Exception as exc:
            failed[exp] = plotmod.failure(exc)
            log(f"plots for {exp} failed: {failed[exp]}")
        infos[exp] = json.loads((folder / "run.json").read_text())
    if not tables:
        raise sweep.SweepError(f"{out}: no results.csv under {', '.join(only)}: nothing to report")
    run_info = {**infos[list(infos)[-1]]}
    run_info["resolutions"] = sorted({r for t in tables.values() for r in t["resolution"].unique()})
    rounds_by_exp = {e: paper_rounds.load_rounds(experiment_folder(out, e)) for e in tables}
    path = write_report(out, tables, run_info, missing, plots, quick, registered, rounds_by_exp, infos,
                        paper_rounds.read_record(out))
    if failed and not any(plots.values()):  # a report without one of its figures is not a success
        first = next(iter(failed))
        raise plotmod.PlotError(f"no figure could be written ({first}: {failed[first]}); {path} and claims.json "
                                "are written without them")
    return path


def cmd_paper(a) -> int:
    from harness.files import check_output_path
    check_output_path(a.out, "--out", folder=True)
    t0 = time.perf_counter()
    only = tuple(a.only) if a.only else EXPERIMENTS
    path = run_paper(a.out, quick=a.quick, resolution=a.resolution, device=a.device,
                     progress=not a.no_progress, only=only, frames=a.frames, rounds=a.rounds,
                     report_only=a.report_only, max_rounds=a.max_rounds)
    print(path.read_text().split("## Claims check", 1)[-1].strip())
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("paper", help="reproduce the poster's two experiments; tables, plots, claims check")
    from harness.run_overrides import describe
    p.add_argument("--quick", action="store_true",
                   help=f"the small version for a CPU device ({describe(sweep.SPECS_DIR / 'paper-quick.toml')}, "
                        f"fewer counts) instead of the poster's ({describe(sweep.SPECS_DIR / 'paper.toml')})")
    p.add_argument("--out", default="out/paper", help="output folder (resumable: rerun to continue)")
    p.add_argument("--only", nargs="*", choices=EXPERIMENTS, default=None, help="run only these experiments")
    from harness import config
    from harness.run_overrides import add_run_overrides
    from harness.scene_args import add_checked
    add_run_overrides(p, sweep.SPECS_DIR / "paper.toml", sweep.SPECS_DIR / "paper-quick.toml")
    add_checked(p, "--max-rounds", config.as_int, config.at_least(0), default=paper_rounds.MAX_ROUNDS,
                help="rounds per point up to which the points of an undecided claim are measured again "
                     f"(default {paper_rounds.MAX_ROUNDS}; 0: none)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--report-only", action="store_true",
                   help="measure nothing: write table.md, claims and plots from the results in --out")
    p.set_defaults(fn=cmd_paper)
    return p
