"""Sweeps, tidy results, resumability and plots from a stored table (the claims check: test_verdicts.py)."""

import numpy as np
import pandas as pd
import pytest

from harness import plots, point_stats, sweep

from synthetic_paper import PASS_SHARES, workloads

TINY = {
    "name": "tiny",
    "protocol": {"warmup": 1, "frames": 2, "rounds": 2, "error": True},
    "fixed": {"resolution": "64x36", "lights": 0, "light_technique": "none"},
    "axes": {"decals": [3, 12], "decal_technique": ["brute-force", "none"]},
}


# -- spec parsing ------------------------------------------------------------------------------------------
BAD = [
    ("[axes]\nfoo = [1]\n", ["t.toml", "foo"]),
    ("[axes]\ndecals = []\n", ["t.toml", "decals", "at least one"]),
    ("[axes]\ndecals = ['ten']\n", ["t.toml", "decals", "'ten'", "integer"]),
    ("[axes]\ndecals = 5\n", ["t.toml", "decals", "list"]),
    ("[fixed]\ndecals = [5]\n", ["t.toml", "decals", "one value"]),
    ("[fixed]\nresolution = '64by36'\n", ["t.toml", "resolution", "64by36", "WIDTHxHEIGHT"]),
    ("[fixed]\nblend = 'mix'\n", ["t.toml", "blend", "mix", "ordered"]),
    ("[fixed]\nfalloff = 'cubic'\n", ["t.toml", "falloff", "cubic", "windowed"]),
    ("[axes]\ndecal_technique = ['brute-force', 'nope']\n", ["t.toml", "decal_technique", "nope", "registered"]),
    ("[fixed]\ndecal_size = -1.0\n", ["t.toml", "decal_size", "-1.0", "> 0"]),
    ("[fixed]\nlayers = 9\n", ["t.toml", "layers", "9"]),
    ("[fixed]\ndecals = true\n", ["t.toml", "decals", "True", "integer"]),
    ("[protocol]\nframes = 0\n", ["t.toml", "frames", "0", ">= 1"]),
    ("[protocol]\nerror = 'yes'\n", ["t.toml", "error", "'yes'", "true or false"]),
    ("[protocol]\nspeed = 1\n", ["t.toml", "speed", "unknown"]),
    ("[fixed]\ndecals = 1\n[axes]\ndecals = [1, 2]\n", ["t.toml", "decals", "both"]),
    ("[sweep]\nx = 1\n", ["t.toml", "sweep", "top-level"]),
    ("[decal_params.brute-force]\nk = 3\n", ["t.toml", "brute-force", "k"]),
    ("[axes\n", ["t.toml", "TOML"]),
]


@pytest.mark.parametrize("text,words", BAD, ids=[b[0].strip().replace("\n", " ")[:40] for b in BAD])
def test_bad_specs_give_clear_one_line_errors(tmp_path, text, words):
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(sweep.SweepError) as exc:
        sweep.load_spec(p)
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def test_missing_spec_file_names_shipped_specs(tmp_path):
    with pytest.raises(sweep.SweepError, match="paper-quick"):
        sweep.load_spec(tmp_path / "nothing.toml")


def test_points_are_the_cartesian_product_with_stable_ids(tmp_path):
    s = sweep.parse_spec({"axes": {"decals": [1, 2, 3], "blend": ["ordered", "layered-wboit"]},
                          "fixed": {"decal_size": 1}})
    pts = s.points()
    assert len(pts) == 6 and len({p["point_id"] for p in pts}) == 6
    assert all(p["decal_size"] == 1.0 and isinstance(p["decal_size"], float) for p in pts)
    again = sweep.parse_spec({"axes": {"blend": ["layered-wboit", "ordered"], "decals": [3, 2, 1]},
                              "fixed": {"decal_size": 1.0}, "protocol": {"rounds": 7}}).points()
    assert {p["point_id"] for p in pts} == {p["point_id"] for p in again}  # order/protocol-independent
    for name in ("paper", "paper-quick", "decal-count"):
        assert sweep.resolve_spec_path(name).exists()
    assert sweep.parse_spec({"axes": {"rotation_deg": ["none", 30]}}).points()[0]["rotation_deg"] is None


