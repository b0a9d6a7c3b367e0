"""host/update and frame/motion per frame, motion = "host" against "gpu", on a floor scene with
every decal moving (docs/dynamic.md, "Motion on the GPU").

    PYTHONPATH=. python scripts/bench_gpu_motion.py [--decals 10000,100000] [--frames N] [--resolution WxH]
        [--technique clustered]
"""
from __future__ import annotations

import argparse

import numpy as np

from harness import config
from harness.gpu import Context
from harness.workload import SceneSpec, build_scene
from harness.render.frame import FrameConfig, Renderer


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--decals", default="10000,100000")
    ap.add_argument("--lights", type=int, default=0)
    config.add_arguments(ap, ("frames", "resolution", "device"))
    ap.add_argument("--technique", default="clustered")
    try:
        a = ap.parse_args()
    except config.ConfigError as exc:  # a value its declaration refuses: one line
        raise SystemExit(f"bench_gpu_motion: error: {exc}") from None
    w, h = config.parse_resolution(a.resolution)
    ctx = Context(device=a.device)
    print("| decals | motion | host/update ms | frame/upload ms | frame/motion ms | frame/total ms |")
    print("|---|---|---|---|---|---|")
    for n in map(int, a.decals.split(",")):
        scene = build_scene(SceneSpec(decals=n, lights=a.lights, width=w, height=h, moving=1.0), ctx)
        for mode in ("host", "gpu"):
            cfg = FrameConfig(decals=a.technique, lights=a.technique if a.lights else "none", motion=mode,
                              counters=False)
            with Renderer(ctx, scene, cfg) as r:
                r.render(1)  # warm-up: the first dispatch of each pipeline
                t = r.render(a.frames)
            med = {k: float(np.median([x.get(k, 0.0) for x in t]))
                   for k in ("host/update", "frame/upload", "frame/motion", "frame/total")}
            print(f"| {n} | {mode} | {med['host/update']:.3f} | {med['frame/upload']:.3f} | "
                  f"{med['frame/motion']:.3f} | {med['frame/total']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
