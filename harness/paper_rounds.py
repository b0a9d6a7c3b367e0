"""More rounds for the points an undecided claim rests on (`decalbench paper`), and the record of
how a paper folder was measured (paper.json: commits, working-tree state, rounds added).

The sequential part works as the regression gate's (harness/regress.py: settle): a verdict whose
interval still holds its threshold gets more rounds of exactly the points its statistic uses,
interleaved in alternating order, until it is decided or those points have `cap` rounds. An added
round is measured with the frames per round of the rounds it joins, so a statistic never mixes
two protocols; it is a round like the sweep's own (samples.csv, done.jsonl), numbered after the
folder's last round.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path

from harness import claims as claims_mod
from harness.files import atomic_write
from harness.provenance import tree_state  # noqa: F401  (paper records it)

RECORD = "paper.json"
MAX_ROUNDS = 8


def read_record(out: Path) -> dict:
    path = Path(out) / RECORD
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return {}
    return doc if isinstance(doc, dict) else {}


def write_record(out: Path, doc: dict):
    path = Path(out) / RECORD
    atomic_write(path, json.dumps(doc, indent=1, default=str))


def note_run(out: Path, args: dict) -> dict:
    """Append this measuring run (date, tree state, arguments) to the folder's record."""
    doc = read_record(out)
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    doc.setdefault("runs", []).append({"date": now, **tree_state(), "args": args})
    write_record(out, doc)
    return doc


def add_rounds(ctx, spec, folder: Path, pids: set[str], n: int, frames: int, log=print) -> int:
    """Measure n more rounds of these points of a sweep folder, each with `frames` frames; returns the
    first new round number. Holds the folder's lock as a sweep does."""
    from harness import sweep
    from harness.measure import References
    from harness.sweep import runner
    from harness.sweep.state import FolderLock
    points = spec.points()
    chosen = [p for p in points if p.point_id in pids]
    # same scene next to each other: the runner keeps two scenes built
    chosen.sort(key=lambda p: (p.decals, p.decal_size, p.lights, p.light_intensity, p.point_id))
    proto = {**spec.protocol, "frames": frames}
    with FolderLock(folder, log=log):
        state = sweep.State(folder)
        first = max((r for _, r in state.done), default=0) + 1
        scenes: dict = {}
        refs = References(ctx)
        for rnd in range(first, first + n):
            # alternate the order round by round, so drift within a round hits both ends alike
            for p in (chosen if (rnd - first) % 2 == 0 else chosen[::-1]):
                runner._run_task(ctx, p, rnd, proto, state, scenes, refs)
        info = ctx.info
        meta = {"device": info.name, "driver": f"{info.driver_name} {info.driver_info}".strip(),
                "api_version": info.api_version, "commit": sweep.git_commit(), "host": os.uname().nodename}
        sweep.write_tables(points, state, meta, folder)
    doc = read_record(folder.parent)
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    doc.setdefault("added_rounds", {}).setdefault(folder.name, []).append(
        {"date": now, "rounds": list(range(first, first + n)), "points": len(chosen), "frames": frames,
         "commit": tree_state()["commit"]})
    write_record(folder.parent, doc)
    return first


def load_rounds(folder: Path) -> dict:
    """{point_id: {round: frame/total times}} of a sweep folder's committed (point, round)s (read
    only: a (point, round) without its done.jsonl record is a measurement cut short)."""
    import pandas as pd

    from harness.sweep.state import SAMPLE_COLUMNS, State
    st = State(Path(folder), writable=False)  # what a resume would count, without touching the folder
    return claims_mod.frame_rounds(pd.DataFrame(st.samples, columns=SAMPLE_COLUMNS))


def settle(ctx, specs: dict, out: Path, evaluate, cap: int = MAX_ROUNDS, log=print):
    """Add rounds until no undecided claim has a statistic under cap rounds. evaluate() -> a list of
    (claims, {kind: experiment}) pairs, one per claims table; specs: {experiment: Spec}. An
    experiment whose rounds stop growing (a point failed) gets no more."""
    step = max(1, min(s.protocol["rounds"] for s in specs.values())) if specs else 1
    stuck: set[str] = set()
    last: dict[str, int] = {}
    while True:
        want: dict[str, set[str]] = {}
        have: dict[str, int] = {}
        for claim_list, exp_of in evaluate():
            for c in claim_list:
                if c["verdict"] != "undecided":
                    continue
                for kind, pids in c["deciding"].items():
                    exp, r = exp_of.get(kind), c["rounds"].get(kind, 0)
                    if c["kind_verdicts"].get(kind) != "undecided" or exp not in specs or exp in stuck or not pids or r >= cap:
                        continue
                    want.setdefault(exp, set()).update(pids)
                    have[exp] = min(have.get(exp, cap), r)
        for exp in [e for e in want if e in last and have[e] <= last[e]]:
            log(f"{exp}: more rounds did not add to the undecided statistics: no more")
            stuck.add(exp)
            del want[exp]
        if not want:
            return
        for exp, pids in want.items():
            last[exp] = have[exp]
            n = max(1, min(cap - have[exp], max(step, claims_mod.MIN_ROUNDS - have[exp])))
            folder = Path(out) / exp
            rounds = load_rounds(folder)
            _, frames, _ = claims_mod.common_rounds(rounds, sorted(pids))
            frames = frames or specs[exp].protocol["frames"]
            log(f"{exp}: undecided on {have[exp]} round(s): {n} more round(s) of {len(pids)} point(s) "
                f"({frames} frames each, the frames of the rounds they join; at most {cap} rounds)")
            try:
                add_rounds(ctx, specs[exp], folder, pids, n, frames, log=log)
            except Exception as exc:  # the sweep's own numbers stand; the verdict stays undecided
                log(f"{exp}: adding rounds failed: {type(exc).__name__}: {exc}")
                stuck.add(exp)
