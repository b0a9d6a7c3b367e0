"""No one-time cost inside the timed frames, proved without a clock: a small count sweep runs twice
in one process while every Vulkan call and every SPIR-V load is watched (tests/vk_watch.py).
Between the start of the first measured frame and the end of the last (harness.timing's
`measured_frames`) a point may only do what every frame does; pipelines, shader modules, memory,
descriptor sets, command-buffer recording and static uploads belong to its set-up. The second
run compiles no shader: the SPIR-V of the first is reused.

Per-frame work that is the technique's own stays allowed, because it is what the frame costs:
  submitting the recorded command buffer and waiting for its fence (PER_FRAME, the only Vulkan
  calls a timed frame makes), reading the frame's timestamps back; a moving scene's update, the
  host's numpy work written into the upload ring mapped at set-up (no Vulkan call: the ring's
  copies are recorded in the frame's command buffer); a rebuild or refit of an acceleration
  structure, a command buffer recorded at set-up that the frame index picks.
"""
import contextvars
import shutil

import pytest

from harness import sweep, timing
import harness.measure as measure
from vk_watch import watch_shaders, watch_vulkan

# The Vulkan calls of one frame: submit, wait on the fence and reset it, read the timestamps (and
# the pipeline statistics, which the frame's Renderer reads only when asked).
PER_FRAME = {"vkQueueSubmit", "vkWaitForFences", "vkResetFences", "vkGetQueryPoolResults"}

PROTOCOL = {"warmup": 1, "frames": 3, "rounds": 1, "error": False}
DECALS = {"name": "decal-counts", "protocol": PROTOCOL,
          "fixed": {"resolution": "32x24", "lights": 0, "light_technique": "none", "decal_size": 1.0},
          "axes": {"decals": [8, 64],
                   "decal_technique": ["brute-force", "clustered", "deferred-decals", "implicit-grid", "z-binning",
                                       "tiled-2.5d", "software-bvh", "ray-query"]}}
LIGHTS = {"name": "light-counts", "protocol": PROTOCOL,
          "fixed": {"resolution": "32x24", "decals": 0, "decal_technique": "none", "light_intensity": 0.05},
          "axes": {"lights": [8, 64], "light_technique": ["clustered", "light-volumes", "ray-query"]}}
# a moving scene: the ring's upload every frame, ray-query's refit and rebuild variants
MOVING = {"name": "moving", "protocol": dict(PROTOCOL, frames=4),
          "fixed": {"resolution": "32x24", "lights": 0, "light_technique": "none", "decal_size": 0.5,
                    "moving": 1.0, "travel": 1.0, "blend": "layered-wboit"},
          "decal_params": {"ray-query": {"update": "refit", "rebuild_every": 2}},
          "axes": {"decals": [8, 64], "decal_technique": ["ray-query", "clustered"]}}

POINT = contextvars.ContextVar("point", default=None)    # the configuration being timed
TIMED = contextvars.ContextVar("timed", default=False)   # inside measured_frames


class Watch:
    def __init__(self):
        self.run = 0
        self.timed: dict[int, list[str]] = {}       # run -> labels of the points whose frames were timed
        self.inside: list[tuple[int, str, str]] = []  # (run, point, call) made inside the timed frames
        self.compiled: dict[int, list[str]] = {}    # run -> shaders glslang compiled
        self.per_frame = 0                          # PER_FRAME calls seen inside: the watch sees the frames

    def call(self, name):
        if TIMED.get():
            if name in PER_FRAME:
                self.per_frame += 1
            else:
                self.inside.append((self.run, POINT.get(), name))

    def load(self, name):
        if TIMED.get():
            self.inside.append((self.run, POINT.get(), f"shader {name}"))

    def compile(self, name):
        self.compiled.setdefault(self.run, []).append(name)


@pytest.fixture
def watch(monkeypatch):
    w = Watch()
    watch_vulkan(monkeypatch, w.call, prefixes=("vk",))
    watch_shaders(monkeypatch, w.load, w.compile)
    timed, frames = measure.timed, timing.measured_frames

    def watched_timed(ctx, scene, cfg, *a, **kw):
        label = f"{cfg.decals}/{cfg.lights} {len(scene.decals)}d {len(scene.lights)}l"  # a checked FrameConfig
        token = POINT.set(label)
        try:
            return timed(ctx, scene, cfg, *a, **kw)
        finally:
            POINT.reset(token)

    def watched_frames(*a, **kw):
        w.timed.setdefault(w.run, []).append(POINT.get())
        token = TIMED.set(True)
        try:
            return frames(*a, **kw)
        finally:
            TIMED.reset(token)

    monkeypatch.setattr(measure, "timed", watched_timed)
    monkeypatch.setattr(timing, "measured_frames", watched_frames)
    return w


def _sweep(ctx, spec: dict, out):
    path = sweep.run_sweep(sweep.parse_spec(spec, "test"), out, ctx=ctx, progress=False, make_plots=False,
                           log=lambda *a: None)
    import pandas as pd
    status = pd.read_csv(path).drop_duplicates("point_id")["status"]
    assert (status == "ok").all(), list(status)  # every point was timed: the check is not vacuous
    return len(status)


@pytest.mark.parametrize("spec", [DECALS, LIGHTS, MOVING], ids=lambda s: s["name"])
def test_timed_frames_do_no_one_time_work(ctx, tmp_path, monkeypatch, watch, spec):
    if shutil.which("glslangValidator"):  # a cold cache: the first run compiles, the second must not
        monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "spirv"))
    for run in (1, 2):
        watch.run = run
        points = _sweep(ctx, spec, tmp_path / f"run{run}")
        assert len(watch.timed.get(run, [])) == points, watch.timed
    assert watch.per_frame, "the watcher saw no frame being submitted"
    assert not watch.inside, f"one-time work inside the timed frames: {sorted(set(watch.inside))[:20]}"
    if shutil.which("glslangValidator"):
        assert watch.compiled.get(1), "the watcher saw no compilation in a cold cache"
    assert not watch.compiled.get(2), f"the second run compiled {sorted(set(watch.compiled[2]))}"


def test_the_watcher_sees_an_allocation_in_a_timed_frame(ctx, watch, monkeypatch):
    """The check can fail: a frame that allocates a buffer and loads a shader is caught."""
    from harness.gpu import compile_file
    from harness.render.frame import Renderer
    from harness.workload import SceneSpec, build_scene
    render = Renderer.render

    def leaky(self, n=1):
        self.ctx.buffer(16).release()
        compile_file("gbuffer.vert", self.shader_defines())
        return render(self, n)

    scene = build_scene(SceneSpec(decals=8, lights=0, width=32, height=24))
    with measure.renderer(ctx, scene, decals="deferred-decals", lights="none") as r:
        monkeypatch.setattr(Renderer, "render", leaky)
        measure.time_frames(r, measure.Protocol(warmup=1, frames=2))
    calls = {name for _, _, name in watch.inside}
    assert {"vkCreateBuffer", "vkAllocateMemory", "shader gbuffer.vert"} <= calls, calls
