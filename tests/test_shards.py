"""Shards, merge, --devices and the Slurm scripts: the union of the shards is the unsharded
sweep, nothing twice, an interrupted shard resumes, merge errors are one line."""
import json
import os
import shutil
import subprocess

import pandas as pd
import pytest

from harness import gpu, plots, sweep
from harness.cli import main
from harness.sweep import merge as merge_mod
from harness.sweep import shards

TINY = {
    "name": "tiny-shards",
    "protocol": {"warmup": 1, "frames": 2, "rounds": 2, "error": True},
    "fixed": {"resolution": "32x18", "lights": 0, "light_technique": "none"},
    "axes": {"decals": [3, 12], "decal_technique": ["brute-force", "none", "deferred-decals"]},
}
TINY_TOML = """name = "tiny-shards"
[protocol]
warmup = 1
frames = 2
rounds = 2
[fixed]
resolution = "32x18"
lights = 0
light_technique = "none"
[axes]
decals = [3, 12]
decal_technique = ["brute-force", "none", "deferred-decals"]
"""
# What differs between two runs of one sweep: the times, and when and where they were taken.
TIMING = {"median", "p5", "p95", "mean", "std", "build_s", "metrics_s", "warmup_frames_max", "warmup_rounds",
          "warmup_unconverged"}


def quiet(ctx):
    return dict(ctx=ctx, progress=False, make_plots=False, log=lambda *a: None)


def comparable(df):
    df = df[[c for c in df.columns if c not in TIMING]]
    return df.sort_values(["point_id", "pass"], na_position="first").reset_index(drop=True)


def one_error_line(capsys, argv, *words):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert str(w) in err, (w, err)
    return err


# -- the partition (no GPU) ------------------------------------------------------------------------------------
@pytest.mark.parametrize("text,words", [("0/2", ["0/2", "1..2"]), ("3/2", ["3/2", "1..2"]), ("1/0", ["1/0", ">= 1"]),
                                        ("a/b", ["a/b", "K/N"]), ("2", ["'2'", "K/N"]), ("1/2/3", ["K/N"])])
def test_bad_shards_are_clear_errors(text, words):
    with pytest.raises(sweep.SweepError) as e:
        shards.parse_shard(text)
    for w in ["--shard", *words]:
        assert w in str(e.value)


def test_partition_covers_every_point_once_and_is_stable():
    spec = sweep.parse_spec(TINY)
    ids = [p["point_id"] for p in spec.points()]
    for n in range(1, 6):
        parts = [shards.select(spec.points(), (k, n)) for k in range(1, n + 1)]
        got = [p["point_id"] for part in parts for p in part]
        assert sorted(got) == sorted(ids) and len(set(got)) == len(got)
    before = {pid: shards.shard_of(pid, 4) for pid in ids}
    # values added to an axis and axes reordered: the old points keep their shard
    d = json.loads(json.dumps(TINY))
    d["axes"] = {"decal_technique": ["deferred-decals", "none", "brute-force"], "decals": [100, 12, 3]}
    later = {p["point_id"]: shards.shard_of(p["point_id"], 4) for p in sweep.parse_spec(d).points()}
    assert all(later[pid] == k for pid, k in before.items()) and len(later) == 9
    # the spec hash: the same sweep whatever the order, another one with other points or protocol
    flipped = {**TINY, "axes": dict(reversed(TINY["axes"].items()))}
    assert shards.spec_hash(spec) == shards.spec_hash(sweep.parse_spec(flipped))
    assert shards.spec_hash(spec) != shards.spec_hash(sweep.parse_spec(d))
    assert shards.spec_hash(spec) != shards.spec_hash(sweep.parse_spec({**TINY, "protocol": {"rounds": 3}}))


