"""The poster's three claims checked against a run's own numbers (`decalbench paper`).

Each claim is decided by one statistic per experiment kind (decals, lights), computed from the
per-point median frame times (frame/total) and given a bootstrap interval over the run's rounds
(harness/resample.py: rounds resampled, the same rounds for every point of the statistic, frames
resampled inside each round). The verdict is three-valued: supported when the interval lies on
the claim's side of the threshold, not supported when it lies on the other side, undecided when
it holds the threshold or rests on fewer than MIN_ROUNDS rounds. `deciding` names the points a
verdict rests on, so more rounds can be measured for exactly those (harness/paper_rounds.py).
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from harness.resample import BOOTSTRAP, CONFIDENCE, interval, resample

TOTAL = "frame/total"
# A technique that dropped more than this share of the true overlaps did less work than the
# others: its time is not compared in the claims check (the tables show it with the share).
LOST_WORK_TOLERANCE = 1e-6
# With fewer rounds the interval sees the frames of one or two passes only, not how a pass
# differs from the next (on a shared 2-core host that is most of the spread): not enough to decide.
MIN_ROUNDS = 3
SEED = 0
# Claim 3 also asks that ray query scale no worse than brute force: exponents this close are a tie.
SLOPE_MARGIN = 0.05
BASELINES = {"decals": ("deferred-decals", "clustered", "brute-force"),
             "lights": ("light-volumes", "clustered", "brute-force")}
# The acceleration-structure method: its ray-query flavour (the paper's) where the device has ray
# queries, else its ray-tracing-pipeline flavour (e.g. the H100, which has no ray queries).
AS_FLAVOURS = ("ray-query", "ray-tracing-pipeline")
RQ = AS_FLAVOURS[0]
CLAIMS = ("the ray-query method is slower overall than deferred decals",
          "its overhead grows with decal/light size",
          "it scales well to many small decals and lights")
RULES = (
    f"Decal workloads (every count x size, deferred shading) measured by both: the geometric mean of the "
    f"ray-query (layered-wboit; ray-tracing-pipeline where no ray queries) / deferred-decals (ordered) "
    f"frame-time ratio; supported when its {CONFIDENCE:.0%} interval lies above 1, not supported when below 1.",
    f"Per kind (decals vs deferred-decals, lights vs light-volumes; else clustered, brute force): the "
    f"geometric-mean ray-query/baseline time ratio at the largest size over that at the smallest, over the "
    f"counts measured at both; supported when every measured kind's {CONFIDENCE:.0%} interval lies above 1, "
    f"not supported when one lies below 1.",
    f"Per kind, at the smallest size: the exponent of ray-query time vs count between the two largest "
    f"counts; supported when its {CONFIDENCE:.0%} interval lies below 1 and, where brute force ran at those "
    f"counts, the exponent minus brute force's lies below {SLOPE_MARGIN:g}, in every measured kind; not "
    f"supported when one interval lies wholly on the other side.",
)
RESAMPLING = (f"bootstrap ({BOOTSTRAP} replicates, seed {SEED}): rounds resampled, the same rounds for every "
              f"point of a statistic, frames resampled inside each round; per point the median frame time; "
              f"{CONFIDENCE:.0%} percentile interval; a statistic on fewer than {MIN_ROUNDS} rounds is undecided")


# -- samples -----------------------------------------------------------------------------------------------
def frame_rounds(samples) -> dict[str, dict[int, np.ndarray]]:
    """samples.csv rows (point_id, round, frame, pass, ms) -> {point_id: {round: frame/total times}}."""
    if samples is None or not len(samples):
        return {}
    s = samples[samples["pass"] == TOTAL].sort_values(["point_id", "round", "frame"])
    out: dict[str, dict[int, np.ndarray]] = {}
    for (pid, rnd), g in s.groupby(["point_id", "round"], sort=False):
        out.setdefault(str(pid), {})[int(rnd)] = g["ms"].to_numpy(float)
    return out


def common_rounds(rounds: dict, pids) -> tuple[list[int], int, list[str]]:
    """(round numbers every point has, frames per round, notes): only rounds of the most common
    frame count among these points (one protocol per statistic: a mean over 40 frames is not a
    mean over 20), and only rounds every point has (so that the draws pair them)."""
    counts = Counter(len(v) for p in pids for v in rounds.get(p, {}).values())
    if not counts:
        return [], 0, ["no samples"]
    frames = max(counts, key=lambda k: (counts[k], k))
    notes = []
    other = sum(n for k, n in counts.items() if k != frames)
    if other:
        notes.append(f"{other} (point, round)(s) of another frame count than {frames} left out")
    sets = [{r for r, v in rounds.get(p, {}).items() if len(v) == frames} for p in pids]
    common = sorted(set.intersection(*sets)) if sets else []
    unpaired = sum(len(s) - len(common) for s in sets)
    if unpaired:
        notes.append(f"{unpaired} (point, round)(s) not measured for every point of the statistic left out")
    return common, frames, notes


class Boot:
    """Per-workload estimates and bootstrap replicates for one statistic's points."""

    def __init__(self, rounds: dict, groups: dict, seed: int = SEED):
        """groups: {key: [point ids]}; a key with several points (e.g. an extra axis) is their median."""
        pids = sorted({p for g in groups.values() for p in g})
        self.rounds, self.frames, self.notes = common_rounds(rounds, pids)
        self.pids = pids
        self.est, self.rep = {}, {}
        if not self.rounds:
            return
        est, rep = resample([[rounds[p][r] for r in self.rounds] for p in pids], "median", frames=True,
                            n_boot=BOOTSTRAP, seed=seed)
        at = {p: i for i, p in enumerate(pids)}
        for k, g in groups.items():
            rows = [at[p] for p in g]
            self.est[k] = float(np.median(est[rows]))
            self.rep[k] = np.median(rep[rows], axis=0)

    @property
    def n_rounds(self) -> int:
        return len(self.rounds)


