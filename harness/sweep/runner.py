"""Running a sweep: every point once per round, rounds interleaved, in one Vulkan context;
resumable; the run's metadata (device, driver, commit, calibration) in run.json."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import socket
import sys
import time
from dataclasses import astuple
from pathlib import Path

from . import shards as _shards
from . import summary
from .run_json import read_run_json
from .points import git_commit, label, refusal, why_not
from .spec import Spec, SweepError, load_spec
from harness import stops
from harness.point import Point, PointBase
from harness.files import WriteError, atomic_write, is_fatal_write, json_default, remove_temporaries
from .lock import FolderLock
from harness.provenance import machine_info
from .state import RESULTS_SCHEMA, State, check_spec_recorded, write_tables


# -- running -------------------------------------------------------------------------------------------
_label = label  # the point in one line (harness.point.Point.label)


def measure_point_metrics(ctx, scene, p: Point, protocol: dict, refs, scene_key) -> dict:
    """Untimed: work counters and image error against the brute-force references."""
    from harness.measure import evaluate
    return evaluate(ctx, scene, p.frame(counters=True), refs, scene_key, error=protocol["error"],
                    max_reference_work=protocol["max_reference_work"], counters=protocol["counters"])


def run_sweep(spec: Spec, out: str | os.PathLike, ctx=None, device: str | None = None, progress: bool = True,
              max_tasks: int | None = None, make_plots: bool = True, log=print, shard=None) -> Path:
    """Run (or resume) a sweep into `out`; returns the path of results.csv.
    `max_tasks` stops after that many (point, round) measurements (a resumable interruption).
    `shard` (K, N): only the points of that shard (harness/sweep/shards.py)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out, log=log):
        return _run_sweep(spec, out, ctx, device, progress, max_tasks, make_plots, log, shard)


