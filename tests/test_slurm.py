"""`decalbench slurm --submit` on a real Slurm: a 2-shard job array of a tiny sweep and its
merge job, against an unsharded run. Runs only with DECALBENCH_SLURM=1 (`make test-slurm`
starts a one-node cluster on this host first: scripts/slurm_local.sh)."""
import json
import os
import re
import shutil
import subprocess
import sys
import time

import pandas as pd
import pytest

from harness import sweep
from harness.sweep.shards import package_env
from test_shards import TIMING, TINY_TOML

pytestmark = pytest.mark.skipif(os.environ.get("DECALBENCH_SLURM") != "1",
                                reason="a real Slurm: DECALBENCH_SLURM=1 (make test-slurm)")

# The same tiny sweep as the shard tests, and the same columns that differ between two runs.
SPEC = TINY_TOML
WAIT_S = 300


def decalbench(*args):
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True,
                          env=package_env())


def job_state(jid: str) -> str:
    r = subprocess.run(["scontrol", "-o", "show", "job", jid], capture_output=True, text=True)
    states = re.findall(r"JobState=(\S+)", r.stdout)
    return ",".join(sorted(set(states))) or "GONE"


def wait_for(jid: str) -> str:
    t0 = time.monotonic()
    while time.monotonic() - t0 < WAIT_S:
        st = job_state(jid)
        if all(s in ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY", "GONE")
               for s in st.split(",")):
            return st
        time.sleep(1)
    pytest.fail(f"job {jid} not finished after {WAIT_S} s (state {job_state(jid)})")


def comparable(df):
    df = df[[c for c in df.columns if c not in TIMING]]
    return df.sort_values(["point_id", "pass"], na_position="first").reset_index(drop=True)


@pytest.fixture(scope="module", autouse=True)
def _cluster_up():
    if shutil.which("sbatch") is None:
        pytest.fail("DECALBENCH_SLURM=1 but no sbatch: run scripts/slurm_local.sh (make test-slurm)")
    r = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    assert r.returncode == 0 and any(s in r.stdout for s in ("idle", "mix", "alloc")), r.stdout + r.stderr


def test_job_array_and_merge_equal_an_unsharded_run(ctx, tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "cluster"
    t0 = time.monotonic()
    r = decalbench("slurm", str(spec), "--shards", "2", "--out", str(out), "--time", "00:10:00", "--submit")
    assert r.returncode == 0, r.stderr
    m = re.search(r"sweep job (\d+) \(array 0-1\), merge job (\d+)", r.stdout)
    assert m, r.stdout
    jid, mid = m.groups()
    assert wait_for(mid) == "COMPLETED", (job_state(jid), (out / "slurm" / "merge.log").read_text()
                                          if (out / "slurm" / "merge.log").exists() else "no merge log")
    assert job_state(jid) in ("COMPLETED", "GONE")
    took = time.monotonic() - t0
    merged = pd.read_csv(out / "results.csv", dtype={"point_id": str})
    full = pd.read_csv(sweep.run_sweep(sweep.load_spec(spec), tmp_path / "full", ctx=ctx, progress=False,
                                       make_plots=False, log=lambda *a: None), dtype={"point_id": str})
    assert list(merged.columns) == list(full.columns)
    pd.testing.assert_frame_equal(comparable(merged), comparable(full))
    run = json.loads((out / "run.json").read_text())
    assert run["merged"] and sorted(tuple(e["shard"]) for e in run["shards"]) == [(1, 2), (2, 2)]
    assert all(e["host"] and e["device"] for e in run["shards"])
    for i in (0, 1):
        assert json.loads((out / f"shard-{i}" / "run.json").read_text())["shard"] == [i + 1, 2]
        assert (out / "slurm" / f"shard-{i}.log").exists()
    print(f"\nslurm: 2-shard array {jid} and merge {mid} done in {took:.1f} s")


def test_sbatch_errors_are_one_line(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    r = decalbench("slurm", str(spec), "--shards", "2", "--out", str(tmp_path / "o"), "--partition", "nosuchpartition",
                   "--submit")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "sbatch" in r.stderr and "partition" in r.stderr.lower()


def test_a_failed_shard_cancels_the_merge(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC)
    out = tmp_path / "cluster"
    r = decalbench("slurm", str(spec), "--shards", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    spec.write_text("[axes]\ndecals = 'not a list'\n")  # every task now fails on the spec
    jid = subprocess.run(["sbatch", "--parsable", str(out / "slurm" / "sweep.sbatch")], capture_output=True,
                         text=True, check=True).stdout.strip().split(";")[0]
    mid = subprocess.run(["sbatch", "--parsable", f"--dependency=afterok:{jid}", "--kill-on-invalid-dep=yes",
                          str(out / "slurm" / "merge.sbatch")], capture_output=True, text=True,
                         check=True).stdout.strip().split(";")[0]
    assert "FAILED" in wait_for(jid)
    assert wait_for(mid) in ("CANCELLED", "GONE")  # not pending forever on a dependency never met
    assert not (out / "results.csv").exists()
