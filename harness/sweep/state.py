"""The output folder of a sweep: raw samples and point records appended as they are measured
(so an interrupted run loses at most the measurement in flight), and the tidy results table
derived from them."""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import socket
from pathlib import Path

import numpy as np

from .spec import AXES, ERROR_COLUMNS, STAT_COLUMNS, SweepError

try:
    import fcntl
except ImportError:  # no advisory locks: the owner's pid and host alone decide
    fcntl = None


# -- one run per folder ------------------------------------------------------------------------------
LOCK_NAME = "sweep.lock"


class FolderLock:
    """An exclusive lock on a results folder for the whole of a run: the file `sweep.lock` holds
    the owner's pid and host (JSON). Two runs appending to one folder interleave their samples
    and commits, so a second run is refused. The file is also held by an advisory lock (flock),
    which the kernel drops when the owner dies: a lock file left by a run that was killed is
    taken over, once its pid is confirmed gone on this host. A lock of another host cannot be
    checked from here and is never taken over."""

    def __init__(self, out: Path, log=print):
        self.path = Path(out) / LOCK_NAME
        self.log = log
        self.fd: int | None = None

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()

    def acquire(self):
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise SweepError(f"{self.path}: cannot create the lock file ({exc.strerror}); "
                                 "use another --out") from None
            try:
                if fcntl is not None:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    except BlockingIOError:
                        raise SweepError(self._busy(_read_owner(fd), "another sweep")) from None
                    except OSError:
                        pass  # a file system without flock: the recorded pid and host decide
                try:  # the owner that released it may have removed the file meanwhile: lock the new one
                    if os.fstat(fd).st_ino != os.stat(self.path).st_ino:
                        continue
                except FileNotFoundError:
                    continue
                owner = _read_owner(fd)
                if owner is not None:
                    if owner.get("unreadable"):
                        raise SweepError(f"{self.path}: a lock file that cannot be read: if no sweep writes to "
                                         f"{self.path.parent}, delete it")
                    if owner.get("host") != me["host"]:
                        raise SweepError(self._busy(owner, "a sweep on another host") + f"; if that run is over, "
                                         f"delete {self.path}")
                    if _pid_alive(owner.get("pid")):
                        raise SweepError(self._busy(owner, "another sweep"))
                    self.log(f"{self.path}: stale lock of pid {owner.get('pid')} on {owner.get('host')} "
                             f"(since {owner.get('started', '?')}; that process is gone): taken over")
                os.ftruncate(fd, 0)
                os.lseek(fd, 0, os.SEEK_SET)
                os.write(fd, (json.dumps(me) + "\n").encode())
                os.fsync(fd)
                self.fd, fd = fd, None
                return
            finally:
                if fd is not None:
                    os.close(fd)
        raise SweepError(f"{self.path}: could not take the lock (removed and recreated while trying); try again")

    def release(self):
        if self.fd is None:
            return
        try:  # remove while still holding it: a run that opened the old file sees it gone and retries
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)
        self.fd = None

    def _busy(self, owner, who):
        if owner is None or owner.get("unreadable"):  # locked a moment ago, its owner not written yet
            whose = "starting"
        else:
            since = f", since {owner['started']}" if owner.get("started") else ""
            whose = f"pid {owner.get('pid', '?')} on {owner.get('host', '?')}{since}"
        return (f"{self.path.parent}: in use by {who} ({whose}; lock {self.path}): "
                "wait for it to finish or use another --out")


def _read_owner(fd: int) -> dict | None:
    """The owner recorded in a lock file; None when it is empty (free). Content that is not an
    owner record is {"unreadable": True}: reported, never taken over."""
    os.lseek(fd, 0, os.SEEK_SET)
    data = os.read(fd, 4096)
    if not data.strip():
        return None
    try:
        rec = json.loads(data)
    except ValueError:
        rec = None
    if not isinstance(rec, dict) or "pid" not in rec or "host" not in rec:
        return {"unreadable": True}
    return rec


