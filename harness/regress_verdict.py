"""The verdicts of the regression gate (harness/regress.py): its tolerances, the time statistic
(the ratio of the fastest frames with a bootstrap interval over rounds), and the comparison of
the two sides' counters, errors and times, metric by metric, with the table it prints."""
from __future__ import annotations

import numpy as np

from harness.resample import BOOTSTRAP, CONFIDENCE, interval, resample

# A point fails when the lower end of its ratio's confidence interval exceeds this
# (docs/regress.md: unchanged points' ratios stay within about x0.9-x1.1, a x1.3 slowdown is caught
# under two CPU hogs on two cores).
TIME_TOLERANCE = 1.10
# ... and the slowdown at the interval's low end is more than this (ms): jitter on sub-millisecond frames.
TIME_SLACK_MS = 0.05
# An interval that still holds the tolerance has decided nothing (a noisy machine widens it): such
# points get more rounds, the matrix's rounds at a time, until it no longer does or they have this
# many times the matrix's rounds.
MAX_ROUNDS_FACTOR = 8
# Image error may grow by this much (absolute, on tone-mapped values) plus ERROR_REL x baseline.
ERROR_EPS = 1e-6
ERROR_REL = 1e-3
# Where the order of atomics can vary (not single-threaded lavapipe) and a technique dropped
# list entries, which entries survive varies: these may move by ORDER_TOL (errors: x3).
ORDER_DEPENDENT = ("decal_overlaps", "decal_false_positives", "light_overlaps", "light_false_positives",
                   "bad_pixels", "rmse", "max_abs", "rmse_vs_exact")
ORDER_TOL = 0.02
ORDER_BAD_PIXELS = 0.005  # of the image's pixels (measured with 2 lavapipe threads: up to 44 of 14,400)
ORDER_ERROR_FACTOR = 3.0


# -- statistics -------------------------------------------------------------------------------------------
def time_ratio(base_rounds: list[list[float]], cand_rounds: list[list[float]], seed: int = 0) -> dict:
    """Candidate / baseline of the fastest frame over all rounds, with a bootstrap interval
    (the rounds resampled, the same rounds for both sides: harness/resample.py). Other load only
    ever adds time to a frame, so the minimum is the estimate it disturbs least (Chen & Revels,
    "Robust benchmarking in noisy environments", 2016); docs/regress.md has the measured
    comparison with medians."""
    (b, c), boot = resample([base_rounds, cand_rounds], "min", frames=False, n_boot=BOOTSTRAP, seed=seed)
    ratio, lo, hi = interval(c / max(b, 1e-9), boot[1] / np.maximum(boot[0], 1e-9), CONFIDENCE)
    return {"ratio": ratio, "lo": lo, "hi": hi, "base_ms": float(b), "cand_ms": float(c)}


def undecided(pr: dict, tol: float) -> bool:
    """The interval holds the tolerance, and its high end is a slowdown larger than the slack."""
    return pr["lo"] <= tol < pr["hi"] and pr["base_ms"] * (pr["hi"] - 1.0) > TIME_SLACK_MS


def _overflowed(counters: dict) -> bool:
    return any(k.endswith("_dropped") and v > 0 for k, v in counters.items())


