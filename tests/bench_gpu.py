"""GPU benchmarks (pytest-benchmark, pedantic mode). Not part of the normal run; run with

    .venv/bin/python -m pytest tests/bench_gpu.py --benchmark-only --benchmark-enable

Host time is what pytest-benchmark measures; the GPU time per pass (median, p5, p95 of the
timestamp queries) and the device are reported in benchmark.extra_info (see --benchmark-json)."""
import time

import numpy as np
import pytest

from harness.workload import SceneSpec, build_scene


def _gpu_stats(samples: list[dict]) -> dict:
    out = {}
    for k in samples[0]:
        v = np.array([s[k] for s in samples])
        out[k] = {"median_ms": float(np.median(v)), "p5_ms": float(np.percentile(v, 5)),
                  "p95_ms": float(np.percentile(v, 95)), "count": int(len(v))}
    return out


@pytest.mark.parametrize("decals,lights", [(100, 0), (0, 100)])
def test_bench_brute_force(benchmark, ctx, decals, lights):
    from harness.render.frame import FrameConfig, Renderer
    scene = build_scene(SceneSpec(decals=decals, lights=lights, width=160, height=90))
    samples = []
    with Renderer(ctx, scene, FrameConfig(decals="brute-force", lights="brute-force", counters=False)) as r:
        r.render(1)
        benchmark.pedantic(lambda: samples.extend(r.render(1)), rounds=10, iterations=1, warmup_rounds=1)
    benchmark.extra_info.update({"device": ctx.info.name, "driver": f"{ctx.info.driver_name} {ctx.info.driver_info}",
                                 "resolution": "160x90", "decals": decals, "lights": lights,
                                 "gpu": _gpu_stats(samples[1:])})  # [0]: the warm-up round
    assert all(np.isfinite(s["frame/total"]) and s["frame/total"] > 0 for s in samples)


def test_bench_scene_build_100k(benchmark):
    """A scene with 100k decals and 100k lights builds in under a second (host time)."""
    spec = SceneSpec(decals=100_000, lights=100_000, width=1920, height=1017)
    scene = benchmark.pedantic(build_scene, args=(spec,), rounds=3, iterations=1, warmup_rounds=1)
    assert len(scene.decals) == 100_000 and len(scene.lights) == 100_000
    t0 = time.perf_counter()
    build_scene(spec)
    benchmark.extra_info["build_s"] = time.perf_counter() - t0
    assert benchmark.stats.stats.median < 1.0, f"scene build {benchmark.stats.stats.median:.2f} s >= 1 s"
