"""A synthetic paper sweep for the tests that read results without a GPU (plots, verdicts): the
paper's techniques at four counts and three sizes, with a known frame time
1 + b * n^slope, the ray-query technique slower by rq_factor x size_growth^size_index."""
import numpy as np

COUNTS = [10, 100, 1000, 10000]
SIZES = [0.25, 1.0, 4.0]
TECHNIQUES = {"decals": [("deferred-decals", "ordered"), ("ray-query", "layered-wboit"), ("brute-force", "ordered"),
                         ("deferred-decals", "layered-wboit")],
              "lights": [("light-volumes", "paper"), ("ray-query", "paper"), ("brute-force", "paper")]}
PASS_SHARES = (("frame/gbuffer", 0.3), ("frame/shading", 0.7), ("frame/total", 1.0))


def workloads(kind="decals", rq_factor=2.0, size_growth=1.5, rq_slope=0.5, resolution=(320, 180)):
    """(size index, count, technique, row of the point's keys, true frame time in ms or None where
    the technique cannot run that mode) for every point of the sweep."""
    w, h = resolution
    for si, s in enumerate(SIZES):
        for n in COUNTS:
            for t, mode in TECHNIQUES[kind]:
                base = {"point_id": f"{t}-{mode}-{s}-{n}", "scene": "floor", "resolution": f"{w}x{h}", "width": w,
                        "height": h, "decal_size": 0.5, "rotation_deg": np.nan, "layers": 1, "light_height": 0.1,
                        "tau": 5 / 256, "seed": 0, "light_intensity": 0.05, "device": "synthetic", "driver": "test",
                        "shading": "deferred"}
                if kind == "decals":
                    base.update(decals=n, decal_size=s, lights=0, decal_technique=t, blend=mode,
                                light_technique="none", falloff="windowed")
                else:
                    base.update(decals=0, lights=n, light_intensity=0.05 * 4 ** si, decal_technique="none",
                                blend="ordered", light_technique=t, falloff=mode)
                if t == "deferred-decals" and mode == "layered-wboit":
                    yield si, n, t, {**base, "status": "unsupported: ordered only", "pass": ""}, None
                elif t == "ray-query":
                    yield si, n, t, base, 1.0 + 0.01 * n ** rq_slope * rq_factor * size_growth ** si
                elif t == "brute-force":
                    yield si, n, t, base, 1.0 + 0.001 * n
                else:
                    yield si, n, t, base, 1.0 + 0.01 * n ** rq_slope
