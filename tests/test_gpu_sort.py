"""The GPU radix sort (techniques/gpu_sort.py) against numpy's stable argsort, under the
validation layers: random, sorted, reversed, all-equal and few-distinct keys, counts around the
tile size (256), fewer key bits (an odd number of passes), a recording re-submitted with new
keys, and a carried payload."""
from __future__ import annotations

import numpy as np
import pytest

from techniques.gpu_sort import GpuRadixSort

COUNTS = (1, 255, 257, 1000, 65537)


def keys_of(pattern: str, n: int, bits: int = 32) -> np.ndarray:
    rng = np.random.default_rng(n)
    top = 1 << bits
    if pattern == "random":
        return rng.integers(0, top, n, dtype=np.uint64).astype(np.uint32)
    if pattern == "sorted":
        return np.sort(rng.integers(0, top, n, dtype=np.uint64)).astype(np.uint32)
    if pattern == "reversed":
        return np.sort(rng.integers(0, top, n, dtype=np.uint64))[::-1].astype(np.uint32)
    if pattern == "equal":
        return np.full(n, 0xDEADBEEF & (top - 1), np.uint32)
    if pattern == "few":  # many ties in every digit: stability shows
        return rng.choice(np.array([0, 1, 0x10, 0xFFFFFFFF], np.uint32) & np.uint32(top - 1), n)
    raise ValueError(pattern)


@pytest.fixture(scope="module")
def sorters(ctx):
    made = {}

    def get(n, bits=32):
        if (n, bits) not in made:
            made[(n, bits)] = GpuRadixSort(ctx, n, key_bits=bits)
        return made[(n, bits)]
    yield get
    for s in made.values():
        s.release()


def check(sorter, keys):
    got_keys, perm = sorter.sort(keys)
    want = np.argsort(keys, kind="stable")
    assert perm.dtype == np.uint32 and perm.shape == keys.shape
    bad = np.flatnonzero(perm != want)
    assert bad.size == 0, f"{bad.size} of {keys.size} wrong, first at {bad[0]}: {perm[bad[0]]} != {want[bad[0]]}"
    np.testing.assert_array_equal(got_keys, keys[want])


@pytest.mark.parametrize("n", COUNTS)
@pytest.mark.parametrize("pattern", ["random", "sorted", "reversed", "equal", "few"])
def test_matches_stable_argsort(sorters, pattern, n):
    check(sorters(n), keys_of(pattern, n))


@pytest.mark.parametrize("bits", [30, 12, 1])
def test_fewer_key_bits(sorters, bits):
    """30: Morton codes (8 passes); 12 and 1: an odd number of passes ends with a copy."""
    for pattern in ("random", "few"):
        check(sorters(1000, bits), keys_of(pattern, 1000, bits))


def test_fewer_bits_means_fewer_passes(ctx, sorters):
    assert (sorters(257, 32).passes, sorters(257, 30).passes, sorters(257, 12).passes) == (8, 8, 3)


def test_a_recording_sorts_whatever_keys_it_finds(ctx):
    """Recorded once, submitted twice with different keys: nothing in the recording depends on them."""
    n = 3000
    sorter = GpuRadixSort(ctx, n)
    cmd = ctx.commands()
    try:
        cmd.begin()
        sorter.record(cmd)
        cmd.end()
        for pattern in ("random", "reversed"):
            keys = keys_of(pattern, n)
            sorter.keys.write(keys)
            ctx.submit(cmd)
            np.testing.assert_array_equal(sorter.values.read(np.uint32, n), np.argsort(keys, kind="stable"))
    finally:
        cmd.release()
        sorter.release()


def test_carries_given_values(ctx):
    """identity=False: the values already in the buffer travel with their keys."""
    n = 700
    keys, values = keys_of("few", n), np.random.default_rng(1).integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32)
    sorter = GpuRadixSort(ctx, n)
    try:
        sorter.keys.write(keys)
        sorter.values.write(values)
        with ctx.one_shot() as cmd:
            sorter.record(cmd, identity=False)
        np.testing.assert_array_equal(sorter.values.read(np.uint32, n), values[np.argsort(keys, kind="stable")])
    finally:
        sorter.release()


def test_empty_and_bad_sizes(ctx):
    empty = GpuRadixSort(ctx, 0)
    try:
        k, p = empty.sort(np.zeros(0, np.uint32))
        assert k.size == 0 and p.size == 0
    finally:
        empty.release()
    with pytest.raises(ValueError, match="key_bits"):
        GpuRadixSort(ctx, 10, key_bits=33)
    with pytest.raises(ValueError, match="at most"):
        GpuRadixSort(ctx, 65535 * 256 + 1)


def test_releases_what_it_made(ctx):
    before = ctx.live_resources
    GpuRadixSort(ctx, 300).release()
    assert ctx.live_resources == before


@pytest.fixture(scope="module")
def moving(ctx):
    from harness.workload import SceneSpec, build_scene
    return build_scene(SceneSpec(decals=400, lights=50, width=96, height=64, moving=0.5, spawn_per_frame=4,
                                 travel=2.0), ctx)


def test_ray_query_rebuild_sorted_on_the_gpu_equals_the_host_sort(ctx, moving):
    """ray-query decals (aabb, rebuild) with the boxes put in Morton order by the GPU sort (pass
    frame/decals/sort) against the host's argsort: the same primitive map, counters and image on
    frames 1, 9 and 119 of a moving scene."""
    import techniques
    from harness.render.frame import FrameConfig, Renderer
    assert not techniques.get("decals", "ray-query").supports({}, ctx.info), "lavapipe has ray queries"
    out = {}
    for sort in ("host", "gpu"):
        cfg = FrameConfig(decals="ray-query", lights="brute-force", blend="layered-wboit", falloff="windowed",
                          decal_params={"sort": sort})
        with Renderer(ctx, moving, cfg) as r:
            for f in (1, 9, 119):
                r.seek(f)
                times = r.render(1)[0]
                assert ("frame/decals/sort" in times) == (sort == "gpu")
                t = r.techniques["decals"]
                out[(sort, f)] = (r.image(), r.counter_totals(), t.map.read(np.uint32, t.n))
    for f in (1, 9, 119):
        (hi, hc, hm), (gi, gc, gm) = out[("host", f)], out[("gpu", f)]
        np.testing.assert_array_equal(gm, hm)
        for k in ("decal_candidates", "decal_overlaps", "light_candidates", "light_overlaps"):
            assert gc[k] == hc[k], (f, k)
        assert hc["decal_overlaps"] > 0
        assert np.abs(gi - hi).max() < 1e-5
    # the frames differ (the check compares moving frames, not one frame three times)
    assert not np.array_equal(out[("host", 1)][2], out[("host", 119)][2])


def test_gpu_sort_wants_full_aabb_builds(ctx, moving):
    from techniques.base import TechniqueError
    from harness.render.frame import FrameConfig, Renderer
    for params in ({"sort": "gpu", "update": "refit"}, {"sort": "gpu", "layout": "instances"}):
        with pytest.raises(TechniqueError, match="sort 'gpu'"):
            Renderer(ctx, moving, FrameConfig(decals="ray-query", lights="brute-force", decal_params=params))
