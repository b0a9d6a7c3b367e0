"""The output folder of a sweep: raw samples and point records appended as they are measured
(so an interrupted run loses at most the measurement in flight), and the tidy results table
derived from them."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .spec import AXES, ERROR_COLUMNS, STAT_COLUMNS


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