def _run_sweep(spec: Spec, out: Path, ctx, device, progress, max_tasks, make_plots, log, shard=None) -> Path:
    from harness import gpu
    from harness.measure import References
    prev = read_run_json(out / "run.json")  # a foreign or broken run.json stops the run before any work
    check_spec_recorded(out, prev)
    _shards.check_folder_shard(out, prev, shard)
    _check_same_sweep(out, prev, spec)
    remove_temporaries(out)  # a killed run's half-written files (we hold the lock)
    state = State(out, frames=spec.protocol["frames"])
    if state.dropped:
        log(f"{out}: resuming: dropped {'; '.join(state.dropped)}")
    points = spec.points()
    shard_info = {"spec_hash": _shards.spec_hash(spec, points), **({"shard": list(shard)} if shard else {})}
    points = _shards.select(points, shard)
    own_ctx = ctx is None
    if own_ctx:
        ctx = gpu.Context(device=device)
    try:
        info = ctx.info
        meta = {"device": info.name, "driver": f"{info.driver_name} {info.driver_info}".strip(),
                "api_version": info.api_version, "commit": git_commit(), "host": socket.gethostname()}
        proto = spec.protocol
        calibration = None
        if proto["calibrate"] and points:
            from harness.calibrate import calibrate, format_calibration
            calibration = calibrate(ctx, *points[0].size)
            log(format_calibration(calibration))
        _write_run_json(out, spec, points, dict(meta, machine=machine_info(ctx)), calibration, shard_info)
        for p in points:  # status of points that cannot run here (recomputed: the device may differ)
            reason = why_not(p, info, proto)
            old = state.info.get(p.point_id, {}).get("status")
            if reason and old != reason:
                state.set_info(p.point_id, {"status": reason})
            elif not reason and old and old != "ok" and not old.startswith("failed"):
                state.set_info(p.point_id, {"status": "pending"})
        reasons = {p.point_id: why_not(p, info, proto) for p in points}
        runnable = [p for p in points if not reasons[p.point_id]]
        tasks = [(r, p) for r in range(1, proto["rounds"] + 1) for p in runnable
                 if (p.point_id, r) not in state.done]
        write_tables(points, state, meta, out)
        n_unsup = len(points) - len(runnable)
        name = spec.name + (f" shard {_shards.shard_text(shard)}" if shard else "")
        log(f"sweep {name}: {len(points)} points ({n_unsup} cannot run here), {proto['rounds']} rounds; "
            f"{len(tasks)} measurements to do -> {out}")
        for line in summary.cannot_run(points, reasons, _label):
            log(line)
        scenes: dict = {}
        refs = References(ctx)
        failed: dict[str, str] = {}  # point_id -> why, in the order they failed
        bar = None
        if progress and tasks:
            from tqdm import tqdm
            bar = tqdm(total=len(tasks), unit="pt", dynamic_ncols=True, file=sys.stderr)
        n_done = 0
        last_write = time.perf_counter()
        try:
            for rnd, p in tasks:
                stops.check()  # a stop Python dropped (see harness.stops) ends the run here
                if max_tasks is not None and n_done >= max_tasks:
                    log(f"stopped after {n_done} measurements (max_tasks); rerun the same command to continue")
                    break
                pid = p.point_id
                if bar is not None:
                    bar.set_description_str(summary.bar_description(f"r{rnd} {_label(p)}"))
                if pid in failed:
                    if bar is not None:
                        bar.update(1)
                    continue
                try:
                    _run_task(ctx, p, rnd, proto, state, scenes, refs)
                except KeyboardInterrupt:
                    raise
                except Exception as exc:  # one bad point must not lose the sweep
                    if is_fatal_write(exc):  # ... but a full disk fails every point after it: stop now
                        raise exc if isinstance(exc, WriteError) else SweepError(
                            f"cannot write {exc.filename or 'a file'}: {exc.strerror} (free some space); "
                            f"what was committed to {out} is unchanged, rerun the same command to continue") from None
                    msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                    failed[pid] = f"point {pid} ({_label(p)}): {msg}"
                    state.set_info(pid, {"status": f"failed: {msg}"})
                    log(f"point {pid} ({_label(p)}) failed: {msg}")
                n_done += 1
                if bar is not None:
                    bar.update(1)
                # results.csv and stats.csv are derived (resume reads samples.csv, done.jsonl and
                # points.jsonl): rewriting them
                # after every task costs O(samples) each time, so at most every 20 s.
                if time.perf_counter() - last_write > 20:
                    write_tables(points, state, meta, out)
                    last_write = time.perf_counter()
        finally:
            if bar is not None:
                bar.close()
            write_tables(points, state, meta, out)
    finally:
        if own_ctx:
            ctx.release()
    for line in summary.summary(points, state.info, state.samples, _label):
        log(line)
    _raise_if_all_failed(spec, points, runnable, state, failed, out)
    if make_plots:
        from harness import plots
        plots.plots_after(out, log)
    return out / "results.csv"


# What decides what one sample is: rounds measured under other values are not one statistic.
SAMPLE_PROTOCOL = ("frames", "warmup", "warmup_tol", "warmup_ms", "warmup_max_s", "max_point_s")


def _check_same_sweep(out: Path, prev: dict, spec: Spec):
    """A folder with committed samples holds one sweep under one protocol: another spec, or the
    same one with other frames or warm-up, would drop its points from the table or mix two
    protocols in one statistic. Refused, naming what differs (more rounds are fine)."""
    old = prev.get("spec")
    if not isinstance(old, dict) or {k: v for k, v in old.items() if k != "source"} == \
            {k: v for k, v in spec.to_dict().items() if k != "source"}:
        return
    state = State(out, writable=False)
    if not state.done:  # nothing committed: nothing a new spec could drop
        return
    from .spec import parse_spec
    try:
        old_spec = parse_spec({k: v for k, v in old.items() if k != "source"}, str(out / "run.json"))
    except SweepError as exc:
        raise SweepError(f"{out}: holds measurements of a spec that no longer loads ({exc}): use another --out") \
            from None
    old_ids = {p.point_id for p in old_spec.points()}
    new_ids = {p.point_id for p in spec.points()}
    if old_ids != new_ids or old_spec.name != spec.name:
        measured = len({pid for pid, _ in state.done})
        raise SweepError(f"{out}: holds sweep {old_spec.name!r} ({len(old_ids)} points, {measured} measured), not "
                         f"{spec.name!r} ({len(new_ids)} points, {len(old_ids & new_ids)} in common): a folder holds "
                         "one sweep; use another --out")
    diff = [k for k in SAMPLE_PROTOCOL if old_spec.protocol.get(k) != spec.protocol.get(k)]
    if diff:
        was = ", ".join(f"{k} = {old_spec.protocol.get(k)}" for k in diff)
        now = ", ".join(f"{k} = {spec.protocol.get(k)}" for k in diff)
        flag = " (--frames {})".format(old_spec.protocol["frames"]) if "frames" in diff else ""
        raise SweepError(f"{out}: measured with {was}; this run asks for {now}: one statistic never mixes "
                         f"two protocols; rerun with the folder's protocol{flag} or use another --out")