def decide(stat: tuple, threshold: float, above: bool, n_rounds: int) -> str:
    """supported / not supported / undecided for a statistic (value, lo, hi) whose claim side of
    `threshold` is above (or below)."""
    _, lo, hi = stat
    if n_rounds < MIN_ROUNDS or not (np.isfinite(lo) and np.isfinite(hi)):
        return "undecided"
    if (lo > threshold) if above else (hi < threshold):
        return "supported"
    if (hi < threshold) if above else (lo > threshold):
        return "not supported"
    return "undecided"


def all_of(verdicts: list[str]) -> str:
    if "not supported" in verdicts:
        return "not supported"
    return "undecided" if "undecided" in verdicts else "supported"


def fmt(stat: tuple, unit: str = "x", digits: int = 2) -> str:
    v, lo, hi = stat
    return f"{v:.{digits}f}{unit} [{lo:.{digits}f}, {hi:.{digits}f}]"


# -- which points -------------------------------------------------------------------------------------------
def _deferred(d):
    if "shading" in d and (d["shading"] == "deferred").any():
        return d[d["shading"] == "deferred"]
    return d


def _rows(df, kind: str, tech: str):
    d = _deferred(df[(df["pass"] == TOTAL) | (df["status"] != "ok")])
    if kind == "decals":
        return d[(d["decal_technique"] == tech) & (d["decals"] > 0)]
    return d[(d["light_technique"] == tech) & (d["lights"] > 0)]


def _keys(kind):
    return ("decal_size", "decals") if kind == "decals" else ("light_radius", "lights")


