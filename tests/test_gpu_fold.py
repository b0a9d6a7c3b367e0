"""`decalbench gpu-fold`: a GPU call's archive folded into the repository's accumulating run, on
lavapipe. One sweep runs uninterrupted; the same sweep, cut short on one machine, is packed as
scripts/gpu_session.sh packs it, folded into an empty results folder, resumed from a copy of that
folder on another machine (the tree a fresh call carries), packed and folded again: the result has
the uninterrupted run's points, rounds and frames. Also: what is refused (another device or driver,
another protocol, a changed committed sample, members that leave the folder), that folding twice
adds nothing, and what every table says at its head."""
import hashlib
import io
import json
import re
import shutil
import socket
import subprocess
import sys
import tarfile
from types import SimpleNamespace

import pandas as pd
import pytest

from harness import gpu_fold, paper, sweep, table_head
from harness.sweep.lock import LOCK_NAME
from harness.sweep.spec import SweepError
from harness.sweep.state import State

from sweep_folders import ROOT, TINY, cli_env
from test_verdicts import synthetic

SPEC = {**TINY, "name": "fold", "axes": {"decals": [3, 7, 12]}}  # 3 points x 2 rounds
DEVICE, EXP = "testgpu", "paper-decals"  # the paper report of the device folder is written too
# What differs between two runs of one sweep: the timings and where and when they ran.
TIMING = {"median", "p5", "p95", "mean", "std", "build_s", "metrics_s", "host", "commit", "warmup_frames_max"}


def _sweep(ctx, out, host, mp, **kw):
    mp.setattr(socket, "gethostname", lambda: host)
    sweep.run_sweep(sweep.parse_spec(SPEC), out, ctx=ctx, progress=False, make_plots=False, log=lambda *a: None, **kw)


