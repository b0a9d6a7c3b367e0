"""The float64 reference, FLIP, and the hard cases (harness.hardcases), every registered technique
that can run against brute force; the runner's own behaviour when a technique raises.

Tolerances (display values, harness.metrics): images equal brute force / the float64 reference
when max_abs <= 2/255 and at most 0.5 % of the pixels are off by more than 1/255: lavapipe's
bilinear filter has 8-bit fixed-point weights and the G-buffer is fp16, so exact equality is not
expected (measured against float64: max_abs ~5.6e-3 on one pixel, rmse ~1.2e-4). A technique
whose image differs is accepted only when it reports the overflow in its stats (clustered
capacity, ray-query k-buffer). Known technique bugs are listed in KNOWN_WRONG: the test that they
are still wrong fails once they are fixed, so the list cannot go stale.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import render
from harness import hardcases as hc
from harness.metrics import image_error
from harness.reference64 import flip_error, read_gbuffer, shade64
from harness.scene import Lights, SceneError, builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights
from harness.render.frame import FrameConfig, Renderer

TOL = hc.MAX_ABS_TOL
NPIX = hc.W * hc.H

# (case, variant prefix, technique): rows that are wrong today, with the reason (docs/hard_cases.md).
KNOWN_WRONG: dict = {
    # Fixed: light-volumes with intensity 1e6 (radius 7155 > far plane 200) lit nothing because the
    # proxy's back faces were clipped at the far plane; proxies now draw with depth clamp.
}

_ROWS: dict[str, list[dict]] = {}


def rows(ctx, key):
    if key not in _ROWS:
        _ROWS[key] = hc.run_case(ctx, hc.CASE_BY_KEY[key], flip=False)
    return _ROWS[key]


def ok_rows(ctx, key):
    return [r for r in rows(ctx, key) if r["status"] == "ok"]


def _known(r):
    return any(r["case"] == c and r["variant"].startswith(v) and r["technique"] == t for c, v, t in KNOWN_WRONG)


def assert_none_wrong(ctx, key):
    rs = rows(ctx, key)
    assert rs, "case built no rows"
    errors = [r for r in rs if r["status"] == "error"]
    assert not errors, [(r["variant"], r["technique"], r["note"]) for r in errors]
    bad = [(r["variant"], r["technique"], r["mode"], r["note"]) for r in rs if r.get("wrong") and not _known(r)]
    assert not bad, bad
    assert any(r["status"] == "ok" and r["technique"] != "brute-force" for r in rs), "no technique besides brute force ran"


# -- the float64 reference -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ref_scene():
    s = builtin_scene("floor", width=hc.W, height=hc.H)
    s = with_decals(s, scatter_decals(s, 40, size=2.0, layers=3, seed=1))
    return with_lights(s, scatter_lights(s, 8, height=0.3, intensity=0.3, seed=2))


@pytest.mark.parametrize("blend", ["ordered", "layered-wboit"])
@pytest.mark.parametrize("falloff", ["paper", "windowed", "physical"])
def test_reference64_matches_brute_force(ctx, ref_scene, blend, falloff):
    img, tot, cnt = render(ctx, ref_scene, decals="brute-force", lights="brute-force", blend=blend, falloff=falloff)
    ref, c64 = shade64(ref_scene, read_gbuffer(ctx, ref_scene), blend, falloff)
    e = image_error(img, ref)
    assert tot["decal_overlaps"] > 300 and tot["light_overlaps"] > 100, tot
    assert e["max_abs"] <= TOL and e["bad_pixels"] <= hc.BAD_FRACTION * NPIX, e
    # per-pixel counters: float32 vs float64 boundary decisions may differ on a rare pixel
    assert (cnt[..., 1] != c64[..., 0]).sum() <= hc.BAD_FRACTION * NPIX
    assert (cnt[..., 3] != c64[..., 1]).sum() <= hc.BAD_FRACTION * NPIX


def test_reference64_detects_a_wrong_blend(ctx, ref_scene):
    """The reference can fail: ordered vs layered-wboit differ by far more than the tolerance."""
    img, _, _ = render(ctx, ref_scene, decals="brute-force", lights="none", blend="layered-wboit")
    ref, _ = shade64(with_lights(ref_scene, Lights.empty()), read_gbuffer(ctx, ref_scene), "ordered")
    assert image_error(img, ref)["max_abs"] > 4 * TOL


def test_flip_error(ctx, ref_scene):
    pytest.importorskip("flip_evaluator")
    img, _, _ = render(ctx, ref_scene, decals="brute-force", lights="none")
    plain, _, _ = render(ctx, ref_scene, decals="none", lights="none")
    m0, emap0 = flip_error(img, img)
    m1, emap1 = flip_error(plain, img)
    assert m0 == 0.0 and emap0.shape == img.shape[:2]
    assert m1 > 1e-3 and emap1.max() > 0.1


# -- the runner ---------------------------------------------------------------------------------------------
def test_technique_error_is_its_own_row(ctx, capsys):
    """A technique that raises gets its own error row, naming the error and the case; the other
    techniques of the variant still run and the variant is not lost to one "(all)" row."""
    s = with_decals(hc.floor(), hc.make_decals(hc.floor_points(4, 1), (0.5, 0.5, 0.1)))
    var = hc.Variant("bad parameter", s, modes=("ordered",),
                     extra_params={"brute-force": [{"no_such_parameter": 1}]})
    case = hc.Case("technique-error", "A technique that raises", "its own error row", lambda: [var])
    rs = hc.run_case(ctx, case, flip=False)
    assert not [r for r in rs if r["technique"] == "(all)"], [(r["technique"], r["note"]) for r in rs]
    bad = [r for r in rs if r["technique"] == "brute-force[no_such_parameter=1]"]
    assert len(bad) == 1, rs
    r = bad[0]
    assert r["status"] == "error" and r["wrong"]
    assert (r["case"], r["variant"], r["mode"]) == ("technique-error", "bad parameter", "ordered")
    assert r["note"].startswith("TechniqueError: ") and "no_such_parameter" in r["note"], r["note"]
    assert any(r["technique"] == "brute-force" and r["status"] == "ok" for r in rs)
    err = capsys.readouterr().err
    assert "technique-error / bad parameter / brute-force[no_such_parameter=1] ordered: TechniqueError" in err, err


# -- the cases --------------------------------------------------------------------------------------------
def test_far_from_origin(ctx):
    assert_none_wrong(ctx, "far-from-origin")
    rs = ok_rows(ctx, "far-from-origin")
    assert {r["variant"] for r in rs} >= {"decals, offset 100000", "lights, offset 100000"}
    worst = max(r["vs_origin_max_abs"] for r in rs)
    assert worst <= TOL, worst
    assert all(r["overlaps"] > 0 for r in rs)


def test_grazing_and_angle_fade(ctx):
    assert_none_wrong(ctx, "grazing")
    rs = ok_rows(ctx, "grazing")
    for r in rs:
        assert r["overlaps"] > 0, (r["variant"], r["technique"])
        if "fade on" in r["variant"]:   # cos(80 deg) < 0.2: the fade removes the decal entirely
            assert r["vs_plain_max_abs"] <= 1e-6, (r["variant"], r["technique"], r["vs_plain_max_abs"])
        if "fade off" in r["variant"]:  # without it the steep boxes streak over the floor
            assert r["vs_plain_max_abs"] > 0.02, (r["variant"], r["technique"])


def test_camera_inside_and_near_plane(ctx):
    assert_none_wrong(ctx, "inside")
    rs = ok_rows(ctx, "inside")
    assert all(r["overlaps"] > 0 for r in rs)
    assert {r["kind"] for r in rs} == {"decals", "lights"}


def test_face_on_surface_coverage_identical(ctx):
    assert_none_wrong(ctx, "face-on-surface")
    rs = ok_rows(ctx, "face-on-surface")
    assert all(r["overlap_mismatch"] == 0 and r["overlaps"] > 0 for r in rs)


def test_face_on_surface_deterministic(ctx):
    var = hc.CASE_BY_KEY["face-on-surface"].build()[0]
    a = render(ctx, var.scene, decals="brute-force", lights="none")[2]
    b = render(ctx, var.scene, decals="brute-force", lights="none")[2]
    np.testing.assert_array_equal(a, b)


def test_degenerate_boxes_rejected(ctx):
    rs = rows(ctx, "degenerate")
    assert len(rs) >= 4 * 2
    for r in rs:
        assert r["status"] == "rejected", (r["variant"], r["technique"], r.get("note"))
        assert r["error"].startswith("decals.half_extents[1]"), r["error"]
        assert r["leaked"] == 0


def test_degenerate_rejected_before_anything_is_created(ctx):
    label, d, i = hc.degenerate_decals()[0]
    before = ctx.live_resources
    with pytest.raises(SceneError, match=rf"decals\.half_extents\[{i}\]"):
        Renderer(ctx, with_decals(hc.floor(), d), FrameConfig())
    assert ctx.live_resources == before


def test_256_overlapping(ctx):
    assert_none_wrong(ctx, "overlap-256")
    rs = ok_rows(ctx, "overlap-256")
    by = {(r["variant"][:27], r["technique"], r["mode"]): r for r in rs}
    for var in ("256 decals on one pixel, on", "256 decals on one pixel, 4 "):
        for mode in ("ordered", "layered-wboit"):
            bf = by[(var, "brute-force", mode)]
            assert bf["f64_max_abs"] <= TOL and bf["f64_bad_pixels"] <= hc.BAD_FRACTION * NPIX, bf
            assert bf["overlaps"] > 20000
            if (var, "clustered[capacity=256]", mode) in by:
                big = by[(var, "clustered[capacity=256]", mode)]
                assert big["max_abs"] <= TOL and big["overlap_mismatch"] == 0
                small = by[(var, "clustered[capacity=16]", mode)]
                assert small["stats"].get("dropped", 0) > 0 and small["overlaps"] < bf["overlaps"]
        if (var, "ray-query", "ordered") in by:
            assert by[(var, "ray-query", "ordered")]["stats"].get("kbuffer_overflow_pixels", 0) > 0
            assert by[(var, "ray-query", "layered-wboit")]["max_abs"] <= TOL


def test_extreme_weights_and_zero_opacity(ctx):
    assert_none_wrong(ctx, "weights")
    rs = ok_rows(ctx, "weights")
    for r in rs:
        assert r["overlaps"] > 0
        if r["variant"] == "zero opacity":
            assert r["vs_plain_max_abs"] <= 1e-6, (r["technique"], r["vs_plain_max_abs"])
        if r["technique"] == "brute-force" and r["mode"] == "ordered":
            assert r["f64_max_abs"] <= TOL, r


def test_opposite_normals(ctx):
    rs = [r for r in rows(ctx, "opposite-normals") if r["variant"] != hc.SINGLE_MATERIAL]
    bad = [(r["variant"], r["technique"], r["mode"], r.get("note")) for r in rs if r.get("wrong")]
    assert not bad, bad
    for r in rs:
        assert r["status"] in ("ok", "skipped")
        if r["status"] == "ok":
            assert not r["nan_inf"] and r["overlaps"] > 0
            assert r["f64_max_abs"] <= TOL, (r["variant"], r["technique"], r["f64_max_abs"])


def test_opposite_pair_is_exactly_opposite():
    """The case's construction: the two decal normals cancel (wboit sums them to ~0 and the shader
    must fall back to the geometric normal instead of producing NaN)."""
    pair = hc.opposite_pair(1.0)
    n = pair.rotation.astype(np.float64) @ (np.array([0.3, 0.3, 1.0]) / np.linalg.norm([0.3, 0.3, 1.0]))
    assert np.abs(n[0] + n[1]).max() < 1e-6


def test_single_decal_material(ctx):
    """A one-layer texture array still gets an array view (it once got a 2D view: a validation
    error, VUID-vkCmdDispatch-viewType-07752, caught by this case)."""
    s = dataclasses.replace(hc.floor(), decal_materials=hc.flat_material(K=1))
    img, counters, _ = render(ctx, with_decals(s, hc.opposite_pair(0.5)), decals="brute-force", lights="none")
    assert np.isfinite(img).all() and counters["decal_overlaps"] > 0


def test_lights_extreme(ctx):
    assert_none_wrong(ctx, "lights-extreme")
    rs = ok_rows(ctx, "lights-extreme")
    assert not any(r["nan_inf"] for r in rs)
    for r in rs:
        if r["technique"] == "brute-force":
            assert r["f64_max_abs"] <= TOL, (r["variant"], r["mode"], r["f64_max_abs"])


def test_known_wrong_still_wrong(ctx):
    """Fails once a KNOWN_WRONG technique is fixed: then remove it from the list (and the doc)."""
    for (case, variant, tech), why in KNOWN_WRONG.items():
        hit = [r for r in rows(ctx, case) if r["variant"].startswith(variant) and r["technique"] == tech
               and r["status"] == "ok"]
        if hit:
            assert any(r["wrong"] for r in hit), f"{case}/{variant}/{tech} is no longer wrong: {why}"


def test_empty_full_and_subpixel(ctx):
    assert_none_wrong(ctx, "empty-full-subpixel")
    rs = ok_rows(ctx, "empty-full-subpixel")
    for r in rs:
        assert r["overlap_mismatch"] == 0
        if r["variant"].startswith("0 "):
            assert r["overlaps"] == 0 and r["vs_plain_max_abs"] == 0.0
        if "covering" in r["variant"]:
            assert r["overlaps"] >= 0.9 * NPIX * (0.9 if r["kind"] == "decals" else 0.5)
    sub = [r for r in rs if r["variant"].startswith("sub-pixel") and r["technique"] == "brute-force"]
    assert sub and 0 < sub[0]["overlaps"] < 100


def test_rotated_decals(ctx):
    assert_none_wrong(ctx, "rotated")
    rs = ok_rows(ctx, "rotated")
    cand = {(r["technique"], r["mode"], r["variant"]): r["candidates"] for r in rs}
    assert cand[("brute-force", "ordered", "spin 0 deg")] == cand[("brute-force", "ordered", "spin 45 deg")]
    if ("ray-query", "layered-wboit", "spin 0 deg") in cand:  # world AABBs grow by sqrt(2) at 45 deg
        assert cand[("ray-query", "layered-wboit", "spin 45 deg")] > cand[("ray-query", "layered-wboit", "spin 0 deg")]


def test_nan_inf_input_rejected(ctx):
    rs = rows(ctx, "bad-input")
    fields = {label: f for label, _, f in hc.bad_inputs()}
    assert len(fields) >= 14 * 3
    for r in rs:
        assert r["status"] == "rejected", (r["variant"], r["technique"], r.get("note"))
        assert fields[r["variant"]] in r["error"], (r["variant"], r["error"])
        assert r["leaked"] == 0


def test_no_nan_or_inf_reaches_any_output(ctx):
    for c in hc.CASES:
        for r in rows(ctx, c.key):
            if r["status"] == "ok":
                assert not r["nan_inf"], (c.key, r["variant"], r["technique"], r["mode"])
