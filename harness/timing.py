"""The frame-timing protocol of a measurement: warm up until the GPU is in a steady state, then
take the measured frames within a time budget.

Why not a fixed warm-up count: on the lent NVIDIA GPU the clocks ramp up over the first ~8
frames of every point (a G-buffer pass at 17.6 ms, then 3.07 ms), so 2 warm-up frames left most
samples of small points in the slow state. Warm-up therefore runs until `window` consecutive
frames agree within `tol` (relative spread of their frame/total) and at least `min_ms` of GPU
time has passed, with `min_frames` as a floor and `max_s` of wall time as a cap; whether it
converged is recorded beside the samples, never assumed.

Everything a point does once (pipelines, shader modules, memory, descriptor sets, command
buffers, static uploads) is made before `warm_up`; `measured_frames` is the one loop whose frames
are the samples, and it only submits what was recorded (tests/test_no_setup_in_timed_frames.py
watches the Vulkan calls made inside it).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from harness.config import PROTOCOL
from harness.constants import WARMUP_WINDOW

TOTAL = "frame/total"


@dataclass(frozen=True)
class WarmUp:
    frames: int        # frames rendered
    converged: bool    # the last `window` frames agreed within `tol`
    spread: float      # relative spread (max - min) / median of the last window
    last_ms: float     # frame/total of the last warm-up frame


def warm_up(render_one, min_frames: int = PROTOCOL["warmup"].default, min_ms: float = PROTOCOL["warmup_ms"].default,
            window: int = WARMUP_WINDOW, tol: float = PROTOCOL["warmup_tol"].default,
            max_s: float = PROTOCOL["warmup_max_s"].default) -> WarmUp:
    """render_one() renders one frame and returns its pass times (ms, with frame/total); the
    defaults are the declared [protocol] keys' (harness.config PROTOCOL)."""
    times: list[float] = []
    t0 = time.perf_counter()
    spread = float("inf")
    if min_frames <= 0 and min_ms <= 0:
        return WarmUp(0, False, spread, float("nan"))
    while True:
        times.append(float(render_one()[TOTAL]))
        if len(times) >= window:
            last = sorted(times[-window:])
            mid = last[len(last) // 2]
            spread = (last[-1] - last[0]) / mid if mid > 0 else 0.0
            if len(times) >= min_frames and sum(times) >= min_ms and spread <= tol:
                return WarmUp(len(times), True, spread, times[-1])
        if time.perf_counter() - t0 > max_s:
            return WarmUp(len(times), False, spread, times[-1])


def frame_budget(frames: int, frame_ms: float, max_s: float | None, at_least: int = 3) -> int:
    """Measured frames for one (point, round): `frames`, fewer when that many would take longer
    than max_s of GPU time (never fewer than `at_least`, nor more than asked for)."""
    if not max_s or not frame_ms or frame_ms <= 0:
        return frames
    return max(min(frames, at_least), min(frames, int(max_s * 1e3 / frame_ms)))


def measured_frames(render, frames: int, max_s: float | None) -> list[dict]:
    """The measured frames: render(n) renders the next n frames and returns their pass times
    (ms, with frame/total). The first frame sets the budget (frame_budget), the rest follow it."""
    first = render(1)
    n = frame_budget(max(frames, 1), first[0][TOTAL], max_s)
    return first + (render(n - 1) if n > 1 else [])
