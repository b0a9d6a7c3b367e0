"""Sweeps: a TOML spec -> the cartesian product of its axes, measured in interleaved rounds
inside one Vulkan context, written as tidy tables that survive an interrupted run.

Spec (TOML, or the same as a dict):

    name = "decal-count"                  # optional
    [protocol]                            # all optional
    warmup = 1                            # frames rendered before each measured batch (the minimum
                                          # when warmup_tol > 0)
    warmup_tol = 0.05                     # warm up until 4 frames agree within 5 % (0: fixed count)
    warmup_ms = 250                       # ... and at least this much GPU time has passed
    warmup_max_s = 2.0                    # ... giving up (recorded: warmup_unconverged) after this
    max_point_s = 4.0                     # fewer measured frames (>= 3) past this GPU time
    calibrate = false                     # device calibration into run.json (GPU runs)
    frames = 10                           # measured frames per point and round
    rounds = 3                            # every point once per round, rounds interleaved
    error = true                          # image error against the brute-force reference
    counters = true                       # work counters (one untimed render per point)
    max_reference_work = 2e9              # pixels x items above which the reference is skipped
    max_work = 1e12                       # brute-force points above this are skipped (status row)
    [fixed]                               # any axis key with one value
    scene = "floor"
    resolution = "320x180"
    [axes]                                # any axis key with a list of values
    decals = [10, 100, 1000]
    decal_technique = ["brute-force", "deferred-decals"]
    [decal_params.ray-query]              # optional technique parameters, by technique name
    k = 8
    [light_params.clustered]
    tile = 16
    capacity = [16, 64, 512]              # a list: this parameter is an axis, for this technique only
    [decal_axes.deferred-decals]          # optional extra axes swept only with that decal technique
    depth_format = ["d32", "d24s8", "d16"]
    [light_axes.light-volumes]            # ... or with that light technique
    tau = [0.02, 0.005]

Files in the output folder:
    samples.csv   raw GPU times: point_id, round, frame, pass, ms (appended as points finish)
    results.csv   tidy: one row per point x pass (rewritten as points finish)
    points.jsonl  per point: status, work counters, error metrics, set-up and warm-up (appended)
    done.jsonl    (point_id, round) pairs whose samples are complete (appended)
    run.json      device, driver, Vulkan version, commit, date, the spec
"""
from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import itertools
import json
import math
import os
import subprocess
import sys
import time
import tomllib
from collections import OrderedDict
from dataclasses import astuple, dataclass, field
from pathlib import Path

import numpy as np

from harness.config import CONFIG_KEYS, KNOB, as_bool, as_float, as_float_or_none, as_int  # noqa: F401

SPECS_DIR = Path(__file__).parent / "specs"


class SweepError(ValueError):
    """A sweep spec or output folder is wrong; the message names the file, key and value."""


# -- the axes: the declared configuration schema (harness/config.py) -------------------------------

# key: (converter, default, check(value) -> error or None)
AXES: dict[str, tuple] = {k.name: (k.convert, k.default, k.check) for k in KNOB.values()}
# Axes added after results were committed: left out of point_id at their default value, so that
# existing output folders keep their point ids (and resume).
LATE_AXES = ("depth_format", "shading")
PROTOCOL: dict[str, tuple] = {
    "warmup": (as_int, 1, lambda v: None if v >= 0 else "must be >= 0"),
    "frames": (as_int, 10, lambda v: None if v >= 1 else "must be >= 1"),
    "rounds": (as_int, 3, lambda v: None if v >= 1 else "must be >= 1"),
    "error": (as_bool, True, None),
    "counters": (as_bool, True, None),
    "max_reference_work": (as_float, 2e9, lambda v: None if v >= 0 else "must be >= 0"),
    "max_work": (as_float_or_none, None, lambda v: None if v is None or v >= 0 else "must be >= 0"),
    # Warm-up until steady (harness/timing.py): `warmup` is then the minimum number of frames.
    # warmup_tol = 0 keeps the fixed count (CPU devices, tests).
    "warmup_tol": (as_float, 0.0, lambda v: None if 0 <= v < 1 else "must be in [0, 1)"),
    "warmup_ms": (as_float, 0.0, lambda v: None if v >= 0 else "must be >= 0"),
    "warmup_max_s": (as_float, 2.0, lambda v: None if v > 0 else "must be > 0"),
    # GPU seconds the measured frames of one (point, round) may take; fewer frames (>= 3) past it.
    "max_point_s": (as_float_or_none, None, lambda v: None if v is None or v > 0 else "must be > 0"),
    # Device calibration (harness/calibrate.py) at the sweep's first resolution, into run.json.
    "calibrate": (as_bool, False, None),
}
TOP_KEYS = {"name", "description", "protocol", "fixed", "axes", "decal_params", "light_params", "decal_axes",
            "light_axes"}
