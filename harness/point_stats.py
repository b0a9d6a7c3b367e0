"""The stats of a results folder's points, long-form in stats.csv beside results.csv: one row per
(point_id, kind, stat, value), and a row only where the point has that stat. As columns of
results.csv they were mostly empty: each technique reports its own (list overflows, structure
sizes), so a row filled a handful of some forty columns.

Kinds:
  counters   what the harness counts alike for every technique: the counter image (candidates
             tested, true overlaps, false positives, per kind), the pipeline statistics (fragment
             and compute invocations) and the true overlaps per item; named as before
             (decal_candidates, fragment_invocations, light_work_per_item)
  decals     the decal technique's own Technique.stats(), named as the technique names them
  lights     the light technique's own (as columns these were decals_NAME and lights_NAME)

A point's stats come from one untimed render (its first measured round), so they have no round.
stats.csv is derived from points.jsonl as results.csv is from samples.csv: rewritten whole, and
rebuilt by a resume and by merge.

Readers add the stats they need to a results table as columns: `attach(table, folder, names)`.
A folder of an older layout (results schema 2 or before) has them as columns of results.csv;
`split_wide` takes them out of it, for readers and for `decalbench migrate`."""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from harness.files import FileError, atomic_write, whole_rows

STATS_FILE = "stats.csv"
COLUMNS = ("point_id", "kind", "stat", "value")
TECHNIQUE_KINDS = ("decals", "lights")
KINDS = ("counters", *TECHNIQUE_KINDS)
# The counts the renderer makes for every technique alike (harness.render.frame counter_totals,
# harness.gpu.queries.STATISTICS) and the visible work per item derived from them
# (harness.measure.visible_work); tests/test_point_stats.py checks a render's names are all here.
COUNTERS = ("decal_candidates", "decal_overlaps", "decal_false_positives",
            "light_candidates", "light_overlaps", "light_false_positives",
            "fragment_invocations", "compute_invocations", "decal_work_per_item", "light_work_per_item")
# The first results schema whose stats are in stats.csv rather than in results.csv's columns.
LONG_FORM_SCHEMA = 3


def stat_key(name: str) -> tuple[str, str] | None:
    """(kind, stat) of a point record's key, or None where the key is not a stat."""
    if name in COUNTERS:
        return "counters", name
    for kind in TECHNIQUE_KINDS:
        if name.startswith(kind + "_") and len(name) > len(kind) + 1:
            return kind, name[len(kind) + 1:]
    return None


def is_stat(name: str) -> bool:
    return stat_key(str(name)) is not None


def column_name(kind: str, stat: str) -> str:
    """The stat's name as a column of a table (the name readers and the renderer use)."""
    return stat if kind == "counters" else f"{kind}_{stat}"


def _number(v) -> float | int | None:
    """A stat's value as a number (an integral float as an int, so a count reads as one), or None."""
    if isinstance(v, bool) or v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    if math.isnan(f):
        return None
    if isinstance(v, int):
        return v
    return int(f) if f.is_integer() and abs(f) < 2 ** 53 else f


def _order(row) -> tuple:
    return KINDS.index(row[1]), row[2]


def rows_of(pid: str, rec: dict) -> list[tuple]:
    """The (point_id, kind, stat, value) rows of one point record, in kind then name order."""
    rows = []
    for name, v in rec.items():
        key, value = stat_key(name), _number(v)
        if key is not None and value is not None:
            rows.append((pid, *key, value))
    return sorted(rows, key=_order)


