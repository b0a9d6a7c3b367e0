"""The command line under bad inputs: concurrent sweeps into one folder, counts too large for
the host, user errors, unwritable outputs and torn files. Each case ends in one line on stderr
and a non-zero exit (or, for damage a resume can repair, one log line and a correct result)."""
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import time

import pandas as pd
import pytest

from harness import paper, sweep
from harness.cli import main as cli

from sweep_folders import TINY, cli_env

LOCK = "sweep.lock"  # the lock file of a results folder

# Long enough (seconds on a CPU device) for a second process to start while it runs.
SLOW = """
[protocol]
warmup = 1
frames = 5
rounds = 60
error = false
counters = false
[fixed]
resolution = "96x54"
light_technique = "none"
[axes]
decals = [10, 200]
"""


def _limit_memory(gib, kind):
    """preexec_fn: a memory limit, so a count that is not refused fails fast instead of taking
    the machine's memory."""
    def limit():
        resource.setrlimit(kind, (gib << 30, gib << 30))
    return limit


def _run_cli(args, cwd, timeout=120, mem_gib=None, limit=resource.RLIMIT_AS):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], cwd=cwd, env=cli_env(),
                       capture_output=True, text=True, timeout=timeout,
                       preexec_fn=_limit_memory(mem_gib, limit) if mem_gib else None)
    return r, time.perf_counter() - t0


def _popen_sweep(spec, out, cwd):
    return subprocess.Popen([sys.executable, "-m", "harness.cli", "sweep", str(spec), "--out", str(out),
                             "--no-plots", "--no-progress"], cwd=cwd, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _start_slow_sweep(tmp_path):
    """(spec, results folder, process) of the SLOW sweep started in the background."""
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW)
    out = tmp_path / "out"
    return spec, out, _popen_sweep(spec, out, tmp_path)


def _one_line(text):
    text = text.strip()
    assert text and "\n" not in text and "Traceback" not in text, text
    return text


def _wait_for(cond, timeout=60):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.05)


def _lock_owner(out):
    try:
        return json.loads((out / LOCK).read_text())
    except (OSError, ValueError):
        return None


def _check_folder(out, frames, rounds):
    """Every point measured exactly rounds x frames times, no sample twice."""
    s = pd.read_csv(out / "samples.csv", dtype={"point_id": str})
    assert not s.duplicated(["point_id", "round", "frame", "pass"]).any()
    df = pd.read_csv(out / "results.csv", dtype={"point_id": str})
    ok = df[df["status"] == "ok"]
    assert len(ok) and (ok["count"] == frames * rounds).all(), ok[["point_id", "pass", "count"]]
    assert (ok["rounds"] == rounds).all()


# -- one results folder, one run -----------------------------------------------------------------------
def test_second_sweep_into_a_busy_folder_is_refused(tmp_path):
    spec, out, a = _start_slow_sweep(tmp_path)
    try:
        _wait_for(lambda: (_lock_owner(out) or {}).get("pid") == a.pid or a.poll() is not None)
        r, dt = _run_cli(["sweep", spec, "--out", out, "--no-plots", "--no-progress"], tmp_path)
        assert a.poll() is None, "the first sweep ended before the second one started: make SLOW slower"
        assert r.returncode == 2, (r.stdout, r.stderr)
        msg = _one_line(r.stderr)
        assert f"pid {a.pid}" in msg and socket.gethostname() in msg and str(out) in msg, msg
        assert dt < 30
    finally:
        a_out, a_err = a.communicate(timeout=300)
    assert a.returncode == 0, a_err
    _check_folder(out, 5, 60)
    assert not (out / LOCK).exists()


