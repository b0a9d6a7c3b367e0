"""`decalbench compare`: which technique ran for the other kind, a table a terminal shows, strict
JSON, CSV, images per row, and shading paths checked before any work."""
import json
import re

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from harness import compare as cmp
from harness.cli import main as cli

SMALL = ["--decals", "20", "--lights", "6", "--resolution", "48x32", "--frames", "2"]


def _strict(text):
    """json.loads that refuses Infinity / NaN, as any strict JSON parser does."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    out = d / "c.json"
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli(["compare", *SMALL, "--json", str(out), "--csv", str(d / "c.csv"), "--images", str(d / "img")])
    return rc, buf.getvalue(), d


def test_default_isolates_the_kind_and_names_the_other(default_run):
    rc, text, d = default_run
    assert rc == 0
    doc = _strict((d / "c.json").read_text())
    assert doc["schema_version"] == cmp.SCHEMA_VERSION and doc["other"] == "none"
    ok = [r for r in doc["rows"] if r["status"] == "ok"]
    assert {r["kind"] for r in ok} == {"decals", "lights"}
    assert all(r["other"] == "none" for r in doc["rows"])
    lights = [r for r in ok if r["kind"] == "lights"]
    decals = [r for r in ok if r["kind"] == "decals"]
    # a light row did no decal work and a decal row no light work: their times are their own kind's
    assert all(r["decals"] == "none" and r["decal_candidates"] == 0 and r["light_overlaps"] > 0 for r in lights)
    assert all(r["lights"] == "none" and r["light_candidates"] == 0 and r["decal_candidates"] > 0 for r in decals)
    assert "other kind: none" in text


def test_table_fits_a_terminal_with_spread(default_run):
    rc, text, _ = default_run
    lines = text.splitlines()
    assert max(len(s) for s in lines) <= cmp.WIDTH, max(lines, key=len)
    assert "NaN" not in text and "nan" not in text
    head = next(s for s in lines if s.startswith("kind"))
    for col in ("other", "geometry", "own passes", "shading", "total", "cand/ovl", "max_abs"):
        assert col in head
    for col in ("×fastest", "verdict"):
        assert col in head
    row = next(s for s in lines if s.startswith("lights") and "clustered" in s)
    # the total as median (p5–p95), the other kind named, a verdict
    assert " none " in row and re.search(r"\d \([\d.]+–[\d.]+\)", row), row
    assert re.search(r"\b(agrees|approximate|differs \d+px)$", row), row
    assert "frame/gbuffer" in text and "frame/total" in text  # the README's pass names
    assert "machine: " in text and "code: commit " in text


def test_rows_are_ranked_and_judged(default_run):
    _, text, d = default_run
    doc = _strict((d / "c.json").read_text())
    for key in ("device", "driver", "cpu", "os", "python", "numpy", "vulkan_package", "vulkan_loader", "commit"):
        assert doc["machine"].get(key), key
    assert doc["commit"] == doc["machine"]["commit"]
    for kind in ("decals", "lights"):
        ok = [r for r in doc["rows"] if r["kind"] == kind and r["status"] == "ok"]
        medians = [r["total:median"] for r in ok]
        assert medians == sorted(medians), kind  # fastest first
        assert ok[0]["ratio_to_fastest"] == 1.0 and ok[0]["same_as_fastest"]
        assert all(r["ratio_lo"] <= r["ratio_to_fastest"] <= r["ratio_hi"] for r in ok)
        assert all(len(r["frame_ms"]) == r["frames"] for r in ok)
    verdicts = {r["technique"] + "/" + r["mode"]: r["agreement"] for r in doc["rows"] if r["status"] == "ok"}
    assert verdicts["brute-force/ordered"] == "agrees"  # the reference against itself


def test_the_verdict_follows_the_tests_rule():
    from harness.metrics import MAX_ABS_TOL, agreement
    px = 1000
    assert agreement({"max_abs": MAX_ABS_TOL, "bad_pixels": 5, "max_abs_vs_exact": 0.0}, px, "ordered") == "agrees"
    assert agreement({"max_abs": 0.5, "bad_pixels": 7}, px, "ordered") == "differs (7 px over the tolerance)"
    assert agreement({"max_abs": 0.0, "bad_pixels": 6}, px, "ordered").startswith("differs")  # > 0.5 % of 1000
    assert agreement({"max_abs": 0.0, "bad_pixels": 0, "max_abs_vs_exact": 0.2}, px, "paper") == "approximate (paper)"
    assert agreement({}, px, "ordered") == "not checked"


def test_sub_pixel_work_is_warned_once_per_table(capsys):
    assert cli(["compare", "--decals", "4", "--decal-size", "0.01", "--resolution", "32x18", "--frames", "1"]) == 0
    err = capsys.readouterr().err
    assert err.count("true overlaps per decal") == 1, err


def test_json_keeps_the_full_row_and_null_for_infinite_psnr(default_run):
    _, _, d = default_run
    rows = _strict((d / "c.json").read_text())["rows"]
    ref = next(r for r in rows if r["kind"] == "decals" and r["technique"] == "brute-force"
               and r["mode"] == "ordered")
    assert ref["psnr"] is None and ref["rmse"] == 0  # identical to itself: infinite PSNR written as null
    for key in ("frame/total:median", "frame/total:p5", "frame/total:p95", "frame/gbuffer:median",
                "flip", "rmse_vs_exact", "decal_false_positives"):
        assert key in ref, key
    cl = next(r for r in rows if r["kind"] == "lights" and r["technique"] == "clustered")
    assert cl["frame/lights/binning:p5"] <= cl["frame/lights/binning:median"] <= cl["frame/lights/binning:p95"]
    assert cl["own:passes"] == "lights/binning lights/sort" and cl["own:median"] > 0


def test_csv_and_images_one_per_row(default_run):
    _, _, d = default_run
    rows = _strict((d / "c.json").read_text())["rows"]
    df = pd.read_csv(d / "c.csv")
    assert len(df) == len(rows) and "frame/total:median" in df and "other" in df
    ok = [r for r in rows if r["status"] == "ok"]
    files = sorted(p.name for p in (d / "img").iterdir())
    assert files == sorted(cmp.image_name(r) for r in ok)
    ref = np.asarray(Image.open(d / "img" / cmp.image_name(ok[0])))
    assert ref.shape[:2] == (32, 48) and ref.std() > 0


def test_other_brute_force_puts_the_other_kind_back(tmp_path, capsys):
    out = tmp_path / "new" / "c.json"  # a folder that does not exist yet is made
    assert cli(["compare", "--decals", "10", "--lights", "4", "--resolution", "32x18", "--frames", "1",
                "--other", "brute-force", "--json", str(out)]) == 0
    rows = [r for r in _strict(out.read_text())["rows"] if r["status"] == "ok"]
    lights = [r for r in rows if r["kind"] == "lights"]
    assert lights and all(r["decals"] == "brute-force" and r["decal_candidates"] > 0 for r in lights)
    assert all(r["other"] == "brute-force" for r in rows)


@pytest.mark.parametrize("args, words", [
    (["--shading", "raster"], ["raster", "deferred, forward, visibility-buffer"]),
    (["--shading", "deferred,vbuffer"], ["vbuffer", "visibility-buffer"]),
    (["--other", "light-volumes"], ["light-volumes", "not a decals technique"]),
    (["--other", "nope"], ["nope", "registered lights"]),
])
def test_bad_choices_are_errors(args, words, capsys):
    assert cli(["compare", "--decals", "5", "--lights", "2", "--resolution", "16x9", "--frames", "1", *args]) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err


def test_strict_json_helper():
    doc = cmp.finite({"a": float("inf"), "b": [np.float32("nan"), np.int64(3)], "c": 1.5})
    assert _strict(json.dumps(doc, allow_nan=False)) == {"a": None, "b": [None, 3], "c": 1.5}
