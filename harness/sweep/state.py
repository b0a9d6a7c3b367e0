"""The output folder of a sweep: raw samples and point records appended as they are measured
(so an interrupted run loses at most the measurement in flight), and the tidy results table
derived from them. Raw samples are never deleted: what a resume cannot count is moved, line for
line, into samples.set-aside.csv and named in one log line."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

from harness.point import Point
from harness.files import append, append_jsonl, atomic_write, atomic_write_with, read_bytes, read_jsonl, rewrite_jsonl
from harness.point_stats import LONG_FORM_SCHEMA, is_stat, rows_of, write_stats
from .records import take_back
from .lock import LOCK_NAME, FolderLock, check_not_in_use  # noqa: F401  (the folder's lock, re-exported)
from .spec import AXES, ERROR_COLUMNS, STAT_COLUMNS, SweepError

# The layout of a results folder. 2: run.json has `schema`, points.jsonl a `code_version` per
# point (harness.measure.code_version), samples.set-aside.csv holds what a resume could not count.
# 3: the counters and technique stats long-form in stats.csv (harness.point_stats), not as
# columns of results.csv; `decalbench migrate` brings a folder of 2 or before to it.
RESULTS_SCHEMA = LONG_FORM_SCHEMA
SAMPLE_HEADER = "point_id,round,frame,pass,ms\n"
SAMPLE_COLUMNS = ["point_id", "round", "frame", "pass", "ms"]
SET_ASIDE = "samples.set-aside.csv"
KEY = ["point_id", "round", "frame", "pass"]


class State:
    """What an output folder holds of committed measurements. Appends are whole lines, each
    (point, round) committed by a done.jsonl record after its samples. On opening:
    - a line torn by a kill (no newline at the end) is cut off; it is not a sample;
    - a (point, round) whose samples are there but whose record is missing (done.jsonl lost,
      truncated, or the run killed between the two appends) is taken back into the journal when
      its samples are whole: every frame has the same passes, and as many frames as the protocol
      (`frames`) or another round of that point measured; a record whose samples are missing is
      measured again;
    - every other line that cannot be counted (malformed, duplicated, a partial round) is moved
      to samples.set-aside.csv, never dropped; `dropped` says what, for one log line.
    writable=False (merge's inputs, reports) reads the same and changes nothing on disk."""

    def __init__(self, out: Path, frames: int | None = None, writable: bool = True):
        self.out = Path(out)
        self.writable = writable
        if writable:
            self.out.mkdir(parents=True, exist_ok=True)
        self.dropped: list[str] = []
        for name in ("done.jsonl", "points.jsonl"):
            torn = self._cut_torn_tail(self.out / name)
            if torn is not None:
                self.dropped.append(f"a torn last line of {name} ({_show(torn)})")
        done: dict[tuple[str, int], int | None] = {}
        for rec in read_jsonl(self.out / "done.jsonl"):
            try:
                done[(str(rec["point_id"]), int(rec["round"]))] = rec.get("samples")
            except (KeyError, TypeError, ValueError):
                continue
        self.info: dict[str, dict] = {}
        for rec in read_jsonl(self.out / "points.jsonl"):
            self.info.setdefault(str(rec["point_id"]), {}).update(rec)
        df, lines, torn, bad, has_header = _read_samples(self.out / "samples.csv")
        if torn is not None:
            self.dropped.append(f"a torn last line of samples.csv ({_show(torn)})")
        aside = list(bad) + ([torn] if torn and torn.strip() else [])  # raw lines that leave samples.csv
        if bad:
            self.dropped.append(f"{len(bad)} malformed line(s) of samples.csv")
        dup = df.duplicated(KEY, keep="first").to_numpy() if len(df) else []
        if len(df) and dup.any():  # two writers measured the same (point, round): the first commit counts
            aside += [lines[i] for i in df.index[dup]]
            self.dropped.append(f"{int(dup.sum())} duplicated sample(s)")
            df = df[~dup]
        have = df.groupby(["point_id", "round"]).size().to_dict() if len(df) else {}
        lost = [k for k, n in done.items() if have.get(k, 0) == 0 or (n is not None and have[k] != n)]
        for k in lost:
            del done[k]
        if lost:
            self.dropped.append(f"{len(lost)} (point, round)(s) in done.jsonl without their samples "
                                + ("(measured again)" if writable else "(left out)"))
        recovered = _whole_rounds(df, set(done), frames)
        if recovered:
            done.update(recovered)
            self.dropped.append(f"{len(recovered)} (point, round)(s) whose samples are whole but whose record "
                                "was missing: " + ("taken back into done.jsonl" if writable else "counted"))
        self.done: set[tuple[str, int]] = set(done)
        # a measured point without its record: points.jsonl lost or cut; never left to read as pending
        unrecorded = sorted({pid for pid, _ in self.done} - {pid for pid, rec in self.info.items() if "status" in rec})
        taken = take_back(self.out, unrecorded) if unrecorded else {}
        for pid, rec in taken.items():
            self.info[pid] = {**rec, **self.info.get(pid, {})}
        if taken:
            self.dropped.append(f"{len(taken)} point record(s) missing from points.jsonl: taken back from "
                                "results.csv and stats.csv" + ("" if writable else " (points.jsonl left as it is)"))
        keep = ([(pid, r) in self.done for pid, r in zip(df["point_id"], df["round"])] if len(df) else [])
        n_partial = len(df) - sum(keep)
        if n_partial:
            aside += [lines[i] for i, k in zip(df.index, keep) if not k]
            self.dropped.append(f"{n_partial} sample(s) of (point, round)s that are neither committed nor whole")
        df = df[keep] if len(df) else df
        if aside:
            # a reader changes nothing: what a resume would move aside is only left out here
            self.dropped.append(f"{len(aside)} line(s) " + (f"kept in {SET_ASIDE}" if writable
                                                             else "left out (the folder is unchanged)"))
        self.samples: list[tuple] = list(df[SAMPLE_COLUMNS].itertuples(index=False, name=None))
        if not writable:
            return
        if aside:  # first the copy, then the removal: a kill in between leaves a line twice, never none
            self._set_aside(aside)
        if not has_header or torn is not None or aside:
            self._rewrite_samples()
        for rec in taken.values():
            append_jsonl(self.out / "points.jsonl", rec)
        if lost or recovered:
            rewrite_jsonl(self.out / "done.jsonl", [{"point_id": pid, "round": r, **({"samples": n} if n else {}),
                                                     **({"recovered": True} if (pid, r) in recovered else {})}
                                                    for (pid, r), n in done.items()])

    def _cut_torn_tail(self, path: Path) -> bytes | None:
        """The bytes after a file's last newline (a line torn by a kill), cut off when writable."""
        data = read_bytes(path) if path.exists() else b""
        if not data or data.endswith(b"\n"):
            return None
        cut = data.rfind(b"\n") + 1
        if self.writable:
            try:
                with open(path, "rb+") as f:
                    f.truncate(cut)
                    os.fsync(f.fileno())
            except OSError:
                pass  # read as if cut; the next writer cuts it
        return data[cut:]

    def _set_aside(self, lines: list[bytes]):
        path = self.out / SET_ASIDE
        have = set(read_bytes(path).split(b"\n")) if path.exists() else set()
        new = [ln for ln in lines if ln not in have]
        if new:
            append(path, (b"" if path.exists() else SAMPLE_HEADER.encode()) + b"".join(ln + b"\n" for ln in new))

    def _rewrite_samples(self):
        atomic_write(self.out / "samples.csv", SAMPLE_HEADER + "".join(
            f"{pid},{int(r)},{int(fr)},{ps},{ms!r}\n" for pid, r, fr, ps, ms in self.samples))

    def add_samples(self, pid: str, rnd: int, frames: list[dict[str, float]]):
        rows = [(pid, rnd, i, k, float(v)) for i, s in enumerate(frames) for k, v in s.items()]
        path = self.out / "samples.csv"
        append(path, ("" if path.exists() and path.stat().st_size else SAMPLE_HEADER)
               + "".join(f"{a},{b},{c},{d},{e!r}\n" for a, b, c, d, e in rows))
        # the commit: its sample count lets a resume tell complete samples from lost ones
        append_jsonl(self.out / "done.jsonl", {"point_id": pid, "round": rnd, "samples": len(rows)})
        self.samples.extend(rows)
        self.done.add((pid, rnd))

    def set_info(self, pid: str, rec: dict):
        rec = {"point_id": pid, **rec}
        self.info.setdefault(pid, {}).update(rec)
        append_jsonl(self.out / "points.jsonl", rec)


def _whole_rounds(df, done: set, frames: int | None) -> dict[tuple[str, int], int]:
    """(point, round) -> sample count for rounds without a record whose samples are whole: frames
    0..F-1 each with the same passes, and the frames and passes of another whole round of the point
    (or, for a point measured once, the protocol's frames)."""
    if not len(df):
        return {}
    g = df.groupby(["point_id", "round"])
    shape = g.agg(n=("ms", "size"), frames=("frame", "nunique"), fmax=("frame", "max"), passes=("pass", "nunique"))
    shape["whole"] = (shape["n"] == shape["frames"] * shape["passes"]) & (shape["fmax"] == shape["frames"] - 1)
    shape["done"] = [k in done for k in shape.index]
    todo = shape[~shape["done"] & shape["whole"]]
    if not len(todo):
        return {}
    pass_sets = g["pass"].agg(frozenset)
    out = {}
    for (pid, rnd), r in todo.iterrows():
        others = shape.loc[pid]
        others = others[(others.index != rnd) & others["whole"]]
        # another whole round of the point fixes the passes a round has (a cut at a frame's end or
        # a writer's lines without the rest would otherwise pass for whole)
        same = [o for o in others.index if pass_sets[(pid, o)] == pass_sets[(pid, rnd)]
                and others.loc[o, "frames"] == r["frames"]]
        if same or (r["frames"] == frames and not len(others)):
            out[(pid, int(rnd))] = int(r["n"])
    return out


def _show(tail: bytes) -> str:
    text = tail.decode("utf-8", "replace")
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _read_samples(path: Path):
    """(samples, raw lines by row index, torn tail or None, malformed raw lines, whether the header
    is there): every line that is not a whole record (a torn tail, a cut field, a glued line) is
    left out of the samples and returned as it was."""
    import pandas as pd
    empty = pd.DataFrame({c: pd.Series(dtype=t) for c, t in zip(SAMPLE_COLUMNS, (str, int, int, str, float))})
    if not path.exists():
        return empty, [], None, [], False
    data = read_bytes(path)
    torn = None
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        data, torn = data[:cut], data[cut:]
    has_header = data.startswith(SAMPLE_HEADER.encode())
    body = data[len(SAMPLE_HEADER):] if has_header else data
    lines = [ln for ln in body.split(b"\n") if ln.strip()]
    if not lines:
        return empty, lines, torn, [], has_header
    text = pd.Series([ln.decode("utf-8", "replace") for ln in lines])
    parts = text.str.split(",", expand=True)
    if parts.shape[1] < 5:
        return empty, lines, torn, lines, has_header
    ncols = text.str.count(",") + 1
    rnd = pd.to_numeric(parts[1], errors="coerce")
    frame = pd.to_numeric(parts[2], errors="coerce")
    ms = pd.to_numeric(parts[4], errors="coerce")
    good = ((ncols == 5) & rnd.notna() & frame.notna() & ms.notna() & (rnd == rnd.round())
            & (frame == frame.round()) & (parts[0].fillna("") != "") & (parts[3].fillna("") != ""))
    bad = [lines[i] for i in good.index[~good]]
    df = pd.DataFrame({"point_id": parts[0][good], "round": rnd[good].astype(int), "frame": frame[good].astype(int),
                       "pass": parts[3][good], "ms": ms[good].astype(float)})
    return df, lines, torn, bad, has_header


# -- results -----------------------------------------------------------------------------------------
def point_columns(p: Point) -> dict:
    row = {"point_id": p.point_id}
    row.update({k: getattr(p, k) for k in AXES})
    row["width"], row["height"] = p.size
    row["light_radius"] = math.sqrt(p.light_intensity / p.tau)
    row["decal_params"] = json.dumps(p.decal_params, sort_keys=True) if p.decal_params else ""
    row["light_params"] = json.dumps(p.light_params, sort_keys=True) if p.light_params else ""
    return row


def build_results(points: list[Point], state: State, meta: dict):
    """The tidy table: one row per point x pass (one status row for a point that did not run);
    a point's stats are in build_stats' table, not here."""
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
        pid = p.point_id
        info = state.info.get(pid, {})
        base = point_columns(p)
        status = info.get("status", "pending")
        if status == "ok" and pid not in stats:
            status = "pending"
        extra = {k: v for k, v in info.items() if k not in ("point_id", "status") and not is_stat(k)}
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


def build_stats(points: list[Point], state: State) -> list[tuple]:
    """The long-form stats (harness.point_stats): the rows of every point of the table that has any."""
    return [row for p in points for row in rows_of(p.point_id, state.info.get(p.point_id, {}))]


def write_results(df, out: Path):
    atomic_write_with(Path(out) / "results.csv", lambda tmp: df.to_csv(tmp, index=False))


def write_tables(points: list[Point], state: State, meta: dict, out: Path):
    """The folder's two derived tables, results.csv and stats.csv, from what it holds now."""
    write_stats(out, build_stats(points, state))
    write_results(build_results(points, state, meta), out)


def check_spec_recorded(out: Path, run: dict):
    """run.json is the only record of the spec and protocol the samples were measured with: a
    folder with measurements but no spec there is refused, never resumed under whatever spec is
    given. A folder holding committed (point, round)s has its spec in `run` (its run.json); else one
    line naming the file."""
    if isinstance(run.get("spec"), dict):
        return
    measured = len(State(out, writable=False).done)
    samples = out / "samples.csv"
    if not measured and not (samples.is_file() and samples.stat().st_size > len(SAMPLE_HEADER)):
        return
    path = out / "run.json"
    what = ("missing" if not path.exists() else "an empty record ({})" if not run else "has no 'spec'")
    held = f"{measured} measured (point, round)(s)" if measured else "samples (samples.csv)"
    raise SweepError(f"{path}: {what}, but {out} holds {held}: the spec and protocol "
                     "(frames, warm-up) they were measured with are recorded nowhere else, so no run may add to "
                     "them; restore run.json (a copy of the folder has it) or use another --out")