def _pid_alive(pid) -> bool:
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return True  # not a pid we can check: assume it runs
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    try:  # a killed process its parent has not reaped yet is gone too
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


# -- output folder state ---------------------------------------------------------------------------
SAMPLE_HEADER = "point_id,round,frame,pass,ms\n"
SAMPLE_COLUMNS = ["point_id", "round", "frame", "pass", "ms"]


class State:
    """What an output folder holds of committed measurements. Appends are whole lines, each
    (point, round) committed by a done.jsonl record after its samples; on opening, what was not
    committed (samples of a (point, round) without its record, a record whose samples are
    missing, a line torn by a kill) is dropped, and `dropped` says what, for one log line.
    Opening one rewrites the folder's files: only the holder of its FolderLock does (run_sweep)."""

    def __init__(self, out: Path):
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.dropped: list[str] = []
        for name in ("done.jsonl", "points.jsonl"):
            torn = _cut_torn_tail(out / name)
            if torn is not None:
                self.dropped.append(f"a torn last line of {name} ({_show(torn)})")
        done: dict[tuple[str, int], int | None] = {}
        for rec in _read_jsonl(out / "done.jsonl"):
            try:
                done[(str(rec["point_id"]), int(rec["round"]))] = rec.get("samples")
            except (KeyError, TypeError, ValueError):
                continue
        self.info: dict[str, dict] = {}
        for rec in _read_jsonl(out / "points.jsonl"):
            self.info.setdefault(rec["point_id"], {}).update(rec)
        path = out / "samples.csv"
        df, torn, n_bad, has_header = _read_samples(path)
        if torn is not None:
            self.dropped.append(f"a torn last line of samples.csv ({_show(torn)})")
        if n_bad:
            self.dropped.append(f"{n_bad} malformed line(s) of samples.csv")
        n_dup = int(df.duplicated(["point_id", "round", "frame", "pass"]).sum())
        if n_dup:  # two writers measured the same (point, round): keep the first commit's samples
            df = df.drop_duplicates(["point_id", "round", "frame", "pass"], keep="first")
            self.dropped.append(f"{n_dup} duplicated sample(s)")
        have = df.groupby(["point_id", "round"]).size().to_dict() if len(df) else {}
        # A (point, round) is done only with its samples all there: a record of a (point, round)
        # whose samples were lost is measured again.
        lost = [k for k, n in done.items() if have.get(k, 0) == 0 or (n is not None and have[k] != n)]
        for k in lost:
            del done[k]
        if lost:
            self.dropped.append(f"{len(lost)} (point, round)(s) in done.jsonl without their samples "
                                "(measured again)")
        self.done: set[tuple[str, int]] = set(done)
        keep = [(pid, r) in self.done for pid, r in zip(df["point_id"], df["round"])] if len(df) else []
        n_uncommitted = len(df) - sum(keep)
        if n_uncommitted:  # a run stopped mid-point: its partial samples
            self.dropped.append(f"{n_uncommitted} sample(s) of (point, round)s not in done.jsonl")
        df = df[keep] if len(df) else df
        self.samples: list[tuple] = list(df[SAMPLE_COLUMNS].itertuples(index=False, name=None))
        if not has_header or torn is not None or n_bad or n_dup or n_uncommitted:
            self._rewrite_samples()
        if lost:
            _rewrite_lines(out / "done.jsonl", [{"point_id": pid, "round": r, **({"samples": n} if n else {})}
                                                for (pid, r), n in done.items()])

    def _rewrite_samples(self):
        tmp = self.out / "samples.csv.tmp"
        with open(tmp, "w") as f:
            f.write(SAMPLE_HEADER)
            f.writelines(f"{pid},{int(r)},{int(fr)},{ps},{ms!r}\n" for pid, r, fr, ps, ms in self.samples)
        os.replace(tmp, self.out / "samples.csv")

    def add_samples(self, pid: str, rnd: int, frames: list[dict[str, float]]):
        rows = [(pid, rnd, i, k, float(v)) for i, s in enumerate(frames) for k, v in s.items()]
        _append(self.out / "samples.csv", "".join(f"{a},{b},{c},{d},{e!r}\n" for a, b, c, d, e in rows))
        # the commit: its sample count lets a resume tell complete samples from lost ones
        _append_jsonl(self.out / "done.jsonl", {"point_id": pid, "round": rnd, "samples": len(rows)})
        self.samples.extend(rows)
        self.done.add((pid, rnd))

    def set_info(self, pid: str, rec: dict):
        rec = {"point_id": pid, **rec}
        self.info.setdefault(pid, {}).update(rec)
        _append_jsonl(self.out / "points.jsonl", rec)