def test_devices_picked_and_shards_assigned_on_a_fake_host():
    names = ["NVIDIA H100 80GB HBM3", "NVIDIA H100 80GB HBM3", "AMD Instinct MI300X", "llvmpipe (LLVM 15)"]
    assert shards.pick_devices("all", names) == [0, 1, 2, 3]
    assert shards.pick_devices("h100", names) == [0, 1]
    assert shards.pick_devices("2, 0", names) == [2, 0]
    assert shards.pick_devices("3,llvm,3", names) == [3]  # one worker per device, however it is named
    for bad, word in (("7", "'7' matches no device"), ("gtx", "'gtx'"), ("0,,1", "empty entry")):
        with pytest.raises(sweep.SweepError, match=word):
            shards.pick_devices(bad, names)
    with pytest.raises(sweep.SweepError, match="no Vulkan device"):
        shards.pick_devices("all", [])
    # identical GPUs are opened by index, a unique name by name
    assert [shards.device_selector(i, names) for i in range(4)] == ["@0", "@1", names[2], names[3]]
    assert shards.assign_shards([0, 1, 2, 3]) == [(0, (1, 4)), (1, (2, 4)), (2, (3, 4)), (3, (4, 4))]
    assert shards.assign_shards([2]) == [(2, (1, 1))]
    # shard 2/3 of a cluster split over a node's two GPUs: exactly its points, each on one device
    plan = shards.assign_shards([0, 1], (2, 3))
    assert plan == [(0, (2, 6)), (1, (5, 6))]
    ids = [f"{i:012x}" for i in range(600)]
    mine = {pid for pid in ids if shards.in_shard(pid, (2, 3))}
    per_dev = [{pid for pid in ids if shards.in_shard(pid, s)} for _, s in plan]
    assert per_dev[0] | per_dev[1] == mine and not per_dev[0] & per_dev[1] and all(per_dev)

    class A:
        spec, rounds, frames, max_tasks = "s.toml", 1, None, None
    cmd = shards.worker_command(A, (5, 6), "@1", shards.worker_folder(__import__("pathlib").Path("o"), (5, 6)))
    assert cmd[3:] == ["sweep", "s.toml", "--shard", "5/6", "--device", "@1", "--out", "o/shard-5-of-6",
                       "--no-progress", "--no-plots", "--rounds", "1"]


def test_device_by_index():
    with gpu.Context(device="@0", validation=False) as c:
        assert c.info.name == gpu.list_devices()[0].name
    with pytest.raises(gpu.GpuError, match="--device @9: no device 9"):
        gpu.Context(device="@9", validation=False)


# -- shards and merge on the device ----------------------------------------------------------------------------
def test_union_of_shards_is_the_unsharded_sweep(ctx, tmp_path):
    spec = sweep.parse_spec(TINY)
    full = pd.read_csv(sweep.run_sweep(spec, tmp_path / "full", **quiet(ctx)), dtype={"point_id": str})
    dirs = [tmp_path / f"s{k}" for k in (1, 2, 3)]
    seen = []
    for k, d in enumerate(dirs, 1):
        df = pd.read_csv(sweep.run_sweep(spec, d, shard=(k, 3), **quiet(ctx)), dtype={"point_id": str})
        seen += list(df["point_id"].unique())
        run = json.loads((d / "run.json").read_text())
        assert run["shard"] == [k, 3] and run["spec_hash"] == shards.spec_hash(spec) and run["host"]
        assert run["device"] == ctx.info.name and run["points"] == df["point_id"].nunique()
        assert (df["host"] == run["host"]).all() and list(df.columns[-2:]) == ["commit", "host"]
    assert sorted(seen) == sorted(full["point_id"].unique())  # nothing twice, nothing missing
    out = tmp_path / "paper" / "decals"
    merged = pd.read_csv(merge_mod.merge(out, dirs, log=lambda *a: None), dtype={"point_id": str})
    assert list(merged.columns) == list(full.columns)
    pd.testing.assert_frame_equal(comparable(merged), comparable(full))
    s = pd.read_csv(out / "samples.csv")
    assert not s.duplicated(["point_id", "round", "frame", "pass"]).any()
    assert len(s) == len(pd.read_csv(tmp_path / "full" / "samples.csv"))
    run = json.loads((out / "run.json").read_text())
    assert run["merged"] and run["devices"] == [ctx.info.name] and run["device"] == ctx.info.name
    assert sorted(tuple(e["shard"]) for e in run["shards"]) == [(1, 3), (2, 3), (3, 3)]
    assert all(e["host"] and e["device"] == ctx.info.name for e in run["shards"])
    # a merged folder is a sweep folder: plots, the paper's report, and a merge of merges
    assert plots.make_plots(out) and (out / "time-vs-decals.png").exists()
    from harness import paper
    assert paper.run_paper(tmp_path / "paper", quick=True, report_only=True, only=("decals",)).exists()
    again = pd.read_csv(merge_mod.merge(tmp_path / "again", [out], log=lambda *a: None), dtype={"point_id": str})
    pd.testing.assert_frame_equal(comparable(again), comparable(full))
    # a missing shard: its points are pending rows, the rest as measured
    part = pd.read_csv(merge_mod.merge(tmp_path / "part", dirs[:2], log=lambda *a: None), dtype={"point_id": str})
    third = {p["point_id"] for p in shards.select(spec.points(), (3, 3))}
    assert (part[part["point_id"].isin(third)]["status"] == "pending").all()
    assert (part[part["point_id"].isin(third)]["device"].isna()).all()
    pd.testing.assert_frame_equal(comparable(part[~part["point_id"].isin(third)]),
                                  comparable(full[~full["point_id"].isin(third)]), check_dtype=False)


