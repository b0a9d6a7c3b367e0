"""A results folder whose own files are damaged, or a command stopped half way: nothing committed
is lost, what cannot be rebuilt is refused with one line naming the file, and what a reader
leaves out it says."""
import json
import os
from pathlib import Path

import pandas as pd
import pytest

from harness import point_stats
from harness.sweep.migrate import migrate
from harness.sweep.spec import SweepError

from sweep_folders import TINY


class Killed(BaseException):
    """A kill at a chosen point of a command (no handler of the command sees it)."""


def _old_layout(folder: Path, points: int = 6) -> Path:
    """A folder as results schema 2 wrote it: the stats as columns of results.csv, no stats.csv."""
    folder.mkdir()
    rows = [{"point_id": f"p{i:02d}", "status": "ok", "pass": ps, "median": 1.0 + i, "decal_overlaps": 10 * i + 1,
             "decals_dropped": i, "device": "lavapipe"} for i in range(points) for ps in ("frame/total", "decals")]
    pd.DataFrame(rows).to_csv(folder / "results.csv", index=False)
    (folder / "run.json").write_text(json.dumps({"schema": 2, "spec": TINY}, indent=1))
    return folder


def _stats(folder: Path) -> set:
    df = point_stats.read_stats(folder / point_stats.STATS_FILE)
    return set(df.itertuples(index=False, name=None))


def _kill_after_replacing(monkeypatch, name: str):
    real = os.replace

    def replace(src, dst):
        real(src, dst)
        if Path(dst).name == name:
            raise Killed(dst)
    monkeypatch.setattr(os, "replace", replace)


# -- migrate: one transaction ----------------------------------------------------------------------------
@pytest.mark.parametrize("stop_after", ["stats.csv", "results.csv"])
def test_a_migration_stopped_half_way_is_finished_by_the_rerun_keeping_every_stat(tmp_path, monkeypatch, stop_after):
    whole = _old_layout(tmp_path / "whole")
    assert migrate(whole, log=lambda *a: None)
    expected = _stats(whole)
    assert len(expected) == 12
    folder = _old_layout(tmp_path / "killed")
    _kill_after_replacing(monkeypatch, stop_after)
    with pytest.raises(Killed):
        migrate(folder, log=lambda *a: None)
    monkeypatch.undo()
    assert json.loads((folder / "run.json").read_text())["schema"] == 2  # the kill came before run.json
    logs = []
    assert migrate(folder, log=logs.append)
    assert _stats(folder) == expected
    assert (folder / "results.csv").read_text() == (whole / "results.csv").read_text()
    run = json.loads((folder / "run.json").read_text())
    assert run["schema"] == point_stats.LONG_FORM_SCHEMA and len(run["migrations"]) == 1
    assert "0 row(s)" not in logs[-1], logs
    assert not migrate(folder, log=logs.append)  # idempotent: a third run changes nothing
    assert _stats(folder) == expected


def test_a_migration_never_writes_fewer_stats_over_more(tmp_path):
    folder = _old_layout(tmp_path / "f")
    more = pd.DataFrame([("p00", "counters", "decal_overlaps", 1.0), ("zz", "counters", "decal_overlaps", 7.0)],
                        columns=point_stats.COLUMNS)
    more.to_csv(folder / point_stats.STATS_FILE, index=False)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises(SweepError) as exc:
        migrate(folder, log=lambda *a: None)
    msg = str(exc.value)
    assert "\n" not in msg and "stats.csv" in msg and "point zz" in msg and "not written over" in msg, msg
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
