"""`decalbench merge OUT DIR...`: sweep folders of one spec (shards, possibly measured on other
devices and hosts, or folders merged before) into one sweep folder that `decalbench plot` and
`decalbench paper --report-only` read like any other. The merged tables (results.csv, stats.csv)
are derived from the merged samples and point records, so folders of an older results schema
merge into the current layout.

Every row keeps the device, driver and host that measured it: the merged points.jsonl carries
them per point, so a merged folder can itself be merged again."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from .shards import in_shard, shard_text, spec_hash
from .run_json import read_run_json
from .spec import Spec, SweepError, parse_spec
from harness import code_versions
from harness.point import Point
from harness.files import atomic_write, json_default, remove_temporaries, rewrite_jsonl
from .lock import FolderLock, check_not_in_use
from harness.point_stats import write_stats
from .state import RESULTS_SCHEMA, SAMPLE_HEADER, State, build_results, build_stats, write_results

# The columns of a results row that say where it was measured (what runner.py puts in every row).
META_COLUMNS = ("device", "driver", "api_version", "commit", "host")


@dataclass
class Part:
    path: Path
    run: dict
    spec: Spec
    points: list[Point]
    hash: str
    entries: list[dict] = field(default_factory=list)   # one per shard it holds
    covered: set[str] = field(default_factory=set)      # point ids it is responsible for


def folder_meta(run: dict) -> dict:
    """A shard folder's row metadata, from its run.json."""
    return {"device": run.get("device", ""), "driver": run.get("driver", ""), "api_version": run.get("vulkan", ""),
            "commit": run.get("commit", ""), "host": run.get("host", "")}


def read_part(path: Path, out: Path) -> Part:
    if not path.is_dir():
        raise SweepError(f"{path}: not a folder (merge takes sweep output folders)")
    if not (path / "run.json").exists():
        raise SweepError(f"{path}: no run.json: not a sweep folder")
    run = read_run_json(path / "run.json")
    if not isinstance(run.get("spec"), dict):
        raise SweepError(f"{path / 'run.json'}: no spec: not a sweep folder")
    data = {k: v for k, v in run["spec"].items() if k != "source"}
    try:
        spec = parse_spec(data, str(path / "run.json"))
    except SweepError as exc:
        raise SweepError(f"{path}: its spec does not load here: {exc}") from None
    points = spec.points()
    part = Part(path, run, spec, points, spec_hash(spec, points))
    where = path / "run.json"
    if run.get("merged"):
        shards = run.get("shards", [])
        if not isinstance(shards, list) or not shards:
            raise SweepError(f"{where}: shards = {shards!r}: a merged folder lists the folders it holds")
        for i, e in enumerate(shards):
            if not isinstance(e, dict) or not isinstance(e.get("folder"), str) or not e["folder"]:
                raise SweepError(f"{where}: shards[{i}] = {e!r}: each entry needs a 'folder'")
            e = dict(e)
            e["shard"] = _checked_shard(e.get("shard"), f"{where}: shards[{i}].shard")
            e["folder"] = _rel(path / e["folder"], out) if not Path(e["folder"]).is_absolute() else e["folder"]
            part.entries.append(e)
    else:
        shard = _checked_shard(run.get("shard"), f"{where}: shard")
        part.entries.append({"folder": _rel(path, out), "shard": list(shard) if shard else None, **folder_meta(run),
                             **({"calibration": run["calibration"]} if run.get("calibration") else {})})
    shards = [tuple(e["shard"]) if e.get("shard") else None for e in part.entries]
    part.covered = {p.point_id for p in points if any(in_shard(p.point_id, s) for s in shards)}
    return part


def _checked_shard(value, where: str):
    """A recorded shard [K, N] (1 <= K <= N), None for a whole sweep; anything else is one line."""
    if value is None:
        return None
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, int) and not isinstance(v, bool) for v in value) and 1 <= value[0] <= value[1])
    if not ok:
        raise SweepError(f"{where} = {value!r}: expected [K, N] with 1 <= K <= N (whole numbers)")
    return tuple(value)


def _rel(p: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(p.resolve(), base.resolve())).as_posix()
    except ValueError:  # another drive
        return str(p.resolve())


