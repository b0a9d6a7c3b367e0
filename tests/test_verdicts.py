"""The claims check's verdicts as statistics: the shared bootstrap (harness/resample.py), the three
claims' intervals and three-valued verdicts (harness/claims.py), the sequential rounds that
decide them (harness/paper_rounds.py) and the report that states protocol, rules and intervals.
No GPU: tables and samples are synthetic, with known effects."""
import json

import numpy as np
import pandas as pd
import pytest

from harness import claims, paper, paper_rounds, provenance
from harness.resample import interval, resample

from synthetic_paper import COUNTS, PASS_SHARES, SIZES, workloads


def synthetic(kind="decals", rq_factor=2.0, size_growth=1.5, rq_slope=0.5, rounds=4, frames=3, noise=0.03,
              round_load=0.0, seed=1):
    """(results table, {point_id: {round: frame times}}) of the synthetic paper sweep
    (tests/synthetic_paper.py) at 160x90: every frame gets relative noise `noise`, every round a
    load factor common to all points of up to `round_load`."""
    rng = np.random.default_rng(seed)
    load = 1 + round_load * rng.random(rounds)
    rows, samples = [], {}
    for si, n, t, base, total in workloads(kind, rq_factor, size_growth, rq_slope, resolution=(160, 90)):
        if total is None:
            rows.append(base)
            continue
        pid = base["point_id"]
        x = total * load[:, None] * (1 + noise * rng.standard_normal((rounds, frames)))
        samples[pid] = {r + 1: x[r] for r in range(rounds)}
        med = float(np.median(x))
        for ps, frac in PASS_SHARES:
            m = med * frac
            rows.append({**base, "status": "ok", "pass": ps, "median": m, "p5": 0.9 * m,
                         "p95": (1.2 if n == 10 else 1.05) * m, "mean": m, "count": rounds * frames,
                         "rounds": rounds, "rmse": 0.001, "rmse_vs_exact": 0.002, "psnr_vs_exact": 40.0})
    return pd.DataFrame(rows), samples


def both(**kw):
    d, ds = synthetic("decals", **kw)
    lt, ls = synthetic("lights", **kw)
    return {"decals": d, "lights": lt}, {"decals": ds, "lights": ls}


def verdicts(tables, samples):
    return [c["verdict"] for c in claims.check_claims(tables, samples)]


# -- the shared bootstrap ------------------------------------------------------------------------------------
def test_known_ratio_lies_in_its_interval():
    rng = np.random.default_rng(7)
    base = 2.0 * (1 + 0.05 * rng.standard_normal((6, 4)))
    cand = 1.3 * 2.0 * (1 + 0.05 * rng.standard_normal((6, 4)))
    est, rep = resample([base, cand], "median", frames=True, seed=3)
    v, lo, hi = interval(est[1] / est[0], rep[1] / rep[0])
    assert lo < 1.3 < hi and lo > 1.0 and hi - lo < 0.2, (v, lo, hi)
    again = resample([base, cand], "median", frames=True, seed=3)
    assert np.array_equal(again[1], rep)  # seeded: the same interval every time


def test_the_same_rounds_are_drawn_for_both_sides():
    # Every round's load multiplies both sides alike (they were measured in the same pass): a
    # ratio resampled with the same rounds for both sides does not see it; drawn apart, it would.
    rng = np.random.default_rng(2)
    load = rng.uniform(1.0, 3.0, 8)[:, None]
    base = load * (1 + 0.01 * rng.standard_normal((8, 3)))
    cand = 1.5 * load * (1 + 0.01 * rng.standard_normal((8, 3)))
    est, rep = resample([base, cand], "median", frames=True, seed=0)
    _, lo, hi = interval(est[1] / est[0], rep[1] / rep[0])
    assert 1.45 < lo < 1.5 < hi < 1.55, (lo, hi)
    _, apart = resample([cand], "median", frames=True, seed=1)
    _, lo2, hi2 = interval(est[1] / est[0], apart[0] / rep[0])
    assert hi2 - lo2 > 10 * (hi - lo)


def test_resample_refuses_mixed_protocols():
    with pytest.raises(ValueError, match="same number of frames"):
        resample([[[1.0, 1.0], [1.0, 1.0, 1.0]]], frames=True)
    with pytest.raises(ValueError, match="same number of rounds"):
        resample([[[1.0]], [[1.0], [1.0]]])


def test_a_statistic_uses_one_frame_count_and_paired_rounds():
    rounds = {"a": {1: np.ones(20), 2: np.ones(20), 3: np.ones(40)}, "b": {1: np.ones(20), 2: np.ones(20)},
              "c": {1: np.ones(20), 2: np.ones(20), 4: np.ones(20)}}
    common, frames, notes = claims.common_rounds(rounds, ["a", "b", "c"])
    assert (common, frames) == ([1, 2], 20)
    assert any("another frame count" in n for n in notes) and any("not measured for every point" in n for n in notes)