ERROR_COLUMNS = ("rmse", "max_abs", "psnr", "bad_pixels", "rmse_vs_exact", "max_abs_vs_exact", "psnr_vs_exact")
STAT_COLUMNS = ("median", "p5", "p95", "mean", "std", "count", "rounds")


@dataclass
class Spec:
    source: str
    name: str
    protocol: dict
    fixed: dict
    axes: dict                 # key -> list of values (spec order)
    decal_params: dict = field(default_factory=dict)   # technique -> {param: value or list of values}
    light_params: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)
    decal_axes: dict = field(default_factory=dict)     # technique -> {axis key: list of values}
    light_axes: dict = field(default_factory=dict)

    def points(self) -> list[dict]:
        """Every point of the cartesian product, each a full parameter dict with a point_id."""
        keys = list(self.axes)
        out = []
        for combo in itertools.product(*(self.axes[k] for k in keys)):
            p = {k: AXES[k][1] for k in AXES}
            p.update(self.fixed)
            p.update(zip(keys, combo))
            out.extend(self._technique_points(p))
        seen = set()
        unique = []
        for p in out:  # an axis repeated a value: keep one
            if p["point_id"] not in seen:
                seen.add(p["point_id"])
                unique.append(p)
        return unique

    def _technique_points(self, p: dict) -> list[dict]:
        """One point per combination of the point's techniques' own axes: list-valued technique
        parameters and [decal_axes.TECH] / [light_axes.TECH] keys."""
        dt, lt = p["decal_technique"], p["light_technique"]
        dp, lp = self.decal_params.get(dt, {}), self.light_params.get(lt, {})
        extra = [(("decal_params", k), v) for k, v in dp.items() if isinstance(v, list)]
        extra += [(("light_params", k), v) for k, v in lp.items() if isinstance(v, list)]
        extra += [((None, k), v) for k, v in {**self.decal_axes.get(dt, {}), **self.light_axes.get(lt, {})}.items()]
        out = []
        for combo in itertools.product(*(v for _, v in extra)):
            q = dict(p)
            q["decal_params"] = {k: v for k, v in dp.items() if not isinstance(v, list)}
            q["light_params"] = {k: v for k, v in lp.items() if not isinstance(v, list)}
            for ((where, k), _), v in zip(extra, combo):
                if where is None:
                    q[k] = v
                else:
                    q[where][k] = v
            q["point_id"] = point_id(q)
            out.append(q)
        return out

    def to_dict(self) -> dict:
        d = {"name": self.name, "source": self.source, "protocol": self.protocol, "fixed": self.fixed,
             "axes": self.axes, "decal_params": self.decal_params, "light_params": self.light_params}
        for k in ("decal_axes", "light_axes"):  # only when used: run.json of older specs stays the same
            if getattr(self, k):
                d[k] = getattr(self, k)
        return d


def point_id(p: dict) -> str:
    """Stable hash of a point's parameters (not of the protocol: more rounds extend a point)."""
    key = {k: p[k] for k in AXES if not (k in LATE_AXES and p[k] == AXES[k][1])}
    key["decal_params"] = p.get("decal_params") or {}
    key["light_params"] = p.get("light_params") or {}
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def _check_value(src: str, where: str, key: str, v, table: dict):
    conv, _, check = table[key]
    try:
        v = conv(v)
    except TypeError as exc:
        raise SweepError(f"{src}: {where} {key} = {v!r}: {exc}") from None
    msg = check(v) if check is not None and v is not None else None
    if msg:
        raise SweepError(f"{src}: {where} {key} = {v!r}: {msg}")
    return v