def series(df, kind: str, tech: str, prefs=("layered-wboit", "ordered")):
    """(mode, {(size, count): [point ids]}, left-out notes) of a technique's usable points (status
    ok, work not lost), in the first mode of `prefs` it has; (None, {}, notes) when it has none."""
    d = _rows(df, kind, tech)
    mode_col = "blend" if kind == "decals" else "falloff"
    modes = list(prefs) if kind == "decals" else list(dict.fromkeys(d[mode_col]))
    for mode in modes:
        g = d[d[mode_col] == mode]
        ok = g[g["status"] == "ok"]
        if "lost_work" in ok:
            lost = ok[ok["lost_work"] > LOST_WORK_TOLERANCE]
            ok = ok[ok["lost_work"] <= LOST_WORK_TOLERANCE]
        else:
            lost = ok.iloc[:0]
        if not len(ok):
            continue
        groups: dict = {}
        size, count = _keys(kind)
        for _, r in ok.iterrows():
            groups.setdefault((float(r[size]), int(r[count])), []).append(str(r["point_id"]))
        notes = []
        why = Counter()
        for _, r in g[g["status"] != "ok"].drop_duplicates("point_id").iterrows():
            s = str(r["status"])
            why["skipped (over the work limit)" if s.startswith("skipped") else
                "unsupported mode" if s.startswith("unsupported") else s.split(":")[0]] += 1
        if len(lost):
            why[f"lost work (> {LOST_WORK_TOLERANCE:g} of the true overlaps)"] += lost["point_id"].nunique()
        notes += [f"{tech}/{mode}: {n} point(s) {w}" for w, n in why.items()]
        return mode, groups, notes
    return None, {}, []


def as_series(df, kind):
    """(flavour, mode, groups, notes) of the first acceleration-structure flavour with points."""
    for name in AS_FLAVOURS:
        mode, groups, notes = series(df, kind, name)
        if groups:
            return name, mode, groups, notes
    return RQ, None, {}, []


def baseline(df, kind):
    for b in BASELINES[kind]:
        mode, groups, notes = series(df, kind, b, prefs=("ordered", "layered-wboit"))
        if groups:
            return b, mode, groups, notes
    return None, None, {}, []


def _gm(values: list):
    return np.exp(np.mean(np.log(np.stack(values)), axis=0))


# -- the claims -------------------------------------------------------------------------------------------------
def check_claims(tables: dict, samples: dict | None = None, registered: dict | None = None,
                 seed: int = SEED) -> list[dict]:
    """tables: {'decals': df, 'lights': df} (results.csv tables, either may be missing); samples:
    {kind: {point_id: {round: frame/total times}}} (frame_rounds of samples.csv).
    One dict per claim: claim, rule, verdict (supported / not supported / undecided / not
    measured), evidence, statistics, left_out, rounds, deciding ({kind: [point ids]})."""
    from harness.plots import prepare
    samples = samples or {}
    tables = {k: prepare(v) for k, v in tables.items() if v is not None and len(v)}
    return [_claim1(tables, samples, seed), _claim2(tables, samples, seed), _claim3(tables, samples, seed)]


def _result(i, verdict, parts, stats, left, deciding, rounds):
    # per kind, so that more rounds go only to the kinds still undecided
    kinds = {k: all_of([s["verdict"] for s in stats if s["kind"] == k] or ["undecided"]) for k in deciding}
    return {"claim": CLAIMS[i], "rule": RULES[i], "verdict": verdict, "evidence": "; ".join(parts),
            "statistics": stats, "left_out": left, "deciding": deciding, "rounds": rounds,
            "kind_verdicts": kinds, "resampling": RESAMPLING}


def _stat(name, kind, st, threshold, above, boot, verdict):
    return {"name": name, "kind": kind, "value": st[0], "lo": st[1], "hi": st[2], "threshold": threshold,
            "claim_side": "above" if above else "below", "rounds": boot.n_rounds, "frames": boot.frames,
            "points": len(boot.pids), "verdict": verdict}


def _rounds_text(b: Boot) -> str:
    few = f" (fewer than {MIN_ROUNDS}: undecided)" if b.n_rounds < MIN_ROUNDS else ""
    return f"{b.n_rounds} round(s) x {b.frames} frames{few}"


