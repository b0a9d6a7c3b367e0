"""The A/B regression gate (harness/regress.py) on its reduced matrix (--quick: brute-force and
ray-query decals, 100 at 96x64, plus the empty frame), run as a user runs it, in a scratch git
repository holding a copy of this tree: the unchanged tree passes against itself, and commits on
scratch branches that slow a shader down, double the candidates or alter the image fail, naming
the metric."""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness import regress

ROOT = Path(__file__).resolve().parent.parent
RQ = "decals/ray-query/ordered 100@0.5"
BF = "decals/brute-force/ordered 100@0.5"


def _git(repo, *args):
    return subprocess.run(["git", *args], cwd=repo, check=True, capture_output=True, text=True).stdout.strip()


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    """A git repository with one commit: this tree's files as they are now (committed or not)."""
    d = tmp_path_factory.mktemp("regress") / "repo"
    d.mkdir()
    top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=ROOT, capture_output=True, text=True)
    if top.returncode == 0 and Path(top.stdout.strip()).resolve() == ROOT:
        files = _git(ROOT, "ls-files", "--cached", "--others", "--exclude-standard", "-z").split("\0")
    else:  # a snapshot of the tree that is not a git checkout (e.g. a packed copy)
        skip = {"out", ".venv", "__pycache__", ".git", ".offline"}
        files = [str(f.relative_to(ROOT)) for f in ROOT.rglob("*")
                 if f.is_file() and not skip & set(f.relative_to(ROOT).parts)]
    for f in filter(None, files):
        src = ROOT / f
        if src.is_file():
            (d / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, d / f)
    _git(d, "init", "-q")
    _git(d, "add", "-A")
    _git(d, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "base")
    return d


def _commit(repo, message, edits: dict[str, tuple[str, str]]) -> str:
    """A commit on top of the base one with (old -> new) text replacements; back on base after."""
    base = _git(repo, "rev-parse", "HEAD")
    for path, (old, new) in edits.items():
        p = repo / path
        text = p.read_text()
        assert old in text, f"{path}: {old!r} not found"
        p.write_text(text.replace(old, new, 1))
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", message)
    sha = _git(repo, "rev-parse", "HEAD")
    _git(repo, "reset", "-q", "--hard", base)
    return sha


def _gate(repo, *argv):
    env = dict(os.environ, PYTHONPATH=str(repo))
    r = subprocess.run([sys.executable, "-m", "harness.regress", "--quick", *argv], cwd=repo, env=env,
                       capture_output=True, text=True, timeout=600)
    return r.returncode, r.stdout + r.stderr


def _failed(out: str) -> list[str]:
    if "REGRESSION:" not in out:
        return []
    lines = out.split("REGRESSION:", 1)[1].splitlines()[1:]
    return [re.match(r"\s+(.+? :: [^:]+?): ", ln).group(1) for ln in lines if ln.startswith("  ") and " :: " in ln]


def test_unchanged_tree_passes(repo, tmp_path):
    bench = tmp_path / "bench.json"
    rc, out = _gate(repo, "--compare", "HEAD", "--json-out", str(bench))
    assert rc == 0, out
    assert "regress: OK" in out and _failed(out) == []
    # pytest-benchmark's own code reads the JSON (what `pytest-benchmark compare FILE` does)
    doc = json.loads(bench.read_text())
    assert {"machine_info", "commit_info", "benchmarks", "datetime", "version"} <= set(doc)
    b = {x["name"]: x for x in doc["benchmarks"]}[f"regress[{RQ}]"]
    assert 0 < b["stats"]["min"] <= b["stats"]["median"] <= b["stats"]["max"]
    assert b["extra_info"]["lo"] <= b["extra_info"]["ratio"] <= b["extra_info"]["hi"]
    exe = Path(sys.executable).with_name("pytest-benchmark")
    if exe.exists():
        res = subprocess.run([str(exe), "compare", str(bench)], capture_output=True, text=True, timeout=120)
        assert res.returncode == 0, res.stderr


SLOW_BRUTE_FORCE = {"shaders/decals/brute_force.glsl": (
    "        DecalSample x;\n",
    "        DecalSample x;\n        float w = p.x + float(i);\n"
    "        for (int k = 0; k < 2; ++k) w = sin(w) * 1.0001 + 0.5;\n"
    "        if (w == 12345.0) continue;\n")}


def test_slower_shader_fails(repo):
    # two extra transcendental steps per pixel and decal in brute force's loop (about x1.3-1.4
    # of its frame here); the result is unchanged, so only its time may fail
    slow = _commit(repo, "slower brute force", SLOW_BRUTE_FORCE)
    rc, out = _gate(repo, "--compare", "HEAD", "--candidate", slow, "--json-out", "")
    failed = _failed(out)
    assert rc == 1, out
    assert failed == [f"{BF} :: time"], out
    assert "SLOWER" in out


MY_SPEC = """name = "mine"
[protocol]
frames = 3
rounds = 10
[fixed]
resolution = "96x64"
decals = 100
lights = 0
light_technique = "none"
[axes]
decal_technique = ["brute-force", "deferred-decals"]
"""


def test_a_users_spec_gets_a_verdict_per_point(repo, tmp_path):
    """`regress --spec`: the same A/B on a user's own points; the slowed shader is flagged on the
    brute-force point and nowhere else."""
    spec = tmp_path / "mine.toml"
    spec.write_text(MY_SPEC)
    slow = _commit(repo, "slower brute force", SLOW_BRUTE_FORCE)
    rc, out = _gate(repo, "--spec", str(spec), "--compare", "HEAD", "--candidate", slow, "--json-out", "")
    assert rc == 1, out
    assert "(spec mine)" in out
    failed = _failed(out)
    assert len(failed) == 1 and "brute-force" in failed[0] and failed[0].endswith(":: time"), out
    assert re.search(r"deferred-decals.* :: time", out), out  # the other point was measured and passed