def _check_technique_table(source, sect: str, kind: str, tech: str, table) -> None:
    """A [decal_params.TECH] / [decal_axes.TECH] (or light_) table names a registered technique."""
    import techniques
    if tech not in techniques.names(kind):
        raise SweepError(f"{source}: [{sect}.{tech}]: unknown {kind} technique; "
                         f"registered: {', '.join(techniques.names(kind))}")
    if not isinstance(table, dict):
        raise SweepError(f"{source}: [{sect}.{tech}] must be a table, got {table!r}")


def parse_spec(data: dict, source: str = "<spec>") -> Spec:
    """Validate a spec dict (as loaded from TOML); errors name the source, key and value."""
    if not isinstance(data, dict):
        raise SweepError(f"{source}: a sweep spec must be a table")
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise SweepError(f"{source}: unknown top-level key(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(TOP_KEYS))}")
    for sect in ("protocol", "fixed", "axes", "decal_params", "light_params", "decal_axes", "light_axes"):
        if sect in data and not isinstance(data[sect], dict):
            raise SweepError(f"{source}: [{sect}] must be a table, got {data[sect]!r}")
    protocol = {}
    for k, v in data.get("protocol", {}).items():
        if k not in PROTOCOL:
            raise SweepError(f"{source}: [protocol] unknown key {k!r} (= {v!r}); known: {', '.join(PROTOCOL)}")
        protocol[k] = _check_value(source, "[protocol]", k, v, PROTOCOL)
    protocol = {**{k: t[1] for k, t in PROTOCOL.items()}, **protocol}
    fixed = {}
    for k, v in data.get("fixed", {}).items():
        if k not in AXES:
            raise SweepError(f"{source}: [fixed] unknown key {k!r} (= {v!r}); known: {', '.join(AXES)}")
        if isinstance(v, list):
            raise SweepError(f"{source}: [fixed] {k} = {v!r}: one value expected (put lists under [axes])")
        fixed[k] = _check_value(source, "[fixed]", k, v, AXES)
    axes = {}
    for k, vals in data.get("axes", {}).items():
        if k not in AXES:
            raise SweepError(f"{source}: [axes] unknown key {k!r} (= {vals!r}); known: {', '.join(AXES)}")
        if k in fixed:
            raise SweepError(f"{source}: {k!r} is both in [fixed] and in [axes]")
        if not isinstance(vals, list):
            raise SweepError(f"{source}: [axes] {k} = {vals!r}: expected a list of values")
        if not vals:
            raise SweepError(f"{source}: [axes] {k} = []: an axis needs at least one value")
        axes[k] = [_check_value(source, "[axes]", k, v, AXES) for v in vals]
    params = {}
    for sect, kind in (("decal_params", "decals"), ("light_params", "lights")):
        params[sect] = {}
        for tech, table in data.get(sect, {}).items():
            import techniques
            _check_technique_table(source, sect, kind, tech, table)
            known = techniques.get(kind, tech).params
            bad = set(table) - set(known)
            if bad:
                raise SweepError(f"{source}: [{sect}.{tech}] unknown parameter(s) {', '.join(sorted(bad))}; "
                                 f"known: {', '.join(sorted(known)) or 'none'}")
            from techniques.base import TechniqueError
            for k, v in table.items():
                if isinstance(v, list) and not v:
                    raise SweepError(f"{source}: [{sect}.{tech}] {k} = []: a parameter axis needs at least one value")
                for one in (v if isinstance(v, list) else [v]):
                    try:
                        techniques.get(kind, tech).checked_params({k: one})
                    except TechniqueError as exc:
                        raise SweepError(f"{source}: [{sect}.{tech}] {exc}") from None
            params[sect][tech] = dict(table)
    tech_axes = {}
    for sect, kind in (("decal_axes", "decals"), ("light_axes", "lights")):
        tech_axes[sect] = {}
        for tech, table in data.get(sect, {}).items():
            _check_technique_table(source, sect, kind, tech, table)
            tech_axes[sect][tech] = {}
            for k, vals in table.items():
                if k not in AXES or k in ("decal_technique", "light_technique"):
                    raise SweepError(f"{source}: [{sect}.{tech}] unknown key {k!r} (= {vals!r}); known: "
                                     f"{', '.join(a for a in AXES if a not in ('decal_technique', 'light_technique'))}")
                if k in axes or k in fixed:
                    raise SweepError(f"{source}: [{sect}.{tech}] {k}: already in [{'axes' if k in axes else 'fixed'}]; "
                                     "a technique axis must be a key the main sweep leaves at its default")
                if not isinstance(vals, list) or not vals:
                    raise SweepError(f"{source}: [{sect}.{tech}] {k} = {vals!r}: expected a non-empty list of values")
                tech_axes[sect][tech][k] = [_check_value(source, f"[{sect}.{tech}]", k, v, AXES) for v in vals]
    name = data.get("name", Path(source).stem if source != "<spec>" else "sweep")
    if not isinstance(name, str):
        raise SweepError(f"{source}: name = {name!r}: expected a string")
    return Spec(source, name, protocol, fixed, axes, params["decal_params"], params["light_params"], raw=data,
                decal_axes=tech_axes["decal_axes"], light_axes=tech_axes["light_axes"])