def write_stats(out: Path, rows: list[tuple]):
    """stats.csv of the folder `out`, whole or not at all (harness.files)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for pid, kind, stat, v in rows:
        v = _number(v)
        w.writerow((pid, kind, stat, repr(v) if isinstance(v, float) else v))
    atomic_write(Path(out) / STATS_FILE, buf.getvalue())


def empty():
    import pandas as pd
    return pd.DataFrame({c: pd.Series(dtype=t) for c, t in zip(COLUMNS, (str, str, str, float))})


def read_stats(path: Path):
    """stats.csv as a table (point_id, kind, stat: text; value: a number); one line naming the file
    and what is wrong where it is not one."""
    import pandas as pd
    path = Path(path)
    df, left = whole_rows(path, dtype={"point_id": str, "kind": str, "stat": str}, keep_default_na=False,
                          na_values={"value": ["", "nan"]})
    if left:  # a stat of a cut row would read as another value: the table is not used
        raise FileError(f"{path}: damaged: {'; '.join(left)}; rerun the sweep (or the merge) that wrote the folder "
                        "to rebuild it from points.jsonl")
    if tuple(df.columns) != COLUMNS:
        raise FileError(f"{path}: columns {','.join(map(str, df.columns))}, expected {','.join(COLUMNS)}")
    bad = df[~df["kind"].isin(KINDS)]
    if len(bad):
        raise FileError(f"{path}: kind = {bad['kind'].iloc[0]!r} (point {bad['point_id'].iloc[0]}): "
                        f"expected one of {', '.join(KINDS)}")
    value = pd.to_numeric(df["value"], errors="coerce")
    bad = df[value.isna() & df["value"].notna()]
    if len(bad):
        raise FileError(f"{path}: value = {bad['value'].iloc[0]!r} ({bad['kind'].iloc[0]} {bad['stat'].iloc[0]} of "
                        f"point {bad['point_id'].iloc[0]}): not a number")
    return df.assign(value=value.astype(float))


def split_wide(table):
    """(the table without its stat columns, those stats long-form): what an older results.csv
    held as columns (a point's first value of each; every pass row of a point has the same)."""
    import pandas as pd
    cols = [c for c in table.columns if is_stat(c)]
    if not cols or "point_id" not in table:
        return table, empty()
    d = table[["point_id", *cols]]
    d = d.mask(d.astype(str) == "").assign(point_id=table["point_id"].astype(str))
    first = d.groupby("point_id", sort=False).first()
    long = first.reset_index().melt(id_vars="point_id", var_name="column", value_name="value")
    long["value"] = pd.to_numeric(long["value"], errors="coerce")
    long = long.dropna(subset=["value"])
    keys = long["column"].map(stat_key)
    long = pd.DataFrame({"point_id": long["point_id"], "kind": keys.str[0], "stat": keys.str[1],
                         "value": long["value"].astype(float),
                         "order": long["point_id"].map({pid: i for i, pid in enumerate(first.index)}),
                         "kind_order": keys.str[0].map(KINDS.index)})
    long = long.sort_values(["order", "kind_order", "stat"], kind="stable").drop(columns=["order", "kind_order"])
    return table.drop(columns=cols), long.reset_index(drop=True)


def wide(long, names=None):
    """The stats as columns, one row per point (index point_id); `names`: only these columns."""
    import pandas as pd
    if not len(long):
        return pd.DataFrame(index=pd.Index([], name="point_id", dtype=str))
    cols = [column_name(k, s) for k, s in zip(long["kind"], long["stat"])]
    d = long.assign(column=cols)
    if names is not None:
        d = d[d["column"].isin(list(names))]
    return d.pivot_table(index="point_id", columns="column", values="value", aggfunc="first", sort=False)


def attach(table, folder: Path, names=None):
    """`table` (a results.csv table) with the stats `names` (all: None) of the folder's points as
    columns, from its stats.csv, or for a folder of the older layout from the table's own stat
    columns. A folder whose run.json says stats.csv belongs there but that has none is one line."""
    table, old = split_wide(table)
    path = Path(folder) / STATS_FILE
    if path.exists():
        long = read_stats(path)
    elif len(old) or _schema(Path(folder)) < LONG_FORM_SCHEMA:
        long = old
    else:
        raise FileError(f"{path}: missing: this folder's results (schema >= {LONG_FORM_SCHEMA}, run.json) keep their "
                        "counters and technique stats there; rerun the sweep (or the merge) that wrote the folder to "
                        "rebuild it from points.jsonl")
    cols = wide(long, names)
    if "point_id" not in table or not len(cols.columns):
        return table
    return table.assign(point_id=table["point_id"].astype(str)).join(cols, on="point_id")


def _schema(folder: Path) -> int:
    """The results schema run.json records (1 for a folder from before it recorded one, or without one)."""
    try:
        doc = json.loads((folder / "run.json").read_text())
    except (OSError, ValueError):
        return 1
    v = doc.get("schema", 1) if isinstance(doc, dict) else 1
    return v if isinstance(v, int) and not isinstance(v, bool) else 1
