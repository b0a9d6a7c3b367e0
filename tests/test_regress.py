"""The CI performance regression gate (harness/regress.py) on its reduced matrix (--quick:
brute-force and ray-query decals, 100 at 96x64, plus the empty frame): it passes on the
unchanged tree against a baseline it just wrote, and fails, naming the metric, when a knob
doubles the candidates ray-query tests (aabb_scale) or adds real GPU work (extra_work)."""
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from harness import regress

RQ = "decals/ray-query/ordered 100@0.5"
BF = "decals/brute-force/ordered 100@0.5"


def _gate(capsys, *argv):
    rc = regress.main(["--quick", *argv])
    out = capsys.readouterr().out
    return rc, out


def _failed(out: str) -> list[str]:
    """The metric names of the REGRESSION list."""
    if "REGRESSION:" not in out:
        return []
    lines = out.split("REGRESSION:", 1)[1].splitlines()[1:]
    return [re.match(r"\s+(.+? :: \S+): ", ln).group(1) for ln in lines if ln.startswith("  ") and " :: " in ln]


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    d = tmp_path_factory.mktemp("regress")
    path = d / "baseline.json"
    rc = regress.main(["--quick", "--update", "--baseline", str(path), "--json-out", str(d / "update-bench.json")])
    assert rc == 0 and path.exists()
    doc = json.loads(path.read_text())
    assert doc["matrix"] == "quick" and doc["metrics"]
    assert f"{RQ} :: decal_candidates" in doc["metrics"] and f"{BF} :: time/yardstick" in doc["metrics"]
    return path


def test_unchanged_tree_passes(baseline, tmp_path, capsys):
    bench = tmp_path / "bench.json"
    rc, out = _gate(capsys, "--baseline", str(baseline), "--json-out", str(bench))
    assert rc == 0, out
    assert "regress: OK" in out and _failed(out) == []
    # pytest-benchmark's own code reads the JSON (what `pytest-benchmark compare FILE` does)
    doc = json.loads(bench.read_text())
    assert {"machine_info", "commit_info", "benchmarks", "datetime", "version"} <= set(doc)
    names = {b["name"] for b in doc["benchmarks"]}
    assert f"regress[{RQ}]" in names and "regress[yardstick]" in names
    for b in doc["benchmarks"]:
        st = b["stats"]
        assert {"min", "max", "mean", "stddev", "median", "iqr", "q1", "q3", "rounds", "iterations", "ops"} <= set(st)
        assert 0 < st["min"] <= st["median"] <= st["max"]
    exe = Path(sys.executable).with_name("pytest-benchmark")
    if exe.exists():
        res = subprocess.run([str(exe), "compare", str(bench)], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        assert "regress[yardstick]" in res.stdout


def test_doubled_candidates_fail(baseline, capsys):
    # aabb_scale sqrt(2): every decal's AABB footprint on the floor doubles -> ~2x candidates;
    # the true overlaps (and the image) must not change, so only the candidate counters fail.
    rc, out = _gate(capsys, "--baseline", str(baseline), "--json-out", "",
                    "--param", "decals.ray-query.aabb_scale=1.4142")
    failed = _failed(out)
    assert rc == 1, out
    assert f"{RQ} :: decal_candidates" in failed, out
    assert f"{RQ} :: decal_overlaps" not in failed and f"{RQ} :: rmse" not in failed, out
    base = json.loads(baseline.read_text())["metrics"][f"{RQ} :: decal_candidates"]["value"]
    row = [ln for ln in out.splitlines() if ln.startswith(f"{RQ} :: decal_candidates")][0]
    now = int(row.split(" :: decal_candidates")[1].split()[1])
    assert 1.6 * base < now < 2.6 * base, row


def test_extra_gpu_work_fails(baseline, capsys):
    # real ALU work in the brute-force gather loop: the frame time ratio must fail, counters not
    rc, out = _gate(capsys, "--baseline", str(baseline), "--json-out", "",
                    "--param", "decals.brute-force.extra_work=4")
    failed = _failed(out)
    assert rc == 1, out
    assert f"{BF} :: time/yardstick" in failed, out
    assert not [f for f in failed if not f.endswith("time/yardstick")], out
    assert "SLOWER" in out


def test_missing_baseline_exits_0_with_hint(tmp_path, capsys):
    path = tmp_path / "none" / "baseline.json"
    rc, out = _gate(capsys, "--baseline", str(path), "--json-out", "")
    assert rc == 0
    assert "no baseline" in out and "decalbench regress --update" in out
    assert not path.exists()


def test_compare_rules():
    base = {"a :: time/yardstick": {"kind": "ratio", "value": 1.0},
            "a :: decal_candidates": {"kind": "counter", "value": 100},
            "a :: rmse": {"kind": "error", "value": 0.01},
            "a :: gone": {"kind": "counter", "value": 1}}
    now = {"a :: time/yardstick": {"kind": "ratio", "value": 1.2},
           "a :: decal_candidates": {"kind": "counter", "value": 100},
           "a :: rmse": {"kind": "error", "value": 0.01}}
    rows = {r["metric"]: r for r in regress.compare(base, now, time_tol=1.25)}
    assert not rows["a :: time/yardstick"]["fail"] and not rows["a :: rmse"]["fail"]
    assert rows["a :: gone"]["fail"]                                   # a metric that vanished fails
    now["a :: time/yardstick"]["value"] = 1.5
    now["a :: decal_candidates"]["value"] = 101
    now["a :: rmse"]["value"] = 0.011
    rows = {r["metric"]: r for r in regress.compare(base, now, time_tol=1.25)}
    assert all(rows[k]["fail"] for k in now)
    now["a :: time/yardstick"]["value"] = 0.5                          # faster: reported, passes
    assert not {r["metric"]: r for r in regress.compare(base, now)}["a :: time/yardstick"]["fail"]
    # overflow: order-dependent counters get a tolerance only where atomics order can vary
    base2 = {"b :: decals_dropped": {"kind": "counter", "value": 5},
             "b :: decal_overlaps": {"kind": "counter", "value": 1000}}
    now2 = {"b :: decals_dropped": {"kind": "counter", "value": 5},
            "b :: decal_overlaps": {"kind": "counter", "value": 1004}}
    assert regress.compare(base2, now2, deterministic=True)[1]["fail"]
    assert not regress.compare(base2, now2, deterministic=False)[1]["fail"]


def test_device_slug_is_a_file_name():
    class Info:
        name, driver_info = "llvmpipe (LLVM 15.0.6, 256 bits)", "Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)"
    assert regress.device_slug(Info) == "llvmpipe-llvm-15-0-6-256-bits-mesa-25-0-7-2-bpo12-1-llvm-15-0-6"