def resolve_spec_path(path: str | os.PathLike) -> Path:
    """A path, or the name of a spec shipped in harness/specs (e.g. `paper-quick`)."""
    p = Path(path)
    if p.exists():
        return p
    for cand in (SPECS_DIR / p.name, SPECS_DIR / f"{p.name}.toml"):
        if cand.exists():
            return cand
    shipped = ", ".join(sorted(q.stem for q in SPECS_DIR.glob("*.toml")))
    raise SweepError(f"{path}: no such spec file (shipped specs: {shipped})")


def load_spec(path: str | os.PathLike) -> Spec:
    """A spec file; `FILE#SECTION` picks one sweep of a file that holds several (e.g. paper.toml#decals)."""
    text = str(path)
    section = None
    if "#" in text and not Path(text).exists():
        text, section = text.rsplit("#", 1)
    p = resolve_spec_path(text)
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not valid TOML: {exc}") from None
    sections = [k for k, v in data.items() if isinstance(v, dict) and "axes" in v]
    if section is not None:
        if section not in sections:
            raise SweepError(f"{p}: no sweep section {section!r}; sections: {', '.join(sections) or 'none'}")
        return parse_spec(data[section], f"{p}#{section}")
    if sections and not ({"axes", "fixed", "protocol"} & set(data)):
        raise SweepError(f"{p} holds several sweeps ({', '.join(sections)}): name one as "
                         f"{p.stem}#{sections[0]} (or run `decalbench paper` for the paper specs)")
    return parse_spec(data, str(p))


# -- what a point needs --------------------------------------------------------------------------
def scene_spec(p: dict):
    from harness.run import SceneSpec, parse_resolution
    w, h = parse_resolution(p["resolution"])
    return SceneSpec(scene=p["scene"], decals=p["decals"], decal_size=p["decal_size"],
                     rotation_deg=p["rotation_deg"], layers=p["layers"], lights=p["lights"],
                     light_height=p["light_height"], light_intensity=p["light_intensity"],
                     width=w, height=h, seed=p["seed"])


def brute_force_work(p: dict, decal_technique: str, light_technique: str) -> float:
    """Pixel x item evaluations of the brute-force parts of a configuration."""
    from harness.run import parse_resolution
    w, h = parse_resolution(p["resolution"])
    n = (p["decals"] if decal_technique == "brute-force" else 0) + \
        (p["lights"] if light_technique == "brute-force" else 0)
    return float(w) * h * n


