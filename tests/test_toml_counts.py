"""A TOML scene's generated `[decals] count` / `[lights] count` are placed when the scene is
built (harness.workload.build_scene), after the viewpoint and the scale, like `--decals N` /
`--lights N`: on a mesh with no declared scale or camera they carry the work the command line's
carry, they land where the camera (the automatic one, or --camera NAME) sees them, a count asked
for replaces them, and without a device a measured scale is refused by name."""
from pathlib import Path

import numpy as np
import pytest

from harness.measure import one_frame
from harness.placement import View, visibility_test
from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError, load_scene

from decal_coverage import covering_fraction

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "scenes"
STEELRIBS = SHARED / "steelribs" / "steelribs.obj"
W, H = 160, 90
# The file's items and the flag's are the same draws (same seed, options, viewpoint and scale), so
# their true overlaps agree; the tolerance leaves room only for a renderer that is not bit-exact.
WORK_TOLERANCE = 0.02


def _boxes_obj(path: Path) -> Path:
    """A slab with a few blocks on it, about 200 units across (no declared scale: measured) and
    no camera (framed automatically); the blocks hide parts of the slab from any viewpoint."""
    boxes = [((-100, -4, -100), (100, 0, 100)), ((-60, 0, -20), (-20, 50, 20)), ((10, 0, -70), (50, 30, -30)),
             ((20, 0, 30), (70, 80, 60)), ((-50, 0, 50), (-30, 20, 90))]
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    # outward-facing quads of a box, as corner indices (counter-clockwise seen from outside)
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (3, 7, 6, 2), (0, 4, 7, 3), (1, 2, 6, 5)]
    lines = []
    for b, (lo, hi) in enumerate(boxes):
        for c in corners:
            lines.append("v " + " ".join(str(hi[i] if c[i] else lo[i]) for i in range(3)))
        for q in quads:
            i = [8 * b + k + 1 for k in q]
            lines += [f"f {i[0]} {i[1]} {i[2]}", f"f {i[0]} {i[2]} {i[3]}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def _toml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _work(ctx, scene, kind: str) -> float:
    """True overlaps per item of one kind (brute force finds every one)."""
    other = "lights" if kind == "decals" else "decals"
    res = one_frame(ctx, scene, **{kind: "brute-force", other: "none"})
    return res.counters[f"{kind[:-1]}_overlaps"] / len(getattr(scene, kind))


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DECALBENCH_SCENE_CACHE", str(tmp_path / "cache"))  # framing computed, not cached


def _same_as_the_flags(ctx, mesh: Path, toml: Path, decals: int, lights: int):
    """The TOML's scene and the mesh's with --decals / --lights; both built on the device."""
    own = build_scene(SceneSpec(scene=str(toml), width=W, height=H), ctx)
    flags = build_scene(SceneSpec(scene=str(mesh), decals=decals, lights=lights, width=W, height=H), ctx)
    return own, flags


def test_a_meshs_generated_items_carry_the_work_of_the_flags(ctx, tmp_path, own_cache):
    mesh = _boxes_obj(tmp_path / "blocks.obj")
    toml = _toml(tmp_path / "blocks.toml", 'mesh = "blocks.obj"\n[decals]\ncount = 300\n[lights]\ncount = 200\n')
    loaded = load_scene(str(toml), width=W, height=H)
    assert len(loaded.decals) == 0 and len(loaded.lights) == 0  # a recipe until the scene is built
    own, flags = _same_as_the_flags(ctx, mesh, toml, 300, 200)
    assert len(own.decals) == 300 and len(own.lights) == 200
    assert own.scale == pytest.approx(flags.scale) and own.scale > 10  # measured, far from the built-in 1
    np.testing.assert_allclose(own.camera.position, flags.camera.position)
    # sizes, heights and intensities follow the measured scale exactly as the flags' do
    np.testing.assert_allclose(own.decals.half_extents[:, 0], 0.25 * own.scale, rtol=1e-6)
    np.testing.assert_allclose(own.lights.intensity, 0.05 * own.scale ** 2, rtol=1e-6)
    for kind in ("decals", "lights"):
        mine, theirs = _work(ctx, own, kind), _work(ctx, flags, kind)
        assert theirs > 1.0, f"{kind}: the flags' items carry {theirs:.3g} overlaps each"
        assert mine == pytest.approx(theirs, rel=WORK_TOLERANCE), kind
    # the file's decals land on what the automatic camera sees (pixel placement: each covers a pixel)
    assert covering_fraction(ctx, own) >= 0.95


def test_the_files_options_are_kept_at_the_measured_scale(ctx, tmp_path, own_cache):
    _boxes_obj(tmp_path / "blocks.obj")
    toml = _toml(tmp_path / "opts.toml", 'mesh = "blocks.obj"\n[decals]\ncount = 100\nsize = 2.0\n'
                 'size_jitter = 0.5\nthickness = 0.5\nlayers = 3\nseed = 9\n'
                 '[lights]\ncount = 50\nheight = 0.3\nintensity = 0.2\nseed = 4\n')
    sc = build_scene(SceneSpec(scene=str(toml), width=W, height=H), ctx)
    s, he = sc.scale, sc.decals.half_extents.astype(np.float64)
    assert np.all(he[:, 0] >= 0.5 * s - 1e-3 * s) and np.all(he[:, 0] <= 1.5 * s + 1e-3 * s)
    assert he[:, 0].max() - he[:, 0].min() > 0.3 * s  # jittered
    np.testing.assert_allclose(he[:, 2] / he[:, 0], 0.5, rtol=1e-5)
    assert set(np.unique(sc.decals.layer).tolist()) == {0, 1, 2}
    np.testing.assert_allclose(sc.lights.intensity, 0.2 * s * s, rtol=1e-6)
    again = build_scene(SceneSpec(scene=str(toml), seed=5, width=W, height=H), ctx)
    np.testing.assert_array_equal(again.decals.center, sc.decals.center)  # the file's seed, not the run's


def test_items_of_the_file_land_where_the_named_camera_sees_them(ctx, tmp_path):
    """A built-in base (scale 1): --camera picks the viewpoint the file's items are placed from,
    and occluded surface gets nothing (the arena's walls and pillars hide much of it)."""
    toml = _toml(tmp_path / "arena.toml", 'base = "arena"\n[cameras.high]\nposition = [0.0, 25.0, 18.0]\n'
                 'target = [0.0, 0.0, 0.0]\n[decals]\ncount = 400\n[lights]\ncount = 100\n')
    default = build_scene(SceneSpec(scene=str(toml), width=W, height=H), ctx)
    high = build_scene(SceneSpec(scene=str(toml), camera="high", width=W, height=H), ctx)
    assert not np.array_equal(default.decals.center, high.decals.center)
    for sc in (default, high):
        assert np.all(sc.camera.in_frustum(sc.decals.center))
        seen = visibility_test(View.render(ctx, sc), sc.camera)
        assert seen(sc.decals.center).all()
    # without the device's occlusion test (frustum only) some of them land behind walls
    blind = build_scene(SceneSpec(scene=str(toml), width=W, height=H))
    assert not visibility_test(View.render(ctx, blind), blind.camera)(blind.decals.center).all()


def test_a_count_asked_for_replaces_the_files_generated_items(tmp_path):
    toml = _toml(tmp_path / "floor.toml", 'base = "floor"\nscale = 2.0\n[decals]\ncount = 300\nsize = 1.5\n'
                 '[lights]\ncount = 40\n')
    sc = build_scene(SceneSpec(scene=str(toml), decals=50, width=W, height=H))
    assert len(sc.decals) == 50 and len(sc.lights) == 40  # the lights are still the file's
    np.testing.assert_allclose(sc.decals.half_extents[:, 0], 0.25 * 2.0)  # --decal-size 0.5, not 1.5
    assert "decals: --decals 50 generated, replacing the scene's own 300" in sc.notes
    # the file's own at the declared scale, with no device: sizes and intensities times the scale
    own = build_scene(SceneSpec(scene=str(toml), width=W, height=H))
    np.testing.assert_allclose(own.decals.half_extents[:, 0], 0.75 * 2.0)
    np.testing.assert_allclose(own.lights.intensity, 0.05 * 4.0)
    assert not any(n.startswith("decals:") for n in own.notes)


def test_moving_file_decals_are_re_placed_from_the_files_recipe(tmp_path):
    toml = _toml(tmp_path / "floor.toml", 'base = "floor"\n[decals]\ncount = 30\n')
    sc = build_scene(SceneSpec(scene=str(toml), spawn_per_frame=2, width=W, height=H))
    assert len(sc.decals) == 30 and sc.motion is not None and len(sc.motion.pool) == 31


def test_a_measured_scale_without_a_device_is_refused_by_name(tmp_path):
    _boxes_obj(tmp_path / "blocks.obj")
    toml = _toml(tmp_path / "s.toml", 'mesh = "blocks.obj"\n[lights]\ncount = 7\n')
    with pytest.raises(SceneError, match=r"s\.toml: lights\.count = 7: .*measured from a render and needs a "
                                         r"device; declare the scene's 'scale'") as e:
        build_scene(SceneSpec(scene=str(toml), width=W, height=H))
    assert "\n" not in str(e.value)
    # a count asked for replaces the file's, and keeps the command line's rule (scale 1 without a device)
    assert len(build_scene(SceneSpec(scene=str(toml), lights=3, width=W, height=H)).lights) == 3


@pytest.mark.parametrize("text, must", [
    # fine at scale 1, a box smaller than the scene model takes at the declared scale
    ('base = "floor"\nscale = 1e-6\n[decals]\ncount = 5\n',
     [r"s.toml: decals.size = 0.5 at the scene's scale 1e-06: ", "half extent"]),
    # checked when the file loads, before anything is placed
    ('base = "floor"\n[decals]\ncount = 5\nsize_jitter = 1.5\n', ["s.toml: decals.size_jitter = 1.5: must be >= 0 and < 1"]),
    ('base = "floor"\n[lights]\ncount = 5\nintensity_jitter = -1\n',
     ["s.toml: lights.intensity_jitter = -1: must be >= 0 and < 1"]),
    # a view that sees no surface for the file's decals: the file, the key and the count named
    ('base = "floor"\n[camera]\nposition = [0.0, 5.0, 0.0]\ntarget = [0.0, 50.0, 1.0]\n[decals]\ncount = 5\n',
     ["s.toml: decals.count = 5: ", "surface samples visible from the camera"]),
])
def test_bad_generated_items_name_the_file_key_and_value(tmp_path, text, must):
    toml = _toml(tmp_path / "s.toml", text)
    with pytest.raises(SceneError) as e:
        build_scene(SceneSpec(scene=str(toml), width=W, height=H))
    msg = str(e.value)
    assert "\n" not in msg
    for m in must:
        assert m in msg, f"{m!r} not in {msg!r}"


@pytest.mark.skipif(not STEELRIBS.is_file(), reason="shared scene data missing: no steelribs/steelribs.obj in "
                                                    "../shared/scenes beside the repository")
def test_steelribs_generated_decals_carry_the_work_of_the_flags(ctx, tmp_path, own_cache):
    """The open floating platforms: the file's decals were placed at scale 1 before the scale was
    measured (about 90), and carried almost no work."""
    toml = _toml(tmp_path / "steelribs.toml", f'mesh = "{STEELRIBS}"\n[decals]\ncount = 1000\n')
    own, flags = _same_as_the_flags(ctx, STEELRIBS, toml, 1000, 0)
    mine, theirs = _work(ctx, own, "decals"), _work(ctx, flags, "decals")
    assert theirs > 1.0 and mine == pytest.approx(theirs, rel=WORK_TOLERANCE)