# -- the claims -------------------------------------------------------------------------------------------------
def test_claims_supported_with_intervals_when_the_numbers_show_them():
    c = claims.check_claims(*both())
    assert [x["verdict"] for x in c] == ["supported"] * 3, [x["evidence"] for x in c]
    st = c[0]["statistics"][0]
    assert st["lo"] > 1 and st["lo"] <= st["value"] <= st["hi"] and st["rounds"] == 4 and st["frames"] == 3
    assert "[" in c[0]["evidence"] and c[0]["rule"] == claims.RULES[0]
    assert set(c[0]["deciding"]["decals"]) == {f"{t}-{m}-{s}-{n}" for t, m in (("ray-query", "layered-wboit"),
                                                                               ("deferred-decals", "ordered"))
                                               for s in SIZES for n in COUNTS}


def test_claims_not_supported_when_the_numbers_say_otherwise():
    assert verdicts(*both(rq_factor=0.3, size_growth=0.7))[:2] == ["not supported"] * 2
    assert verdicts(*both(rq_slope=1.3))[2] == "not supported"


def test_an_effect_smaller_than_the_noise_is_undecided():
    # ray query 2 % slower than deferred decals, frames and rounds 30 % apart
    t, s = both(rq_factor=1.02, size_growth=1.0, rq_slope=0.0, noise=0.3, round_load=0.6, rounds=5)
    c = claims.check_claims(t, s)
    assert c[0]["verdict"] == "undecided" and c[1]["verdict"] == "undecided", [x["evidence"] for x in c]
    st = c[0]["statistics"][0]
    assert st["lo"] < 1 < st["hi"]


def test_too_few_rounds_decide_nothing():
    c = claims.check_claims(*both(rounds=2))
    assert [x["verdict"] for x in c] == ["undecided"] * 3
    assert "fewer than 3" in c[0]["evidence"]
    assert c[0]["statistics"][0]["lo"] > 1  # the interval alone would have decided


def test_claims_not_measured_and_left_out_points():
    t, s = both()
    d = t["decals"]
    c = claims.check_claims({"decals": d[d["decal_technique"] != "ray-query"]}, s)
    assert [x["verdict"] for x in c] == ["not measured"] * 3
    c = claims.check_claims({"decals": d[d["decal_technique"] != "deferred-decals"]}, s)
    assert c[0]["verdict"] == "not measured" and "deferred-decals" in c[0]["evidence"]
    assert c[1]["verdict"] == "supported"  # falls back to brute force as the baseline
    lost = d.copy()
    lost["decal_overlaps"] = 1000
    hit = (lost["decal_technique"] == "ray-query") & (lost["decals"] == 10000) & (lost["decal_size"] == 4.0)
    lost.loc[hit, "decal_overlaps"] = 990  # 1 % fewer true overlaps than the others on that workload
    lost.loc[(lost["decal_technique"] == "deferred-decals") & (lost["decals"] == 10), "status"] = "skipped: work"
    c = claims.check_claims({"decals": lost}, s)
    left = " ".join(c[0]["left_out"])
    assert "ray-query/layered-wboit: 1 point(s) lost work" in left
    assert "deferred-decals/ordered: 3 point(s) skipped" in left
    assert "workload(s) measured by one side only" in left
    assert not any("10000" in p and "4.0" in p and "ray-query" in p for p in c[0]["deciding"]["decals"])


# -- sequential rounds ------------------------------------------------------------------------------------------
class _Spec:
    protocol = {"rounds": 1, "frames": 3}


def test_undecided_claims_get_rounds_of_their_points_until_decided(monkeypatch):
    t, s = both(rounds=1, noise=0.02)
    calls = []
    rng = np.random.default_rng(5)

    def add_rounds(ctx, spec, folder, pids, n, frames, log=print):
        calls.append((folder.name, len(pids), n, frames))
        for exp_samples in (s[folder.name],):
            for p in pids:
                last = max(exp_samples[p])
                ref = exp_samples[p][1]
                for r in range(last + 1, last + 1 + n):
                    exp_samples[p][r] = np.median(ref) * (1 + 0.02 * rng.standard_normal(frames))

    monkeypatch.setattr(paper_rounds, "add_rounds", add_rounds)
    monkeypatch.setattr(paper_rounds, "load_rounds", lambda folder: s[folder.name])
    evaluate = lambda: [(claims.check_claims(t, s), {"decals": "decals", "lights": "lights"})]  # noqa: E731
    assert [c["verdict"] for c in evaluate()[0][0]] == ["undecided"] * 3
    paper_rounds.settle(None, {"decals": _Spec(), "lights": _Spec()}, paper_rounds.Path("/nonexistent"), evaluate,
                        cap=8, log=lambda *a: None)
    assert [c["verdict"] for c in evaluate()[0][0]] == ["supported"] * 3
    # straight to the fewest rounds that can decide, with the frames of the rounds they join
    assert calls and all(c[2] == claims.MIN_ROUNDS - 1 and c[3] == 3 for c in calls), calls
    assert {c[0] for c in calls} == {"decals", "lights"}
    n_decals = len({p for c in claims.check_claims(t, s) for p in c["deciding"].get("decals", [])})
    assert max(c[1] for c in calls if c[0] == "decals") == n_decals


