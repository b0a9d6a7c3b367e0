"""A results folder whose own files are damaged, or a command stopped half way: nothing committed
is lost, what cannot be rebuilt is refused with one line naming the file, and what a reader
leaves out it says."""
import json
import os
from pathlib import Path

import pandas as pd
import pytest

from harness import plots, point_stats, sweep
from harness.files import FileError
from harness.sweep.merge import merge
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


# -- the folder's own files as the only record -------------------------------------------------------------
def _quiet_sweep(ctx, out, spec=TINY, logs=None, **kw):
    return sweep.run_sweep(sweep.parse_spec(spec), out, ctx=ctx, progress=False, make_plots=False,
                           log=(logs.append if logs is not None else (lambda *a: None)), **kw)


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.parametrize("damage", ["deleted", "emptied to {}", "without its spec"])
def test_a_folder_without_its_spec_is_resumed_by_no_spec(ctx, tmp_path, damage):
    _quiet_sweep(ctx, tmp_path)
    run = tmp_path / "run.json"
    if damage == "deleted":
        run.unlink()
    elif damage == "emptied to {}":
        run.write_text("{}")
    else:
        run.write_text(json.dumps({k: v for k, v in json.loads(run.read_text()).items() if k != "spec"}))
    before = _snapshot(tmp_path)
    longer = {**TINY, "protocol": {**TINY["protocol"], "frames": 4}}
    other = {**TINY, "name": "other", "axes": {"decals": [3, 40]}}
    for spec in (TINY, longer, other):
        with pytest.raises(SweepError) as exc:
            _quiet_sweep(ctx, tmp_path, spec=spec)
        msg = str(exc.value)
        assert "\n" not in msg and str(run) in msg and "4 measured (point, round)(s)" in msg, msg
        assert "restore run.json" in msg, msg
    assert _snapshot(tmp_path) == before  # nothing mixed in, nothing rewritten


COUNTED = {**TINY, "protocol": {**TINY["protocol"], "counters": True}}


def test_a_lost_points_journal_is_taken_back_from_the_tables(ctx, tmp_path):
    _quiet_sweep(ctx, tmp_path, spec=COUNTED)
    results, stats = (tmp_path / "results.csv").read_bytes(), (tmp_path / "stats.csv").read_bytes()
    assert len(stats.splitlines()) > 1
    (tmp_path / "points.jsonl").unlink()
    logs = []
    _quiet_sweep(ctx, tmp_path, spec=COUNTED, logs=logs)
    assert any("2 point record(s) missing from points.jsonl: taken back" in str(m) for m in logs), logs
    assert (tmp_path / "stats.csv").read_bytes() == stats
    assert (tmp_path / "results.csv").read_bytes() == results
    assert (plots.load(tmp_path)["status"] == "ok").all()
    recs = [json.loads(ln) for ln in (tmp_path / "points.jsonl").read_text().splitlines()]
    assert sorted(r["status"] for r in recs) == ["ok", "ok"] and all("code_version" in r for r in recs)


def test_a_lost_points_journal_without_a_copy_is_refused(ctx, tmp_path):
    _quiet_sweep(ctx, tmp_path, spec=COUNTED)
    (tmp_path / "points.jsonl").unlink()
    (tmp_path / "results.csv").unlink()
    before = _snapshot(tmp_path)
    with pytest.raises(FileError) as exc:
        _quiet_sweep(ctx, tmp_path, spec=COUNTED)
    msg = str(exc.value)
    assert "\n" not in msg and str(tmp_path / "points.jsonl") in msg and "2 measured point(s)" in msg, msg
    assert _snapshot(tmp_path) == before
    with pytest.raises(FileError, match="points.jsonl"):  # a merge of it is refused alike
        merge(tmp_path / "m", [tmp_path], log=lambda *a: None)


# -- damaged inputs: readers say what they leave out -------------------------------------------------------
def test_a_results_table_cut_mid_row_is_not_plotted_as_whole(ctx, tmp_path, capsys):
    _quiet_sweep(ctx, tmp_path, spec=COUNTED)
    whole = plots.load(tmp_path)
    raw = (tmp_path / "results.csv").read_bytes()
    (tmp_path / "results.csv").write_bytes(raw[:raw.rstrip(b"\n").rfind(b",")])  # the last row cut in a cell
    capsys.readouterr()
    cut = plots.load(tmp_path)
    err = capsys.readouterr().err
    assert "results.csv: left out its last line, cut short" in err and "not plotted" in err, err
    assert len(cut) == len(whole) - 1 and cut.notna().sum().sum() == whole.iloc[:-1].notna().sum().sum()
    # a row short of fields inside the table is left out alike
    lines = raw.decode().splitlines()
    (tmp_path / "results.csv").write_text("\n".join(lines[:2] + [lines[2][:lines[2].rfind(",")]] + lines[3:]) + "\n")
    assert len(plots.load(tmp_path)) == len(whole) - 1
    assert "1 row(s) without the header's" in capsys.readouterr().err
    # a cut stats.csv would read a smaller count: refused, naming it
    stats = (tmp_path / "stats.csv").read_bytes()
    (tmp_path / "stats.csv").write_bytes(stats[:-2])
    (tmp_path / "results.csv").write_bytes(raw)
    with pytest.raises(plots.PlotError) as exc:
        plots.load(tmp_path)
    assert "stats.csv: damaged: its last line, cut short" in str(exc.value) and "\n" not in str(exc.value)


def test_merge_of_a_garbage_shard_says_truly_what_it_left_out(ctx, tmp_path):
    shards = []
    for k in (1, 2):
        shards.append(tmp_path / f"s{k}")
        _quiet_sweep(ctx, shards[-1], shard=(k, 2))
    (shards[0] / "samples.csv").write_bytes(b"point_id,round,frame,pass,ms\n\xff\xfe\x00garbage\nnot,a,sample\n")
    logs = []
    merge(tmp_path / "m", shards, log=logs.append)
    text = "\n".join(map(str, logs))
    assert "measured again" not in text and "set-aside" not in text, text
    assert f"{shards[0]}: read as it is (nothing in it changed)" in text and "left out" in text, text
    assert f"what {shards[0]} could not count is left out" in logs[-1], logs
    assert (shards[0] / "samples.csv").read_bytes().startswith(b"point_id,round,frame,pass,ms\n\xff\xfe")


def test_set_aside_lines_keep_their_bytes(ctx, tmp_path):
    _quiet_sweep(ctx, tmp_path)
    foreign = b"\xff\xfe,1,0,frame/total,\xe9\x00"
    with open(tmp_path / "samples.csv", "ab") as f:
        f.write(foreign + b"\n")
    _quiet_sweep(ctx, tmp_path)
    aside = (tmp_path / "samples.set-aside.csv").read_bytes()
    assert aside == b"point_id,round,frame,pass,ms\n" + foreign + b"\n", aside
