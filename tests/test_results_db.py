"""The results folder as a database: nothing committed is ever deleted or rewritten by a resume, a
merge or another spec; a folder holds one sweep under one protocol; a full disk or a signal stops
a run with one line and leaves no half-written file. The kill-anywhere and full-disk cases run
the real command line in a subprocess."""
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from harness import sweep
from harness.sweep.merge import merge

from small_disk import fill as _fill, small_disk  # noqa: F401 (a fixture)
from sweep_folders import TINY, cli_env

# Enough rounds of quick points that a kill lands in every phase of a measurement.
KILLABLE = """
name = "killable"
[protocol]
warmup = 0
frames = 2
rounds = 12
error = false
counters = false
[fixed]
resolution = "32x18"
light_technique = "none"
lights = 0
[axes]
decals = [2, 5, 9]
"""


def _quiet(ctx):
    return dict(ctx=ctx, progress=False, make_plots=False)


def _sweep(ctx, out, spec=TINY, logs=None, **kw):
    return sweep.run_sweep(sweep.parse_spec(spec), out, log=(logs.append if logs is not None else (lambda *a: None)),
                           **_quiet(ctx), **kw)


def _sample_lines(out):
    return set((out / "samples.csv").read_text().splitlines()[1:])


def _snapshot(folder):
    """Every file of a folder with its bytes' hash: a reader must leave it exactly so."""
    return {p.relative_to(folder).as_posix(): hashlib.sha1(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _cli(*args, timeout=180, **kw):
    return subprocess.run([sys.executable, "-m", "harness.entry", *map(str, args)], env=cli_env(), capture_output=True,
                          text=True, timeout=timeout, **kw)


def _one_line(text):
    text = text.strip()
    assert text and "\n" not in text and "Traceback" not in text, text
    return text


def _no_temporaries(folder):
    left = [p.name for p in folder.rglob("*") if p.name.endswith(".tmp") or p.name == "sweep.lock"]
    assert not left, left


def _check_complete(out, frames, rounds):
    s = pd.read_csv(out / "samples.csv", dtype={"point_id": str})
    assert not s.duplicated(["point_id", "round", "frame", "pass"]).any()
    df = pd.read_csv(out / "results.csv", dtype={"point_id": str})
    ok = df[df["status"] == "ok"]
    assert len(ok) and (ok["count"] == frames * rounds).all(), ok[["point_id", "pass", "count"]]


# -- a resume never deletes a sample -------------------------------------------------------------------
@pytest.mark.parametrize("damage", ["missing", "truncated", "empty"])
def test_lost_journal_keeps_every_sample(ctx, tmp_path, damage):
    _sweep(ctx, tmp_path)
    before = _sample_lines(tmp_path)
    journal = tmp_path / "done.jsonl"
    lines = journal.read_text().splitlines()
    if damage == "missing":
        journal.unlink()
    elif damage == "truncated":
        journal.write_text(lines[0] + "\n" + lines[1][:7])
    else:
        journal.write_text("")
    logs = []
    _sweep(ctx, tmp_path, logs=logs, max_tasks=0)
    assert _sample_lines(tmp_path) == before  # nothing deleted, nothing re-measured
    assert len(sweep.State(tmp_path).done) == 4
    assert any("taken back into done.jsonl" in str(m) for m in logs), logs
    _check_complete(tmp_path, 2, 2)


def test_partial_round_is_set_aside_not_deleted(ctx, tmp_path):
    """Samples of a (point, round) without a record that are not whole (a cut write) leave the
    statistic but stay on disk, line for line, in samples.set-aside.csv."""
    _sweep(ctx, tmp_path, max_tasks=3)
    spec = sweep.parse_spec(TINY)
    committed = {(json.loads(ln)["point_id"], json.loads(ln)["round"])
                 for ln in (tmp_path / "done.jsonl").read_text().splitlines()}
    pending = next(p["point_id"] for p in spec.points() if (p["point_id"], 2) not in committed)
    partial = [f"{pending},2,0,frame/total,1.5", f"{pending},2,1,frame/total,1.25"]
    with open(tmp_path / "samples.csv", "a") as f:
        f.write("".join(ln + "\n" for ln in partial) + "garbage line\n")
    logs = []
    _sweep(ctx, tmp_path, logs=logs)
    aside = (tmp_path / "samples.set-aside.csv").read_text().splitlines()
    assert aside[0] == "point_id,round,frame,pass,ms" and set(partial + ["garbage line"]) <= set(aside[1:])
    _check_complete(tmp_path, 2, 2)
    assert sum("set-aside" in str(m) for m in logs) == 1, logs


# -- merge only reads its inputs ---------------------------------------------------------------------------
def _shards(ctx, tmp_path):
    folders = []
    for k in (1, 2):
        d = tmp_path / f"s{k}"
        _sweep(ctx, d, shard=(k, 2))
        folders.append(d)
    return folders


def test_merge_leaves_its_inputs_byte_for_byte(ctx, tmp_path):
    a, b = _shards(ctx, tmp_path)
    (a / "done.jsonl").unlink()  # a damaged input: read as it is, never repaired in place
    with open(b / "samples.csv", "a") as f:
        f.write("torn,1,")
    before = {d: _snapshot(d) for d in (a, b)}
    merge(tmp_path / "m", [a, b], log=lambda *x: None)
    for d in (a, b):
        assert _snapshot(d) == before[d], d
    m = pd.read_csv(tmp_path / "m" / "samples.csv", dtype={"point_id": str})
    assert len(m) == len(pd.read_csv(a / "samples.csv")) + len(pd.read_csv(b / "samples.csv").dropna())


@pytest.mark.parametrize("shard,words", [([3, 2], "[3, 2]"), ("x", "'x'"), ([1, 0], "[1, 0]"),
                                         ([1, 2, 3], "[1, 2, 3]"), ([True, 2], "[True, 2]")])
def test_bad_recorded_shard_is_one_line(ctx, tmp_path, shard, words):
    a, b = _shards(ctx, tmp_path)
    run = json.loads((a / "run.json").read_text())
    run["shard"] = shard
    (a / "run.json").write_text(json.dumps(run))
    with pytest.raises(sweep.SweepError) as exc:
        merge(tmp_path / "m", [a, b], log=lambda *x: None)
    msg = str(exc.value)
    assert "\n" not in msg and "run.json" in msg and "shard" in msg and words in msg, msg


def test_merged_entry_without_folder_is_one_line(ctx, tmp_path):
    a, b = _shards(ctx, tmp_path)
    merge(tmp_path / "m", [a, b], log=lambda *x: None)
    run = json.loads((tmp_path / "m" / "run.json").read_text())
    del run["shards"][0]["folder"]
    (tmp_path / "m" / "run.json").write_text(json.dumps(run))
    with pytest.raises(sweep.SweepError, match=r"shards\[0\].*'folder'"):
        merge(tmp_path / "m2", [tmp_path / "m"], log=lambda *x: None)


# -- one folder, one sweep, one protocol ---------------------------------------------------------------------
def test_another_spec_does_not_take_over_a_folder(ctx, tmp_path):
    _sweep(ctx, tmp_path)
    before = _snapshot(tmp_path)
    other = {**TINY, "axes": {"decals": [3, 40]}}
    with pytest.raises(sweep.SweepError, match="holds sweep 'tiny'.*use another --out"):
        _sweep(ctx, tmp_path, spec=other)
    assert _snapshot(tmp_path) == before


def test_other_frames_are_refused_more_rounds_are_not(ctx, tmp_path):
    _sweep(ctx, tmp_path)
    longer = {**TINY, "protocol": {**TINY["protocol"], "frames": 4}}
    with pytest.raises(sweep.SweepError, match=r"frames = 2.*frames = 4.*--frames 2"):
        _sweep(ctx, tmp_path, spec=longer)
    more = {**TINY, "protocol": {**TINY["protocol"], "rounds": 3}}
    _sweep(ctx, tmp_path, spec=more)
    _check_complete(tmp_path, 2, 3)


def test_render_refuses_one_file_for_two_outputs(tmp_path):
    r = _cli("render", "--decals", "3", "--resolution", "32x18", "-o", tmp_path / "s.png",
             "--heatmap", tmp_path / "s.png", timeout=60)
    assert r.returncode == 2 and "the same file" in _one_line(r.stderr)
    assert not (tmp_path / "s.png").exists()


@pytest.mark.parametrize("args,words", [
    (["sweep", "paper-quick#decals", "--rounds", "1000000000"], "--rounds 1000000000: must be >= 1 and <= 1000"),
    (["sweep", "paper-quick#decals", "--frames", "100000000000"], "--frames 100000000000: must be >= 1 and <= 10000"),
    (["sweep", "paper-quick#decals", "--max-tasks", "-5"], "--max-tasks -5"),
    (["slurm", "paper-quick#decals", "--shards", "100000000"], "at most"),
    (["slurm", "paper-quick#decals", "--shards", "2", "--time", "00:61:99"], "--time 00:61:99"),
])
def test_unbounded_requests_are_refused_at_once(tmp_path, args, words):
    t0 = time.perf_counter()
    r = _cli(*args, "--out", tmp_path / "o", timeout=60)
    assert r.returncode == 2 and words in _one_line(r.stderr), r.stderr
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / "o" / "samples.csv").exists()


# -- signals -------------------------------------------------------------------------------------------------
def _spec_file(tmp_path):
    p = tmp_path / "killable.toml"
    p.write_text(KILLABLE)
    return p


def _popen(spec, out):
    return subprocess.Popen([sys.executable, "-m", "harness.entry", "sweep", str(spec), "--out", str(out),
                             "--no-plots", "--no-progress"], env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for_samples(out, p, timeout=90):
    t0 = time.time()
    while not ((out / "done.jsonl").exists() and (out / "done.jsonl").stat().st_size):
        assert p.poll() is None, p.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


def test_sigterm_commits_releases_the_lock_and_resumes(tmp_path):
    spec, out = _spec_file(tmp_path), tmp_path / "out"
    p = _popen(spec, out)
    _wait_for_samples(out, p)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143 and "terminated" in _one_line(err) and "rerun the same command" in err
    assert not (out / "sweep.lock").exists()
    committed = _sample_lines(out)
    r = _cli("sweep", spec, "--out", out, "--no-plots", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert committed <= _sample_lines(out)
    _check_complete(out, 2, 12)


def test_kill_anywhere_loses_and_duplicates_nothing(tmp_path):
    """SIGKILL at random moments (mid-append, between a round's samples and its record, inside a
    results rewrite), resume after each: every committed sample survives every later run, none
    is counted twice, and the last resume completes the sweep."""
    spec, out = _spec_file(tmp_path), tmp_path / "out"
    rng = random.Random(7)
    committed: set[str] = set()
    for _ in range(4):
        p = _popen(spec, out)
        _wait_for_samples(out, p)
        time.sleep(rng.uniform(0.0, 0.8))
        p.kill()
        p.communicate()
        if p.returncode == 0:
            break
        state = sweep.State(out, writable=False)
        now = {f"{pid},{r},{f},{ps},{ms!r}" for pid, r, f, ps, ms in state.samples}
        assert committed <= now  # nothing an earlier run committed is gone
        committed = now
    r = _cli("sweep", spec, "--out", out, "--no-plots", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert committed <= _sample_lines(out)
    _check_complete(out, 2, 12)
    _no_temporaries(out)


def test_killed_merge_leaves_inputs_unchanged(ctx, tmp_path):
    a, b = _shards(ctx, tmp_path)
    before = {d: _snapshot(d) for d in (a, b)}
    for delay in (0.3, 0.9, 1.5):
        p = subprocess.Popen([sys.executable, "-m", "harness.entry", "merge", str(tmp_path / "m"), str(a), str(b)],
                             env=cli_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        p.kill()
        p.wait()
        for d in (a, b):
            assert _snapshot(d) == before[d]
    r = _cli("merge", tmp_path / "m", a, b, "--no-plots")
    assert r.returncode == 0, r.stderr
    _no_temporaries(tmp_path / "m")  # what a killed merge left half written is cleared by the next one


# -- a full disk -------------------------------------------------------------------------------------------------
def test_full_disk_stops_at_the_first_failed_write(tmp_path, small_disk):
    spec = _spec_file(tmp_path)
    out = small_disk / "out"
    first = _cli("sweep", spec, "--out", out, "--no-plots", "--no-progress", "--max-tasks", "6")
    assert first.returncode == 0, first.stderr
    committed = _sample_lines(out)
    before = {n: (out / n).read_bytes() for n in ("samples.csv", "done.jsonl")}
    _fill(small_disk, 3 * 4096 + 100)  # room for the lock and a few rounds, not for the rest
    t0 = time.perf_counter()
    r = _cli("sweep", spec, "--out", out, "--no-plots", "--no-progress")
    msg = _one_line(r.stderr)
    assert r.returncode == 2 and "cannot write" in msg and str(out) in msg and "space" in msg, msg
    assert "lock" not in msg  # the run started and stopped at a write of its results
    assert time.perf_counter() - t0 < 60
    assert r.stdout.count("failed") == 0, r.stdout  # stopped, not every point logged as failed
    _no_temporaries(out)
    for n, data in before.items():  # committed lines all there, and nothing half written after them
        now = (out / n).read_bytes()
        assert now.startswith(data) and now.endswith(b"\n")
    assert committed <= _sample_lines(out)
    (small_disk / "filler").unlink()
    r = _cli("sweep", spec, "--out", out, "--no-plots", "--no-progress")
    assert r.returncode == 0, r.stderr
    _check_complete(out, 2, 12)


def test_full_disk_in_merge_and_render_is_one_line(ctx, tmp_path, small_disk):
    a, b = _shards(ctx, tmp_path)
    shutil.copytree(a, small_disk / "a")
    _fill(small_disk, 1024)
    r = _cli("merge", small_disk / "m", small_disk / "a", b, "--no-plots")
    assert r.returncode == 2 and "cannot write" in _one_line(r.stderr), r.stderr
    assert not [q for q in (small_disk / "m").iterdir() if q.name.endswith(".tmp") or q.stat().st_size == 0]
    r = _cli("render", "--decals", "3", "--resolution", "320x180", "-o", small_disk / "r.png", timeout=60)
    assert r.returncode == 2 and "r.png" in _one_line(r.stderr), r.stderr
    assert not (small_disk / "r.png").exists()


# -- flags refused before the work -------------------------------------------------------------------------------
@pytest.mark.parametrize("args,words", [
    (["refit-decay", "--decals", "50", "--moving", "1", "--frames", "5", "--count-every", "10"],
     "--count-every 10: must be in 1..5"),
    (["refit-decay", "--decals", "50", "--moving", "1", "--count-every", "0"], "--count-every 0"),
    (["refit-decay", "--decals", "50", "--moving", "1", "--rebuild-every", "abc"], "--rebuild-every 'abc'"),
    (["refit-decay", "--decals", "50", "--moving", "1", "--param", "decals.clustered.capacity=8"],
     "refit-decay runs decals.ray-query only"),
    (["refit-decay", "--kind", "lights", "--lights", "0", "--moving", "1"], "the scene has no lights"),
])
def test_refit_decay_refuses_what_it_would_ignore(tmp_path, args, words):
    r = _cli(*args, "--resolution", "32x18", "--out", tmp_path / "o", timeout=120)
    assert r.returncode == 2 and words in _one_line(r.stderr), r.stderr
    assert not (tmp_path / "o" / "decay.csv").exists()


def test_hardcases_refuses_a_folder_as_out_before_rendering(tmp_path):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "harness.hardcases", "--out", str(tmp_path)], env=cli_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "is a directory" in _one_line(r.stderr), r.stderr
    assert time.perf_counter() - t0 < 20


def test_count_above_the_device_limit_is_refused_before_placement(tmp_path):
    t0 = time.perf_counter()
    r = _cli("render", "--decals", "5000000", "--resolution", "32x18", "-o", tmp_path / "r.png", timeout=60)
    msg = _one_line(r.stderr)
    assert r.returncode == 2 and msg.startswith("decalbench render: error: --decals 5000000: more than one storage")
    assert time.perf_counter() - t0 < 10  # decided before 5M decals are placed (that took 20 s)


# -- which code measured a row ------------------------------------------------------------------------------------
def test_every_point_records_its_code_version_and_a_change_is_named(ctx, tmp_path, monkeypatch):
    from harness import measure
    _sweep(ctx, tmp_path, max_tasks=2)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["schema"] == sweep.state.RESULTS_SCHEMA
    first = {pid: r["code_version"] for pid, r in sweep.State(tmp_path, writable=False).info.items()
             if "code_version" in r}
    assert first and all(len(v) == 12 for v in first.values())
    # the same configuration's code is the same at every count (defines are configuration, not code)
    assert len(set(first.values())) == 1
    monkeypatch.setattr(measure, "code_version", lambda cfg, keys: "0123456789ab")
    _sweep(ctx, tmp_path)
    info = sweep.State(tmp_path, writable=False).info
    mixed = [r["code_version"] for r in info.values() if "+" in str(r.get("code_version", ""))]
    assert mixed and all(v.endswith("+0123456789ab") for v in mixed), info


def test_merge_says_when_rows_come_from_different_code(ctx, tmp_path, monkeypatch):
    from harness import measure
    spec = {**TINY, "protocol": {**TINY["protocol"], "rounds": 1}, "axes": {"decals": [3, 5, 8, 12, 20, 30]}}
    a = tmp_path / "s1"
    _sweep(ctx, a, spec=spec, shard=(1, 2))
    monkeypatch.setattr(measure, "code_version", lambda cfg, keys: "0123456789ab")
    b = tmp_path / "s2"
    _sweep(ctx, b, spec=spec, shard=(2, 2))
    assert len(sweep.State(a).done) and len(sweep.State(b).done)  # both shards hold points
    logs = []
    merge(tmp_path / "m", [a, b], log=logs.append)
    assert any("rows from different code" in str(m) and "0123456789ab" in str(m) for m in logs), logs


# -- what a run tells the user ------------------------------------------------------------------------------------
def test_sweep_names_what_cannot_run_and_ends_with_a_summary(ctx, tmp_path):
    spec = {**TINY, "protocol": {**TINY["protocol"], "rounds": 1},
            "axes": {"decals": [3, 12], "decal_technique": ["brute-force", "deferred-decals"],
                     "blend": ["ordered", "layered-wboit"]}}
    logs = []
    _sweep(ctx, tmp_path, spec=spec, logs=logs)
    text = "\n".join(map(str, logs))
    assert "2 unsupported: decals technique 'deferred-decals' does not support blend mode 'layered-wboit' (supports: ordered)" in text
    assert "deferred-decals/layered-wboit 3d@" in text  # the points are named, not only counted
    assert "summary: 6 ok, 2 unsupported" in text
    fastest = text.split("fastest per workload")[1].splitlines()[1:]
    assert len([ln for ln in fastest if " ms " in ln]) == 2  # one line per workload (3 and 12 decals)


def test_progress_label_gives_way_to_the_bar(monkeypatch):
    from harness.sweep import summary
    monkeypatch.setattr(summary.shutil, "get_terminal_size", lambda fallback=None: os.terminal_size((80, 24)))
    label = summary.bar_description("r1 1920x1017 ray-tracing-pipeline/layered-wboit 100000d@0.25, {\"k\": 8}")
    assert len(label) <= 80 - 48