def test_sequential_rounds_stop_at_the_cap(monkeypatch):
    t, s = both(rq_factor=1.0, size_growth=1.0, rq_slope=0.0, rounds=1, noise=0.3)
    seen = []

    def add_rounds(ctx, spec, folder, pids, n, frames, log=print):
        seen.append(n)
        for p in pids:
            last = max(s[folder.name][p])
            for r in range(last + 1, last + 1 + n):
                s[folder.name][p][r] = s[folder.name][p][1][::-1] * (1 + 0.3 * (r % 2))

    monkeypatch.setattr(paper_rounds, "add_rounds", add_rounds)
    monkeypatch.setattr(paper_rounds, "load_rounds", lambda folder: s[folder.name])
    evaluate = lambda: [(claims.check_claims({"decals": t["decals"]}, s), {"decals": "decals"})]  # noqa: E731
    paper_rounds.settle(None, {"decals": _Spec()}, paper_rounds.Path("/x"), evaluate, cap=5, log=lambda *a: None)
    c = evaluate()[0][0]
    assert c[0]["verdict"] == "undecided" and c[0]["rounds"]["decals"] == 5
    assert sum(seen) == 4


# -- the report ------------------------------------------------------------------------------------------------
def test_report_states_protocol_rules_intervals_and_spread(tmp_path):
    t, s = both()
    info = {"spec": {"protocol": {"frames": 3, "rounds": 4, "warmup": 1, "warmup_tol": 0.0}},
            "runs": [{"commit": "abc123"}], "commit": "abc123"}
    record = {"runs": [{"date": "d", "commit": "abc123", "dirty": True, "changed": ["techniques/new.py"]}],
              "max_rounds": 8}
    path = paper.write_report(tmp_path, t, {"device": "synthetic", "driver": "test", "resolutions": ["160x90"]},
                              ["lights/clustered"], {}, True, {}, s, {"decals": info, "lights": info}, record)
    text = path.read_text()
    head = text.split("## (a)")[0]
    assert "3 frames per round, 4 round(s)" in head and "resolution 160x90" in head and "placement seed 0" in head
    assert "fixed warm-up of 1 frame(s)" in head and "convergence not checked" in head
    assert "abc123" in head and "DIRTY" in head and "techniques/new.py" in head
    assert "seed 0" in head and "rounds resampled" in head and "up to 8 per point" in head
    assert text.count("**supported**") == 3
    for i, rule in enumerate(claims.RULES, 1):
        assert f"- Rule {i}: {rule}" in text
    claims_part = text.split("## Claims check")[1]
    assert claims_part.count(" [") >= 6  # every ratio and exponent with its interval
    assert "| 0.25 | 10 | " in text and " †" in text.split("| 0.25 | 10 | ")[1].split("\n")[0]
    assert " †" not in text.split("| 0.25 | 100 | ")[1].split("\n")[0]
    assert "deferred-decals/layered-wboit: unsupported" in text and "lights/clustered" in text
    doc = json.loads((tmp_path / "claims.json").read_text())
    e = doc["protocol"]["experiments"]["decals"]
    assert (e["frames_per_round"], e["rounds"], e["rounds_per_point"], e["resolution"]) == (3, 4, [4, 4], ["160x90"])
    assert doc["protocol"]["bootstrap_seed"] == claims.SEED and doc["protocol"]["measured_by"][0]["dirty"]
    assert [c["verdict"] for c in doc["claims"]] == ["supported"] * 3
    assert all("lo" in st and "hi" in st for c in doc["claims"] for st in c["statistics"])


def test_tree_state_counts_untracked_code_files():
    st = provenance.tree_state()
    assert st["commit"] != "unknown" and isinstance(st["dirty"], bool)
    probe = provenance.ROOT / "harness" / "_untracked_probe_for_tree_state.py"
    probe.write_text("")
    try:
        after = provenance.tree_state()
        assert after["dirty"] and "harness/_untracked_probe_for_tree_state.py" in after["changed"]
    finally:
        probe.unlink()


def test_tree_state_leaves_out_what_runs_write():
    """A run into a committed results folder rewrites tracked files there: its rows are still
    measured by a clean tree."""
    before = provenance.tree_state()
    table = provenance.ROOT / "results" / "paper" / "lavapipe" / "table.md"
    text = table.read_bytes()
    table.write_bytes(text + b"\n")
    try:
        after = provenance.tree_state()
        assert after["dirty"] == before["dirty"] and "results/paper/lavapipe/table.md" not in after["changed"]
    finally:
        table.write_bytes(text)
