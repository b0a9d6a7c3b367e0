"""One timing path: every command that prints a time (`render`, `compare`, a sweep, the
regression gate's worker) takes it from frames rendered with the work counters off; counters and
images come from an extra untimed frame. A watcher records every frame rendered inside the one
timing loop (harness.measure.time_frames) and whether that frame's Renderer ran the counters."""
import contextlib
import contextvars
import io

import pytest

import harness.measure as measure
from harness.cli import main as cli
from harness.render.frame import Renderer

TIMING = contextvars.ContextVar("timing", default=False)
SMALL = ["--decals", "20", "--lights", "6", "--resolution", "48x32", "--frames", "2"]


@pytest.fixture
def timed_frames(monkeypatch):
    """[(counters on, pass names)] of every frame rendered inside time_frames."""
    seen: list[tuple[bool, tuple[str, ...]]] = []
    loop, render = measure.time_frames, Renderer.render

    def watched_loop(r, protocol):
        token = TIMING.set(True)
        try:
            return loop(r, protocol)
        finally:
            TIMING.reset(token)

    def watched_render(self, n=1):
        frames = render(self, n)
        if TIMING.get():
            seen.extend((bool(self.cfg.counters), tuple(f)) for f in frames)
        return frames

    monkeypatch.setattr(measure, "time_frames", watched_loop)
    monkeypatch.setattr(Renderer, "render", watched_render)
    return seen


def _no_counters(seen):
    assert seen, "no frame was timed"
    on = [passes for counting, passes in seen if counting]
    assert not on, f"{len(on)} of {len(seen)} timed frames ran with the counters on"
    named = sorted({p for _, passes in seen for p in passes if "counters" in p})
    assert not named, f"timed frames recorded counters passes: {named}"


def test_the_watcher_sees_a_counting_frame(ctx, timed_frames):
    """The check can fail: a Renderer with counters on, timed directly, is caught."""
    from harness.workload import SceneSpec, build_scene
    scene = build_scene(SceneSpec(decals=20, lights=0, width=48, height=32))
    with measure.renderer(ctx, scene, decals="deferred-decals", lights="none", counters=True) as r:
        measure.time_frames(r, measure.Protocol(warmup=0, frames=2))
    with pytest.raises(AssertionError, match="counters"):
        _no_counters(timed_frames)


def test_render_times_frames_with_the_counters_off(tmp_path, timed_frames):
    with contextlib.redirect_stdout(io.StringIO()) as out:
        assert cli(["render", *SMALL, "--technique", "deferred-decals", "-o", str(tmp_path / "a.png")]) == 0
    _no_counters(timed_frames)
    assert "decal_overlaps" in out.getvalue()  # the counters still come, from the untimed frame


def test_compare_times_frames_with_the_counters_off(timed_frames):
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli(["compare", *SMALL]) == 0
    _no_counters(timed_frames)


def test_a_sweep_times_frames_with_the_counters_off(tmp_path, timed_frames):
    from harness.sweep import parse_spec, run_sweep
    spec = parse_spec({"name": "one", "protocol": {"warmup": 1, "frames": 2, "rounds": 1, "error": False},
                       "fixed": {"resolution": "48x32", "lights": 0, "light_technique": "none", "decals": 20},
                       "axes": {"decal_technique": ["deferred-decals", "clustered"]}}, "test")
    run_sweep(spec, tmp_path / "s", progress=False, make_plots=False, log=lambda *a: None)
    _no_counters(timed_frames)


def test_the_gate_worker_times_frames_with_the_counters_off(timed_frames):
    from harness.regress_matrix import matrix
    from harness.regress_worker import Worker
    w = Worker()
    try:
        setup = w.setup(matrix("quick"), [])
        for key in setup["points"]:
            w.time(key, warmup=1, frames=2)
    finally:
        w.close()
    _no_counters(timed_frames)
