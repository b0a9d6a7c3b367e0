"""`decalbench regress`: the CI performance regression gate (issue 8).

Runs a fixed small matrix (every registered technique that can run here, decals and lights, a
few counts) on the current device in ONE Vulkan context, in interleaved rounds, and compares it
with the stored baseline of this device (results/baselines/<device-slug>.json):

  (a) work counters (candidates, true overlaps, false positives, fragment / compute invocations
      from pipeline statistics, technique overflow counters) must match EXACTLY: they are
      deterministic (measured: identical over repeated runs and processes, docs/regress.md);
  (b) time RATIOS: each point's GPU frame time divided by a yardstick measured in the same run,
      right before it in every round (a fixed ALU compute kernel that no project code touches):
      the fastest frame over all rounds / the fastest yardstick run (CPU interference only adds
      time; medians are reported too, not gated). A ratio may grow by at most TIME_TOLERANCE.
      On lavapipe the gate's context runs single-threaded (see _context); measured noise and
      the choice of tolerance: docs/regress.md;
  (c) image error against the brute-force reference (rmse, max_abs, rmse_vs_exact) must not
      grow by more than ERROR_EPS.

Prints a table (metric, baseline, now, change, verdict); exits 1 on a regression, naming the
metric(s). `--update` (re)writes the baseline and prints what changed. A device without a
baseline is not an error: the gate says so, prints the hint and exits 0. Also writes
pytest-benchmark-compatible JSON (`--json-out`) that `pytest-benchmark compare` reads.

The frame time is the whole frame (frame/total): on lavapipe the per-pass timestamps book work
to the wrong pass from frame to frame (measured: a brute-force shading pass of 12 ms was split
6 + 7 ms between the G-buffer and shading timestamps in 2 of 8 frames), while the frame total is
stable. Per-pass medians are reported (not gated) in the benchmark JSON's extra_info.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import platform
import re
import sys
import time
from dataclasses import astuple
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BASELINE_DIR = ROOT / "results" / "baselines"
SCHEMA = 1

# A ratio may grow by this factor before the gate fails (docs/regress.md: measured spread of the
# ratios over repeated runs on the 2-core lavapipe machine, and why this catches 1.5x).
TIME_TOLERANCE = 1.25
# ... plus this much absolute frame time (ms): the fixed per-frame overhead (submit, thread wake-up)
# jitters by ~0.1 ms, which is 20 % of a 0.5 ms frame but nothing on a 10 ms one.
TIME_SLACK_MS = 0.1
# Image error may grow by this much (absolute, on tone-mapped values) plus ERROR_REL x baseline.
ERROR_EPS = 1e-6
ERROR_REL = 1e-3
ERROR_KEYS = ("rmse", "max_abs", "rmse_vs_exact")
# Only where the order of atomics can vary (not single-threaded lavapipe) and a technique dropped
# list entries: which entries survive varies, so these may move (measured with 2 lavapipe threads,
# 1 run in 6: overlaps +0.3 %, rmse x2.1; docs/regress.md).
ORDER_DEPENDENT = ("decal_overlaps", "decal_false_positives", "light_overlaps", "light_false_positives",
                   "bad_pixels") + ERROR_KEYS
ORDER_TOL = 0.02
ORDER_ERROR_FACTOR = 3.0

# The matrices. "full" is the CI gate; "quick" is a reduced one for the gate's own tests.
MATRICES = {
    "full": {
        "resolution": "160x90", "decal_size": 0.5, "decal_counts": [100, 1000], "light_counts": [100, 1000],
        "rotations": [0.0], "as_rotations": [0.0, 45.0], "blend": "ordered", "falloff": "windowed",
        "decal_techniques": None, "light_techniques": None,   # None: every registered one that runs here
        "rounds": 5, "frames": 3, "warmup": 1, "yard_frames": 3, "yard_iters": 2000,
    },
    "quick": {
        "resolution": "96x64", "decal_size": 0.5, "decal_counts": [100], "light_counts": [],
        "rotations": [0.0], "as_rotations": [0.0], "blend": "ordered", "falloff": "windowed",
        "decal_techniques": ["brute-force", "ray-query"], "light_techniques": [],
        "rounds": 5, "frames": 3, "warmup": 1, "yard_frames": 3, "yard_iters": 2000,
    },
}

from harness.calibrate import YARD_INVOCATIONS, Yardstick  # noqa: E402  (the time unit of the ratios)


class RegressError(ValueError):
    """Bad arguments or a baseline that cannot be used; the message says what to do."""


# -- device and paths ----------------------------------------------------------------------------
def device_slug(info) -> str:
    """A file-name-safe key of the device and driver version: slug of info.name + driver_info,
    e.g. llvmpipe-llvm-15-0-6-256-bits-mesa-25-0-7-2-bpo12-1-llvm-15-0-6."""
    return re.sub(r"[^a-z0-9]+", "-", f"{info.name} {info.driver_info}".lower()).strip("-")[:120]


def default_baseline(info, matrix: str) -> Path:
    suffix = "" if matrix == "full" else f"-{matrix}"
    return BASELINE_DIR / f"{device_slug(info)}{suffix}.json"


# -- the matrix ----------------------------------------------------------------------------------
def _point(**kw) -> dict:
    from harness.sweep import AXES, point_id
    p = {k: AXES[k][1] for k in AXES}
    p.update({k: v for k, v in kw.items() if k in AXES})
    p["decal_params"] = dict(kw.get("decal_params") or {})
    p["light_params"] = dict(kw.get("light_params") or {})
    p["point_id"] = point_id(p)
    return p


def point_key(p: dict) -> str:
    """The stable name of a point (independent of injected technique parameters)."""
    if p["decals"]:
        rot = f" rot{p['rotation_deg']:g}" if p["rotation_deg"] else ""
        return f"decals/{p['decal_technique']}/{p['blend']} {p['decals']}@{p['decal_size']:g}{rot}"
    if p["lights"]:
        return f"lights/{p['light_technique']}/{p['falloff']} {p['lights']}"
    return "frame/empty"


def matrix_points(m: dict, info, params: dict | None = None) -> tuple[list[dict], list[str]]:
    """(points that run here, notes on registered techniques that cannot)."""
    import techniques
    from harness.sweep import why_not
    params = params or {}
    res = m["resolution"]
    pts = [_point(resolution=res, decal_technique="none", light_technique="none")]
    notes = []
    for kind in ("decals", "lights"):
        names = m[f"{kind[:-1]}_techniques"]
        names = [n for n in techniques.names(kind) if n != "none"] if names is None else names
        for name in names:
            cls = techniques.get(kind, name)
            reason = cls.why_not(info)
            if reason:
                notes.append(f"{kind}/{name}: cannot run here ({reason})")
                continue
            if kind == "decals":
                is_as = "acceleration_structure" in cls.requires
                for rot in (m["as_rotations"] if is_as else m["rotations"]):
                    for n in m["decal_counts"]:
                        pts.append(_point(resolution=res, decals=n, decal_size=m["decal_size"],
                                          rotation_deg=rot or None, decal_technique=name, light_technique="none",
                                          blend=m["blend"], decal_params=params.get(("decals", name))))
            else:
                for n in m["light_counts"]:
                    pts.append(_point(resolution=res, lights=n, decal_technique="none", light_technique=name,
                                      falloff=m["falloff"], light_params=params.get(("lights", name))))
    proto = {"max_work": None}
    runnable = []
    for p in pts:
        reason = why_not(p, info, proto)
        if reason:
            notes.append(f"{point_key(p)}: {reason}")
        else:
            runnable.append(p)
    return runnable, notes


# -- the yardstick ---------------------------------------------------------------------------------
# -- measuring -------------------------------------------------------------------------------------
def measure(ctx, m: dict, params: dict | None = None, log=print, only: set[str] | None = None) -> dict:
    """Run the matrix: counters + error (untimed, one render per point), then `rounds`
    interleaved rounds of (yardstick, point) timings. Returns the run record (see baseline)."""
    from harness.run import build_scene
    from harness.sweep import _frame_config, _Refs, measure_point_metrics, scene_spec
    from techniques.frame import FrameConfig, Renderer
    t0 = time.perf_counter()
    info = ctx.info
    points, notes = matrix_points(m, info, params)
    if only is not None:
        points, notes = [p for p in points if point_key(p) in only], []
    for n in notes:
        log(f"  note: {n}")
    scenes: dict = {}
    refs = _Refs(size=16)
    proto = {"counters": True, "error": True, "max_reference_work": float("inf")}
    rec_points: dict[str, dict] = {}
    renderers: dict[str, Renderer] = {}
    yard = Yardstick(ctx, m["yard_iters"])
    try:
        for p in points:
            key = point_key(p)
            sspec = scene_spec(p)
            skey = astuple(sspec)
            if skey not in scenes:
                scenes[skey] = build_scene(sspec)
            metrics = measure_point_metrics(ctx, scenes[skey], p, proto, refs, skey)
            counters = {k: int(v) for k, v in metrics.items() if isinstance(v, int) and not isinstance(v, bool)}
            errors = {k: float(metrics[k]) for k in ERROR_KEYS if k in metrics}
            rec_points[key] = {"point": {k: v for k, v in p.items() if k != "point_id"}, "counters": counters,
                               "errors": errors, "rounds": []}
            renderers[key] = Renderer(ctx, scenes[skey], FrameConfig(**_frame_config(p, counters=False)))
        t_setup = time.perf_counter() - t0
        keys = list(rec_points)
        yard.measure(m["yard_frames"])  # warm-up
        for rnd in range(m["rounds"]):
            order = keys if rnd % 2 == 0 else keys[::-1]
            for key in order:
                y = yard.measure(m["yard_frames"])
                r = renderers[key]
                if m["warmup"]:
                    r.render(m["warmup"])
                frames = r.render(m["frames"])
                rec_points[key]["rounds"].append({"yard_ms": y, "frames": frames})
    finally:
        for r in renderers.values():
            r.release()
        yard.release()
    for key, rp in rec_points.items():
        ratios, totals, yards = [], [], []
        passes: dict[str, list[float]] = {}
        for rr in rp["rounds"]:
            t = [f["frame/total"] for f in rr["frames"]]
            ratios.append(float(min(t) / min(rr["yard_ms"])))
            totals += t
            yards += rr["yard_ms"]
            for f in rr["frames"]:
                for k, v in f.items():
                    passes.setdefault(k, []).append(v)
        # The gated ratio: fastest frame / fastest yardstick run over all rounds. Interference on a
        # CPU device only ever adds time, so minima estimate the uncontended cost (docs/regress.md:
        # medians spread x1.3-1.5 between runs here, minima x1.1).
        rp["ratio"] = float(min(totals) / min(yards))
        rp["ratio_rounds"] = ratios
        rp["ratio_median"] = float(np.median(totals) / np.median(yards))
        rp["frame_ms"] = float(np.median(totals))
        rp["frame_min_ms"] = float(min(totals))
        rp["yard_ms"] = float(np.median(yards))
        rp["yard_min_ms"] = float(min(yards))
        rp["pass_ms"] = {k: float(np.median(v)) for k, v in passes.items()}
        rp["samples_ms"] = totals
    elapsed = time.perf_counter() - t0
    return {"points": rec_points, "notes": notes, "setup_s": round(t_setup, 2), "elapsed_s": round(elapsed, 2)}


def flat_metrics(run: dict) -> dict[str, dict]:
    """metric name -> {kind, value} (the gated quantities)."""
    out = {}
    for key, rp in run["points"].items():
        out[f"{key} :: time/yardstick"] = {"kind": "ratio", "value": rp["ratio"], "median": rp["ratio_median"],
                                           "rounds": rp["ratio_rounds"], "frame_min_ms": rp["frame_min_ms"],
                                           "yard_min_ms": rp["yard_min_ms"]}
        for k, v in rp["errors"].items():
            out[f"{key} :: {k}"] = {"kind": "error", "value": v}
        for k, v in rp["counters"].items():
            out[f"{key} :: {k}"] = {"kind": "counter", "value": v}
    return out


# -- comparing --------------------------------------------------------------------------------------
def _overflowed(metrics: dict[str, dict], key: str) -> bool:
    return any(name.startswith(f"{key} :: ") and name.endswith("_dropped") and m["value"] > 0
               for name, m in metrics.items())


def compare(base: dict[str, dict], now: dict[str, dict], time_tol: float = TIME_TOLERANCE,
            error_eps: float = ERROR_EPS, deterministic: bool = True) -> list[dict]:
    """One row per metric: metric, kind, baseline, now, change, verdict, fail.
    deterministic=False (a multi-threaded CPU device or a GPU): at points whose technique dropped
    list entries (overflow), which entries survive depends on the order of atomics, so the
    order-dependent counters get ORDER_TOL and their image errors ORDER_ERROR_FACTOR."""
    rows = []
    for name in list(base) + [n for n in now if n not in base]:
        b, n = base.get(name), now.get(name)
        kind = (b or n)["kind"]
        key, _, metric = name.partition(" :: ")
        loose = (not deterministic and b is not None and n is not None and metric in ORDER_DEPENDENT
                 and _overflowed(base, key))
        row = {"metric": name, "kind": kind, "baseline": b["value"] if b else None,
               "now": n["value"] if n else None, "change": "", "verdict": "ok", "fail": False}
        if b is None:
            row.update(verdict="new (not in baseline)")
        elif n is None:
            row.update(verdict="MISSING (not measured now)", fail=True)
        elif kind == "counter":
            bv, nv = int(b["value"]), int(n["value"])
            if nv != bv:
                pct = f" ({(nv - bv) / bv * 100:+.1f}%)" if bv else ""
                row["change"] = f"{nv - bv:+d}{pct}"
                if loose and abs(nv - bv) <= ORDER_TOL * max(abs(bv), 1):
                    row["verdict"] = f"ok (overflow: order-dependent, within {ORDER_TOL:.0%})"
                else:
                    row.update(verdict="CHANGED (counters must match exactly)", fail=True)
        elif kind == "ratio":
            c = n["value"] / b["value"] if b["value"] > 0 else math.inf
            row["change"] = f"x{c:.3f}"
            # the absolute slack, as a ratio: TIME_SLACK_MS in units of this run's yardstick
            yard = n.get("yard_min_ms") or 0.0
            slack = TIME_SLACK_MS / yard / b["value"] if yard > 0 and b["value"] > 0 else 0.0
            if c > time_tol + slack:
                row.update(verdict=f"SLOWER (> x{time_tol + slack:.3g})", fail=True)
            elif c < 1 / time_tol:
                row.update(verdict=f"faster (< x{1 / time_tol:.3g}; --update to lock it in)")
        elif kind == "error":
            d = n["value"] - b["value"]
            row["change"] = f"{d:+.3g}"
            if loose and n["value"] <= ORDER_ERROR_FACTOR * b["value"] + error_eps:
                if d > error_eps + ERROR_REL * abs(b["value"]):
                    row["verdict"] = f"ok (overflow: order-dependent, within x{ORDER_ERROR_FACTOR:g})"
            elif d > error_eps + ERROR_REL * abs(b["value"]):
                row.update(verdict="WORSE (image error grew)", fail=True)
            elif d < -(error_eps + ERROR_REL * abs(b["value"])):
                row.update(verdict="better")
        rows.append(row)
    return rows


def _fmt(v, kind) -> str:
    if v is None:
        return "-"
    if kind == "counter":
        return f"{int(v):d}"
    if kind == "ratio":
        return f"{v:.4g}"
    return f"{v:.4g}"


def format_table(rows: list[dict], verbose: bool = False) -> str:
    """Ratio and error rows always; counter rows only when not ok (all of them with verbose)."""
    shown = [r for r in rows if verbose or r["kind"] != "counter" or r["fail"] or r["verdict"] not in ("ok", "new (not in baseline)")]
    hidden = [r for r in rows if r not in shown]
    head = ("metric", "baseline", "now", "change", "verdict")
    cells = [head] + [(r["metric"], _fmt(r["baseline"], r["kind"]), _fmt(r["now"], r["kind"]), r["change"],
                       r["verdict"]) for r in shown]
    w = [max(len(c[i]) for c in cells) for i in range(5)]
    lines = ["  ".join(c[i].ljust(w[i]) if i in (0, 4) else c[i].rjust(w[i]) for i in range(5)).rstrip()
             for c in cells]
    lines.insert(1, "  ".join("-" * x for x in w))
    if hidden:
        lines.append(f"({len(hidden)} counter rows not shown (identical or new); --verbose shows them)")
    return "\n".join(lines)


# -- files ----------------------------------------------------------------------------------------------
def _device_record(info) -> dict:
    return {"name": info.name, "driver_name": info.driver_name, "driver_info": info.driver_info,
            "api_version": info.api_version, "slug": device_slug(info)}


def baseline_doc(info, matrix: str, m: dict, run: dict, threads: str | None = None) -> dict:
    from harness.sweep import git_commit
    return {"schema": SCHEMA, "device": _device_record(info), "lp_num_threads": threads,
            "matrix": matrix, "matrix_spec": m,
            "commit": git_commit(), "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "time_tolerance": TIME_TOLERANCE, "error_eps": ERROR_EPS,
            "yardstick_ms": float(np.median([rp["yard_ms"] for rp in run["points"].values()])),
            "elapsed_s": run["elapsed_s"], "metrics": flat_metrics(run)}


def _commit_info() -> dict:
    try:
        from pytest_benchmark.utils import get_commit_info
        return get_commit_info("decalbench")
    except Exception:  # pytest-benchmark is a test extra; fall back to git
        from harness.sweep import git_commit
        c = git_commit()
        return {"id": c.removesuffix("-dirty"), "dirty": c.endswith("-dirty"), "project": "decalbench",
                "branch": "(unknown)", "time": None, "author_time": None}


def _machine_info(info) -> dict:
    try:
        from pytest_benchmark.plugin import pytest_benchmark_generate_machine_info
        mi = pytest_benchmark_generate_machine_info()
    except Exception:
        mi = {"node": platform.node(), "processor": platform.processor(), "machine": platform.machine(),
              "python_implementation": platform.python_implementation(), "python_version": platform.python_version(),
              "release": platform.release(), "system": platform.system(), "cpu": {}}
    mi["vulkan_device"] = _device_record(info)
    return mi


def _stats(data_s: list[float]) -> dict:
    try:
        from pytest_benchmark.stats import Stats
        s = Stats()
        for v in data_s:
            s.update(v)
        out = s.as_dict()
    except Exception:
        a = np.asarray(data_s)
        q1, q3 = np.percentile(a, [25, 75])
        out = {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean()),
               "stddev": float(a.std(ddof=1)) if len(a) > 1 else 0.0, "rounds": len(a),
               "median": float(np.median(a)), "iqr": float(q3 - q1), "q1": float(q1), "q3": float(q3),
               "iqr_outliers": 0, "stddev_outliers": 0, "outliers": "0;0", "ld15iqr": float(a.min()),
               "hd15iqr": float(a.max()), "ops": float(1 / a.mean()), "total": float(a.sum())}
    out["data"] = list(data_s)
    out["iterations"] = 1
    return out


def benchmark_json(info, matrix: str, m: dict, run: dict) -> dict:
    """pytest-benchmark's JSON layout (version, datetime, machine_info, commit_info, benchmarks
    with stats in seconds): GPU frame time per point; ratios, counters, errors in extra_info."""
    try:
        from pytest_benchmark import __version__ as pb_version
    except Exception:
        pb_version = "5.1.0"
    options = {"disable_gc": False, "timer": "vulkan_timestamp", "min_rounds": m["rounds"] * m["frames"],
               "max_time": 0.0, "min_time": 0.0, "warmup": bool(m["warmup"])}
    benches = []
    yard_all = []
    for key, rp in run["points"].items():
        yard_all += [y for rr in rp["rounds"] for y in rr["yard_ms"]]
        name = f"regress[{key}]"
        benches.append({
            "group": f"regress-{matrix}", "name": name, "fullname": f"harness/regress.py::{name}",
            "params": None, "param": key, "options": options,
            "extra_info": {"ratio": rp["ratio"], "ratio_median": rp["ratio_median"], "ratio_rounds": rp["ratio_rounds"],
                           "yardstick_ms": rp["yard_ms"], "yardstick_min_ms": rp["yard_min_ms"],
                           "pass_median_ms": rp["pass_ms"], "counters": rp["counters"], "errors": rp["errors"],
                           "device": info.name, "driver": f"{info.driver_name} {info.driver_info}",
                           "point": rp["point"]},
            "stats": _stats([v / 1e3 for v in rp["samples_ms"]])})
    benches.append({"group": f"regress-{matrix}", "name": "regress[yardstick]",
                    "fullname": "harness/regress.py::regress[yardstick]", "params": None, "param": "yardstick",
                    "options": options, "extra_info": {"iters": m["yard_iters"], "invocations": YARD_INVOCATIONS},
                    "stats": _stats([v / 1e3 for v in yard_all])})
    return {"machine_info": _machine_info(info), "commit_info": _commit_info(), "benchmarks": benches,
            "datetime": _dt.datetime.now(_dt.timezone.utc).isoformat(), "version": pb_version}


# -- the command ---------------------------------------------------------------------------------
def _parse_params(items: list[str]) -> dict:
    try:
        from harness.run import parse_params
        return parse_params(items)
    except ValueError as exc:
        raise RegressError(str(exc)) from None


def _context(device: str | None):
    """The gate's own context. On lavapipe it runs single-threaded (LP_NUM_THREADS=1 unless the
    caller set it): with its default of one thread per core, a frame waits for its slowest thread,
    so any other process on the 2-core machine halved the speed of some frames (ratios spread x2-3
    between runs, against x1.1 single-threaded), and cluster overflow made some counters depend on
    the atomic order of two threads. The variable is read when the device is created and put back
    afterwards, so later contexts of the same process are unaffected."""
    from harness import gpu
    import os
    old = os.environ.get("LP_NUM_THREADS")
    if old is None:
        os.environ["LP_NUM_THREADS"] = "1"
    try:
        ctx = gpu.Context(device=device)
    finally:
        if old is None:
            os.environ.pop("LP_NUM_THREADS", None)
    ctx.regress_threads = old if old is not None else "1"
    return ctx


def _threads(ctx) -> str | None:
    """LP_NUM_THREADS of the context on a CPU device (None: a real GPU, or a context from outside)."""
    if ctx.info.device_type != "cpu":
        return None
    return getattr(ctx, "regress_threads", "default")


def cmd_regress(a, ctx=None) -> int:
    from harness import gpu
    matrix = "quick" if a.quick else "full"
    m = dict(MATRICES[matrix])
    for k in ("rounds", "frames"):
        if getattr(a, k) is not None:
            if getattr(a, k) < 1:
                raise RegressError(f"--{k} {getattr(a, k)}: must be >= 1")
            m[k] = getattr(a, k)
    params = _parse_params(a.param)
    tol = a.time_tolerance if a.time_tolerance is not None else TIME_TOLERANCE
    if tol <= 1:
        raise RegressError(f"--time-tolerance {tol}: must be > 1 (a factor, e.g. 1.25)")
    own = ctx is None
    if own:
        ctx = _context(a.device)
    try:
        info = ctx.info
        path = Path(a.baseline) if a.baseline else default_baseline(info, matrix)
        old = None
        if path.exists():
            try:
                old = json.loads(path.read_text())
            except json.JSONDecodeError as exc:
                raise RegressError(f"{path}: not valid JSON ({exc}); rewrite it with `decalbench regress --update`")
            if not a.update:
                if old.get("schema") != SCHEMA:
                    raise RegressError(f"{path}: baseline schema {old.get('schema')!r}, expected {SCHEMA}; "
                                       "rewrite it with `decalbench regress --update`")
                if old.get("matrix") != matrix:
                    raise RegressError(f"{path}: written for matrix {old.get('matrix')!r}, this run is {matrix!r}")
                if old.get("device", {}).get("slug") != device_slug(info):
                    print(f"warning: {path} was written on {old.get('device', {}).get('slug')!r}, this device is "
                          f"{device_slug(info)!r}")
        elif not a.update:
            print(f"decalbench regress: no baseline for this device ({info.name}; {info.driver_name} "
                  f"{info.driver_info}): {path} does not exist.")
            print("hint: run `decalbench regress --update` on this machine to create it, then commit it.")
            return 0
        print(f"decalbench regress ({matrix} matrix) on {info.name} ({info.driver_info}); baseline {path}"
              f"{' [update]' if a.update else ''}")
        if params:
            print(f"  injected technique parameters: "
                  f"{', '.join(f'{k}/{t}.{p}={v!r}' for (k, t), d in params.items() for p, v in d.items())}")
        threads = _threads(ctx)
        if threads is not None:
            print(f"  lavapipe threads: LP_NUM_THREADS={threads}")
        if old and not a.update and old.get("lp_num_threads") != threads:
            print(f"warning: the baseline was measured with LP_NUM_THREADS={old.get('lp_num_threads')}, this run "
                  f"with {threads}: time ratios are not comparable")
        run = measure(ctx, m, params)
        if ctx.validation and ctx.validation_errors:
            print("decalbench regress: validation errors:\n  " + "\n  ".join(ctx.validation_errors[:5]))
            return 2
        doc = baseline_doc(info, matrix, m, run, threads)
        n_pts = len(run["points"])
        print(f"  {n_pts} points x {m['rounds']} rounds x {m['frames']} frames in {run['elapsed_s']:.1f} s "
              f"(setup {run['setup_s']:.1f} s); yardstick {doc['yardstick_ms']:.2f} ms")
        if a.json_out:
            out = Path(a.json_out)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(benchmark_json(info, matrix, m, run), indent=1, default=float))
            print(f"  wrote {out} (pytest-benchmark JSON)")
        rows = compare(old["metrics"], doc["metrics"], tol, deterministic=threads == "1") if old else []
        slow = [r["metric"].split(" :: ")[0] for r in rows if r["fail"] and r["kind"] == "ratio"]
        if slow and not a.update and not a.no_confirm:
            # A contention burst can slow every frame of a point in one pass (measured: x1.4 once in
            # ~10 runs); a real slowdown persists. Re-measure only those points,
            # three times the rounds, and keep the faster ratio of the two measurements (the minimum estimator again).
            print(f"  {len(slow)} time ratio(s) over tolerance; re-measuring those points to confirm")
            m2 = dict(m, rounds=3 * m["rounds"])
            run2 = measure(ctx, m2, params, only=set(slow))
            for key, rp in run2["points"].items():
                name = f"{key} :: time/yardstick"
                first = doc["metrics"][name]
                second = flat_metrics(run2)[name]
                best = min(first, second, key=lambda x: x["value"])
                doc["metrics"][name] = dict(best, first=first["value"], confirm=second["value"])
            rows = compare(old["metrics"], doc["metrics"], tol, deterministic=threads == "1")
            for r in rows:
                if r["kind"] == "ratio" and r["metric"].split(" :: ")[0] in slow:
                    r["verdict"] += " [confirmed]" if r["fail"] else " [not confirmed on re-measure]"
        if a.update:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(doc, indent=1, default=float) + "\n")
            if old:
                changed = [r for r in rows if r["verdict"] != "ok"]
                print(f"\nchanges against the previous baseline ({len(changed)} of {len(rows)} metrics):")
                print(format_table(rows if a.verbose else changed, verbose=True) if changed or a.verbose
                      else "  none beyond tolerance")
            else:
                print(f"\nnew baseline: {len(doc['metrics'])} metrics")
                print(format_table(compare({}, doc["metrics"]), verbose=a.verbose))
            print(f"\nwrote baseline {path}")
            return 0
        print()
        print(format_table(rows, verbose=a.verbose))
        bad = [r for r in rows if r["fail"]]
        if bad:
            print(f"\nREGRESSION: {len(bad)} metric(s) failed:")
            for r in bad:
                print(f"  {r['metric']}: {_fmt(r['baseline'], r['kind'])} -> {_fmt(r['now'], r['kind'])} "
                      f"{r['change']} {r['verdict']}")
            print("if the change is deliberate: `decalbench regress --update` and commit the baseline")
            return 1
        print(f"\nregress: OK ({len(rows)} metrics; time ratios within x{tol:g}, counters identical, "
              f"image error not grown)")
        return 0
    finally:
        if own:
            ctx.release()


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("regress", help="CI performance regression gate against this device's baseline")
    p.add_argument("--baseline", default=None,
                   help="baseline JSON (default results/baselines/<device-slug>.json)")
    p.add_argument("--update", action="store_true", help="(re)write the baseline from this run; prints what changed")
    p.add_argument("--json-out", default="out/regress-benchmark.json",
                   help="pytest-benchmark-compatible JSON of this run ('' for none)")
    p.add_argument("--device", default=None, help="substring of the Vulkan device name to use")
    p.add_argument("--quick", action="store_true", help="the reduced matrix (the gate's own tests)")
    p.add_argument("--rounds", type=int, default=None, help="override the matrix's interleaved rounds")
    p.add_argument("--frames", type=int, default=None, help="override the measured frames per point and round")
    p.add_argument("--time-tolerance", type=float, default=None,
                   help=f"allowed growth factor of a time ratio (default {TIME_TOLERANCE})")
    p.add_argument("--param", action="append", default=[], metavar="KIND.TECH.KEY=VALUE",
                   help="technique parameter for this run (e.g. decals.ray-query.aabb_scale=2): what-if checks")
    p.add_argument("--no-confirm", action="store_true",
                   help="fail on the first measurement (default: re-measure points over tolerance once)")
    p.add_argument("-v", "--verbose", action="store_true", help="print every metric")
    p.set_defaults(fn=cmd_regress)
    return p


def main(argv=None, ctx=None) -> int:
    """`decalbench regress ...` on its own (tests pass a shared Context as ctx)."""
    from harness import gpu
    from harness.scene import SceneError
    parser = argparse.ArgumentParser(prog="decalbench")
    sub = parser.add_subparsers(dest="command", required=True)
    add_cli(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] != "regress":
        argv = ["regress", *argv]
    a = parser.parse_args(argv)
    try:
        return cmd_regress(a, ctx=ctx)
    except (SceneError, gpu.GpuError, ValueError) as exc:
        print(f"decalbench regress: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