def _raise_if_all_failed(spec: Spec, points, runnable, state: State, failed: dict, out: Path):
    """A sweep that measured nothing because every point that can run here failed is a user error
    (an unknown scene, a bad parameter...), not a result: one line with the first reason."""
    bad = [p for p in runnable if state.info.get(p.point_id, {}).get("status", "").startswith("failed")]
    if not runnable or len(bad) < len(runnable):
        return
    first = next(iter(failed.values()), None) or \
        f"point {bad[0].point_id} ({_label(bad[0])}): {state.info[bad[0].point_id]['status']}"
    unsup = len(points) - len(runnable)
    raise SweepError(f"sweep {spec.name}: all {len(runnable)} points failed"
                     + (f" ({unsup} more cannot run here)" if unsup else "")
                     + f"; first: {first}; a status row per point in {out / 'results.csv'}")


def _run_task(ctx, p: Point, rnd, proto, state: State, scenes: dict, refs):
    from harness.measure import Protocol, timed
    from harness.workload import build_scene, key_label
    assert isinstance(p, PointBase), "a sweep measures the checked Points of its spec"
    pid = p.point_id
    sspec = p.scene_spec()
    key = astuple(sspec)
    if key not in scenes:
        while len(scenes) >= 2:  # scenes of 1M decals are large: keep the current and the last
            scenes.pop(next(iter(scenes)))
        scenes[key] = build_scene(sspec, ctx, label=key_label)
    scene = scenes[key]
    from techniques.base import SceneSize
    reason = refusal(p, ctx.info, SceneSize.of(scene))  # the built scene's own items may be more than the point said
    if reason:
        state.set_info(pid, {"status": reason})
        return
    if state.info.get(pid, {}).get("status") != "ok":
        t0 = time.perf_counter()
        rec = measure_point_metrics(ctx, scene, p, proto, refs, key) if proto["counters"] or proto["error"] else {}
        from harness.measure import visible_work_warnings
        warn = visible_work_warnings(scene, rec)
        if warn:
            rec["note"] = "; ".join(([rec["note"]] if rec.get("note") else []) + warn)
        rec["metrics_s"] = round(time.perf_counter() - t0, 3)
        state.set_info(pid, {"status": "ok", **rec})
    t = timed(ctx, scene, p.frame(counters=False), Protocol.from_dict(proto))
    rec = state.info.get(pid, {})
    # the code that measured this round; two versions in one point's rounds are named, not hidden
    versions = [v for v in str(rec.get("code_version", "")).split("+") if v]
    if t["code_version"] not in versions:
        versions.append(t["code_version"])
    warm = {"build_s": round(t["build_s"], 3), "code_version": "+".join(versions),
            "warmup_frames_max": max(t["warmup_frames"], rec.get("warmup_frames_max", 0)),
            "warmup_rounds": rec.get("warmup_rounds", 0) + 1,
            "warmup_unconverged": rec.get("warmup_unconverged", 0) + (0 if t["converged"] else 1)}
    state.add_samples(pid, rnd, t["samples"])
    state.set_info(pid, warm)


