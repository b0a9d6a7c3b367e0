"""The shared passes and the brute-force reference."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from conftest import render
from harness.cli import main as cli
from harness.scene import (SceneError, builtin_scene, load_scene, scatter_decals, scatter_lights, with_decals,
                           with_lights)
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer

ZDM2 = Path(__file__).resolve().parents[2] / "shared" / "scenes" / "zdm2" / "zdm2.glb"


def small(name="floor", w=96, h=64, decals=0, lights=0, **kw):
    s = builtin_scene(name, width=w, height=h)
    if decals:
        s = with_decals(s, scatter_decals(s, decals, seed=3, **kw))
    if lights:
        s = with_lights(s, scatter_lights(s, lights, seed=4, height=0.2, intensity=0.2))
    return s


def test_decal_coverage_equals_numpy_point_in_box(ctx):
    """Per-pixel true-overlap counts of the GPU equal a float64 numpy point-in-oriented-box
    count at the G-buffer positions, except where a point lies within 1e-4 of a box face."""
    scene = small(decals=80, size=3.0, layers=2)  # random spin about the normal: AABB != box
    with Renderer(ctx, scene, FrameConfig()) as r:
        r.render(1)
        gpu_count = r.counter_image()[..., 1].astype(np.int64)
        pos = r.gbuffer[3].read().astype(np.float64)
    geo = pos[..., 3] > 0
    world = pos[..., :3].reshape(-1, 3) + scene.camera.position
    inside = scene.decals.contains(world)                     # (P, N) bool
    local = np.abs(scene.decals.to_local(world)).max(-1)        # (P, N) inf-norm of local coords
    near_face = (np.abs(local - 1.0) < 1e-4).any(-1)
    want = np.where(geo.reshape(-1), inside.sum(-1), 0)
    got = gpu_count.reshape(-1)
    assert want.sum() > 500, f"the constructed case must cover a good part of the image ({want.sum()}, gpu {got.sum()})"
    mismatch = (want != got) & ~near_face
    assert not mismatch.any(), f"{mismatch.sum()} pixels differ from numpy away from box faces"


@pytest.mark.parametrize("name", ["floor", "arena", "mirror-floor"])
def test_builtin_scenes_render(ctx, name):
    img, counters, _ = render(ctx, small(name, decals=30, lights=30, size=1.5))
    assert np.isfinite(img).all()
    assert img.mean() > 0.05, "scene rendered black"
    assert counters["decal_overlaps"] > 0 and counters["light_overlaps"] > 0


@pytest.mark.skipif(not ZDM2.exists(), reason="shared/scenes/zdm2 is not present on this machine")
def test_zdm2_renders(ctx):
    scene = load_scene(str(ZDM2), width=96, height=64)
    lo, hi = scene.geometry.bounds()
    size = 0.05 * float(np.linalg.norm(hi - lo))  # zdm2 is ~100 units across
    scene = with_decals(scene, scatter_decals(scene, 30, size=size, seed=1))
    img, counters, _ = render(ctx, scene)
    assert np.isfinite(img).all() and img.mean() > 0.01
    assert counters["decal_overlaps"] > 0


def test_zero_decals_and_zero_lights(ctx):
    img, counters, _ = render(ctx, small())
    assert np.isfinite(img).all() and img.mean() > 0.05
    assert counters["decal_candidates"] == 0 and counters["light_candidates"] == 0


def test_decals_and_lights_change_the_image(ctx):
    base, _, _ = render(ctx, small())
    decorated, _, _ = render(ctx, small(decals=30, lights=30))
    assert np.abs(decorated - base).max() > 0.05


def test_same_scene_and_seed_bit_identical(ctx):
    a, _, _ = render(ctx, small(decals=50, lights=50, layers=3), blend="layered-wboit")
    b, _, _ = render(ctx, small(decals=50, lights=50, layers=3), blend="layered-wboit")
    assert np.array_equal(a, b)


def test_counters_off_renders_the_same_image(ctx):
    s = small(decals=30, lights=30)
    a, _, _ = render(ctx, s)
    b, totals, ci = render(ctx, s, counters=False)
    assert ci is None and "decal_candidates" not in totals
    assert np.array_equal(a, b)


def test_nan_in_scene_is_rejected_before_rendering(ctx):
    s = small(decals=5)
    center = s.decals.center.copy()
    center[2, 1] = np.nan
    bad = with_decals(s, dataclasses.replace(s.decals, center=center))
    with pytest.raises(SceneError, match=r"decals\.center\[2\]"):
        Renderer(ctx, bad, FrameConfig())


@pytest.mark.parametrize("cfg, match", [
    (dict(decals="no-such"), "unknown decals technique 'no-such'"),
    (dict(lights="nope"), "unknown lights technique 'nope'"),
    (dict(blend="sorted"), "blend = 'sorted'"),
    (dict(falloff="linear"), "falloff = 'linear'"),
    (dict(tau=0.0), "tau = 0.0"),
])
def test_bad_configuration_errors(ctx, cfg, match):
    before = ctx.live_resources
    with pytest.raises(TechniqueError, match=match):
        Renderer(ctx, small(), FrameConfig(**cfg))
    assert ctx.live_resources == before, "a failed build must release what it made"


@pytest.mark.parametrize("args, match", [
    (["render", "--decals", "-1"], "--decals -1"),
    (["render", "--resolution", "100by20"], "--resolution '100by20'"),
    (["render", "--decal-size", "0"], "--decal-size 0"),
    (["render", "--scene", "/nonexistent.glb"], "nonexistent.glb"),
    (["render", "--technique", "nope"], "unknown decals technique"),
])
def test_cli_errors_are_one_line(args, match, capsys):
    assert cli(args + ["--resolution" if "--resolution" not in args else "--seed",
                       "32x24" if "--resolution" not in args else "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err and "Traceback" not in err


def test_cli_render_writes_png(tmp_path, capsys):
    out = tmp_path / "r.png"
    assert cli(["render", "--decals", "10", "--lights", "10", "--resolution", "48x32", "--frames", "2",
                "-o", str(out), "--heatmap", str(tmp_path / "h.png")]) == 0
    assert out.exists() and (tmp_path / "h.png").exists() and (tmp_path / "h-false-positives.png").exists()
    text = capsys.readouterr().out
    assert "frame/shading" in text and "frame/gbuffer" in text


def test_host_time_between_frames_is_small(ctx):
    """Frames re-submit a recorded command buffer: the host gap is a small part of a frame."""
    with Renderer(ctx, small(w=160, h=90, decals=200, lights=100), FrameConfig()) as r:
        r.render(2)
        o = r.render_host_overhead(20)
    print(f"host gap {o['host_gap_ms']:.3f} ms between frames of {o['frame_ms']:.1f} ms GPU time")
    assert o["host_gap_ms"] < 0.05 * o["frame_ms"], o


def test_cli_render_error_maps(tmp_path, capsys):
    out, emap = tmp_path / "r.png", tmp_path / "err.png"
    assert cli(["render", "--decals", "20", "--decal-size", "1.5", "--technique", "ray-query", "--blend",
                "layered-wboit", "--resolution", "48x32", "--frames", "1", "-o", str(out),
                "--error-map", str(emap)]) == 0
    assert emap.exists() and (tmp_path / "err-flip.png").exists()
    assert "FLIP" in capsys.readouterr().out


def test_an_unknown_image_extension_fails_before_rendering(tmp_path, capsys):
    assert cli(["render", "--decals", "5", "--resolution", "32x18", "-o", str(tmp_path / "afile")]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown image file extension" in err and "\n" not in err
    assert not (tmp_path / "afile").exists()
