"""The GPU radix sort against numpy at 10k-1M keys (GPU timestamps), then host/update and the
sort pass of ray-query decals (aabb, rebuild) with sort host / gpu on a moving scene (160x90,
moving 1), alternated twice. From the repository root:
    PYTHONPATH=. python scripts/bench_gpu_sort.py [decals ...]   (default: 10000 100000)"""
import sys
import time

import numpy as np

from harness import gpu
from harness.workload import SceneSpec, build_scene
from harness.render.frame import FrameConfig, Renderer
from techniques.gpu_sort import GpuRadixSort


def bench_sort(ctx):
    for n in (10_000, 100_000, 1_000_000):
        keys = np.random.default_rng(0).integers(0, 1 << 30, n, dtype=np.uint64).astype(np.uint32)
        sorter, ts = GpuRadixSort(ctx, n, key_bits=30), gpu.TimestampPool(ctx, 4)
        cmd = ctx.commands()
        cmd.begin()
        cmd.reset_queries(ts)
        cmd.timestamp(ts, "a")
        sorter.record(cmd)
        cmd.timestamp(ts, "b")
        cmd.end()
        g, h = [], []
        for _ in range(6):
            sorter.keys.write(keys)
            ctx.submit(cmd)
            r = ts.read()
            g.append((r["b"] - r["a"]) / 1e6)
            t = time.perf_counter()
            want = np.argsort(keys, kind="stable")
            h.append((time.perf_counter() - t) * 1e3)
        assert (sorter.values.read(np.uint32, n) == want).all()
        print(f"{n} keys: gpu sort {np.median(g[1:]):.2f} ms, numpy stable argsort {np.median(h[1:]):.2f} ms")
        cmd.release(), ts.release(), sorter.release()


def bench_frames(ctx, n):
    scene = build_scene(SceneSpec(decals=n, lights=100, width=160, height=90, moving=1.0), ctx)
    for sort in ("host", "gpu", "host", "gpu"):
        cfg = FrameConfig(decals="ray-query", lights="brute-force", blend="layered-wboit", falloff="windowed",
                          decal_params={"sort": sort})
        with Renderer(ctx, scene, cfg) as r:
            r.render(1)
            t = r.render(4)
        med = {k: float(np.median([x.get(k, 0.0) for x in t]))
               for k in ("host/update", "frame/decals/sort", "frame/decals/build", "frame/total")}
        print(n, "decals, sort", sort, " ".join(f"{k} {v:.2f}" for k, v in med.items()))


if __name__ == "__main__":
    with gpu.Context(validation=False) as c:
        bench_sort(c)
        for count in [int(x) for x in sys.argv[1:]] or [10_000, 100_000]:
            bench_frames(c, count)
