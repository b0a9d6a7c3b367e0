"""Devices or commits that measured one spec, side by side: per point the ratio of median frame
times (frame/total) with a bootstrap interval, and the claims whose verdict differs.

The two sides were measured in different runs, so their rounds are not paired as the claims'
rounds are: each side is resampled on its own (harness.resample, the claims' bootstrap: rounds
drawn, frames drawn inside each round) and the ratio is taken replicate by replicate."""
from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass

import numpy as np
import pandas as pd

from harness.resample import interval, resample

TOTAL = "frame/total"


@dataclass
class Side:
    run: object          # collect.Run
    exp: object          # collect.Experiment

    @property
    def label(self) -> str:
        r = self.exp.run
        return f"{r.get('device', '?')} @ {str(r.get('commit', '?'))[:10]}"


def _rounds(folder) -> dict[str, list[np.ndarray]]:
    """{point_id: [frame/total times of each round]}, only rounds of the point's usual frame count
    (the bootstrap draws frames inside a round, so they must be alike)."""
    path = folder / "samples.csv"
    if not path.exists():
        return {}
    s = pd.read_csv(path, usecols=["point_id", "round", "frame", "pass", "ms"])
    s = s[s["pass"] == TOTAL].sort_values(["point_id", "round", "frame"])
    out = {}
    for pid, g in s.groupby("point_id", sort=False):
        per = [r["ms"].to_numpy(float) for _, r in g.groupby("round")]
        frames = Counter(len(x) for x in per).most_common(1)[0][0]
        out[str(pid)] = [x for x in per if len(x) == frames]
    return out


def _labels(folder, spec: dict) -> dict[str, str]:
    """{point_id: its axis values}, from results.csv (one row a pass)."""
    path = folder / "results.csv"
    axes = list(spec.get("axes", {})) if isinstance(spec, dict) else []
    if not path.exists() or not axes:
        return {}
    df = pd.read_csv(path, usecols=lambda c: c in {"point_id", "pass", *axes}).drop_duplicates("point_id")
    axes = [a for a in axes if a in df.columns]
    return {str(r["point_id"]): ", ".join(f"{a} {r[a]}" for a in axes) for _, r in df.iterrows()}


def ratio_rows(a: Side, b: Side) -> list[dict]:
    """Per point both measured: medians, b/a ratio and its interval, and which side is faster."""
    ra, rb = _rounds(a.exp.folder), _rounds(b.exp.folder)
    labels = _labels(a.exp.folder, a.exp.run.get("spec", {}))
    rows = []
    for i, pid in enumerate(sorted(set(ra) & set(rb), key=lambda p: labels.get(p, p))):
        ea, boot_a = resample([ra[pid]], seed=i)
        eb, boot_b = resample([rb[pid]], seed=i)
        value, lo, hi = interval(eb[0] / ea[0], boot_b[0] / boot_a[0])
        few = min(len(ra[pid]), len(rb[pid])) < 3  # the claims' rule: fewer rounds decide nothing
        if few or not (lo > 1 or hi < 1):
            verdict = "undecided"
        else:
            verdict = "slower" if lo > 1 else "faster"
        rows.append({"point": labels.get(pid, pid), "a": float(ea[0]), "b": float(eb[0]), "ratio": value,
                     "lo": lo, "hi": hi, "verdict": verdict, "rounds": f"{len(ra[pid])} / {len(rb[pid])}"})
    return rows


def verdict_changes(a: Side, b: Side) -> list[dict]:
    """The claims both runs checked, with each verdict and whether it changed; a claim is one per
    list of claims (the paper checks the same three on the built-in scene and on the real level)."""
    def verdicts(run):
        return {(title, c["claim"]): c["verdict"] for title, cs in run.claims for c in cs if "claim" in c}
    va, vb = verdicts(a.run), verdicts(b.run)
    return [{"set": k[0], "claim": k[1], "a": va[k], "b": vb[k], "changed": va[k] != vb[k]} for k in va if k in vb]


def comparisons(runs) -> list[dict]:
    """Every group of experiments of one spec measured on more than one (device, commit): the first
    side against each other."""
    groups = defaultdict(list)
    for r in runs:
        for e in r.experiments:
            groups[e.spec_id].append(Side(r, e))
    out = []
    for spec_id, sides in groups.items():
        distinct = list({(s.exp.run.get("device"), s.exp.run.get("commit")): s for s in sides}.values())
        for b in distinct[1:]:
            a = distinct[0]
            out.append({"spec": a.exp.run.get("spec", {}).get("name", spec_id), "spec_id": spec_id,
                        "experiment": a.exp.name, "a": a, "b": b, "rows": ratio_rows(a, b),
                        "verdicts": verdict_changes(a, b)})
    return out