def _claim1(tables, samples, seed):
    d = tables.get("decals")
    if d is None:
        return _result(0, "not measured", ["no decal experiment"], [], [], {}, {})
    rqn, mode, rq, n1 = as_series(d, "decals")
    dmode, dd, n2 = series(d, "decals", "deferred-decals", ("ordered",))
    if not rq or not dd:
        miss = [t for t, s in (("/".join(AS_FLAVOURS), rq), ("deferred-decals", dd)) if not s]
        return _result(0, "not measured", [f"no measurements of {', '.join(miss)} (technique missing or could not "
                                           "run)"], [], n1 + n2, {}, {})
    keys = sorted(set(rq) & set(dd))
    left = n1 + n2 + [f"{len(set(rq) ^ set(dd))} workload(s) measured by one side only"] * bool(set(rq) ^ set(dd))
    if not keys:
        return _result(0, "not measured", ["no workload measured with both"], [], left, {}, {})
    groups = {("rq", k): rq[k] for k in keys} | {("dd", k): dd[k] for k in keys}
    b = Boot(samples.get("decals", {}), groups, seed)
    deciding = {"decals": b.pids}
    left += b.notes
    if not b.n_rounds:
        return _result(0, "undecided", ["no samples of these points"], [], left, deciding, {"decals": 0})
    ratios = [b.est[("rq", k)] / b.est[("dd", k)] for k in keys]
    reps = [b.rep[("rq", k)] / b.rep[("dd", k)] for k in keys]
    st = interval(float(np.exp(np.mean(np.log(ratios)))), _gm(reps))
    verdict = decide(st, 1.0, True, b.n_rounds)
    per = [decide(interval(r, x), 1.0, True, b.n_rounds) for r, x in zip(ratios, reps)]
    text = (f"{rqn} ({mode}) / deferred-decals ({dmode}) frame time: geometric mean {fmt(st)} over {len(keys)} "
            f"workloads, {_rounds_text(b)}; per workload slower (interval above 1) at {per.count('supported')}, "
            f"faster at {per.count('not supported')}, undecided at {per.count('undecided')}")
    return _result(0, verdict, [text], [_stat("geometric-mean time ratio", "decals", st, 1.0, True, b, verdict)],
                   left, deciding, {"decals": b.n_rounds})


def _series_by_kind(tables, parts):
    """(kind, table, name, series, notes) of each kind measured with the ray-query technique;
    what is missing for the others is said in `parts`."""
    for kind in ("decals", "lights"):
        t = tables.get(kind)
        if t is None:
            parts.append(f"{kind}: not measured")
            continue
        rqn, _, rq, notes = as_series(t, kind)
        if not rq:
            parts.append(f"{kind}: not measured ({rqn} missing)")
            continue
        yield kind, t, rqn, rq, notes


def _claim2(tables, samples, seed):
    parts, stats, left, deciding, verdicts, rounds = [], [], [], {}, [], {}
    for kind, t, rqn, rq, n1 in _series_by_kind(tables, parts):
        bname, _, base, n2 = baseline(t, kind)
        if not base:
            parts.append(f"{kind}: not measured ({bname} missing)")
            continue
        keys = set(rq) & set(base)
        sizes = sorted({k[0] for k in keys})
        if len(sizes) < 2:
            parts.append(f"{kind}: not measured (one size only)")
            continue
        small, large = sizes[0], sizes[-1]
        counts = sorted({c for s, c in keys if s == small} & {c for s, c in keys if s == large})
        if not counts:
            parts.append(f"{kind}: not measured (no count measured at both sizes)")
            continue
        left += n1 + n2
        mid = sizes[1:-1]
        if mid:
            left.append(f"{kind}: sizes {', '.join(f'{s:.3g}' for s in mid)} (between the smallest and largest)")
        ks = [(s, c) for s in (small, large) for c in counts]
        groups = {("rq", k): rq[k] for k in ks} | {("b", k): base[k] for k in ks}
        b = Boot(samples.get(kind, {}), groups, seed)
        deciding[kind], rounds[kind] = b.pids, b.n_rounds
        left += [f"{kind}: {n}" for n in b.notes]
        if not b.n_rounds:
            verdicts.append("undecided")
            parts.append(f"{kind}: no samples of these points")
            continue

        def at(s):
            e = float(np.exp(np.mean(np.log([b.est[("rq", (s, c))] / b.est[("b", (s, c))] for c in counts]))))
            return e, _gm([b.rep[("rq", (s, c))] / b.rep[("b", (s, c))] for c in counts])
        (es, rs), (el, rl) = at(small), at(large)
        growth = interval(el / es, rl / rs)
        v = decide(growth, 1.0, True, b.n_rounds)
        verdicts.append(v)
        unit = "size" if kind == "decals" else "radius"
        parts.append(f"{kind}: {rqn}/{bname} time ratio {fmt(interval(es, rs))} at {unit} {small:.3g} -> "
                     f"{fmt(interval(el, rl))} at {unit} {large:.3g} (geometric means over {len(counts)} counts); "
                     f"growth {fmt(growth)}, {_rounds_text(b)}")
        stats.append(_stat("growth of the time ratio, largest / smallest size", kind, growth, 1.0, True, b, v))
    verdict = all_of(verdicts) if verdicts else "not measured"
    return _result(1, verdict, parts, stats, left, deciding, rounds)


