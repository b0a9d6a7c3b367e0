"""The one pre-flight check: a configuration a technique cannot run is refused before anything is
allocated, with the same reason in a sweep's status row, in `compare` and from the renderer."""
import contextlib
import io
import json

import pandas as pd
import pytest

from harness import sweep
from harness.cli import main as cli
from harness.render.frame import FrameConfig, Renderer
from techniques.base import TechniqueError
from vk_watch import watch_vulkan

# (decal technique, its params, light technique, its params, frame settings) that no device runs:
# each was refused in a constructor, after the frame's resources were built
REFUSED = {
    "implicit-grid morton, ordered": ("implicit-grid", {"order": "morton"}, "none", {}, {"blend": "ordered"}),
    "z-binning depth, ordered": ("z-binning", {"order": "depth"}, "none", {}, {"blend": "ordered"}),
    "light-volumes icosahedron, paper": ("none", {}, "light-volumes", {"proxy": "icosahedron"},
                                        {"falloff": "paper"}),
}
RUNS = ("implicit-grid", {"order": "morton"}, "none", {}, {"blend": "layered-wboit"})


@pytest.fixture
def vk_calls(monkeypatch):
    """A list that receives the name of every Vulkan object creation and memory allocation."""
    calls = []
    watch_vulkan(monkeypatch, calls.append)
    return calls


def _spec(decals, dp, lights, lp, frame):
    return {"name": "refused", "protocol": {"warmup": 0, "frames": 1, "rounds": 1, "error": False},
            "fixed": {"resolution": "16x16", "decals": 4, "lights": 2, "decal_technique": decals,
                      "light_technique": lights, **frame},
            "decal_params": {decals: dp} if dp else {}, "light_params": {lights: lp} if lp else {}}


def _sweep_status(ctx, tmp_path, case) -> str:
    df = pd.read_csv(sweep.run_sweep(sweep.parse_spec(_spec(*case)), tmp_path, ctx=ctx, progress=False,
                                     make_plots=False, log=lambda *a: None))
    return df["status"].iloc[0]


@pytest.mark.parametrize("case", REFUSED.values(), ids=REFUSED.keys())
def test_a_sweep_records_the_refusal_and_allocates_nothing(ctx, tmp_path, vk_calls, case):
    before = ctx.live_resources
    status = _sweep_status(ctx, tmp_path / "refused", case)
    assert status.startswith("unsupported: ") and "failed" not in status, status
    assert vk_calls == [] and ctx.live_resources == before
    # the counting sees a point that runs: its resources are made (and released)
    assert _sweep_status(ctx, tmp_path / "runs", RUNS) == "ok"
    assert "vkAllocateMemory" in vk_calls and ctx.live_resources == before


@pytest.mark.parametrize("case", REFUSED.values(), ids=REFUSED.keys())
def test_the_renderer_refuses_the_same_before_allocating(ctx, tmp_path, vk_calls, case):
    from harness.workload import SceneSpec, build_scene
    decals, dp, lights, lp, frame = case
    scene = build_scene(SceneSpec.of({"resolution": "16x16", "decals": 4, "lights": 2}), ctx)
    del vk_calls[:]
    before = ctx.live_resources
    cfg = FrameConfig(decals=decals, lights=lights, decal_params=dp, light_params=lp, **frame)
    with pytest.raises(TechniqueError) as err:
        Renderer(ctx, scene, cfg)
    assert vk_calls == [] and ctx.live_resources == before
    assert f"unsupported: {err.value}" == _sweep_status(ctx, tmp_path, case)


def test_compare_shows_the_sweeps_reason(ctx, tmp_path):
    case = REFUSED["implicit-grid morton, ordered"]
    out = tmp_path / "c.json"
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli(["compare", "--decals", "4", "--lights", "0", "--resolution", "16x16", "--frames", "1",
                    "--param", "decals.implicit-grid.order=morton", "--json", str(out)]) == 0
    rows = {(r["technique"], r["mode"]): r["status"] for r in json.loads(out.read_text())["rows"]}
    assert rows[("implicit-grid", "layered-wboit")] == "ok"
    assert rows[("implicit-grid", "ordered")] == _sweep_status(ctx, tmp_path / "s", case)