def _spec_difference(a: Part, b: Part) -> str:
    ia, ib = {p.point_id for p in a.points}, {p.point_id for p in b.points}
    if ia != ib:
        return f"different points ({len(ia)} vs {len(ib)}, {len(ia & ib)} in common)"
    keys = [k for k in a.spec.protocol if a.spec.protocol[k] != b.spec.protocol.get(k)]
    if keys:
        return "different protocol (" + ", ".join(f"{k} {a.spec.protocol[k]} vs {b.spec.protocol.get(k)}"
                                                  for k in keys) + ")"
    return f"different names ({a.spec.name!r} vs {b.spec.name!r})"


def check_parts(parts: list[Part]):
    """One spec, each shard once, each point in one folder only; one line naming the folders."""
    first = parts[0]
    for p in parts[1:]:
        if p.hash != first.hash:
            raise SweepError(f"{first.path} and {p.path}: not shards of one sweep (spec {first.hash} vs {p.hash}: "
                             f"{_spec_difference(first, p)})")
    seen_shard: dict[tuple, Path] = {}
    owner: dict[str, Path] = {}
    for p in parts:
        for e in p.entries:
            s = tuple(e["shard"]) if e.get("shard") else None
            if s is not None and s in seen_shard and seen_shard[s] != p.path:
                raise SweepError(f"{seen_shard[s]} and {p.path}: both hold shard {shard_text(s)}: "
                                 "merge each shard once")
            if s is not None:
                seen_shard.setdefault(s, p.path)
        both = sorted(pid for pid in p.covered if pid in owner)
        if both:
            raise SweepError(f"{owner[both[0]]} and {p.path}: {len(both)} point(s) in both (e.g. {both[0]}): "
                             "merge each point once")
        owner.update(dict.fromkeys(p.covered, p.path))


def check_merge_target(out: Path):
    """OUT is new, empty or a merged folder: never a folder of measurements that a merge would
    overwrite."""
    run = read_run_json(out / "run.json")
    if (run and not run.get("merged")) or (not run and (out / "samples.csv").exists()):
        raise SweepError(f"{out}: holds a sweep's own measurements: merge into a new folder (or a merged one)")


def merge(out, dirs, shard=None, lock: bool = True, log=print) -> Path:
    """Merge sweep folders `dirs` into `out`; returns out/results.csv. `shard` is what the
    whole stands for (recorded). lock=False: the caller holds out's lock."""
    out = Path(out)
    dirs = [Path(d) for d in dirs]
    if not dirs:
        raise SweepError("merge: no folders to merge")
    seen: dict[Path, Path] = {}
    for d in dirs:
        r = d.resolve()
        if r == out.resolve():
            raise SweepError(f"{d}: is OUT itself: merge into another folder")
        if r in seen:
            raise SweepError(f"{seen[r]} and {d}: the same folder twice")
        seen[r] = d
    out.mkdir(parents=True, exist_ok=True)
    if lock:
        with FolderLock(out, log=log):
            return _merge(out, dirs, shard, log)
    return _merge(out, dirs, shard, log)