def why_not(p: dict, info, protocol: dict) -> str | None:
    """None when the point can run on this device, else the status to record."""
    import techniques
    for kind, key in (("decals", "decal_technique"), ("lights", "light_technique")):
        try:
            cls = techniques.get(kind, p[key])
        except ValueError as exc:
            return f"unsupported: {exc}"
        reason = cls.why_not(info)
        if reason:
            return f"unsupported: {kind} technique {p[key]!r}: {reason}"
        if kind == "decals" and p["blend"] not in cls.blend_modes:
            return (f"unsupported: decals technique {p[key]!r} does not support blend {p['blend']!r} "
                    f"(supports {', '.join(cls.blend_modes)})")
        if kind == "lights" and p["falloff"] not in cls.falloffs:
            return (f"unsupported: lights technique {p[key]!r} does not support falloff {p['falloff']!r} "
                    f"(supports {', '.join(cls.falloffs)})")
        shading = p.get("shading", "deferred")
        if shading not in cls.shading_paths:
            return (f"unsupported: {kind} technique {p[key]!r} does not support shading path {shading!r} "
                    f"(supports {', '.join(cls.shading_paths)})")
    mw = protocol.get("max_work")
    if mw is not None:
        work = brute_force_work(p, p["decal_technique"], p["light_technique"])
        if work > mw:
            return f"skipped: brute-force work {work:.3g} pixel x items > max_work {mw:.3g}"
    return None


def _frame_config(p: dict, counters: bool, **override) -> dict:
    cfg = dict(decals=p["decal_technique"], lights=p["light_technique"], blend=p["blend"], falloff=p["falloff"],
               tau=p["tau"], counters=counters, decal_params=p["decal_params"] or None,
               light_params=p["light_params"] or None)
    if p.get("depth_format", "d32") != "d32":  # only when set: FrameConfig before depth_format still works
        cfg["depth_format"] = p["depth_format"]
    if p.get("shading", "deferred") != "deferred":
        cfg["shading"] = p["shading"]
    cfg.update(override)
    return cfg


def git_commit() -> str:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        if out.returncode != 0:
            return "unknown"
        commit = out.stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# -- output folder state ---------------------------------------------------------------------------
SAMPLE_HEADER = "point_id,round,frame,pass,ms\n"


class State:
    """What an output folder already holds; appends are line-at-a-time and re-read tolerantly."""

    def __init__(self, out: Path):
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.done: set[tuple[str, int]] = set()
        for rec in _read_jsonl(out / "done.jsonl"):
            self.done.add((rec["point_id"], int(rec["round"])))
        self.info: dict[str, dict] = {}
        for rec in _read_jsonl(out / "points.jsonl"):
            self.info.setdefault(rec["point_id"], {}).update(rec)
        self.samples: list[tuple] = []
        path = out / "samples.csv"
        if path.exists():
            import pandas as pd
            try:
                df = pd.read_csv(path, dtype={"point_id": str})
            except (pd.errors.EmptyDataError, pd.errors.ParserError):
                df = _read_samples_tolerant(path)
            n0 = len(df)
            if len(df):
                keep = [(pid, int(r)) in self.done for pid, r in zip(df["point_id"], df["round"])]
                df = df[keep].dropna()
            self.samples = list(df[["point_id", "round", "frame", "pass", "ms"]].itertuples(index=False, name=None))
            if len(df) != n0:  # a run was stopped mid-point: drop its partial samples
                self._rewrite_samples()
        else:
            self._rewrite_samples()

    def _rewrite_samples(self):
        tmp = self.out / "samples.csv.tmp"
        with open(tmp, "w") as f:
            f.write(SAMPLE_HEADER)
            f.writelines(f"{pid},{int(r)},{int(fr)},{ps},{ms!r}\n" for pid, r, fr, ps, ms in self.samples)
        os.replace(tmp, self.out / "samples.csv")

    def add_samples(self, pid: str, rnd: int, frames: list[dict[str, float]]):
        rows = [(pid, rnd, i, k, float(v)) for i, s in enumerate(frames) for k, v in s.items()]
        with open(self.out / "samples.csv", "a") as f:
            f.write("".join(f"{a},{b},{c},{d},{e!r}\n" for a, b, c, d, e in rows))
            f.flush()
            os.fsync(f.fileno())
        _append_jsonl(self.out / "done.jsonl", {"point_id": pid, "round": rnd})
        self.samples.extend(rows)
        self.done.add((pid, rnd))

    def set_info(self, pid: str, rec: dict):
        rec = {"point_id": pid, **rec}
        self.info.setdefault(pid, {}).update(rec)
        _append_jsonl(self.out / "points.jsonl", rec)


def _read_jsonl(path: Path):
    if not path.exists():
        return
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by an interrupted run
        if isinstance(rec, dict) and "point_id" in rec:
            yield rec


