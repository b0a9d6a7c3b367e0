"""The scene cache keeps each entry with a checksum of its content: an entry edited (another
scale, another camera) or damaged is named, discarded and computed again, never used."""
import json

import numpy as np
import pytest

from harness.scene import cache
from harness.workload import SceneSpec, build_scene

BOX = """v -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nv -0.2 0 -0.2\nv 0.2 0 -0.2\nv 0.2 0.5 -0.2\nv -0.2 0.5 -0.2
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\n"""


def _entries(folder):
    return [p for p in folder.glob("*.json") if not p.name.startswith("file-")]


@pytest.mark.parametrize("edit", ["scale", "camera", "garbage"])
def test_an_edited_cache_entry_is_named_discarded_and_rebuilt(ctx, tmp_path, monkeypatch, edit):
    monkeypatch.setenv("DECALBENCH_SCENE_CACHE", str(tmp_path / "cache"))
    mesh = tmp_path / "m.obj"
    mesh.write_text(BOX)
    spec = SceneSpec(scene=str(mesh), decals=20, width=64, height=36)
    first = build_scene(spec, ctx)
    (entry,) = _entries(tmp_path / "cache")
    stored = entry.read_text()
    doc = json.loads(stored)
    if edit == "garbage":
        entry.write_text(stored[:len(stored) // 2])
    else:
        held = doc.get("content", doc)  # the entry's values, wherever the file keeps them
        if edit == "scale":
            held["scale"] = 1e300
        else:
            held["camera"]["position"] = [40.0, 1.0, 0.0]
        entry.write_text(json.dumps(doc))
    again = build_scene(spec, ctx)
    assert again.scale == first.scale
    assert np.array_equal(again.camera.position, first.camera.position)
    said = [n for n in again.notes if n.startswith("scene cache:")]
    assert len(said) == 1 and str(entry) in said[0] and "discarded, computed again" in said[0], again.notes
    assert entry.read_text() == stored  # written again as this run computed it
    third = build_scene(spec, ctx)  # and taken from the cache from then on
    assert not [n for n in third.notes if n.startswith("scene cache:")]
    assert any("from the scene cache" in n for n in third.notes), third.notes
    assert cache.read_checked(entry.stem) == (json.loads(stored)["content"], None)
