"""What a results folder's own files say when points.jsonl is gone (run.json's spec is checked
by state.check_spec_recorded). points.jsonl holds each point's status, counters, image error
and code version; what the samples cannot say is taken back from the copy the derived tables hold (results.csv, stats.csv,
both written from points.jsonl by this tool), and a point with a copy in neither is refused."""
from __future__ import annotations

import math
from pathlib import Path

from harness.files import FileError
from .spec import AXES, STAT_COLUMNS

# Columns of results.csv that are the point's axes or its timing statistics, not its record.
_NOT_RECORD = {"point_id", "pass", "width", "height", "light_radius", "decal_params", "light_params",
               *AXES, *STAT_COLUMNS}


def take_back(out: Path, pids: list[str]) -> dict[str, dict]:
    """The records of the measured points `pids` that points.jsonl lacks, from results.csv and
    stats.csv; FileError naming points.jsonl when any of them has no copy there."""
    found = _copies(out, pids)
    lost = [pid for pid in pids if pid not in found]
    if lost:
        raise FileError(f"{out / 'points.jsonl'}: no record of {len(lost)} measured point(s) (e.g. {lost[0]}) and "
                        "results.csv holds no copy of it: their status, counters, image error and code version are "
                        "recorded nowhere else; restore points.jsonl (a copy of the folder has it) or use another "
                        "--out")
    return found


def _copies(out: Path, pids: list[str]) -> dict[str, dict]:
    import pandas as pd
    from harness.point_stats import attach
    path = out / "results.csv"
    if not path.exists():
        return {}
    try:
        table = pd.read_csv(path, dtype={"point_id": str})
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return {}
    if "point_id" not in table or "status" not in table:
        return {}
    table = attach(table, out)  # the stats, from stats.csv (or the older layout's own columns)
    rows = table[table["point_id"].isin(pids) & table["status"].notna()].drop_duplicates("point_id")
    found = {}
    for _, r in rows.iterrows():
        rec = {k: _value(v) for k, v in r.items() if k not in _NOT_RECORD and not _blank(v)}
        found[r["point_id"]] = {"point_id": r["point_id"], **rec}
    return found


def _blank(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v)


def _value(v):
    """A cell as the record had it: a count read as a float column's 3.0 is 3 again."""
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and v.is_integer() and abs(v) < 2 ** 53:
        return int(v)
    return v
