"""`decalbench migrate FOLDER...`: a results folder of an older schema brought to the current one in
place, without measuring. To schema 3: the counters and technique stats leave results.csv's columns
for stats.csv (harness.point_stats); every other cell of results.csv stays as it was, text for text,
and the stats keep their values. run.json records the schema and the migration.

Readers take an older folder as it is, and a resume or a merge writes the current layout; this is
for folders that are kept as they are (committed results), so they match what a sweep writes now."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
from pathlib import Path

from harness.files import atomic_write, atomic_write_with, json_default, remove_temporaries
from harness.point_stats import STATS_FILE, read_stats, split_wide, write_stats
from .lock import FolderLock
from .run_json import read_run_json
from .spec import SweepError
from .state import RESULTS_SCHEMA


def migrate(folder, log=print) -> bool:
    """Bring `folder` to RESULTS_SCHEMA; False when it is there already."""
    import pandas as pd
    folder = Path(folder)
    run = read_run_json(folder / "run.json")
    results = folder / "results.csv"
    if not run or not isinstance(run.get("spec"), dict) or not results.exists():
        raise SweepError(f"{folder}: not a sweep folder (needs run.json with a spec and results.csv)")
    was = run.get("schema", 1)
    if not isinstance(was, int) or isinstance(was, bool) or was > RESULTS_SCHEMA:
        raise SweepError(f"{folder / 'run.json'}: schema = {was!r}: this version reads up to {RESULTS_SCHEMA}")
    with FolderLock(folder, log=log):
        remove_temporaries(folder)
        # as text: the cells that stay are written back exactly as they were read
        table = pd.read_csv(results, dtype=str, keep_default_na=False)
        kept, long = split_wide(table)
        moved = len(table.columns) - len(kept.columns)
        stats = folder / STATS_FILE
        have = read_stats(stats) if stats.exists() else None
        if was == RESULTS_SCHEMA and not moved and have is not None:
            log(f"{folder}: already results schema {RESULTS_SCHEMA}")
            return False
        # Each step is decided by what the folder holds now, so a migration stopped anywhere
        # is finished by running it again: the stats leave results.csv only after stats.csv
        # holds them, and run.json says the new schema only after both.
        if moved:
            rows = list(long.itertuples(index=False, name=None))
            _check_not_smaller(stats, have, rows)
            write_stats(folder, rows)
            atomic_write_with(results, lambda tmp: kept.to_csv(tmp, index=False))
            said = f"{moved} stat column(s) of results.csv -> {len(rows)} row(s) of {STATS_FILE}"
        elif have is not None:  # stopped after results.csv lost its stat columns: stats.csv holds them
            said = f"finished an interrupted migration ({STATS_FILE} kept as it was: {len(have)} row(s))"
        else:  # a folder measured without counters: it has no stats to move
            write_stats(folder, [])
            said = f"no stat columns in results.csv: an empty {STATS_FILE}"
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        doc = {**run, "schema": RESULTS_SCHEMA,
               "migrations": run.get("migrations", []) + [{"from": was, "to": RESULTS_SCHEMA, "date": now}]}
        atomic_write(folder / "run.json", json.dumps(doc, indent=1, default=json_default))
    log(f"{folder}: results schema {was} -> {RESULTS_SCHEMA}: {said}")
    return True


def _check_not_smaller(path: Path, have, rows: list[tuple]):
    """stats.csv is written from results.csv's columns only when it holds nothing those columns
    lack: a stats.csv with other rows or other values is not this migration's, and not replaced."""
    if have is None:
        return
    new = {(str(p), k, s): float(v) for p, k, s, v in rows}
    for p, k, s, v in have.itertuples(index=False, name=None):
        if new.get((p, k, s)) != v:
            got = "no such stat" if (p, k, s) not in new else f"value {new[(p, k, s)]!r}"
            raise SweepError(f"{path}: holds {k} {s} = {v!r} of point {p}, which results.csv's stat columns do not "
                             f"({got}): not written over; move {path.name} away to migrate from results.csv")


# -- CLI -----------------------------------------------------------------------------------------------
def cmd_migrate(a) -> int:
    for d in a.dirs:
        migrate(d)
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("migrate", help="bring sweep folders of an older results schema to the current one, "
                                              "in place (nothing is measured)")
    p.add_argument("dirs", metavar="FOLDER", nargs="+", help="sweep output folders")
    p.set_defaults(fn=cmd_migrate)
    return p
