"""A results folder keeps its points' counters and technique stats long-form in stats.csv
(harness.point_stats), not as columns of results.csv: a sweep writes them, a resume and a merge
rebuild them, a folder of the older layout (stats as columns) is read, merged, resumed and
migrated with the same values, and the readers (plots, the paper's tables) take them from there."""
import json
import shutil

import numpy as np
import pandas as pd
import pytest

from harness import plots, point_stats, sweep
from harness.plots import layout
from harness.files import FileError
from harness.sweep.merge import merge
from harness.sweep.migrate import migrate

# clustered reports its own stats (dropped, binned_entries, ...); brute force none of its own
SPEC = {
    "name": "tiny-stats",
    "protocol": {"warmup": 0, "frames": 2, "rounds": 2, "error": False, "counters": True},
    "fixed": {"resolution": "64x36", "lights": 0, "light_technique": "none", "decal_size": 2.0},
    "axes": {"decals": [8, 32], "decal_technique": ["brute-force", "clustered"]},
}


def _sweep(ctx, out, **kw):
    return sweep.run_sweep(sweep.parse_spec(SPEC), out, ctx=ctx, progress=False, log=lambda *a: None,
                           **{"make_plots": False, **kw})


def _results(folder):
    return pd.read_csv(folder / "results.csv", dtype={"point_id": str})


def _stats(folder) -> dict:
    """{(point_id, kind, stat): value} of a folder's stats.csv."""
    df = point_stats.read_stats(folder / point_stats.STATS_FILE)
    return {(p, k, s): v for p, k, s, v in df.itertuples(index=False, name=None)}


def _old_layout(folder, dest):
    """A copy of `folder` as a sweep of results schema 2 left it: the stats as columns of every
    row of results.csv (before where it ran, as that table had them), no stats.csv."""
    shutil.copytree(folder, dest)
    df = _results(dest)
    wide = point_stats.wide(point_stats.read_stats(dest / point_stats.STATS_FILE))
    tail = [c for c in ("device", "driver", "api_version", "commit", "host") if c in df]
    df = df.join(wide, on="point_id")
    df[[c for c in df.columns if c not in tail] + tail].to_csv(dest / "results.csv", index=False)
    (dest / point_stats.STATS_FILE).unlink()
    run = json.loads((dest / "run.json").read_text())
    (dest / "run.json").write_text(json.dumps({**run, "schema": 2}, indent=1))
    return dest


def test_a_sweep_writes_its_stats_long_form(ctx, tmp_path):
    _sweep(ctx, tmp_path, make_plots=True)
    df = _results(tmp_path)
    assert not [c for c in df.columns if c.startswith(("decals_", "lights_")) or c in point_stats.COUNTERS]
    assert {"median", "p5", "p95", "code_version", "status"} <= set(df.columns)
    assert json.loads((tmp_path / "run.json").read_text())["schema"] == point_stats.LONG_FORM_SCHEMA
    stats = _stats(tmp_path)
    info = sweep.State(tmp_path, writable=False).info
    ok = df[df["status"] == "ok"].drop_duplicates("point_id")
    assert len(ok) == 4
    for _, r in ok.iterrows():
        pid, rec = r["point_id"], info[r["point_id"]]
        mine = {k[1:]: v for k, v in stats.items() if k[0] == pid}
        # every counter and technique stat of the point's record, once, with its value
        expect = {point_stats.stat_key(k): float(v) for k, v in rec.items() if point_stats.is_stat(k)}
        assert mine == expect, (pid, mine, expect)
        assert ("counters", "decal_overlaps") in mine and ("counters", "fragment_invocations") in mine
        own = {s for k, s in mine if k == "decals"}
        if r["decal_technique"] == "clustered":
            assert {"dropped", "overflow_clusters", "binned_entries", "clusters"} <= own, own
        else:
            assert not own, own  # brute force reports no stats of its own: no empty rows for it
    assert min(v for (p, k, s), v in stats.items() if s == "decal_overlaps") > 0
    # the candidates-per-overlap figure reads them from there
    assert (tmp_path / "candidates-vs-decals.png").exists()
    loaded = plots.load(tmp_path).groupby("point_id")["decal_candidates"].first()
    assert loaded.to_dict() == {p: v for (p, k, s), v in stats.items() if s == "decal_candidates"}


def test_every_stat_a_render_reports_is_a_stat(ctx):
    """The names the renderer gives (counter image, pipeline statistics, each technique's stats)
    are all classified as stats, so none is left behind as a results.csv column."""
    from harness.measure import one_frame, visible_work
    from harness.workload import build_scene
    from harness.sweep.points import _frame_config, scene_spec
    p = sweep.parse_spec({**SPEC, "axes": {"decal_technique": ["clustered"]}, "fixed": {**SPEC["fixed"], "decals": 8}
                          }).points()[0]
    scene = build_scene(scene_spec(p), ctx)
    res = one_frame(ctx, scene, **_frame_config(p, counters=True))
    names = set(res.counters) | set(visible_work(scene, res.counters))
    assert names and all(point_stats.is_stat(n) for n in names), [n for n in names if not point_stats.is_stat(n)]