def test_stale_lock_of_a_killed_sweep_is_taken_over_and_resumed(tmp_path):
    spec, out, a = _start_slow_sweep(tmp_path)
    try:
        # killed mid-run: after some (point, round)s were committed
        _wait_for(lambda: (out / "done.jsonl").exists() and len((out / "done.jsonl").read_text().splitlines()) >= 5
                  or a.poll() is not None)
        assert a.poll() is None
        os.kill(a.pid, signal.SIGKILL)
    finally:
        a.wait(timeout=60)
    assert _lock_owner(out)["pid"] == a.pid
    r, _ = _run_cli(["sweep", spec, "--out", out, "--no-plots", "--no-progress"], tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    stale = [ln for ln in (r.stdout + r.stderr).splitlines() if "stale lock" in ln]
    assert len(stale) == 1 and f"pid {a.pid}" in stale[0] and socket.gethostname() in stale[0], r.stdout
    _check_folder(out, 5, 60)


def test_lock_of_another_host_is_not_taken(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text("[protocol]\nframes = 1\nrounds = 1\n[fixed]\nresolution = '32x18'\n[axes]\ndecals = [1]\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK).write_text(json.dumps({"pid": 4242, "host": "elsewhere.example"}))
    r, _ = _run_cli(["sweep", spec, "--out", out, "--no-plots", "--no-progress"], tmp_path)
    assert r.returncode == 2
    msg = _one_line(r.stderr)
    assert "pid 4242" in msg and "elsewhere.example" in msg and LOCK in msg


def test_resume_counts_only_what_was_committed(ctx, tmp_path):
    """Samples twice for a (point, round) (two writers), samples of a (point, round) that is not in
    done.jsonl (a crash before the commit): neither is counted on resume."""
    quiet = dict(ctx=ctx, progress=False, make_plots=False)
    spec = sweep.parse_spec(TINY)
    sweep.run_sweep(spec, tmp_path, max_tasks=3, log=lambda *a: None)
    s = (tmp_path / "samples.csv").read_text().splitlines()
    done = (tmp_path / "done.jsonl").read_text().splitlines()
    first = json.loads(done[0])
    twice = [ln for ln in s[1:] if ln.startswith(f"{first['point_id']},{first['round']},")]
    committed = {(json.loads(ln)["point_id"], json.loads(ln)["round"]) for ln in done}
    pending = next(p["point_id"] for p in spec.points() if (p["point_id"], 2) not in committed)
    with open(tmp_path / "samples.csv", "a") as f:
        f.write("".join(ln + "\n" for ln in twice))
        f.write(f"{pending},2,0,frame/total,1.0\n{pending},2,1,frame/total,1.0\n")
    with open(tmp_path / "done.jsonl", "a") as f:
        f.write(done[0] + "\n")
    logs = []
    sweep.run_sweep(spec, tmp_path, log=logs.append, **quiet)
    _check_folder(tmp_path, 2, 2)
    assert sum("dropped" in str(m) for m in logs) == 1, logs


# -- counts the host cannot hold -------------------------------------------------------------------------
def test_huge_decal_count_is_refused_in_seconds(tmp_path):
    r, dt = _run_cli(["render", "--decals", "1000000000", "--resolution", "32x18", "-o", tmp_path / "r.png"],
                     tmp_path, timeout=60, mem_gib=4)
    assert r.returncode == 2, r.stderr[-2000:]
    msg = _one_line(r.stderr)
    assert "--decals 1000000000" in msg and "available" in msg, msg
    assert dt < 20


def test_count_above_an_address_space_limit_is_refused(tmp_path):
    """20M decals fit a machine's memory but not a 2 GiB address space: the limit counts."""
    r, dt = _run_cli(["compare", "--lights", "20000000", "--resolution", "32x18"], tmp_path, timeout=60,
                     mem_gib=2)
    assert r.returncode == 2, r.stderr[-2000:]
    msg = _one_line(r.stderr)
    assert "--lights 20000000" in msg and "available" in msg, msg
    assert dt < 20


def test_huge_count_in_a_toml_scene_is_refused(tmp_path):
    scene = tmp_path / "big.toml"
    scene.write_text('base = "floor"\n[decals]\ncount = 1000000000\n')
    r, dt = _run_cli(["render", "--scene", scene, "--resolution", "32x18", "-o", tmp_path / "r.png"], tmp_path,
                     timeout=60, mem_gib=4)
    assert r.returncode == 2, r.stderr[-2000:]
    msg = _one_line(r.stderr)
    assert str(scene) in msg and "decals.count = 1000000000" in msg and "available" in msg, msg
    assert dt < 20


def test_sweep_point_with_a_huge_count_fails_alone(tmp_path):
    spec = tmp_path / "big.toml"
    spec.write_text("[protocol]\nframes = 1\nrounds = 1\nerror = false\n[fixed]\nresolution = '32x18'\n"
                    "light_technique = 'none'\n[axes]\ndecals = [3, 1000000000]\n")
    # a data-size limit, not an address-space one: GPU drivers reserve large address ranges
    r, dt = _run_cli(["sweep", spec, "--out", tmp_path / "out", "--no-plots", "--no-progress"], tmp_path,
                     timeout=120, mem_gib=8, limit=resource.RLIMIT_DATA)
    assert r.returncode == 0, r.stderr[-2000:]
    df = pd.read_csv(tmp_path / "out" / "results.csv")
    big = df[df["decals"] == 1000000000]["status"].iloc[0]
    assert big.startswith("failed") and "decals = 1000000000" in big and "available" in big, big
    assert (df[df["decals"] == 3]["status"] == "ok").all()
    assert dt < 60


# -- user errors -------------------------------------------------------------------------------------------
def test_sweep_whose_every_point_failed_exits_non_zero(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text("[protocol]\nframes = 1\nrounds = 1\n[fixed]\nscene = 'nosuch'\nresolution = '32x18'\n"
                    "[axes]\ndecals = [1, 2]\n")
    r, _ = _run_cli(["sweep", spec, "--out", tmp_path / "out", "--no-plots", "--no-progress"], tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    msg = _one_line(r.stderr)
    assert "all 2 points failed" in msg and "nosuch" in msg, msg
    assert (tmp_path / "out" / "results.csv").exists()  # the status rows are still written


@pytest.mark.parametrize("args, match", [
    (["render", "--frames", "-5"], "--frames -5"),
    (["render", "--frames", "0"], "--frames 0"),
    (["compare", "--frames", "0"], "--frames 0"),
    (["render", "--seed", "-1"], "--seed -1"),
    (["paper", "--quick", "--frames", "0"], "--frames 0"),
    (["paper", "--quick", "--rounds", "0"], "--rounds 0"),
    (["ikkala", "--quick", "--frames", "0"], "--frames 0"),
    (["ikkala", "--rounds", "0"], "--rounds 0"),
])
def test_bad_counts_and_seeds_name_the_flag(args, match, capsys, monkeypatch, tmp_path):
    from harness import ikkala
    monkeypatch.setattr(paper, "run_paper", lambda *a, **k: pytest.fail("the paper ran"))
    monkeypatch.setattr(ikkala, "run", lambda *a, **k: pytest.fail("the comparison ran"))
    out = ["--out", str(tmp_path / "paper")] if args[0] in ("paper", "ikkala") else \
        ["--resolution", "32x18"] + (["-o", str(tmp_path / "r.png")] if args[0] == "render" else [])
    assert cli(args + out) == 2
    err = _one_line(capsys.readouterr().err)
    assert match in err and "must be" in err, err


def test_empty_spec_is_an_error_naming_the_file(tmp_path, capsys):
    spec = tmp_path / "empty.toml"
    spec.write_text("# nothing\n[protocol]\nframes = 2\n")
    with pytest.raises(sweep.SweepError, match="empty.toml"):
        sweep.load_spec(spec)
    assert cli(["sweep", str(spec), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    assert "empty.toml" in _one_line(capsys.readouterr().err)


def test_directory_as_spec_is_one_line(tmp_path, capsys):
    d = tmp_path / "specs"
    d.mkdir()
    assert cli(["sweep", str(d), "--out", str(tmp_path / "o")]) == 2
    err = _one_line(capsys.readouterr().err)
    assert str(d) in err and "directory" in err


@pytest.mark.parametrize("text", ["[1, 2]", "{not json"])
def test_run_json_that_is_not_an_object_is_one_line(tmp_path, text):
    spec = tmp_path / "tiny.toml"
    spec.write_text("[protocol]\nframes = 1\nrounds = 1\n[fixed]\nresolution = '32x18'\n[axes]\ndecals = [1]\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "run.json").write_text(text)
    r, _ = _run_cli(["sweep", spec, "--out", out, "--no-plots", "--no-progress"], tmp_path)
    assert r.returncode == 2
    msg = _one_line(r.stderr)
    assert str(out / "run.json") in msg and "JSON object" in msg
    assert (out / "run.json").read_text() == text  # not overwritten


# -- outputs checked before the work -------------------------------------------------------------------------
def _no_work(monkeypatch):
    from harness import workload as run
    from harness.sweep import runner
    monkeypatch.setattr(run, "build_scene", lambda *a, **k: pytest.fail("work started before the check"))
    monkeypatch.setattr(runner, "run_sweep", lambda *a, **k: pytest.fail("work started before the check"))
    monkeypatch.setattr(paper, "run_paper", lambda *a, **k: pytest.fail("work started before the check"))
    from harness import ikkala
    monkeypatch.setattr(ikkala, "run", lambda *a, **k: pytest.fail("work started before the check"))


@pytest.mark.parametrize("cmd, flag", [
    ("render", "-o"), ("render", "--heatmap"), ("render", "--error-map"), ("compare", "--json"),
    ("sweep", "--out"), ("paper", "--out"), ("ikkala", "--out"),
])
def test_unwritable_outputs_are_refused_before_the_work(cmd, flag, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    bad = blocker / "sub" / "out.png"  # its parent cannot be created: a file is in the way
    args = {"render": ["render", "--resolution", "32x18"], "compare": ["compare", "--resolution", "32x18"],
            "sweep": ["sweep", "decal-count"], "paper": ["paper", "--quick"], "ikkala": ["ikkala", "--quick"]}[cmd]
    assert cli(args + [flag, str(bad)]) == 2
    err = _one_line(capsys.readouterr().err)
    assert flag in err and str(bad) in err and str(blocker) in err, err


def test_output_that_is_a_directory_is_refused(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    assert cli(["render", "--resolution", "32x18", "-o", str(tmp_path)]) == 2
    err = _one_line(capsys.readouterr().err)
    assert "-o" in err and "directory" in err
    f = tmp_path / "file"
    f.write_text("")
    assert cli(["sweep", "decal-count", "--out", str(f)]) == 2
    assert "--out" in _one_line(capsys.readouterr().err)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_output_in_a_read_only_folder_is_refused(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert cli(["render", "--resolution", "32x18", "-o", str(ro / "deep" / "r.png")]) == 2
        err = _one_line(capsys.readouterr().err)
        assert "-o" in err and "writable" in err
    finally:
        ro.chmod(0o700)


# -- torn files in a sweep folder -------------------------------------------------------------------------
def _sweep(ctx, out, logs=None, **kw):
    return sweep.run_sweep(sweep.parse_spec(TINY), out, ctx=ctx, progress=False, make_plots=False,
                           log=(logs.append if logs is not None else (lambda *a: None)), **kw)


@pytest.mark.parametrize("tail", ["0de1fec9", "0de1fec913f2,1", "0de1fec913f2,1,0,frame/to"])
def test_torn_last_line_of_samples_is_dropped_on_resume(ctx, tmp_path, tail):
    _sweep(ctx, tmp_path, max_tasks=2)
    with open(tmp_path / "samples.csv", "a") as f:
        f.write(tail)  # a kill inside a write
    logs = []
    _sweep(ctx, tmp_path, logs)
    _check_folder(tmp_path, 2, 2)
    dropped = [m for m in logs if "dropped" in str(m)]
    assert len(dropped) == 1 and "samples.csv" in dropped[0], logs


def test_torn_done_line_does_not_swallow_the_next_record(ctx, tmp_path):
    _sweep(ctx, tmp_path, max_tasks=2)
    with open(tmp_path / "done.jsonl", "a") as f:
        f.write('{"point_id": "0de1f')
    logs = []
    _sweep(ctx, tmp_path, logs, max_tasks=1)
    assert len(sweep.State(tmp_path).done) == 3
    for line in (tmp_path / "done.jsonl").read_text().splitlines():
        json.loads(line)
    assert sum("dropped" in str(m) and "done.jsonl" in str(m) for m in logs) == 1, logs
    _sweep(ctx, tmp_path)
    _check_folder(tmp_path, 2, 2)


@pytest.mark.parametrize("content", ["", "point_id,round,frame,pass,ms\n"])
def test_emptied_samples_are_measured_again(ctx, tmp_path, content):
    _sweep(ctx, tmp_path)
    (tmp_path / "samples.csv").write_text(content)
    logs = []
    _sweep(ctx, tmp_path, logs)
    _check_folder(tmp_path, 2, 2)
    dropped = [m for m in logs if "dropped" in str(m)]
    assert len(dropped) == 1 and "4" in dropped[0] and "done.jsonl" in dropped[0], logs