def _merge(out: Path, dirs: list[Path], shard, log) -> Path:
    check_merge_target(out)
    remove_temporaries(out)  # a killed merge's half-written files (we hold the lock)
    parts = [read_part(d, out) for d in dirs]
    check_parts(parts)
    samples, done, info, damaged = [], [], {}, []
    for part in parts:
        check_not_in_use(part.path)  # not a folder a sweep still writes; inputs are only read
        st = State(part.path, frames=part.spec.protocol["frames"], writable=False)
        if st.dropped:
            log(f"{part.path}: read as it is (nothing in it changed): {'; '.join(st.dropped)}")
            damaged.append(str(part.path))
        meta = {} if part.run.get("merged") else folder_meta(part.run)
        samples += [s for s in st.samples if s[0] in part.covered]
        done += sorted((pid, r) for pid, r in st.done if pid in part.covered)
        for pid in sorted(part.covered):
            info[pid] = {**meta, **st.info.get(pid, {}), "point_id": pid}
    spec, points = parts[0].spec, parts[0].points
    missing = [p for p in points if p.point_id not in info]
    # run.json first: it marks OUT as a merged folder, so a merge killed after this line leaves
    # a folder the next merge may rewrite (samples without a merged run.json would be refused).
    _write_merged_run_json(out, parts, points, shard)
    _write_samples(out, samples)
    counts: dict[tuple, int] = {}
    for s in samples:
        counts[(s[0], s[1])] = counts.get((s[0], s[1]), 0) + 1
    rewrite_jsonl(out / "done.jsonl", [{"point_id": pid, "round": r, "samples": counts[(pid, r)]}
                                        for pid, r in done])
    rewrite_jsonl(out / "points.jsonl", [info[p.point_id] for p in points if p.point_id in info])
    state = State(out)
    df = build_results(points, state, {})
    tail = [c for c in META_COLUMNS if c in df.columns]
    write_stats(out, build_stats(points, state))
    write_results(df[[c for c in df.columns if c not in tail] + tail], out)
    mixed = _code_versions(parts, info)
    if mixed:
        log(mixed)
    n_ok = len({pid for pid, _ in done})
    log(f"merged {len(parts)} folder(s) of sweep {spec.name} ({parts[0].hash}): {n_ok} of {len(points)} points "
        f"measured" + (f", {len(missing)} in no folder given (pending rows)" if missing else "")
        + (f"; what {', '.join(damaged)} could not count is left out (said above)" if damaged else "") + f" -> {out}")
    return out / "results.csv"


def _code_versions(parts: list[Part], info: dict) -> str:
    """One line when the merged rows of one configuration come from different code (shards
    measured at different commits, say), else ''."""
    points = {p.point_id: p for p in parts[0].points}
    found = code_versions.mixed({**points[pid].to_dict(), "code_version": rec.get("code_version")}
                                for pid, rec in info.items() if pid in points)
    line = code_versions.mixed_line(found, "points.jsonl: code_version; the commits are in run.json's shards")
    return f"note: {line}" if line else ""


def _write_samples(out: Path, samples: list[tuple]):
    atomic_write(out / "samples.csv", SAMPLE_HEADER + "".join(
        f"{pid},{int(r)},{int(fr)},{ps},{ms!r}\n" for pid, r, fr, ps, ms in samples))


def _joined(values) -> str:
    return ", ".join(dict.fromkeys(v for v in values if v))


def _write_merged_run_json(out: Path, parts: list[Part], points: list[Point], shard):
    entries = [e for p in parts for e in p.entries]
    devices = list(dict.fromkeys(e.get("device", "") for e in entries if e.get("device")))
    doc = {"schema": RESULTS_SCHEMA, "merged": True, "device": _joined(e.get("device") for e in entries),
           "driver": _joined(e.get("driver") for e in entries),
           "vulkan": _joined(e.get("api_version") for e in entries),
           "commit": _joined(e.get("commit") for e in entries), "host": _joined(e.get("host") for e in entries),
           "devices": devices, "hosts": list(dict.fromkeys(e.get("host", "") for e in entries if e.get("host"))),
           "resolutions": sorted({p.resolution for p in points}),
           "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "points": len(points),
           "spec_hash": parts[0].hash, "spec": parts[0].run["spec"], "shards": entries}
    if shard:
        doc["shard"] = list(shard)
    cal = [e["calibration"] for e in entries if e.get("calibration")]
    if len(devices) == 1 and cal:  # one device: its calibration stands for the run (per shard in `shards`)
        doc["calibration"] = cal[0]
    atomic_write(out / "run.json", json.dumps(doc, indent=1, default=json_default))


# -- CLI -----------------------------------------------------------------------------------------------
def cmd_merge(a) -> int:
    from harness.files import check_output_path
    out = Path(a.out)
    check_output_path(out, "OUT", folder=True)
    path = merge(out, a.dirs)
    if not a.no_plots:
        from harness import plots
        plots.plots_after(out)
    print(f"wrote {path}")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("merge", help="merge sweep folders of one spec (shards) into one folder")
    p.add_argument("out", metavar="OUT", help="the merged folder (new, or one merged before: rewritten)")
    p.add_argument("dirs", metavar="DIR", nargs="+", help="sweep output folders of the same spec")
    p.add_argument("--no-plots", action="store_true", help="do not draw the plots")
    p.set_defaults(fn=cmd_merge)
    return p
