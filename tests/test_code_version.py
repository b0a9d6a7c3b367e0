"""A measurement's code version covers the code that ran it: its technique and that technique's
bases, the Vulkan door, the measuring and timing loops; not another plug-in."""
from pathlib import Path

import pytest

from harness import measure

ROOT = Path(__file__).resolve().parent.parent
RT = {"decals": "ray-tracing-pipeline", "lights": "none"}


def _rel(files):
    return {str(p.resolve().relative_to(ROOT)) for p in files}


def test_the_files_are_the_import_closure_of_what_ran():
    files = _rel(measure.code_files(RT))
    for f in ("techniques/rt_pipeline.py", "techniques/ray_query.py",  # the base the pipeline flavour inherits
              "techniques/base.py", "harness/gpu/context.py", "harness/gpu/accel.py", "harness/measure.py",
              "harness/timing.py", "harness/render/frame.py", "harness/constants.py"):
        assert f in files, f
    assert "techniques/clustered.py" not in files  # another plug-in is not this measurement's code


@pytest.mark.parametrize("changed", ["techniques/ray_query.py", "harness/gpu/commands.py", "harness/timing.py"])
def test_a_change_in_a_base_or_below_moves_the_version(monkeypatch, changed):
    before = measure.code_version(RT, {"shader-key"})
    target = (ROOT / changed).resolve()
    read = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda p: read(p) + (b"# edited\n" if p.resolve() == target else b""))
    assert measure.code_version(RT, {"shader-key"}) != before
    monkeypatch.undo()
    assert measure.code_version(RT, {"shader-key"}) == before


def test_another_plug_in_leaves_the_version_alone(monkeypatch):
    before = measure.code_version(RT, set())
    target = (ROOT / "techniques/clustered.py").resolve()
    read = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda p: read(p) + (b"# edited\n" if p.resolve() == target else b""))
    assert measure.code_version(RT, set()) == before