def test_an_old_layout_folder_is_read_merged_resumed_and_migrated_alike(ctx, tmp_path):
    new = tmp_path / "new"
    _sweep(ctx, new, max_tasks=5)  # half measured: the resume below has work to do
    stats = _stats(new)
    assert stats
    old = _old_layout(new, tmp_path / "old")
    # read: the plots take the stats from results.csv's own columns
    table = plots.load(old)
    got = table.groupby("point_id")["decal_overlaps"].first().dropna()
    assert got.to_dict() == {p: v for (p, k, s), v in stats.items() if s == "decal_overlaps"}
    assert (plots.lost_work(table) == 0).all()
    # merged: the current layout, the same stats
    merge(tmp_path / "merged", [old], log=lambda *a: None)
    assert _stats(tmp_path / "merged") == stats
    assert not [c for c in _results(tmp_path / "merged").columns if point_stats.is_stat(c)]
    # migrated in place: the other cells of results.csv stay text for text
    mig = shutil.copytree(old, tmp_path / "migrated")
    before = pd.read_csv(old / "results.csv", dtype=str, keep_default_na=False)
    assert migrate(mig, log=lambda *a: None)
    after = pd.read_csv(mig / "results.csv", dtype=str, keep_default_na=False)
    assert after.equals(before[[c for c in before.columns if not point_stats.is_stat(c)]])
    assert _stats(mig) == stats
    run = json.loads((mig / "run.json").read_text())
    assert run["schema"] == point_stats.LONG_FORM_SCHEMA and run["migrations"][0]["from"] == 2
    assert not migrate(mig, log=lambda *a: None)  # once is enough
    # resumed: every point measured, every stat kept, the folder in the current layout
    samples = set((old / "samples.csv").read_text().splitlines())
    _sweep(ctx, old)
    assert samples <= set((old / "samples.csv").read_text().splitlines())
    assert set(stats.items()) <= set(_stats(old).items())
    assert {p for p, _, _ in _stats(old)} == {p["point_id"] for p in sweep.parse_spec(SPEC).points()}
    assert not [c for c in _results(old).columns if point_stats.is_stat(c)]
    assert json.loads((old / "run.json").read_text())["schema"] == point_stats.LONG_FORM_SCHEMA


def test_stats_file_errors_are_one_line(tmp_path):
    (tmp_path / "results.csv").write_text("point_id,pass,median,decal_technique\nab,frame/total,1.0,none\n")
    (tmp_path / "run.json").write_text(json.dumps({"schema": point_stats.LONG_FORM_SCHEMA}))
    with pytest.raises(plots.PlotError, match="stats.csv: missing"):
        plots.load(tmp_path)
    for text, words in (("point_id,kind,stat,value\nab,counters,decal_overlaps,many\n", "'many'"),
                        ("point_id,kind,stat,value\nab,widgets,x,1\n", "kind = 'widgets'"),
                        ("id,what\n", "expected point_id,kind,stat,value"), ("", "empty file")):
        (tmp_path / point_stats.STATS_FILE).write_text(text)
        with pytest.raises(FileError) as exc:
            point_stats.read_stats(tmp_path / point_stats.STATS_FILE)
        assert "\n" not in str(exc.value) and words in str(exc.value) and "stats.csv" in str(exc.value)


def _two_codes(versions):
    """A results table of two configurations at three counts; `versions`: code_version per row."""
    rows = []
    for i, (tech, n) in enumerate((t, n) for t in ("brute-force", "clustered") for n in (10, 100, 1000)):
        rows.append({"point_id": f"p{i}", "scene": "floor", "resolution": "64x36", "width": 64, "height": 36,
                     "decals": n, "decal_size": 0.5, "lights": 0, "light_intensity": 0.05, "tau": 5 / 256,
                     "decal_technique": tech, "blend": "ordered", "light_technique": "none", "falloff": "windowed",
                     "decal_params": "", "shading": "deferred", "status": "ok", "pass": "frame/total",
                     "median": 1.0 + i, "p5": 0.9 + i, "p95": 1.1 + i, "code_version": versions[i]})
    return pd.DataFrame(rows)


def test_plot_says_when_a_configurations_rows_come_from_different_code(tmp_path, capsys):
    one = ["aaaaaaaaaaaa"] * 3 + ["bbbbbbbbbbbb"] * 3  # each configuration its own code: nothing to say
    plots.make_plots(_two_codes(one), tmp_path / "same")
    assert "different code" not in capsys.readouterr().err
    mixed = ["aaaaaaaaaaaa"] * 3 + ["bbbbbbbbbbbb", "cccccccccccc+bbbbbbbbbbbb", "bbbbbbbbbbbb"]
    _two_codes(mixed).to_csv(tmp_path / "results.csv", index=False)
    from harness.cli import main
    assert main(["plot", str(tmp_path)]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("warning: rows from different code"), err
    assert "clustered/ordered" in err[0] and "bbbbbbbbbbbb, cccccccccccc" in err[0] and "brute-force" not in err[0]
    fig = plots.plot_vs(plots.prepare(_two_codes(mixed)), "decals")
    caption = " ".join(layout.caption_text(fig).split())
    assert "rows from different code" in caption and "clustered/ordered" in caption, caption
    assert "2 code versions" in caption and "brute-force/ordered" not in caption.split("different code")[1]


def test_the_paper_tables_read_their_stats_from_stats_csv(tmp_path):
    """paper --report-only's reader: results.csv plus the overlaps the claims' lost work needs."""
    from harness.paper import read_table
    t = _two_codes(["a"] * 6)
    t.to_csv(tmp_path / "results.csv", index=False)
    point_stats.write_stats(tmp_path, [(f"p{i}", "counters", "decal_overlaps", 100 if i != 4 else 40)
                                       for i in range(6)] + [("p4", "decals", "dropped", 60)])
    got = read_table(tmp_path)
    assert list(got["decal_overlaps"]) == [100, 100, 100, 100, 40, 100]
    assert "decals_dropped" not in got  # only what the readers use is pivoted
    lost = plots.lost_work(got)
    assert np.isclose(lost[4], 0.6) and (lost.drop(4) == 0).all()
