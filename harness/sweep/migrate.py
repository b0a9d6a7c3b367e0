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
from harness.point_stats import STATS_FILE, split_wide, write_stats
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
        if was == RESULTS_SCHEMA and len(kept.columns) == len(table.columns) and (folder / STATS_FILE).exists():
            log(f"{folder}: already results schema {RESULTS_SCHEMA}")
            return False
        write_stats(folder, list(long.itertuples(index=False, name=None)))
        atomic_write_with(results, lambda tmp: kept.to_csv(tmp, index=False))
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        doc = {**run, "schema": RESULTS_SCHEMA,
               "migrations": run.get("migrations", []) + [{"from": was, "to": RESULTS_SCHEMA, "date": now}]}
        atomic_write(folder / "run.json", json.dumps(doc, indent=1, default=json_default))
    log(f"{folder}: results schema {was} -> {RESULTS_SCHEMA}: {len(table.columns) - len(kept.columns)} stat "
        f"column(s) of results.csv -> {len(long)} row(s) of {STATS_FILE}")
    return True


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