def test_interrupted_shard_resumes(ctx, tmp_path):
    spec = sweep.parse_spec(TINY)
    n = len(shards.select(spec.points(), (1, 2))) * 2
    sweep.run_sweep(spec, tmp_path, shard=(1, 2), max_tasks=2, **quiet(ctx))
    assert len(sweep.State(tmp_path).done) == 2
    df = pd.read_csv(sweep.run_sweep(spec, tmp_path, shard=(1, 2), **quiet(ctx)))
    assert len(sweep.State(tmp_path).done) == n and (df["status"] == "ok").all()
    s = pd.read_csv(tmp_path / "samples.csv")
    assert not s.duplicated(["point_id", "round", "frame", "pass"]).any() and s["point_id"].nunique() == n // 2
    assert len(json.loads((tmp_path / "run.json").read_text())["runs"]) == 2
    # a shard's folder stays that shard's
    for other, word in (((2, 2), "holds shard 1/2, not shard 2/2"), (None, "not the whole")):
        with pytest.raises(sweep.SweepError, match=word):
            sweep.run_sweep(spec, tmp_path, shard=other, **quiet(ctx))


def test_merge_errors_are_one_line(ctx, tmp_path, capsys):
    spec = sweep.parse_spec(TINY)
    a, b, full = tmp_path / "a", tmp_path / "b", tmp_path / "full"
    sweep.run_sweep(spec, a, shard=(1, 2), max_tasks=1, **quiet(ctx))
    sweep.run_sweep(spec, full, max_tasks=1, **quiet(ctx))
    shutil.copytree(a, b)
    out = str(tmp_path / "out")
    one_error_line(capsys, ["merge", out, str(a), str(b)], a, b, "both hold shard 1/2")
    one_error_line(capsys, ["merge", out, str(a), str(full)], a, full, "point(s) in both")
    one_error_line(capsys, ["merge", out, str(a), str(a)], a, "the same folder twice")
    other = sweep.parse_spec({**TINY, "protocol": {**TINY["protocol"], "rounds": 1}})
    sweep.run_sweep(other, tmp_path / "c", shard=(2, 2), max_tasks=1, **quiet(ctx))
    one_error_line(capsys, ["merge", out, str(a), str(tmp_path / "c")], a, tmp_path / "c", "not shards of one sweep",
                   "rounds 2 vs 1")
    (tmp_path / "empty").mkdir()
    one_error_line(capsys, ["merge", out, str(a), str(tmp_path / "empty")], tmp_path / "empty", "not a sweep folder")
    one_error_line(capsys, ["merge", str(full), str(a)], full, "own measurements")
    one_error_line(capsys, ["merge", str(a), str(a)], a, "OUT itself")
    assert not (tmp_path / "out" / "results.csv").exists()
    # a merged folder is not resumed as a sweep
    assert main(["merge", out, str(a), "--no-plots"]) == 0
    capsys.readouterr()
    one_error_line(capsys, ["sweep", str(_toml(tmp_path)), "--out", out], "a merged folder")
    one_error_line(capsys, ["sweep", str(_toml(tmp_path)), "--shard", "2/0"], "--shard 2/0")


def _toml(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY_TOML)
    return p