def _read_samples_tolerant(path: Path):
    import pandas as pd
    rows = []
    for line in path.read_text().splitlines()[1:]:
        parts = line.split(",")
        if len(parts) != 5:
            continue
        try:
            rows.append((parts[0], int(parts[1]), int(parts[2]), parts[3], float(parts[4])))
        except ValueError:
            continue
    return pd.DataFrame(rows, columns=["point_id", "round", "frame", "pass", "ms"])


def _append_jsonl(path: Path, rec: dict):
    with open(path, "a") as f:
        f.write(json.dumps(rec, default=_json_default) + "\n")
        f.flush()
        os.fsync(f.fileno())


def _json_default(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return str(v)


# -- results -----------------------------------------------------------------------------------------
def point_columns(p: dict) -> dict:
    from harness.run import parse_resolution
    w, h = parse_resolution(p["resolution"])
    row = {"point_id": p["point_id"]}
    row.update({k: p[k] for k in AXES})
    row["width"], row["height"] = w, h
    row["light_radius"] = math.sqrt(p["light_intensity"] / p["tau"])
    row["decal_params"] = json.dumps(p["decal_params"], sort_keys=True) if p["decal_params"] else ""
    row["light_params"] = json.dumps(p["light_params"], sort_keys=True) if p["light_params"] else ""
    return row


def build_results(points: list[dict], state: State, meta: dict):
    """The tidy table: one row per point x pass (one status row for a point that did not run)."""
    import pandas as pd
    samples = pd.DataFrame(state.samples, columns=["point_id", "round", "frame", "pass", "ms"])
    stats = {}
    if len(samples):
        g = samples.groupby(["point_id", "pass"], sort=False)["ms"]
        agg = pd.DataFrame({"median": g.median(), "p5": g.quantile(0.05), "p95": g.quantile(0.95),
                            "mean": g.mean(), "std": g.std(ddof=0), "count": g.count()})
        agg["rounds"] = samples.groupby(["point_id", "pass"], sort=False)["round"].nunique()
        for (pid, ps), r in agg.iterrows():
            stats.setdefault(pid, []).append((ps, r.to_dict()))
    rows = []
    for p in points:
        pid = p["point_id"]
        info = state.info.get(pid, {})
        base = point_columns(p)
        status = info.get("status", "pending")
        if status == "ok" and pid not in stats:
            status = "pending"
        extra = {k: v for k, v in info.items() if k not in ("point_id", "status")}
        base.update({"status": status, "note": extra.pop("note", "")})
        base.update(extra)
        base.update(meta)
        if pid in stats and status == "ok":
            for ps, st in stats[pid]:
                rows.append({**base, "pass": ps, **st})
        else:
            rows.append({**base, "pass": ""})
    df = pd.DataFrame(rows)
    for c in ("count", "rounds"):
        if c in df:
            df[c] = df[c].astype("Int64")
    front = list(point_columns(points[0]) if points else ["point_id"]) + ["status", "note", "pass", *STAT_COLUMNS]
    front = [c for c in front if c in df.columns]
    errs = [c for c in ERROR_COLUMNS if c in df.columns]
    tail = [c for c in meta if c in df.columns]
    rest = sorted(c for c in df.columns if c not in front and c not in errs and c not in tail)
    return df[front + errs + rest + tail]


def write_results(df, out: Path):
    tmp = out / "results.csv.tmp"
    df.to_csv(tmp, index=False)
    os.replace(tmp, out / "results.csv")


# -- running -------------------------------------------------------------------------------------------
def _label(p: dict) -> str:
    parts = []
    if p["decals"]:
        parts.append(f"{p['decal_technique']}/{p['blend']} {p['decals']}d@{p['decal_size']:g}")
    if p["lights"]:
        parts.append(f"{p['light_technique']}/{p['falloff']} {p['lights']}l@r{math.sqrt(p['light_intensity'] / p['tau']):.2g}")
    if not parts:
        parts.append(f"{p['decal_technique']}+{p['light_technique']} (empty)")
    for k in ("decal_params", "light_params"):
        if p.get(k):
            parts.append(json.dumps(p[k], sort_keys=True))
    if p.get("depth_format", "d32") != "d32":
        parts.append(p["depth_format"])
    return f"{p['resolution']} " + ", ".join(parts)


def measure_point_metrics(ctx, scene, p: dict, protocol: dict, refs, scene_key) -> dict:
    """Untimed: work counters and image error against the brute-force references."""
    from harness.measure import evaluate
    return evaluate(ctx, scene, _frame_config(p, counters=True), refs, scene_key, error=protocol["error"],
                    max_reference_work=protocol["max_reference_work"])


def run_sweep(spec: Spec, out: str | os.PathLike, ctx=None, device: str | None = None, progress: bool = True,
              max_tasks: int | None = None, make_plots: bool = True, log=print) -> Path:
    """Run (or resume) a sweep into `out`; returns the path of results.csv.
    `max_tasks` stops after that many (point, round) measurements (a resumable interruption)."""
    from harness import gpu
    from harness.measure import References
    out = Path(out)
    state = State(out)
    points = spec.points()
    own_ctx = ctx is None
    if own_ctx:
        ctx = gpu.Context(device=device)
    try:
        info = ctx.info
        meta = {"device": info.name, "driver": f"{info.driver_name} {info.driver_info}".strip(),
                "api_version": info.api_version, "commit": git_commit()}
        proto = spec.protocol
        calibration = None
        if proto["calibrate"] and points:
            from harness.calibrate import calibrate, format_calibration
            from harness.run import parse_resolution
            calibration = calibrate(ctx, *parse_resolution(points[0]["resolution"]))
            log(format_calibration(calibration))
        _write_run_json(out, spec, points, meta, calibration)
        for p in points:  # status of points that cannot run here (recomputed: the device may differ)
            reason = why_not(p, info, proto)
            old = state.info.get(p["point_id"], {}).get("status")
            if reason and old != reason:
                state.set_info(p["point_id"], {"status": reason})
            elif not reason and old and old != "ok" and not old.startswith("failed"):
                state.set_info(p["point_id"], {"status": "pending"})
        runnable = [p for p in points if not why_not(p, info, proto)]
        tasks = [(r, p) for r in range(1, proto["rounds"] + 1) for p in runnable
                 if (p["point_id"], r) not in state.done]
        write_results(build_results(points, state, meta), out)
        n_unsup = len(points) - len(runnable)
        log(f"sweep {spec.name}: {len(points)} points ({n_unsup} cannot run here), {proto['rounds']} rounds; "
            f"{len(tasks)} measurements to do -> {out}")
        scenes: dict = {}
        refs = References(ctx)
        failed: set[str] = set()
        bar = None
        if progress and tasks:
            from tqdm import tqdm
            bar = tqdm(total=len(tasks), unit="pt", dynamic_ncols=True, file=sys.stderr)
        n_done = 0
        last_write = time.perf_counter()
        try:
            for rnd, p in tasks:
                if max_tasks is not None and n_done >= max_tasks:
                    log(f"stopped after {n_done} measurements (max_tasks); rerun the same command to continue")
                    break
                pid = p["point_id"]
                if bar is not None:
                    bar.set_description_str(f"r{rnd} {_label(p)}"[:70])
                if pid in failed:
                    if bar is not None:
                        bar.update(1)
                    continue
                try:
                    _run_task(ctx, p, rnd, proto, state, scenes, refs)
                except KeyboardInterrupt:
                    raise
                except Exception as exc:  # one bad point must not lose the sweep
                    failed.add(pid)
                    msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                    state.set_info(pid, {"status": f"failed: {msg}"})
                    log(f"point {pid} ({_label(p)}) failed: {msg}")
                n_done += 1
                if bar is not None:
                    bar.update(1)
                # results.csv is derived (resume reads samples.csv and done.jsonl): rewriting it
                # after every task costs O(samples) each time, so at most every 20 s.
                if time.perf_counter() - last_write > 20:
                    write_results(build_results(points, state, meta), out)
                    last_write = time.perf_counter()
        finally:
            if bar is not None:
                bar.close()
            write_results(build_results(points, state, meta), out)
    finally:
        if own_ctx:
            ctx.release()
    if make_plots:
        try:
            from harness import plots
            made = plots.make_plots(out)
            if made:
                log(f"plots: {', '.join(p.name for p in made)}")
        except Exception as exc:  # plots are a convenience; the tables are the result
            log(f"plots failed: {type(exc).__name__}: {exc}")
    return out / "results.csv"


def _run_task(ctx, p, rnd, proto, state: State, scenes: dict, refs):
    from harness.measure import Protocol, timed
    from harness.run import build_scene
    pid = p["point_id"]
    sspec = scene_spec(p)
    key = astuple(sspec)
    if key not in scenes:
        while len(scenes) >= 2:  # scenes of 1M decals are large: keep the current and the last
            scenes.pop(next(iter(scenes)))
        scenes[key] = build_scene(sspec)
    scene = scenes[key]
    if state.info.get(pid, {}).get("status") != "ok":
        t0 = time.perf_counter()
        rec = measure_point_metrics(ctx, scene, p, proto, refs, key) if proto["counters"] or proto["error"] else {}
        if not proto["counters"]:
            rec = {k: v for k, v in rec.items() if not isinstance(v, int) or k == "bad_pixels"}
        rec["metrics_s"] = round(time.perf_counter() - t0, 3)
        state.set_info(pid, {"status": "ok", **rec})
    t = timed(ctx, scene, _frame_config(p, counters=False), Protocol.from_dict(proto))
    rec = state.info.get(pid, {})
    warm = {"build_s": round(t["build_s"], 3),
            "warmup_frames_max": max(t["warmup_frames"], rec.get("warmup_frames_max", 0)),
            "warmup_rounds": rec.get("warmup_rounds", 0) + 1,
            "warmup_unconverged": rec.get("warmup_unconverged", 0) + (0 if t["converged"] else 1)}
    state.add_samples(pid, rnd, t["samples"])
    state.set_info(pid, warm)


def _write_run_json(out: Path, spec: Spec, points: list[dict], meta: dict, calibration: dict | None = None):
    path = out / "run.json"
    old = {}
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except json.JSONDecodeError:
            old = {}
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    run = {"date": now, "commit": meta["commit"], "device": meta["device"], "driver": meta["driver"]}
    if calibration:
        run["calibration"] = calibration
    runs = old.get("runs", []) + [run]
    doc = {"device": meta["device"], "driver": meta["driver"], "vulkan": meta["api_version"],
           "resolutions": sorted({p["resolution"] for p in points}), "commit": meta["commit"],
           "date": old.get("date", now), "runs": runs, "points": len(points), "spec": spec.to_dict()}
    cal = calibration or old.get("calibration")
    if cal:
        doc["calibration"] = cal
    if old.get("spec") and old["spec"] != doc["spec"]:
        doc["previous_spec"] = old["spec"]
    path.write_text(json.dumps(doc, indent=1, default=_json_default))


# -- CLI -----------------------------------------------------------------------------------------------
def cmd_sweep(a) -> int:
    spec = load_spec(a.spec)
    out = Path(a.out) if a.out else Path("out") / f"sweep-{spec.name}"
    if a.dry_run:
        for p in spec.points():
            print(f"{p['point_id']}  {_label(p)}")
        print(f"{len(spec.points())} points x {spec.protocol['rounds']} rounds")
        return 0
    t0 = time.perf_counter()
    path = run_sweep(spec, out, device=a.device, progress=not a.no_progress, max_tasks=a.max_tasks,
                     make_plots=not a.no_plots)
    print(f"wrote {path} ({time.perf_counter() - t0:.0f} s)")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="measure the cartesian product of a TOML spec's axes (resumable)")
    p.add_argument("spec", help="sweep spec (.toml), or the name of one in harness/specs (e.g. paper-quick)")
    p.add_argument("--out", default=None, help="output folder (default out/sweep-NAME); rerun to resume")
    p.add_argument("--device", default=None, help="substring of the Vulkan device name to use")
    p.add_argument("--no-plots", action="store_true", help="do not draw the plots at the end")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--dry-run", action="store_true", help="list the points and exit")
    p.add_argument("--max-tasks", type=int, default=None,
                   help="stop after this many (point, round) measurements (resume later)")
    p.set_defaults(fn=cmd_sweep)
    return p
