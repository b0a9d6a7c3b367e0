"""`decalbench regress`: the CI performance regression gate, A/B in one run.

The candidate (this checkout, as it is) and a baseline commit (named in
results/baselines/regress.json, moved only by `--update`) are measured on the same machine in
the same job: the baseline's tree is exported with `git archive` under out/regress/trees/, and
each tree is measured by its own worker process (harness/regress_worker.py; both use this
venv and the shared SPIR-V cache). Rounds are interleaved point by point in alternating order
(A B, B A, ...), so drift and other load hit both sides alike.

  (a) counters (candidates, true overlaps, false positives, fragment and compute invocations,
      technique overflow counters) must be identical to the baseline's, measured in this run;
  (b) time: per point the ratio candidate / baseline of the fastest frame (frame/total) over
      all rounds, with a bootstrap confidence interval over the rounds. A point fails only when
      the whole interval lies above TIME_TOLERANCE (and the slowdown at the interval's low end
      is more than TIME_SLACK_MS); an interval that still holds the tolerance gets more rounds
      first; docs/regress.md has the measured noise;
  (c) image error against each tree's brute-force reference (rmse, max_abs, rmse_vs_exact)
      may not grow.
Nothing here is keyed by device: both sides run on whatever machine CI gets.

When the baseline commit is not in the clone (a shallow clone), the gate says so and checks
what needs no baseline: every technique's true overlaps equal brute force's on the same
workload. `--compare REV` measures any commit against this checkout (or `--candidate REV2`).
Exit codes: 0 pass, 1 regression (the failing metrics are named), 2 usage or validation error.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from harness.regress_verdict import (MAX_ROUNDS_FACTOR, TIME_TOLERANCE, _fmt, compare,  # noqa: F401
                                     format_table, self_check, time_ratio, undecided)
from harness import regress_matrix

ROOT = Path(__file__).resolve().parent.parent
BASELINE_FILE = ROOT / "results" / "baselines" / "regress.json"
TREES = ROOT / "out" / "regress" / "trees"


class RegressError(ValueError):
    """Bad arguments, a baseline that cannot be used, or a worker that failed; says what to do."""


# -- trees --------------------------------------------------------------------------------------------
def _git(*args, cwd=ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=120)


def resolve(rev: str) -> str | None:
    """The full commit id of `rev`, or None when this clone does not have it."""
    r = _git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}")
    return r.stdout.strip() if r.returncode == 0 else None


def tree_of(commit: str) -> Path:
    """The committed tree of `commit`, exported once under out/regress/trees/<commit>."""
    dest = TREES / commit[:12]
    if (dest / ".complete").exists():
        return dest
    tmp = TREES / f".{commit[:12]}.{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "archive", commit], cwd=ROOT, capture_output=True, timeout=120)
    if archive.returncode != 0:
        raise RegressError(f"git archive {commit[:12]} failed: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True, timeout=120)
    (tmp / ".complete").write_text(commit + "\n")
    if dest.exists():  # a half-written export of an interrupted run
        import shutil
        shutil.rmtree(dest)
    tmp.rename(dest)
    return dest


def read_baseline(path: Path) -> dict:
    if not path.exists():
        raise RegressError(f"{path}: no such baseline file; the committed one is {BASELINE_FILE.relative_to(ROOT)} "
                           "(create it with `decalbench regress --update`)")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RegressError(f"{path}: not valid JSON ({exc}); rewrite it with `decalbench regress --update`") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("commit"), str):
        raise RegressError(f"{path}: expected {{\"commit\": \"<sha>\", ...}}; rewrite it with `decalbench regress --update`")
    return doc


# -- the two workers ------------------------------------------------------------------------------------
class Side:
    """A worker process measuring one tree."""

    def __init__(self, name: str, tree: Path):
        self.name, self.tree = name, tree
        if not (tree / "harness" / "regress_worker.py").exists():
            raise RegressError(f"the {name} tree ({tree}) has no harness/regress_worker.py: it predates the A/B "
                               "gate; move the baseline to a later commit with `decalbench regress --update`")
        env = dict(os.environ, PYTHONPATH=str(tree) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        # lavapipe single-threaded unless the caller chose: with one thread per core a frame
        # waits for its slowest thread, and overflowing clusters keep entries in atomic order.
        env.setdefault("LP_NUM_THREADS", "1")
        self.proc = subprocess.Popen([sys.executable, "-m", "harness.regress_worker"], cwd=tree, env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ask(self, **req) -> dict:
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RegressError(f"the {self.name} worker ({self.tree}) exited (code {self.proc.wait()}); "
                               "its error is printed above")
        res = json.loads(line)
        if "validation" in res:
            raise RegressError(f"validation errors in the {self.name} tree:\n  " + "\n  ".join(res["validation"]))
        if "error" in res:
            raise RegressError(f"the {self.name} tree failed: {res['error']}")
        return res

    def close(self):
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write('{"cmd": "quit"}\n')
                self.proc.stdin.flush()
                self.proc.wait(timeout=60)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()


def measure(sides: dict[str, Side], m: dict, params: dict, device: str | None, log=print) -> dict:
    """Set up every side, then m["rounds"] rounds; each point is timed on every side in turn,
    the order alternating by round and point. Returns {side: {"setup": ..., "rounds": {key: [[ms]]}}}."""
    t0 = time.perf_counter()
    out = {}
    for name, s in sides.items():
        inject = [[k, t, d] for (k, t), d in params.items()] if name == "candidate" else []
        out[name] = {"setup": s.ask(cmd="setup", matrix=m, params=inject, device=device), "rounds": {}}
    keys = [k for k in out["candidate"]["setup"]["points"] if all(k in o["setup"]["points"] for o in out.values())]
    time_rounds(sides, out, keys, m, m["rounds"])
    log(f"  {len(keys)} points x {m['rounds']} rounds x {m['frames']} frames on {len(sides)} side(s) in "
        f"{time.perf_counter() - t0:.1f} s")
    return out


def time_rounds(sides: dict[str, Side], out: dict, keys: list[str], m: dict, rounds: int):
    names = list(sides)
    for rnd in range(rounds):
        for i, key in enumerate(keys):
            for name in (names if (rnd + i) % 2 == 0 else names[::-1]):
                r = sides[name].ask(cmd="time", key=key, warmup=m["warmup"], frames=m["frames"])
                out[name]["rounds"].setdefault(key, []).append(r["frame_ms"])


def settle(sides: dict[str, Side], run: dict, keys: list[str], m: dict, tol: float, log=print):
    """More rounds for the points whose interval still holds the tolerance (added to theirs), until
    none does or each has MAX_ROUNDS_FACTOR x m["rounds"]: the sequential part of the gate, which
    lets a slowdown fail on a noisy machine where a fixed count of rounds would leave it open."""
    limit = MAX_ROUNDS_FACTOR * m["rounds"]
    while True:
        open_ = [k for k in keys if len(run["candidate"]["rounds"][k]) < limit
                 and undecided(time_ratio(run["baseline"]["rounds"][k], run["candidate"]["rounds"][k]), tol)]
        if not open_:
            return
        log(f"  {len(open_)} interval(s) still hold x{tol:g}: {m['rounds']} more rounds for them")
        time_rounds(sides, run, open_, m, m["rounds"])


# -- pytest-benchmark JSON -----------------------------------------------------------------------------------
def benchmark_json(run: dict, matrix: str, m: dict, baseline_commit: str | None) -> dict:
    """pytest-benchmark's layout (machine_info, commit_info, benchmarks with stats in seconds):
    the candidate's GPU frame times per point; the baseline's, the ratio and its interval, the
    counters and errors in extra_info. `pytest-benchmark compare FILE` reads it."""
    import platform
    try:
        from pytest_benchmark import __version__ as pb_version
        from pytest_benchmark.plugin import pytest_benchmark_generate_machine_info
        from pytest_benchmark.stats import Stats
        from pytest_benchmark.utils import get_commit_info
        machine, commit_info = pytest_benchmark_generate_machine_info(), get_commit_info("decalbench")
    except ImportError:
        raise RegressError("--json-out needs pytest-benchmark (pip install -e .[test]); or pass --json-out ''")
    machine.setdefault("node", platform.node())
    cand = run["candidate"]
    machine["vulkan_device"] = cand["setup"]["device"]
    options = {"disable_gc": False, "timer": "vulkan_timestamp", "min_rounds": m["rounds"] * m["frames"],
               "max_time": 0.0, "min_time": 0.0, "warmup": bool(m["warmup"])}
    benches = []
    for key, rounds in cand["rounds"].items():
        s = Stats()
        data = [v / 1e3 for r in rounds for v in r]
        for v in data:
            s.update(v)
        stats = dict(s.as_dict(), data=data, iterations=1)
        extra = {"counters": cand["setup"]["points"][key]["counters"],
                 "errors": cand["setup"]["points"][key]["errors"], "baseline_commit": baseline_commit}
        if "baseline" in run and key in run["baseline"]["rounds"]:
            extra.update(time_ratio(run["baseline"]["rounds"][key], rounds))
        name = f"regress[{key}]"
        benches.append({"group": f"regress-{matrix}", "name": name, "fullname": f"harness/regress.py::{name}",
                        "params": None, "param": key, "options": options, "extra_info": extra, "stats": stats})
    return {"machine_info": machine, "commit_info": commit_info, "benchmarks": benches,
            "datetime": _dt.datetime.now(_dt.timezone.utc).isoformat(), "version": pb_version}


# -- the command ---------------------------------------------------------------------------------------------
def _candidate_tree(rev: str | None) -> tuple[Path, str]:
    if rev is None:
        from harness.sweep import git_commit
        return ROOT, f"this checkout ({git_commit()[:12]})"
    commit = resolve(rev)
    if commit is None:
        raise RegressError(f"--candidate {rev}: no such commit in this clone")
    return tree_of(commit), f"{rev} ({commit[:12]})"


def _run(base_commit: str, cand_tree: Path, m: dict, params: dict, device, tol: float = TIME_TOLERANCE,
         log=print) -> dict:
    """The A/B run. Points whose time fails are measured again with twice the rounds (their
    samples are replaced): a burst of other load can slow one side of a few rounds, a real
    slowdown persists (the confirmation is reported beside the verdict)."""
    sides = {}
    try:
        sides["baseline"] = Side("baseline", tree_of(base_commit))
        sides["candidate"] = Side("candidate", cand_tree)
        run = measure(sides, m, params, device, log)
        settle(sides, run, list(run["candidate"]["rounds"]), m, tol, log)
        slow = [r["metric"].split(" :: ")[0] for r in compare(run, tol) if r["fail"] and r["kind"] == "time"]
        if slow:
            log(f"  {len(slow)} time(s) over tolerance: measuring them again with {2 * m['rounds']} rounds")
            for side in run.values():
                for key in slow:
                    side["rounds"].pop(key)
            time_rounds(sides, run, slow, m, 2 * m["rounds"])
            settle(sides, run, slow, m, tol, log)
            run["confirmed"] = slow
        return run
    finally:
        for s in sides.values():
            s.close()


def _report(rows: list[dict], verbose: bool, tol: float) -> int:
    print()
    print(format_table(rows, verbose=verbose))
    bad = [r for r in rows if r["fail"]]
    if bad:
        print(f"\nREGRESSION: {len(bad)} metric(s) failed:")
        for r in bad:
            print(f"  {r['metric']}: {_fmt(r['baseline'], r['kind'])} -> {_fmt(r['now'], r['kind'])} "
                  f"{r['change']} {r['verdict']}")
        print("if the change is deliberate: `decalbench regress --update` and commit results/baselines/regress.json")
        return 1
    print(f"\nregress: OK ({len(rows)} metrics; no time interval above x{tol:g}, counters identical, "
          "image error not grown)")
    return 0


def spec_matrix(path: str) -> tuple[str, dict]:
    """(name, matrix) of a user's sweep spec for the A/B run: its points (each named by its label),
    its protocol's frames, warm-up, rounds (at least 2: an interval needs them) and work limit."""
    from harness.sweep import load_spec
    from harness.sweep.points import label
    spec = load_spec(path)
    proto = spec.protocol
    points = []
    for p in spec.points():
        points.append(dict(p.to_dict(), key=f"{label(p)} [{p.point_id}]"))  # a worker's JSON: plain dicts
    return f"spec {spec.name}", {"points": points, "rounds": max(int(proto["rounds"]), 2),
                                 "frames": int(proto["frames"]), "warmup": int(proto["warmup"]),
                                 "max_work": proto.get("max_work")}