def _slope(b, tag, lo_key, hi_key):
    (_, c1), (_, c2) = lo_key, hi_key
    e = np.log(b.est[(tag, hi_key)] / b.est[(tag, lo_key)]) / np.log(c2 / c1)
    r = np.log(b.rep[(tag, hi_key)] / b.rep[(tag, lo_key)]) / np.log(c2 / c1)
    return float(e), r


def _claim3(tables, samples, seed):
    parts, stats, left, deciding, verdicts, rounds = [], [], [], {}, [], {}
    for kind, t, rqn, rq, n1 in _series_by_kind(tables, parts):
        small = min(k[0] for k in rq)
        counts = sorted(c for s, c in rq if s == small)
        if len(counts) < 2:
            parts.append(f"{kind}: not measured (one count only)")
            continue
        left += n1
        lo_k, hi_k = (small, counts[-2]), (small, counts[-1])
        groups = {("rq", lo_k): rq[lo_k], ("rq", hi_k): rq[hi_k]}
        _, bf, n2 = series(t, kind, "brute-force", ("ordered", "layered-wboit"))
        bcounts = sorted(c for s, c in bf if s == small and (s, c) in rq)
        if len(bcounts) >= 2:
            blo, bhi = (small, bcounts[-2]), (small, bcounts[-1])
            groups |= {("bf", blo): bf[blo], ("bf", bhi): bf[bhi]}
            left += n2
        b = Boot(samples.get(kind, {}), groups, seed)
        deciding[kind], rounds[kind] = b.pids, b.n_rounds
        left += [f"{kind}: {n}" for n in b.notes]
        unit = "size" if kind == "decals" else "radius"
        if not b.n_rounds:
            verdicts.append("undecided")
            parts.append(f"{kind}: no samples of these points")
            continue
        e, r = _slope(b, "rq", lo_k, hi_k)
        st = interval(e, r)
        v = decide(st, 1.0, False, b.n_rounds)
        stats.append(_stat("exponent of time vs count", kind, st, 1.0, False, b, v))
        txt = (f"{kind}: {rqn} time ~ count^{fmt(st, '')} over {lo_k[1]}->{hi_k[1]} at {unit} {small:.3g}, "
               f"{_rounds_text(b)}")
        vs = [v]
        if len(bcounts) >= 2:
            be, br = _slope(b, "bf", blo, bhi)
            diff = interval(e - be, r - br)
            vb = decide(diff, SLOPE_MARGIN, False, b.n_rounds)
            vs.append(vb)
            stats.append(_stat("exponent minus brute force's", kind, diff, SLOPE_MARGIN, False, b, vb))
            txt += (f"; brute-force ^{fmt(interval(be, br), '')} over {blo[1]}->{bhi[1]}, difference "
                    f"{fmt(diff, '')}")
        else:
            txt += "; brute force not measured at two of these counts"
        verdicts.append(all_of(vs))
        parts.append(txt)
    verdict = all_of(verdicts) if verdicts else "not measured"
    return _result(2, verdict, parts, stats, left, deciding, rounds)