def test_devices_all_runs_one_worker_per_device_and_merges(ctx, tmp_path, capsys):
    spec_path = _toml(tmp_path)
    out = tmp_path / "out"
    assert main(["sweep", str(spec_path), "--devices", "all", "--out", str(out), "--no-plots", "--rounds", "1"]) == 0
    log = capsys.readouterr().out
    n = len(gpu.list_devices())
    assert f"{n} device worker(s)" in log and "[#0 " in log
    df = pd.read_csv(out / "results.csv", dtype={"point_id": str})
    spec = sweep.load_spec(spec_path)
    assert sorted(df["point_id"].unique()) == sorted(p["point_id"] for p in spec.points())
    assert (df["status"] == "ok").all() and (df["rounds"] == 1).all() and df["host"].notna().all()
    run = json.loads((out / "run.json").read_text())
    assert run["merged"] and len(run["shards"]) == n and run["shards"][0]["folder"] == f"shard-1-of-{n}"
    one_error_line(capsys, ["sweep", str(spec_path), "--devices", "all", "--device", "x", "--out", str(out)],
                   "--device and --devices")
    one_error_line(capsys, ["sweep", str(spec_path), "--devices", "nosuchgpu", "--out", str(out)], "nosuchgpu")


def test_slurm_scripts_run_as_plain_shell(ctx, tmp_path, capsys):
    """The scripts a cluster runs, run here without Slurm (the #SBATCH lines are comments)."""
    spec_path = _toml(tmp_path)
    out = tmp_path / "cluster"
    assert main(["slurm", str(spec_path), "--shards", "2", "--out", str(out), "--partition", "gpu",
                 "--gres", "gpu:1", "--time", "00:10:00"]) == 0
    printed = capsys.readouterr().out
    arr, mrg = out / "slurm" / "sweep.sbatch", out / "slurm" / "merge.sbatch"
    assert str(arr) in printed and "--dependency=afterok:" in printed
    text = arr.read_text()
    for s in ("#SBATCH --array=0-1", "#SBATCH --gres=gpu:1", "#SBATCH --partition=gpu", "#SBATCH --time=00:10:00",
              "$SLURM_ARRAY_TASK_ID", "--shard $((ID + 1))/2", f"--out {out}/shard-$ID"):
        assert s in text, s
    assert "--gres" not in mrg.read_text() and " merge " in mrg.read_text()
    env = {**os.environ, "PYTHONPATH": ""}
    for i in (0, 1):
        r = subprocess.run(["bash", str(arr)], env={**env, "SLURM_ARRAY_TASK_ID": str(i)}, capture_output=True,
                           text=True, cwd="/")
        assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run(["bash", str(mrg)], env=env, capture_output=True, text=True, cwd="/")
    assert r.returncode == 0, r.stdout + r.stderr
    full = sweep.run_sweep(sweep.load_spec(spec_path), tmp_path / "full", **quiet(ctx))
    pd.testing.assert_frame_equal(comparable(pd.read_csv(out / "results.csv", dtype={"point_id": str})),
                                  comparable(pd.read_csv(full, dtype={"point_id": str})))
    one_error_line(capsys, ["slurm", str(spec_path), "--shards", "2", "--time", "10 min"], "--time '10 min'")
    one_error_line(capsys, ["slurm", str(spec_path), "--shards", "0"], "--shards 0")
    one_error_line(capsys, ["slurm", str(spec_path), "--shards", "2", "--out", str(tmp_path / "full")],
                   "own measurements")
    if shutil.which("sbatch") is None:
        one_error_line(capsys, ["slurm", str(spec_path), "--shards", "2", "--out", str(out), "--submit"],
                       "sbatch not found")


# -- plots of several devices (no GPU) -------------------------------------------------------------------------
def test_plots_split_by_device(tmp_path):
    from tests.test_sweep import synthetic_results
    a, b = synthetic_results("decals"), synthetic_results("decals", rq_factor=4.0)
    a["device"], b["device"] = "GPU A", "GPU B"
    both = pd.concat([a, b], ignore_index=True)
    both.to_csv(tmp_path / "results.csv", index=False)
    names = {p.name for p in plots.make_plots(tmp_path)}
    for dev in ("gpu-a", "gpu-b"):
        assert {f"time-vs-decals-{dev}.png", f"breakdown-{dev}.png", f"speed-vs-error-{dev}.png"} <= names
    assert "time-vs-decals.png" not in names
    # plotted directly, a line per device (never one curve over two devices), or refused
    fig = plots.plot_vs(plots.prepare(both), "decals")
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert all("device=GPU A" in s or "device=GPU B" in s for s in labels)
    with pytest.raises(ValueError, match="2 devices"):
        plots.plot_breakdown(plots.prepare(both))
    one = tmp_path / "one"
    one.mkdir()
    a.to_csv(one / "results.csv", index=False)
    assert "time-vs-decals.png" in {p.name for p in plots.make_plots(one)}