def cmd_regress(a) -> int:
    from harness.config import parse_params
    if a.spec:
        if a.update:
            raise RegressError("--update with --spec: the committed baseline belongs to the gate's matrix; "
                               "name the baseline of a spec run with --compare REV")
        matrix, m = spec_matrix(a.spec)
    else:
        matrix = "quick" if a.quick else "full"
        m = regress_matrix.matrix(matrix)  # harness/specs/regress-{full,quick}.toml
    for k in ("rounds", "frames"):
        v = getattr(a, k)
        if v is not None:
            if v < (2 if k == "rounds" else 1):
                raise RegressError(f"--{k} {v}: must be >= {2 if k == 'rounds' else 1}")
            m[k] = v
    params = parse_params(a.param)
    tol = TIME_TOLERANCE if a.time_tolerance is None else a.time_tolerance
    if tol <= 1:
        raise RegressError(f"--time-tolerance {tol}: must be > 1 (a factor, e.g. 1.1)")
    path = Path(a.baseline) if a.baseline else BASELINE_FILE
    if a.compare:
        base_rev = a.compare
    elif a.update and not path.exists():
        base_rev = "HEAD"  # the first baseline: nothing to compare it with
    else:
        base_rev = read_baseline(path)["commit"]
    base_commit = resolve(base_rev)
    cand_tree, cand_label = _candidate_tree(a.candidate)
    if a.update:
        head = resolve("HEAD")
        if head is None:
            raise RegressError("--update: this checkout has no commit (HEAD) to make the baseline")
        if base_commit and base_commit != head:
            print(f"decalbench regress --update: {base_commit[:12]} -> {head[:12]}; what changed:")
            run = _run(base_commit, tree_of(head), m, {}, a.device)
            changed = [r for r in compare(run, tol) if r["verdict"] != "ok"]
            print(format_table(changed, verbose=True) if changed else "  nothing beyond the tolerances")
        path.parent.mkdir(parents=True, exist_ok=True)
        subject = _git("log", "-1", "--format=%s", head).stdout.strip()
        path.write_text(json.dumps({"commit": head, "subject": subject,
                                    "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")},
                                   indent=1) + "\n")
        print(f"wrote {path}: baseline commit {head[:12]} ({subject}); commit this file")
        return 0
    print(f"decalbench regress ({matrix}{'' if a.spec else ' matrix'}): baseline {base_rev[:12]} "
          f"vs candidate {cand_label}")
    if params:
        print("  injected into the candidate: "
              + ", ".join(f"{k}/{t}.{p}={v!r}" for (k, t), d in params.items() for p, v in d.items()))
    if base_commit is None:
        print(f"  the baseline commit {base_rev[:12]} is not in this clone (a shallow clone?): times, counters and "
              "errors cannot be compared with it. `git fetch --unshallow` brings it. Checking instead what needs "
              "no baseline: true overlaps of every technique against brute force.")
        side = Side("candidate", cand_tree)
        try:
            setup = side.ask(cmd="setup", matrix=m, params=[[k, t, d] for (k, t), d in params.items()],
                             device=a.device)
        finally:
            side.close()
        return _report(self_check(setup), a.verbose, tol)
    run = _run(base_commit, cand_tree, m, params, a.device, tol)
    dev = run["candidate"]["setup"]["device"]
    print(f"  device {dev['name']} ({dev['driver_info']})"
          + (f"; LP_NUM_THREADS={dev['lp_num_threads']}" if dev["device_type"] == "cpu" else ""))
    for note in run["candidate"]["setup"]["notes"]:
        print(f"  note: {note}")
    deterministic = dev["device_type"] == "cpu" and dev["lp_num_threads"] == "1"
    rows = compare(run, tol, deterministic)
    if a.json_out:
        out = Path(a.json_out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(benchmark_json(run, matrix, m, base_commit), indent=1, default=float))
        print(f"  wrote {out} (pytest-benchmark JSON)")
    return _report(rows, a.verbose, tol)


