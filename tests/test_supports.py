"""One answer to "can this technique run this configuration here": Technique.supports decides it,
and the renderer, a sweep's recorded status, `compare`'s printed notes and the README's table
all say what it says."""
import pandas as pd
import pytest

import techniques
from harness import compare as cmp
from harness import sweep
from harness.workload import SceneSpec, build_scene
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer


def test_modes_are_the_kinds_own():
    for cls in techniques.all_techniques():
        assert cls.modes == (cls.blend_modes if cls.kind == "decals" else cls.falloffs)
    assert techniques.get("decals", "deferred-decals").modes == ("ordered",)
    assert "physical" not in techniques.get("lights", "clustered").modes


@pytest.mark.parametrize("kind, name, cfg, words", [
    ("decals", "deferred-decals", {"blend": "layered-wboit"}, "does not support blend mode 'layered-wboit'"),
    ("decals", "deferred-decals", {"blend": "ordered", "shading": "forward"}, "does not support shading path 'forward'"),
    ("lights", "clustered", {"falloff": "physical"}, "does not support falloff 'physical'"),
    ("lights", "light-volumes", {"falloff": "windowed", "shading": "visibility-buffer"},
     "does not support shading path 'visibility-buffer'"),
])
def test_refusals_name_the_technique_and_what_it_supports(ctx, kind, name, cfg, words):
    reason = techniques.get(kind, name).supports(cfg, ctx.info)
    assert reason.startswith(f"{kind} technique {name!r} {words}") and "(supports: " in reason
    assert not reason.device
    with pytest.raises(TechniqueError) as exc:  # the renderer refuses with the same words
        Renderer(ctx, build_scene(SceneSpec(decals=2, lights=2, width=16, height=16)),
                 FrameConfig(**{"decals": "none", "lights": "none", kind: name, **cfg}))
    assert str(exc.value) == reason


def test_what_runs_is_not_refused(ctx):
    assert techniques.get("decals", "brute-force").supports({"blend": "layered-wboit", "shading": "forward"},
                                                            ctx.info) is None
    assert techniques.get("lights", "clustered").supports({"falloff": "paper"}, ctx.info) is None


class _NoFeature:
    """A device lacking every feature: the refusal is the device's, not the configuration's."""
    name = "no-device"

    def why_not(self, feature):
        return f"no-device does not support {feature}"


def test_a_device_refusal_says_so():
    cls = next(c for c in techniques.all_techniques() if c.requires)
    reason = cls.supports({}, _NoFeature())
    assert reason == f"{cls.kind} technique {cls.name!r} cannot run here: no-device does not support {cls.requires[0]}"
    assert reason.device


def test_the_sweep_records_what_supports_says(ctx, tmp_path):
    spec = {"name": "supports", "protocol": {"warmup": 0, "frames": 1, "rounds": 1, "error": False, "counters": False},
            "fixed": {"resolution": "16x16", "decals": 2, "lights": 0, "light_technique": "none",
                      "decal_technique": "deferred-decals"},
            "axes": {"blend": ["ordered", "layered-wboit"], "shading": ["deferred", "forward"]}}
    sweep.run_sweep(sweep.parse_spec(spec), tmp_path, log=lambda *a: None, ctx=ctx, progress=False,
                    make_plots=False)
    df = pd.read_csv(tmp_path / "results.csv")
    cls = techniques.get("decals", "deferred-decals")
    seen = set()
    for _, row in df.drop_duplicates("point_id").iterrows():
        reason = cls.supports({"blend": row["blend"], "shading": row["shading"]}, ctx.info)
        assert row["status"] == ("ok" if reason is None else f"unsupported: {reason}"), row.to_dict()
        seen.add(row["status"] == "ok")
    assert seen == {True, False}  # both answers were checked


def test_compare_prints_what_supports_says(ctx, monkeypatch):
    # Three techniques keep it to one render; their refusals cover mode and shading path.
    chosen = [techniques.get("decals", "deferred-decals"), techniques.get("lights", "clustered"),
              techniques.get("lights", "light-volumes")]
    monkeypatch.setattr(techniques, "all_techniques", lambda: chosen)
    scene = build_scene(SceneSpec(decals=3, lights=3, width=16, height=16))
    rows = cmp.compare(ctx, scene, frames=1, falloff="physical", shading=("deferred", "forward"))
    text = " ".join(cmp.format_table(rows).split())  # the notes are wrapped to the terminal
    assert len(rows) == 6  # deferred-decals ordered, the two light techniques physical; two paths each
    for row in rows:
        cls = techniques.get(row["kind"], row["technique"])
        reason = cls.supports({cls.mode_key: row["mode"], "shading": row["shading"]}, ctx.info)
        assert row["status"] == ("ok" if reason is None else f"unsupported: {reason}"), row
        if reason is not None:
            assert f"unsupported: {reason}" in text
    assert {r["status"] == "ok" for r in rows} == {True, False}


def test_the_readme_table_lists_every_technique_with_the_needs_it_declares():
    import re
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = text.split("\n## Techniques\n", 1)[1].split("\n## ", 1)[0]
    listed = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 6 and cells[0] in ("decals", "lights"):
            for name in re.findall(r"`([^`]+)`", cells[1]):
                listed[(cells[0], name)] = cells[5]
    for cls in techniques.all_techniques():
        needs = listed.get((cls.kind, cls.name))
        assert needs is not None, f"README's technique table has no row for {cls.kind}/{cls.name}"
        if needs == "as for decals":
            needs = listed[("decals", cls.name)]
        assert needs == (", ".join(f"`{r}`" for r in cls.requires) or "—"), (cls.kind, cls.name, needs)