def _pack(tree, archive):
    """As scripts/gpu_session.sh packs a call's results: locks removed, the device folder whole."""
    for lock in (tree / "results" / "gpu").rglob(LOCK_NAME):
        lock.unlink()
    subprocess.run(["tar", "czf", str(archive), "-C", str(tree / "results" / "gpu"), DEVICE], check=True)
    return archive


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha1(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _shape(folder):
    """{(point, round): (frames, passes)} of a folder's committed rounds."""
    out = {}
    for pid, r, fr, ps, _ in State(folder, writable=False).samples:
        f, p = out.setdefault((pid, r), (set(), set()))
        f.add(fr)
        p.add(ps)
    return {k: (len(f), tuple(sorted(p))) for k, (f, p) in out.items()}


@pytest.fixture(scope="module")
def run(ctx, tmp_path_factory):
    root = tmp_path_factory.mktemp("fold")
    repo = root / "repo" / "results" / "gpu"
    repo.mkdir(parents=True)
    logs = SimpleNamespace(a=[], b=[])
    with pytest.MonkeyPatch.context() as mp:
        _sweep(ctx, root / "full", "machine-a", mp)
        a = root / "a" / "results" / "gpu" / DEVICE
        _sweep(ctx, a / EXP, "machine-a", mp, max_tasks=2)  # cut short: round 1 of two points
        (a / "logs").mkdir()
        (a / "logs" / f"{EXP}.log").write_text("call 1\n")
        (a / "2020-01-01").mkdir()
        (a / "2020-01-01" / "note.txt").write_text("an older run's layout\n")
        gpu_fold.fold(_pack(root / "a", root / "a.tgz"), repo, plots=False, log=logs.a.append)
        after_a = (repo / DEVICE / EXP / "samples.csv").read_text()
        table_a = (repo / DEVICE / EXP / "table.md").read_text()
        shutil.copytree(root / "repo", root / "b")  # a fresh machine: the committed tree
        b = root / "b" / "results" / "gpu" / DEVICE
        with open(b / "logs" / f"{EXP}.log", "a") as f:
            f.write("call 2\n")
        _sweep(ctx, b / EXP, "machine-b", mp)
        gpu_fold.fold(_pack(root / "b", root / "b.tgz"), repo, plots=False, log=logs.b.append)
    return SimpleNamespace(root=root, repo=repo, full=root / "full", folder=repo / DEVICE / EXP, logs=logs,
                           after_a=after_a, table_a=table_a, a=root / "a.tgz", b=root / "b.tgz")


def test_two_partial_archives_fold_into_the_uninterrupted_run(run):
    assert _shape(run.folder) == _shape(run.full) and len(_shape(run.full)) == 6
    mine, full = (pd.read_csv(f / "results.csv", dtype={"point_id": str}) for f in (run.folder, run.full))
    assert list(mine.columns) == list(full.columns)
    same = [c for c in full.columns if c not in TIMING]
    key = ["point_id", "pass"]
    pd.testing.assert_frame_equal(mine[same].sort_values(key).reset_index(drop=True),
                                  full[same].sort_values(key).reset_index(drop=True))
    # the same table, timings aside
    def cells(text):
        rows = [line.split(" | ")[:-1] for line in text.splitlines() if line.startswith("| ")]
        return rows
    assert cells(gpu_fold.write_table(run.full).read_text()) == cells((run.folder / "table.md").read_text())
    assert len(cells((run.folder / "table.md").read_text())) == 1 + 3


def test_what_each_fold_added_and_how_complete_it_is(run):
    first, second = run.logs.a[0], run.logs.b[0]
    assert first.startswith(f"{DEVICE}/{EXP}: took the folder: 2 point(s), 2 round(s), ")
    assert "partial: 2 of 3 points measured, rounds per point 1–1 of 2" in first
    assert second.startswith(f"{DEVICE}/{EXP}: added 3 point(s), 4 round(s), ")
    assert "complete: 3 of 3 points measured, rounds per point 2–2 of 2" in second
    assert "partial: 2 of 3 points measured" in run.table_a.split("| decals")[0]
    head = (run.folder / "table.md").read_text().split("| decals")[0]
    assert "complete: 3 of 3" in head and "rounds from 2 hosts (machine-a: 2 rounds, machine-b: 4 rounds)" in head
    assert any(line == f"{DEVICE}/2020-01-01: not folded: neither a sweep folder (run.json) nor logs/"
               for line in run.logs.a)
    assert (run.repo / DEVICE / "logs" / f"{EXP}.log").read_text() == "call 1\ncall 2\n"
    assert not (run.repo / DEVICE / "2020-01-01").exists()
    report = (run.repo / DEVICE / "table.md").read_text().split("## (a)")[0]
    assert "- decals: complete: 3 of 3 points measured, rounds per point 2–2 of 2; rounds from 2 hosts" in report


def test_committed_lines_are_kept_and_each_round_keeps_its_host(run):
    assert (run.folder / "samples.csv").read_text().startswith(run.after_a)  # appended, never rewritten
    hosts = [json.loads(line) for line in (run.folder / table_head.HOSTS).read_text().splitlines()]
    by_round = {(h["point_id"], h["round"]): h["host"] for h in hosts}
    assert set(by_round) == set(_shape(run.full))
    assert sorted(by_round.values()).count("machine-a") == 2
    first = State(run.folder, writable=False).samples[0]
    assert by_round[(first[0], first[1])] == "machine-a"


def test_folding_again_adds_nothing(run):
    before = _snapshot(run.repo)
    for archive in (run.b, run.a):  # the last archive again, and the older one
        lines = []
        gpu_fold.fold(archive, run.repo, plots=False, log=lines.append)
        assert _snapshot(run.repo) == before
        assert lines[0].startswith(f"{DEVICE}/{EXP}: no new rounds; complete: 3 of 3"), lines


def _edited(run, tmp_path, edit):
    """A copy of the last archive with `edit(folder)` applied to its experiment folder."""
    with tarfile.open(run.b) as tf:
        tf.extractall(tmp_path / "x")
    edit(tmp_path / "x" / DEVICE / EXP)
    archive = tmp_path / "edited.tgz"
    subprocess.run(["tar", "czf", str(archive), "-C", str(tmp_path / "x"), DEVICE], check=True)
    return archive


def _run_json(**change):
    def edit(folder):
        doc = json.loads((folder / "run.json").read_text())
        for k, v in change.items():
            if k == "frames":
                doc["spec"]["protocol"]["frames"] = v
            else:
                doc[k] = v
        (folder / "run.json").write_text(json.dumps(doc))
    return edit


def _tamper(folder):
    """One committed sample's time changed."""
    lines = (folder / "samples.csv").read_text().splitlines()
    pid, r, fr, ps, ms = lines[1].split(",")
    lines[1] = ",".join([pid, r, fr, ps, repr(float(ms) * 2 + 1)])
    (folder / "samples.csv").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("edit, words", [
    (_run_json(driver="other driver 1.0"), r"driver 'other driver 1\.0' in the archive, '.*' in .*run\.json"),
    (_run_json(frames=5), r"not the sweep of .*different protocol \(frames 2 vs 5\)"),
    (_tamper, r"point \w+ round 1 differs between .*samples\.csv and the archive \(frame 0 .* ms here, frame 0 "),
])
def test_what_may_not_be_folded_is_refused_in_one_line(run, tmp_path, edit, words):
    before = _snapshot(run.repo)
    with pytest.raises(SweepError, match=words) as err:
        gpu_fold.fold(_edited(run, tmp_path, edit), run.repo, plots=False, log=lambda *a: None)
    assert "\n" not in str(err.value)
    assert _snapshot(run.repo) == before


def test_another_device_is_refused_by_the_command_and_its_table_says_what_the_gpu_is(run, tmp_path):
    archive = _edited(run, tmp_path, _run_json(device="NVIDIA H200"))
    before = _snapshot(run.repo)
    res = subprocess.run([sys.executable, "-m", "harness.entry", "gpu-fold", str(archive), "--into", str(run.repo),
                          "--no-plots"], env=cli_env(), capture_output=True, text=True, timeout=300)
    err = res.stderr.strip()
    assert res.returncode == 2 and "\n" not in err, res.stderr
    assert re.fullmatch(rf"decalbench gpu-fold: error: {DEVICE}/{EXP}: device 'NVIDIA H200' in the archive, '.+' "
                        r"in .*run\.json: a folder holds the rounds of one device name and driver", err), err
    assert _snapshot(run.repo) == before
    # into a folder of its own it is taken, and its table says the H200 has no RT cores
    gpu_fold.fold(archive, tmp_path / "gpu", plots=False, log=lambda *a: None)
    assert table_head.NO_RT_CORES in (tmp_path / "gpu" / DEVICE / EXP / "table.md").read_text()
    assert table_head.NO_RT_CORES not in (run.folder / "table.md").read_text()  # lavapipe's does not


def test_the_gpu_readme_carries_the_note():
    assert table_head.NO_RT_CORES in (ROOT / "results" / "gpu" / "README.md").read_text().replace("\n", " ")


@pytest.mark.parametrize("member, words", [
    ("../outside.txt", "is absolute or climbs out"), ("/tmp/absolute.txt", "is absolute or climbs out"),
    ("dev/link", "is a link or a special file"), ("loose.txt", "file 'loose.txt' at the top"),
])
def test_archive_members_that_leave_the_folder_are_refused(tmp_path, member, words):
    archive = tmp_path / "bad.tgz"
    with tarfile.open(archive, "w:gz") as tf:
        info = tarfile.TarInfo(member)
        if member.endswith("link"):
            info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
            tf.addfile(info)
        else:
            info.size = 2
            tf.addfile(info, io.BytesIO(b"x\n"))
    with pytest.raises(SweepError, match=re.escape(words)):
        gpu_fold.fold(archive, tmp_path / "into", plots=False, log=lambda *a: None)
    assert not (tmp_path / "outside.txt").exists() and not (tmp_path / "into").exists()


# -- the paper's table of a partial run -------------------------------------------------------------------
def _paper(tmp_path, table, rounds, device="synthetic"):
    info = {"spec": {"protocol": {"frames": 3, "rounds": 4, "warmup": 1, "warmup_tol": 0.0}}, "runs": []}
    path = paper.write_report(tmp_path, {"decals": table}, {"device": device, "driver": "test",
                              "resolutions": ["160x90"]}, [], {}, True, {}, {"decals": rounds}, {"decals": info})
    text = path.read_text()
    return text.split("## (a)")[0], json.loads((tmp_path / "claims.json").read_text())["claims"]


def test_a_partial_paper_run_says_so_and_its_verdicts_stay_undecided(tmp_path):
    t, s = synthetic("decals", rounds=4)
    head, claims = _paper(tmp_path, t, s)
    ok = t[t["status"] == "ok"]["point_id"].nunique()
    assert f"- decals: complete: {ok} of {ok} points measured, rounds per point 4–4 of 4" in head
    assert claims[0]["verdict"] == "supported"
    # half the points lost rounds 3 and 4, one point is not measured yet
    pids = sorted(s)
    cut = {p: ({r: v for r, v in s[p].items() if r <= 2} if i % 2 else s[p]) for i, p in enumerate(pids)}
    cut.pop(pids[0])
    t = t.copy()
    t.loc[t["point_id"] == pids[0], ["status", "pass"]] = ["pending", ""]
    t = t.drop_duplicates(["point_id", "pass"])
    head, claims = _paper(tmp_path, t, cut, device="NVIDIA H100 80GB HBM3")
    assert f"- decals: partial: {ok - 1} of {ok} points measured, rounds per point 2–4 of 4" in head
    assert claims[0]["verdict"] == "undecided" and claims[0]["rounds"]["decals"] == 2
    assert table_head.NO_RT_CORES in head