def compare(run: dict, tol: float = TIME_TOLERANCE, deterministic: bool = True) -> list[dict]:
    """One row per metric: metric, kind, baseline, now, change, verdict, fail."""
    base, cand = run["baseline"]["setup"]["points"], run["candidate"]["setup"]["points"]
    rows = []

    def row(metric, kind, b, n, change="", verdict="ok", fail=False):
        rows.append({"metric": metric, "kind": kind, "baseline": b, "now": n, "change": change,
                     "verdict": verdict, "fail": fail})

    for key in list(base) + [k for k in cand if k not in base]:
        if key not in cand:
            row(f"{key} :: *", "point", None, None, verdict="MISSING (not measured in the candidate)", fail=True)
            continue
        if key not in base:
            row(f"{key} :: *", "point", None, None, verdict="new (not in the baseline)")
            continue
        bp, cp = base[key], cand[key]
        loose = not deterministic and _overflowed(bp["counters"])
        pr = time_ratio(run["baseline"]["rounds"][key], run["candidate"]["rounds"][key])
        verdict, fail = "ok", False
        # The slack in the interval's own terms: the smallest slowdown it admits, in ms of the
        # baseline's fastest frame.
        if pr["lo"] > tol and pr["base_ms"] * (pr["lo"] - 1.0) > TIME_SLACK_MS:
            verdict, fail = f"SLOWER (interval above x{tol:g})", True
        elif pr["hi"] < 1 / tol:
            verdict = f"faster (interval below x{1 / tol:.3g})"
        elif undecided(pr, tol):
            verdict = f"ok (undecided after {len(run['candidate']['rounds'][key])} rounds)"
        if key in run.get("confirmed", ()):
            verdict += " [confirmed]" if fail else " [not confirmed on re-measure]"
        row(f"{key} :: time", "time", pr["base_ms"], pr["cand_ms"],
            f"x{pr['ratio']:.3f} [{pr['lo']:.3f}, {pr['hi']:.3f}]", verdict, fail)
        for k in list(bp["counters"]) + [k for k in cp["counters"] if k not in bp["counters"]]:
            bv, nv = bp["counters"].get(k), cp["counters"].get(k)
            if bv is None or nv is None:
                row(f"{key} :: {k}", "counter", bv, nv, verdict="new" if bv is None else "MISSING", fail=nv is None)
            elif nv != bv:
                pct = f" ({(nv - bv) / bv * 100:+.1f}%)" if bv else ""
                slack = ORDER_TOL * max(abs(bv), 1)
                if k == "bad_pixels":  # a handful of pixels either way, whatever the count was
                    w, h = (int(v) for v in bp["point"]["resolution"].split("x"))
                    slack = max(slack, ORDER_BAD_PIXELS * w * h)
                if loose and k in ORDER_DEPENDENT and abs(nv - bv) <= slack:
                    row(f"{key} :: {k}", "counter", bv, nv, f"{nv - bv:+d}{pct}",
                        f"ok (overflow: order-dependent, within {ORDER_TOL:.0%})")
                else:
                    row(f"{key} :: {k}", "counter", bv, nv, f"{nv - bv:+d}{pct}",
                        "CHANGED (counters must match exactly)", True)
            else:
                row(f"{key} :: {k}", "counter", bv, nv)
        for k in bp["errors"]:
            bv, nv = bp["errors"][k], cp["errors"].get(k)
            if nv is None:
                row(f"{key} :: {k}", "error", bv, None, verdict="MISSING", fail=True)
                continue
            d = nv - bv
            limit = ERROR_EPS + ERROR_REL * abs(bv)
            if d > limit and not (loose and nv <= ORDER_ERROR_FACTOR * bv + ERROR_EPS):
                row(f"{key} :: {k}", "error", bv, nv, f"{d:+.3g}", "WORSE (image error grew)", True)
            else:
                row(f"{key} :: {k}", "error", bv, nv, f"{d:+.3g}" if d else "", "better" if d < -limit else "ok")
    return rows


def self_check(setup: dict) -> list[dict]:
    """Without a baseline: every technique's true overlaps equal brute force's on its workload."""
    rows = []
    pts = setup["points"]
    for key, p in pts.items():
        q = p["point"]
        for kind, tech_key in (("decal", "decal_technique"), ("light", "light_technique")):
            if not q[f"{kind}s"] or q[tech_key] in ("brute-force", "none"):
                continue
            ref = [r for r in pts.values() if r["point"][tech_key] == "brute-force"
                   and all(r["point"][k] == q[k] for k in ("resolution", f"{kind}s", "decal_size", "rotation_deg",
                                                            "light_intensity", "blend", "falloff"))]
            if not ref:
                continue
            bv, nv = ref[0]["counters"][f"{kind}_overlaps"], p["counters"][f"{kind}_overlaps"]
            bad = nv != bv and not _overflowed(p["counters"])
            rows.append({"metric": f"{key} :: {kind}_overlaps vs brute force", "kind": "check", "baseline": bv,
                         "now": nv, "change": f"{nv - bv:+d}" if nv != bv else "",
                         "verdict": "CHANGED (true overlaps differ from brute force)" if bad else "ok", "fail": bad})
    return rows


def _fmt(v, kind) -> str:
    if v is None:
        return "-"
    if kind in ("counter", "check"):
        return f"{int(v):d}"
    if kind == "time":
        return f"{v:.4g} ms"
    return f"{v:.4g}"


def format_table(rows: list[dict], verbose: bool = False) -> str:
    """Time and error rows always; counter rows only when not ok (every row with verbose)."""
    shown = [r for r in rows if verbose or r["kind"] != "counter" or r["verdict"] != "ok"]
    hidden = len(rows) - len(shown)
    head = ("metric", "baseline", "now", "change", "verdict")
    cells = [head] + [(r["metric"], _fmt(r["baseline"], r["kind"]), _fmt(r["now"], r["kind"]), r["change"],
                       r["verdict"]) for r in shown]
    w = [max(len(c[i]) for c in cells) for i in range(5)]
    lines = ["  ".join(c[i].ljust(w[i]) if i in (0, 4) else c[i].rjust(w[i]) for i in range(5)).rstrip()
             for c in cells]
    lines.insert(1, "  ".join("-" * x for x in w))
    if hidden:
        lines.append(f"({hidden} counter rows identical; --verbose shows them)")
    return "\n".join(lines)