def _show(tail: bytes) -> str:
    text = tail.decode("utf-8", "replace")
    return repr(text if len(text) <= 40 else text[:37] + "...")


def _cut_torn_tail(path: Path) -> bytes | None:
    """Truncate a file after its last newline; the bytes cut (a line torn by a kill), or None."""
    try:
        with open(path, "rb+") as f:
            size = f.seek(0, os.SEEK_END)
            if size == 0:
                return None
            f.seek(max(0, size - 1))
            if f.read(1) == b"\n":
                return None
            f.seek(0)
            data = f.read()
            cut = data.rfind(b"\n") + 1
            f.truncate(cut)
            f.flush()
            os.fsync(f.fileno())
            return data[cut:]
    except FileNotFoundError:
        return None


def _read_jsonl(path: Path):
    if not path.exists():
        return
    for line in path.read_text(errors="replace").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by an interrupted run
        if isinstance(rec, dict) and "point_id" in rec:
            yield rec


def _read_samples(path: Path):
    """(samples, torn tail or None, malformed lines, whether the header is there): every line
    that is not a whole record (a torn tail, a cut field, a glued line) is left out."""
    import io

    import pandas as pd
    empty = pd.DataFrame({c: pd.Series(dtype=t) for c, t in zip(SAMPLE_COLUMNS, (str, int, int, str, float))})
    if not path.exists():
        return empty, None, 0, False
    data = path.read_bytes()
    torn = None
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        data, torn = data[:cut], data[cut:]
    has_header = data.startswith(SAMPLE_HEADER.encode())
    body = data[len(SAMPLE_HEADER):] if has_header else data
    lines = [ln for ln in body.split(b"\n") if ln.strip()]
    if not lines:
        return empty, torn, 0, has_header
    raw = pd.read_csv(io.BytesIO(b"\n".join(lines)), header=None, names=SAMPLE_COLUMNS, dtype=str,
                      on_bad_lines="skip", keep_default_na=False).fillna("")
    n_bad = len(lines) - len(raw)
    rnd = pd.to_numeric(raw["round"], errors="coerce")
    frame = pd.to_numeric(raw["frame"], errors="coerce")
    ms = pd.to_numeric(raw["ms"], errors="coerce")
    good = (rnd.notna() & frame.notna() & ms.notna() & (rnd == rnd.round()) & (frame == frame.round())
            & (raw["point_id"] != "") & (raw["pass"] != ""))
    n_bad += int((~good).sum())
    df = pd.DataFrame({"point_id": raw["point_id"][good], "round": rnd[good].astype(int),
                       "frame": frame[good].astype(int), "pass": raw["pass"][good], "ms": ms[good].astype(float)})
    return df.reset_index(drop=True), torn, n_bad, has_header


def _append(path: Path, text: str):
    """Append whole lines, starting on a fresh line whatever the file ends with (a write torn by
    a kill must not glue onto the next record)."""
    with open(path, "ab+") as f:
        if f.seek(0, os.SEEK_END) > 0:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                text = "\n" + text
        f.write(text.encode())
        f.flush()
        os.fsync(f.fileno())


def _rewrite_lines(path: Path, recs: list[dict]):
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.writelines(json.dumps(r, default=_json_default) + "\n" for r in recs)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _append_jsonl(path: Path, rec: dict):
    _append(path, json.dumps(rec, default=_json_default) + "\n")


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


