"""Moving scenes: the motion model (harness/scene/motion.py), the upload ring and per-frame
updates of every technique (harness/render/dynamic.py), refit against rebuild, and the error of a
moving frame against a reference rendered from that frame as a static scene."""
import numpy as np
import pytest

import techniques
from harness.measure import References, evaluate
from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError
from harness.scene.motion import EVAL_FRAME, TURN_FRAMES, decals_at, lights_at, scene_at, with_motion
from harness.render.frame import FrameConfig, Renderer

W, H = 96, 64


@pytest.fixture(scope="module")
def moving(ctx):
    """Floor: 300 decals, 200 lights, half of them moving, 4 decals re-placed a frame."""
    return build_scene(SceneSpec(decals=300, lights=200, width=W, height=H, moving=0.5, spawn_per_frame=4,
                                 travel=2.0), ctx)


def test_frames_are_a_closed_form_of_their_index(moving):
    m = moving.motion
    f0 = scene_at(moving, 0)
    assert np.array_equal(f0.decals.center, moving.decals.center)
    assert np.array_equal(f0.lights.position, moving.lights.position)
    a, b = decals_at(m, 17), decals_at(m, 17)
    assert np.array_equal(a.center, b.center) and np.array_equal(a.rotation, b.rotation)
    # lights: movers circle in the horizontal plane, the others stay
    li = lights_at(m, 23)
    moved = np.linalg.norm(li.position - moving.lights.position, axis=1) > 0
    assert np.array_equal(moved, m.light_moves) and 0.3 < m.light_moves.mean() < 0.7
    assert np.allclose(li.position[:, 1], moving.lights.position[:, 1])
    # a full circle later a light is back
    assert np.allclose(lights_at(m, TURN_FRAMES).position, moving.lights.position)
    # moving decals keep orthonormal, right-handed frames and their projection axis
    d = decals_at(m, 31)
    r = d.rotation.astype(np.float64)
    assert np.allclose(np.einsum("nji,njk->nik", r, r), np.eye(3), atol=1e-5)
    assert np.allclose(np.linalg.det(r), 1.0, atol=1e-5)
    # slots past the 31 x 4 re-placed so far that do not move are where they were placed
    still = ~m.decal_moves & (np.arange(len(d)) >= 31 * m.spawn_per_frame)
    assert still.sum() > 50 and np.array_equal(d.center[still], moving.decals.center[still])
    assert not np.array_equal(d.center[m.decal_moves], moving.decals.center[m.decal_moves])
    assert np.array_equal(d.layer, moving.decals.layer) and np.array_equal(d.weight, moving.decals.weight)