# -- running on the device -------------------------------------------------------------------------------
def _check_tidy(df, n_points, rounds, frames):
    expected = {"point_id", "scene", "resolution", "decals", "decal_size", "decal_technique", "light_technique",
                "blend", "falloff", "tau", "seed", "pass", "median", "p5", "p95", "mean", "count", "status",
                "rmse", "max_abs", "psnr", "rmse_vs_exact", "device", "driver", "commit"}
    assert expected <= set(df.columns), expected - set(df.columns)
    assert not [c for c in df.columns if point_stats.is_stat(c)]  # the stats are in stats.csv
    ok = df[df["status"] == "ok"]
    assert ok["point_id"].nunique() == n_points
    assert not df.duplicated(["point_id", "pass"]).any()
    for c in ("median", "p5", "p95", "mean"):
        assert np.isfinite(ok[c]).all() and (ok[c] >= 0).all()
    assert (ok["p5"] <= ok["median"] + 1e-9).all() and (ok["median"] <= ok["p95"] + 1e-9).all()
    assert (ok["count"] == rounds * frames).all()
    assert {"frame/gbuffer", "frame/shading", "frame/total"} <= set(ok["pass"])


def test_sweep_writes_tidy_results(ctx, tmp_path):
    spec = sweep.parse_spec(TINY)
    path = sweep.run_sweep(spec, tmp_path, ctx=ctx, progress=False, make_plots=True, log=lambda *a: None)
    _check_tidy(pd.read_csv(path), 4, 2, 2)
    df = point_stats.attach(pd.read_csv(path, dtype={"point_id": str}), tmp_path)
    bf = df[(df["decal_technique"] == "brute-force") & (df["pass"] == "frame/total")]
    assert (bf["rmse"] == 0).all() and (bf["rmse_vs_exact"] == 0).all()
    # counters match between the two techniques' view of the scene: none tests no decal
    none = df[(df["decal_technique"] == "none") & (df["pass"] == "frame/total")]
    assert (none["decal_candidates"] == 0).all() and (bf["decal_candidates"] > 0).all()
    s = pd.read_csv(tmp_path / "samples.csv")
    assert list(s.columns) == ["point_id", "round", "frame", "pass", "ms"]
    assert len(s.groupby(["point_id", "round"])) == 4 * 2
    run = __import__("json").loads((tmp_path / "run.json").read_text())
    assert run["device"] == ctx.info.name and run["resolutions"] == ["64x36"] and run["spec"]["name"] == "tiny"
    assert (tmp_path / "time-vs-decals.png").exists()


def test_unsupported_points_become_status_rows(ctx, tmp_path):
    import techniques
    d = {"protocol": {"frames": 1, "rounds": 1, "error": False},
         "fixed": {"resolution": "32x18", "decals": 2, "lights": 0, "light_technique": "none"},
         "axes": {"blend": ["ordered", "layered-wboit"], "decal_technique": ["brute-force"]}}
    fake = None
    only_ordered = [n for n in techniques.names("decals")
                    if techniques.get("decals", n).blend_modes == ("ordered",)]
    if only_ordered:
        d["axes"]["decal_technique"].append(only_ordered[0])
        fake = only_ordered[0]
    df = pd.read_csv(sweep.run_sweep(sweep.parse_spec(d), tmp_path, ctx=ctx, progress=False, make_plots=False,
                                     log=lambda *a: None))
    if fake:
        row = df[(df["decal_technique"] == fake) & (df["blend"] == "layered-wboit")]
        assert len(row) == 1 and row["status"].iloc[0].startswith("unsupported") and pd.isna(row["median"].iloc[0])
    # the work limit turns brute force into a 'skipped' status row
    d["protocol"]["max_work"] = 1.0
    df = pd.read_csv(sweep.run_sweep(sweep.parse_spec(d), tmp_path / "lim", ctx=ctx, progress=False,
                                     make_plots=False, log=lambda *a: None))
    assert df[df["decal_technique"] == "brute-force"]["status"].str.startswith("skipped").all()