def add_cli(subparsers) -> argparse.ArgumentParser:
    from harness import config
    p = subparsers.add_parser("regress", help="CI performance regression gate: this checkout against the "
                                              "baseline commit, A/B on this machine")
    p.add_argument("--baseline", default=None,
                   help=f"file naming the baseline commit (default {BASELINE_FILE.relative_to(ROOT)})")
    p.add_argument("--update", action="store_true",
                   help="make HEAD the baseline commit; prints what changed against the old one")
    p.add_argument("--compare", default=None, metavar="REV",
                   help="measure commit REV as the baseline instead of the committed one")
    p.add_argument("--candidate", default=None, metavar="REV",
                   help="measure commit REV as the candidate instead of this checkout")
    p.add_argument("--json-out", default="out/regress-benchmark.json",
                   help="pytest-benchmark JSON of the candidate ('' for none)")
    config.add_arguments(p, ("device",))
    p.add_argument("--quick", action="store_true", help="the reduced matrix (the gate's own tests)")
    p.add_argument("--spec", default=None, metavar="SPEC",
                   help="A/B on the points of a sweep spec (a file or a name in harness/specs, FILE#SECTION) "
                        "instead of the gate's matrix: a verdict per point; its protocol's rounds (at least 2) "
                        "and frames, unless --rounds / --frames")
    config.add_overrides(p, ("rounds", "frames"), "the matrix's")
    p.add_argument("--time-tolerance", type=float, default=None,
                   help=f"fail when a ratio's whole interval is above this factor (default {TIME_TOLERANCE})")
    p.add_argument("--param", action="append", default=[], metavar="KIND.TECH.KEY=VALUE",
                   help="technique parameter injected into the candidate (what-if checks)")
    p.add_argument("-v", "--verbose", action="store_true", help="print every metric")
    p.set_defaults(fn=cmd_regress)
    return p


def main(argv=None) -> int:
    """`decalbench regress ...` on its own."""
    parser = argparse.ArgumentParser(prog="decalbench")
    sub = parser.add_subparsers(dest="command", required=True)
    add_cli(sub)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] != "regress":
        argv = ["regress", *argv]
    try:
        return cmd_regress(parser.parse_args(argv))
    except ValueError as exc:  # a flag its declaration refuses (harness.schema ConfigError) too
        print(f"decalbench regress: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