def test_replaced_slots_follow_the_pool_in_turn(moving):
    m = moving.motion
    n, k = len(moving.decals), m.spawn_per_frame
    # the model written as a loop over frames: frame f re-places slots (f-1)k .. fk-1 (mod n)
    frames = 2 * n // k + 3  # past a whole pass over the slots
    src = np.full(n, -1)
    for f in range(1, frames + 1):
        for e in range((f - 1) * k, f * k):
            src[e % n] = e % len(m.pool)
    got = decals_at(m, frames)
    assert (src >= 0).all()
    # half extents are never moved, only re-placed; unmoved slots sit where the pool placed them
    assert np.array_equal(got.half_extents, m.pool.half_extents[src])
    still = ~m.decal_moves
    assert np.array_equal(got.center[still], m.pool.center[src[still]])
    # one placement more than slots: every pass over the slots places them anew
    assert len(m.pool) == n + 1
    a, b = decals_at(m, n // k + 5), decals_at(m, 2 * (n // k) + 5)
    assert (np.linalg.norm(a.center[still] - b.center[still], axis=1) > 0).mean() > 0.9


def test_bad_motion_is_refused(ctx):
    with pytest.raises(SceneError, match="--moving"):
        build_scene(SceneSpec(decals=10, moving=1.5, width=W, height=H), ctx)
    with pytest.raises(SceneError, match="--spawn-per-frame"):
        build_scene(SceneSpec(decals=10, spawn_per_frame=-2, width=W, height=H), ctx)
    sc = build_scene(SceneSpec(decals=10, width=W, height=H), ctx)
    with pytest.raises(SceneError, match="pool"):
        with_motion(sc, 0.5, spawn_per_frame=3)


def _configs():
    """Every registered technique that runs here, with the other kind brute force."""
    out = []
    for cls in techniques.all_techniques():
        if cls.name == "none":
            continue
        if cls.kind == "decals":
            blend = "ordered" if "ordered" in cls.blend_modes else cls.blend_modes[0]
            out.append(dict(decals=cls.name, lights="brute-force", blend=blend))
        else:
            out.append(dict(decals="brute-force", lights=cls.name, falloff="windowed"))
    return out


@pytest.mark.parametrize("cfg", _configs(), ids=lambda c: f"{c['decals']}+{c['lights']}")
def test_a_moving_frame_equals_its_static_build(ctx, moving, cfg):
    """Frame F of the dynamic renderer (set up from frame 0, updated through the ring) against a
    renderer set up from frame F as a static scene: the same work, the same image."""
    from techniques import get
    for kind in ("decals", "lights"):
        reason = get(kind, cfg[kind]).supports({}, ctx.info)
        if reason:
            pytest.skip(reason)
    frame = 9
    with Renderer(ctx, moving, FrameConfig(**cfg)) as r:
        r.render(frame)
        dyn, dyn_counts = r.image(), r.counter_totals()
        assert r.frame_index == frame
    with Renderer(ctx, scene_at(moving, frame), FrameConfig(**cfg)) as r:
        r.render(1)
        static, static_counts = r.image(), r.counter_totals()
    for k in ("decal_candidates", "decal_overlaps", "light_candidates", "light_overlaps"):
        assert dyn_counts[k] == static_counts[k], k
    assert np.abs(dyn - static).max() < 1e-5
    # and the frame really moved: frame 0 has other overlaps
    with Renderer(ctx, moving, FrameConfig(**cfg)) as r:
        r.seek(1)
        r.render(1)
        assert r.counter_totals()["decal_overlaps"] != dyn_counts["decal_overlaps"]


@pytest.mark.parametrize("kind,layout", [("decals", "aabb"), ("decals", "instances"), ("lights", "aabb")])
def test_refit_finds_exactly_what_a_rebuild_finds(ctx, moving, kind, layout):
    if techniques.get(kind, "ray-query").supports({}, ctx.info):
        pytest.skip("no ray queries here")
    params = {} if kind == "lights" else {"layout": layout}
    out = {}
    for update in ("rebuild", "refit"):
        cfg = FrameConfig(**{kind: "ray-query", f"{kind[:-1]}_params": dict(params, update=update)},
                          blend="layered-wboit")
        with Renderer(ctx, moving, cfg) as r:
            times = r.render(12)
            out[update] = (r.counter_totals(), r.image())
        assert f"frame/{kind}/{'refit' if update == 'refit' else 'build'}" in times[-1]
    (a, ia), (b, ib) = out["rebuild"], out["refit"]
    for k in (f"{kind[:-1]}_candidates", f"{kind[:-1]}_overlaps"):
        assert a[k] == b[k], k
    assert np.abs(ia - ib).max() < 1e-5


def test_rebuild_every_k_frames(ctx, moving):
    if techniques.get("decals", "ray-query").supports({}, ctx.info):
        pytest.skip("no ray queries here")
    cfg = FrameConfig(decals="ray-query", lights="brute-force",
                      decal_params={"update": "refit", "rebuild_every": 4})
    with Renderer(ctx, moving, cfg) as r:
        passes = ["frame/decals/build" in t for t in r.render(8)]
    assert passes == [f % 4 == 0 for f in range(1, 9)]


def test_frames_allocate_nothing_and_report_host_time(ctx, moving):
    cfg = FrameConfig(decals="clustered", lights="clustered")
    with Renderer(ctx, moving, cfg) as r:
        r.render(1)
        live = ctx.live_resources
        times = r.render(5)
        assert ctx.live_resources == live
    assert all(t["host/update"] > 0 and t["frame/upload"] >= 0 for t in times)


def test_evaluate_measures_a_moving_frame(ctx, moving):
    refs = References(ctx)
    cfg = dict(decals="clustered", lights="clustered", blend="ordered", falloff="windowed")
    rec = evaluate(ctx, moving, cfg, refs, "moving")
    assert rec["eval_frame"] == EVAL_FRAME
    assert rec["decal_overlaps"] > 0 and rec["rmse"] < 1e-6
    # a renderer that skipped the updates would show frame 0's decals: the error says so
    stale = dict(cfg, decals="brute-force", lights="brute-force")
    from harness.measure import render
    frame0 = render(ctx, scene_at(moving, 0), frames=1, warmup=0, **stale)
    ref = refs.get(scene_at(moving, EVAL_FRAME), ("moving", EVAL_FRAME), stale)
    assert np.abs(frame0.image - ref.image).max() > 0.01


def test_a_dynamic_sweep_reports_updates_and_the_moving_frame_error(ctx, tmp_path):
    import pandas as pd

    from harness import sweep
    if techniques.get("decals", "ray-query").supports({}, ctx.info):
        pytest.skip("no ray queries here")
    spec = sweep.parse_spec({
        "name": "moving", "protocol": {"warmup": 1, "frames": 2, "rounds": 1, "error": True},
        "fixed": {"resolution": "64x36", "decals": 60, "lights": 0, "light_technique": "none",
                  "blend": "layered-wboit", "decal_technique": "ray-query"},
        "decal_params": {"ray-query": {"update": ["rebuild", "refit"]}},
        "axes": {"moving": [0.0, 1.0]}})
    df = pd.read_csv(sweep.run_sweep(spec, tmp_path, ctx=ctx, progress=False, make_plots=True, log=lambda *a: None))
    ok = df[df["status"] == "ok"]
    assert len(ok["point_id"].unique()) == 4
    still, moved = ok[ok["moving"] == 0.0], ok[ok["moving"] == 1.0]
    assert {"frame/upload", "host/update", "frame/decals/refit", "frame/decals/build"} <= set(moved["pass"])
    assert "frame/upload" not in set(still["pass"])  # a static scene records no upload
    assert (moved["eval_frame"] == EVAL_FRAME).all() and (moved["rmse"] < 1e-6).all()
    assert (tmp_path / "time-vs-moving.png").exists()
    # the report: frame/update per point from the per-frame samples (upload + structure passes)
    from harness import dynamic_report
    made = dynamic_report.report(tmp_path)
    assert (tmp_path / "dynamic.md") in made and (tmp_path / "update-vs-moving.png") in made
    upd = dynamic_report.with_update(df, pd.read_csv(tmp_path / "samples.csv", dtype={"point_id": str}))
    upd = upd[upd["pass"] == "frame/update"].set_index("point_id")["median"]
    parts = ok[ok["pass"].isin(["frame/upload", "frame/decals/build", "frame/decals/refit"])]
    assert (upd >= parts.groupby("point_id")["median"].max().reindex(upd.index).fillna(0) - 1e-9).all()
    assert "| ray-query" in (tmp_path / "dynamic.md").read_text()


def test_cli_on_a_moving_scene(tmp_path, capsys):
    import json

    from harness.cli import main as cli
    out = tmp_path / "c.json"
    assert cli(["compare", "--decals", "30", "--lights", "10", "--resolution", "48x32", "--frames", "1",
                "--moving", "0.5", "--spawn-per-frame", "2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "moving 0.5:" in text and "rest passes: upload" in text
    rows = [r for r in json.loads(out.read_text())["rows"] if r["status"] == "ok"]
    # compare judges the moving frame a sweep judges, rendered untimed after the timed ones
    from harness.scene.motion import EVAL_FRAME
    assert rows and all(r["eval_frame"] == EVAL_FRAME for r in rows)
    assert all(r["rmse"] < 1e-4 for r in rows if r["technique"] == "brute-force")
    assert cli(["render", "--decals", "30", "--resolution", "48x32", "--frames", "2", "--moving", "1",
                "--technique", "clustered", "-o", str(tmp_path / "r.png")]) == 0
    text = capsys.readouterr().out
    assert f"the image is frame {EVAL_FRAME}" in text and "frame/upload" in text and "host/update" in text