def _write_run_json(out: Path, spec: Spec, points: list[Point], meta: dict, calibration: dict | None = None,
                    extra: dict | None = None):
    path = out / "run.json"
    old = read_run_json(path)
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    run = {"date": now, "commit": meta["commit"], "device": meta["device"], "driver": meta["driver"],
           "host": meta.get("host", "")}
    if meta.get("machine"):  # every run of the folder keeps the machine and tree that measured it
        run["machine"] = meta["machine"]
    if calibration:
        run["calibration"] = calibration
    runs = old.get("runs", []) + [run]
    doc = {"schema": RESULTS_SCHEMA, "device": meta["device"], "driver": meta["driver"], "vulkan": meta["api_version"],
           "resolutions": sorted({p.resolution for p in points}), "commit": meta["commit"],
           "host": meta.get("host", ""), "date": old.get("date", now), "runs": runs, "points": len(points),
           **(extra or {}), "spec": spec.to_dict()}
    if old.get("migrations"):  # what `decalbench migrate` did to the folder stays on record
        doc["migrations"] = old["migrations"]
    cal = calibration or old.get("calibration")
    if cal:
        doc["calibration"] = cal
    if old.get("spec") and old["spec"] != doc["spec"]:
        doc["previous_spec"] = old["spec"]
    atomic_write(path, json.dumps(doc, indent=1, default=json_default))  # a kill never leaves half a run.json


# -- CLI -----------------------------------------------------------------------------------------------
def cmd_sweep(a) -> int:
    from harness.files import check_output_path
    spec = load_spec(a.spec)
    for k in ("rounds", "frames"):  # a shorter protocol for a lent machine's budget
        v = getattr(a, k)
        if v is not None:  # checked by its declaration as it was parsed
            spec.protocol[k] = v
    if a.max_tasks is not None and a.max_tasks < 0:
        raise SweepError(f"--max-tasks {a.max_tasks}: must be >= 0")
    out = Path(a.out) if a.out else Path("out") / f"sweep-{spec.name}"
    shard = _shards.parse_shard(a.shard) if a.shard else None
    if a.dry_run:
        points = _shards.select(spec.points(), shard)
        for p in points:
            print(f"{p.point_id}  {_label(p)}")
        print(f"{len(points)} points" + (f" (shard {a.shard} of {len(spec.points())})" if shard else "")
              + f" x {spec.protocol['rounds']} rounds")
        return 0
    check_output_path(out, "--out", folder=True)
    t0 = time.perf_counter()
    if a.devices:
        from .devices import sweep_on_devices
        path = sweep_on_devices(a, spec, out, make_plots=not a.no_plots)
    else:
        path = run_sweep(spec, out, device=a.device, progress=not a.no_progress, max_tasks=a.max_tasks,
                         make_plots=not a.no_plots, shard=shard)
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    from harness import config
    p = subparsers.add_parser("sweep", help="measure the cartesian product of a TOML spec's axes (resumable)")
    p.add_argument("spec", help="sweep spec (.toml), or the name of one in harness/specs (e.g. paper-quick)")
    p.add_argument("--out", default=None, help="output folder (default out/sweep-NAME); rerun to resume")
    config.add_arguments(p, ("device",))
    p.add_argument("--shard", default=None, metavar="K/N",
                   help="only shard K of N (by a hash of each point id); each shard into its own --out")
    p.add_argument("--devices", default=None, metavar="all|LIST",
                   help="one worker per Vulkan device (all, or a comma list of indices and name substrings), "
                        "each a shard; merged into --out")
    p.add_argument("--no-plots", action="store_true", help="do not draw the plots at the end")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--dry-run", action="store_true", help="list the points and exit")
    p.add_argument("--max-tasks", type=int, default=None,
                   help="stop after this many (point, round) measurements (resume later)")
    config.add_overrides(p, ("rounds", "frames"), "the spec's")
    p.set_defaults(fn=cmd_sweep)
    return p
