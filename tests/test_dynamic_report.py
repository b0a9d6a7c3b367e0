"""decalbench dynamic-report on a sweep that runs both motion paths: the update's parts (upload,
motion, sort, boxes) per point, host against GPU motion side by side, and the generated part of
a page (--doc) between its markers."""
import pandas as pd
import pytest

from harness import dynamic_report, sweep


@pytest.fixture(scope="module")
def both_paths(ctx, tmp_path_factory):
    out = tmp_path_factory.mktemp("motion-sweep")
    spec = sweep.parse_spec({
        "name": "motion-paths", "protocol": {"warmup": 0, "frames": 2, "rounds": 1, "error": False},
        "fixed": {"resolution": "32x18", "lights": 0, "light_technique": "none",
                  "blend": "layered-wboit", "decal_technique": "ray-query", "moving": 1.0},
        "axes": {"decals": [20, 40], "motion": ["host", "gpu"]}})
    sweep.run_sweep(spec, out, ctx=ctx, progress=False, make_plots=False, log=lambda *a: None)
    return out


def test_the_update_counts_the_motion_and_boxes_passes(both_paths):
    df = pd.read_csv(both_paths / "results.csv", dtype={"point_id": str})
    samples = pd.read_csv(both_paths / "samples.csv", dtype={"point_id": str})
    upd = dynamic_report.with_update(df, samples)
    ok = upd[upd["status"] == "ok"]
    gpu = ok[ok["motion"] == "gpu"]
    assert {"frame/motion", "frame/decals/sort", "frame/decals/boxes", "host/update"} <= set(gpu["pass"])
    # per point, frame/update is at least its motion, sort, boxes and build passes together (medians
    # of per-frame sums against sums of medians: compared on the mean, which adds up exactly)
    for pid, g in gpu.groupby("point_id"):
        mean = g.set_index("pass")["mean"]
        parts = mean[["frame/motion", "frame/decals/sort", "frame/decals/boxes", "frame/decals/build"]].sum()
        assert abs(mean["frame/update"] - parts) < 1e-6 * max(1.0, parts), pid


def test_the_report_shows_both_paths(both_paths):
    dynamic_report.report(both_paths)
    text = (both_paths / "dynamic.md").read_text()
    header = next(line for line in text.splitlines() if line.startswith("| configuration | decals | moving"))
    assert all(f"{p} ms" in header for p in ("upload", "motion", "sort", "boxes", "host"))
    assert "motion=gpu" in text and "motion=host" in text
    side = text.split("## Host against GPU motion")[1]
    rows = [line for line in side.splitlines() if line.startswith("| ray-query")]
    assert len(rows) == 2  # one per count, both paths in each
    assert all("—" not in r for r in rows), rows


def test_doc_gets_the_tables_between_its_markers(both_paths, tmp_path):
    begin, end = dynamic_report.DOC_MARKERS
    doc = tmp_path / "page.md"
    doc.write_text(f"# Page\n\nbefore\n{begin}\nold numbers\n{end}\nafter\n")
    dynamic_report.write_doc(doc, [both_paths])
    text = doc.read_text()
    assert "old numbers" not in text and text.startswith("# Page\n\nbefore\n") and text.endswith(f"{end}\nafter\n")
    assert "| ray-query" in text.split(begin)[1].split(end)[0]
    doc.write_text("# Page without markers\n")
    with pytest.raises(dynamic_report.ReportError, match="page.md: needs the line"):
        dynamic_report.write_doc(doc, [both_paths])