def test_interrupted_sweep_resumes_without_duplicates_or_losses(ctx, tmp_path, monkeypatch):
    spec = sweep.parse_spec(TINY)
    quiet = dict(ctx=ctx, progress=False, make_plots=False, log=lambda *a: None)
    # 1) stop after 3 of the 8 (point, round) measurements
    sweep.run_sweep(spec, tmp_path, max_tasks=3, **quiet)
    assert len(sweep.State(tmp_path).done) == 3
    # 2) crash inside the 2nd measurement of the next run, after part of its samples were written
    real = sweep.State.add_samples
    calls = {"n": 0}

    def crashing(self, pid, rnd, frames):
        calls["n"] += 1
        if calls["n"] == 2:
            with open(self.out / "samples.csv", "a") as f:  # a torn write, as from a kill
                f.write(f"{pid},{rnd},0,frame/total,1.0\n{pid},{rnd},1,frame/to")
            raise KeyboardInterrupt
        return real(self, pid, rnd, frames)
    monkeypatch.setattr(sweep.State, "add_samples", crashing)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(spec, tmp_path, **quiet)
    monkeypatch.setattr(sweep.State, "add_samples", real)
    assert len(sweep.State(tmp_path).done) == 4
    # 3) rerun: completes the rest
    runs = []
    from harness.sweep import runner
    orig = runner._run_task
    monkeypatch.setattr(runner, "_run_task", lambda ctx_, p, rnd, *a: (runs.append((p["point_id"], rnd)),
                                                                        orig(ctx_, p, rnd, *a)))
    df = pd.read_csv(sweep.run_sweep(spec, tmp_path, **quiet))
    assert len(runs) == 4 and len(set(runs)) == 4
    _check_tidy(df, 4, 2, 2)
    s = pd.read_csv(tmp_path / "samples.csv")
    assert not s.duplicated(["point_id", "round", "frame", "pass"]).any()
    assert len(s.groupby(["point_id", "round"])) == 8
    # 4) a finished sweep rerun does nothing
    runs.clear()
    sweep.run_sweep(spec, tmp_path, **quiet)
    assert runs == []


# -- plots from a stored table (no GPU) ----------------------------------------------------------------------
def synthetic_results(kind="decals", **kw):
    """A results.csv-like table of the synthetic paper sweep (tests/synthetic_paper.py)."""
    rows = []
    for si, n, t, base, total in workloads(kind, **kw):
        if total is None:
            rows.append(base)
            continue
        err = 0.0 if t == "brute-force" else 0.001 * (si + 1)
        for ps, frac in PASS_SHARES:
            m = total * frac
            rows.append({**base, "status": "ok", "pass": ps, "median": m, "p5": 0.9 * m, "p95": 1.1 * m,
                         "mean": m, "count": 6, "rmse": err, "rmse_vs_exact": err + 0.002, "psnr_vs_exact": 40.0})
    return pd.DataFrame(rows)


def test_plots_from_a_stored_csv_without_gpu(tmp_path):
    df = synthetic_results("decals")
    df.to_csv(tmp_path / "results.csv", index=False)
    made = plots.make_plots(tmp_path)
    names = {p.name for p in made}
    assert {"time-vs-decals.png", "time-vs-decal-size.png", "breakdown.png", "speed-vs-error.png"} <= names
    assert "time-vs-rotation-deg.png" not in names and "time-vs-lights.png" not in names  # axes that don't vary
    for p in made:
        assert p.stat().st_size > 5000
    made = plots.make_plots(tmp_path, pass_="frame/shading", at={"decals": 100})
    assert any(p.name == "shading-vs-decals.png" for p in made)
    with pytest.raises(ValueError, match="frame/nothing"):
        plots.make_plots(tmp_path, pass_="frame/nothing")
    lights = tmp_path / "lights"
    lights.mkdir()
    synthetic_results("lights").to_csv(lights / "results.csv", index=False)
    names = {p.name for p in plots.make_plots(lights)}
    assert {"time-vs-lights.png", "time-vs-light-radius.png"} <= names and "time-vs-decals.png" not in names


def test_pareto_front():
    pts = np.array([[0.0, 10.0], [0.1, 5.0], [0.2, 6.0], [0.05, 20.0], [0.3, 1.0]])
    assert list(plots.pareto_front(pts)) == [0, 1, 4]