def test_doubled_candidates_fail(repo):
    # every decal's AABB grown by sqrt(2): about twice the candidates, the same true overlaps and image
    wide = _commit(repo, "wider AABBs", {"techniques/ray_query.py": (
        '"aabb_scale": Param(1.0,', '"aabb_scale": Param(1.4142,')})
    rc, out = _gate(repo, "--compare", "HEAD", "--candidate", wide, "--json-out", "")
    failed = _failed(out)
    assert rc == 1, out
    assert f"{RQ} :: decal_candidates" in failed, out
    assert f"{RQ} :: decal_overlaps" not in failed and f"{RQ} :: rmse" not in failed, out


def test_altered_image_fails(repo):
    # boxes shrunk by 30 %: ray-query misses the outer parts of its decals, and its image shows it
    shrunk = _commit(repo, "shrunk boxes", {"techniques/ray_query.py": ("REL_PAD = 1e-4", "REL_PAD = -0.3")})
    rc, out = _gate(repo, "--compare", "HEAD", "--candidate", shrunk, "--json-out", "")
    failed = _failed(out)
    assert rc == 1, out
    assert f"{RQ} :: rmse" in failed and f"{RQ} :: decal_overlaps" in failed, out


def test_committed_baseline_is_used_and_moved_by_update(repo, tmp_path):
    path = tmp_path / "baseline.json"
    rc, out = _gate(repo, "--baseline", str(path))
    assert rc == 2 and "no such baseline file" in out and "--update" in out   # a typo never passes
    rc, out = _gate(repo, "--baseline", str(path), "--update")
    assert rc == 0 and path.exists(), out
    assert json.loads(path.read_text())["commit"] == _git(repo, "rev-parse", "HEAD")
    rc, out = _gate(repo, "--baseline", str(path), "--json-out", "")
    assert rc == 0 and "regress: OK" in out, out


def test_unreachable_baseline_falls_back_to_the_self_check(repo):
    rc, out = _gate(repo, "--compare", "0" * 40, "--json-out", "")
    assert rc == 0, out
    assert "not in this clone" in out and f"{RQ} :: decal_overlaps vs brute force" in out


def test_time_ratio_interval():
    base = [[10.0, 10.1, 9.9]] * 10
    same = regress.time_ratio(base, base)
    assert same["ratio"] == 1.0 and same["lo"] == same["hi"] == 1.0
    slower = regress.time_ratio(base, [[13.0 + 0.1 * (i % 3)] * 3 for i in range(10)])
    assert slower["ratio"] == pytest.approx(13.0 / 9.9)
    assert 1.30 < slower["lo"] <= slower["ratio"] <= slower["hi"] < 1.34


def test_time_ratio_ignores_load_on_some_rounds():
    # other load on a third of one side's rounds (frames x2-3) leaves the fastest frames alone
    base = [[10.0, 10.1, 9.9]] * 12
    loaded = [[25.0, 30.0, 21.0] if i % 3 == 0 else r for i, r in enumerate(base)]
    r = regress.time_ratio(base, loaded)
    assert r["ratio"] == 1.0 and r["hi"] < regress.TIME_TOLERANCE


class _FakeSide:
    """A worker whose frames come from a function of (key, how many times it was asked)."""
    def __init__(self, frames):
        self.frames, self.asked = frames, {}

    def ask(self, cmd, key, warmup, frames):
        n = self.asked[key] = self.asked.get(key, 0) + 1
        return {"frame_ms": self.frames(key, n)}


def test_settle_adds_rounds_only_where_the_interval_holds_the_tolerance():
    rng = np.random.default_rng(1)
    m = {"rounds": 10, "frames": 3, "warmup": 1}
    # "open": a x1.3 slowdown under heavy noise (an undisturbed frame only now and then);
    # "clear": unchanged, on a quiet machine
    def frames(slow):
        def f(key, n):
            if key == "clear":
                return list(10.0 * (1 + rng.uniform(0, 0.02, 3)))
            quiet = rng.random(3) < 0.1
            return list(10.0 * (1.3 if slow else 1.0)
                        * (1 + np.where(quiet, rng.uniform(0, 0.03, 3), rng.uniform(0.2, 1.2, 3))))
        return f
    sides = {"baseline": _FakeSide(frames(False)), "candidate": _FakeSide(frames(True))}
    run = {name: {"rounds": {}} for name in sides}
    regress.time_rounds(sides, run, ["open", "clear"], m, m["rounds"])
    first = regress.time_ratio(run["baseline"]["rounds"]["open"], run["candidate"]["rounds"]["open"])
    assert regress.undecided(first, regress.TIME_TOLERANCE)
    clear = regress.time_ratio(run["baseline"]["rounds"]["clear"], run["candidate"]["rounds"]["clear"])
    assert not regress.undecided(clear, regress.TIME_TOLERANCE)
    regress.settle(sides, run, ["open", "clear"], m, regress.TIME_TOLERANCE, log=lambda *a: None)
    assert len(run["candidate"]["rounds"]["clear"]) == 10
    n_open = len(run["candidate"]["rounds"]["open"])
    assert 10 < n_open <= regress.MAX_ROUNDS_FACTOR * 10
    r = regress.time_ratio(run["baseline"]["rounds"]["open"], run["candidate"]["rounds"]["open"])
    assert r["lo"] > regress.TIME_TOLERANCE or n_open == regress.MAX_ROUNDS_FACTOR * 10
