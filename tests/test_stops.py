"""A storm of stops: SIGTERM and SIGINT at random moments (while importing, building the scene,
between a frame's submit and its wait, while a sweep commits) into real `render` and `sweep`
processes. Every one must end with its one line and its exit status (143 for SIGTERM, 130 for
SIGINT), never with a crash, and leave no lock or temporary file behind. Before the device was
waited for on a stop, a stop in flight crashed in vkDestroyPipeline (exit -11, no message)."""
import random
import re
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from harness import stops
from harness.scene import builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights

from sweep_folders import cli_env

STOPS = 30
# Long enough that no process finishes before its stop (10000 frames take seconds here).
RENDER = ["render", "--resolution", "16x8", "--decals", "4", "--lights", "2", "--frames", "10000"]
SPEC = """
name = "storm"
[protocol]
warmup = 0
frames = 2
rounds = 1000
error = false
counters = false
[fixed]
resolution = "16x8"
lights = 2
[axes]
decals = [1, 4]
"""
LAST_LINE = re.compile(r"^decalbench( render| sweep)?: (terminated|interrupted)(; rerun the same command to continue)?$")


def _schedule(seed=36):
    """(command, signal, delay) for each stop: a seeded mix, so a failure can be replayed. The
    delays start after the stop handlers are wired (the interpreter's own start-up, before any
    of the suite's code runs, is not the suite's to answer for)."""
    rng = random.Random(seed)
    # Most stops land in a render's frame loop (from about 1.5 s on), where a stop between a
    # frame's submit and its wait is caught about once in ten; the rest while starting up.
    return [(rng.choice(("render", "render", "sweep")), rng.choice((signal.SIGTERM, signal.SIGINT)),
             rng.choice((rng.uniform(0.15, 1.5), rng.uniform(1.5, 4.0), rng.uniform(1.5, 4.0)))) for _ in range(STOPS)]


def _one_stop(tmp_path, i, command, sig, delay):
    folder = tmp_path / f"s{i}"
    folder.mkdir()
    if command == "render":
        args = [*RENDER, "-o", str(folder / "r.png")]
    else:
        (folder / "storm.toml").write_text(SPEC)
        args = ["sweep", str(folder / "storm.toml"), "--out", str(folder / "out"), "--no-plots", "--no-progress"]
    p = subprocess.Popen([sys.executable, "-m", "harness.entry", *args], env=cli_env(), cwd=folder,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    left = sorted(q.name for q in folder.rglob("*") if q.name == "sweep.lock" or q.name.endswith(".tmp"))
    return command, sig, delay, p.returncode, err, left


def test_a_storm_of_stops_ends_each_with_its_line_and_status(tmp_path):
    t0 = time.perf_counter()
    # A child inherits an ignored SIGINT (the suite run as a shell's background job, or under
    # nohup) and would never see the stops sent here; a handled one is reset to the default at exec.
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with ThreadPoolExecutor(max_workers=2) as pool:  # two at a time: the machine has few cores
            runs = list(pool.map(lambda a: _one_stop(tmp_path, *a), [(i, *s) for i, s in enumerate(_schedule())]))
    finally:
        signal.signal(signal.SIGINT, old)
    bad = []
    for command, sig, delay, rc, err, left in runs:
        lines = err.strip().splitlines()
        want = 143 if sig == signal.SIGTERM else 130
        why = ("crashed" if rc < 0 else f"exit {rc}, not {want}" if rc != want
               else "a traceback" if "Traceback" in err or "Exception ignored" in err
               else "no stop line last" if not lines or not LAST_LINE.match(lines[-1])
               else f"left {left}" if left else None)
        if why:
            bad.append(f"{command} {sig.name} after {delay:.2f} s: {why}: {err.strip()[-400:]!r}")
    assert not bad, "\n".join(bad)
    assert {c for c, *_ in runs} == {"render", "sweep"} and {s for _, s, *_ in runs} == {signal.SIGTERM, signal.SIGINT}
    assert time.perf_counter() - t0 < 120  # the storm must stay a quick test


def test_a_stop_between_submit_and_wait_frees_nothing_the_frame_uses(ctx, monkeypatch):
    """The storm's crash made certain: the stop is raised as the submit returns, the frame still
    running. The validation layer (on in these tests) reports any object destroyed while a
    submitted frame uses it, so the renderer must wait for the device before releasing."""
    from harness.render.frame import FrameConfig, Renderer
    scene = builtin_scene("floor", width=64, height=32)
    scene = with_lights(with_decals(scene, scatter_decals(scene, 20, seed=1)), scatter_lights(scene, 4, seed=1))

    def stopped_before_the_wait():
        raise stops.Terminated()

    with pytest.raises(stops.Terminated):
        with Renderer(ctx, scene, FrameConfig()) as r:
            monkeypatch.setattr(ctx, "wait", stopped_before_the_wait)
            r.render(1)
    monkeypatch.undo()
    assert not ctx.in_flight  # released after the device was idle, and the fence is ready again
    with Renderer(ctx, scene, FrameConfig()) as r:  # the context still renders
        r.render(1)
        assert r.image().shape[:2] == (32, 64)


def test_a_stop_python_dropped_is_raised_again(monkeypatch):
    """A stop raised where Python only prints "Exception ignored" (a __del__, a weakref callback)
    is remembered; the command line raises it again at its next check."""
    monkeypatch.setattr(stops, "_asked", None)
    stops.check()  # nothing asked: nothing raised
    with pytest.raises(stops.Terminated):
        try:
            stops._on_sigterm(signal.SIGTERM, None)
        finally:
            signal.signal(signal.SIGTERM, stops._on_sigterm)  # the handler puts the default back
    with pytest.raises(stops.Terminated):  # dropped, then asked for again
        stops.check()
    stops.handled()
    stops.check()
