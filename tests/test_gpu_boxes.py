"""The acceleration-structure techniques with the motion on the GPU (techniques/as_boxes.py,
shaders/as_boxes.comp): the build input derived on the GPU from the moved arrays against the host
path (the reference): the same frames, counters and images; the same bits as the host formula;
and a host whose writes per frame do not grow with the items."""
import numpy as np
import pytest

import techniques
from harness.gpu.accel import INSTANCE_DTYPE, instance_records
from harness.gpu.resources import Buffer
from harness.layout import DECAL, LIGHT
from harness.render.frame import FrameConfig, Renderer
from harness.workload import SceneSpec, build_scene
from techniques.as_boxes import box_centres, decal_boxes, decal_transforms, light_boxes, morton_codes32, morton_order
from techniques.base import TechniqueError
from techniques.ray_query import PADS

W, H = 96, 64
FRAMES = (1, 9, 119)  # with rebuild_every 3: refit, rebuild, refit
COUNTERS = ("decal_candidates", "decal_overlaps", "light_candidates", "light_overlaps")
REFIT = {"update": "refit", "rebuild_every": 3}
CONFIGS = {
    "aabb rebuild": dict(decal_params={"layout": "aabb"}),
    "aabb refit": dict(decal_params={"layout": "aabb", **REFIT}, light_params=REFIT),
    "instances rebuild": dict(decal_params={"layout": "instances"}, light_params=REFIT),
    "instances refit": dict(decal_params={"layout": "instances", **REFIT}),
}


@pytest.fixture(scope="module")
def moving(ctx):
    """Floor: 300 decals, 200 lights, half of them moving (travel 2), nothing re-placed."""
    return build_scene(SceneSpec(decals=300, lights=200, width=W, height=H, moving=0.5, travel=2.0), ctx)


def _frames(ctx, scene, cfg, inputs=False):
    """Per frame: counters, image, pass times, and (inputs) what the structures were built from."""
    out = {}
    with Renderer(ctx, scene, cfg) as r:
        for f in FRAMES:
            r.seek(f)
            times = r.render(1)[0]
            out[f] = (r.counter_totals(), r.image(), times, _inputs(r) if inputs else None)
    return out


def _inputs(r) -> dict:
    """The packed arrays as moved, and each technique's build input and order, read back."""
    d, li = r.techniques["decals"], r.techniques["lights"]
    out = {"decals": r.decals.read(DECAL, len(r.decals_np)), "lights": r.lights.read(LIGHT, len(r.lights_np)),
           "light_boxes": li.blas.input.read(np.float32, 6 * li.n).reshape(-1, 6),
           "light_map": li.map.read(np.uint32, li.n)}
    if d.p["layout"] == "aabb":
        out["decal_boxes"] = d.blas.input.read(np.float32, 6 * d.n).reshape(-1, 6)
        out["decal_map"] = d.map.read(np.uint32, d.n)
    else:
        out["instances"] = d.tlas.input.read(INSTANCE_DTYPE, d.n)
        out["blas"] = d.blas
    return out


# ray-tracing-pipeline builds ray-query's structures: two configurations cover its wiring
CASES = [("ray-query", name) for name in sorted(CONFIGS)] + [("ray-tracing-pipeline", "aabb refit"),
                                                              ("ray-tracing-pipeline", "instances rebuild")]


@pytest.mark.parametrize("tech,name", CASES, ids=[f"{t} {n}" for t, n in CASES])
def test_gpu_boxes_render_the_host_frames(ctx, moving, tech, name):
    cfg = dict(decals=tech, lights=tech, blend="layered-wboit", **CONFIGS[name])
    host = _frames(ctx, moving, FrameConfig(**cfg))
    dev = _frames(ctx, moving, FrameConfig(**cfg, motion="gpu"))
    for f in FRAMES:
        (hc, hi, ht, _), (gc, gi, gt, _) = host[f], dev[f]
        for k in COUNTERS:
            assert hc[k] == gc[k], (f, k)
        assert np.abs(hi - gi).max() < 1e-5, f
        assert "frame/upload" in ht and "frame/upload" not in gt and "frame/motion" in gt, f
        structure = {p.rsplit("/", 1)[1] for p in ht if p.startswith("frame/decals/")}
        assert structure == {"build"} or structure == {"refit"}, structure
        want = ({"sort", "boxes"} if structure == {"build"} else {"boxes"}) | structure
        assert {p.rsplit("/", 1)[1] for p in gt if p.startswith("frame/decals/")} == want, f
    # frame 9 rebuilt the refit configurations: its tree differs from frame 1's, and both paths agree
    assert host[9][0]["decal_overlaps"] != host[1][0]["decal_overlaps"]


@pytest.mark.parametrize("name", ["aabb refit", "instances rebuild"])
def test_gpu_boxes_are_the_host_formula_bit_for_bit(ctx, moving, name):
    """On the arrays the motion pass moved, the GPU's boxes, instance records and Morton order are
    the host formula's (techniques/as_boxes.py) exactly: one formula, both sides."""
    cfg = FrameConfig(decals="ray-query", lights="ray-query", motion="gpu", **CONFIGS[name])
    frames = _frames(ctx, moving, cfg, inputs=True)

    def rebuilds(params, f):
        return (params or {}).get("update", "rebuild") == "rebuild" or f % 3 == 0

    for f in FRAMES:
        got = frames[f][3]
        lights = light_boxes(got["lights"], PADS)
        if rebuilds(cfg.light_params, f):  # the order of this frame's sort
            assert np.array_equal(got["light_map"], morton_order(box_centres(lights))), f
        assert np.array_equal(got["light_boxes"].view(np.uint32), lights[got["light_map"]].view(np.uint32)), f
        packed = got["decals"]
        if "decal_boxes" in got:
            boxes = decal_boxes(packed, PADS)
            if rebuilds(cfg.decal_params, f):
                assert np.array_equal(got["decal_map"], morton_order(box_centres(boxes))), f
            assert np.array_equal(got["decal_boxes"].view(np.uint32), boxes[got["decal_map"]].view(np.uint32)), f
        else:
            perm = got["instances"]["a"] & 0xFFFFFF
            if rebuilds(cfg.decal_params, f):
                assert np.array_equal(perm, morton_order(packed["center"][:, :3])), f
            want = instance_records(decal_transforms(packed[perm]), got["blas"], custom_index=perm)
            assert got["instances"].tobytes() == want.tobytes(), f


def test_morton_codes32_is_exact_and_spatial():
    """Powers of two per axis: a point at the bounds' low corner is code 0, the high corner's
    coordinates stay in 10 bits, and nearby points share high bits."""
    rng = np.random.default_rng(3)
    p = rng.uniform(-50, 50, (4000, 3)).astype(np.float32)
    codes = morton_codes32(p)
    assert codes.dtype == np.uint32 and codes.max() < (1 << 30)
    assert codes[np.argmin(p.sum(1))] < codes[np.argmax(p.sum(1))]
    lo = p.min(0)
    assert morton_codes32(np.vstack([lo, p]))[0] == 0
    order = morton_order(p)
    step = np.linalg.norm(np.diff(p[order], axis=0), axis=1).mean()
    assert step < 0.2 * np.linalg.norm(np.diff(p, axis=0), axis=1).mean()
    assert np.array_equal(morton_codes32(np.zeros((3, 3), np.float32)), np.zeros(3, np.uint32))


def _host_bytes_per_frame(ctx, n: int, motion: str, monkeypatch) -> tuple[int, int]:
    """(bytes the frame updates say they wrote, bytes that went through Buffer.write) per frame,
    over frames 2-4 of a scene of n decals and n lights, all moving, ray-query for both."""
    sc = build_scene(SceneSpec(decals=n, lights=n, width=32, height=18, moving=1.0), ctx)
    written = []
    write = Buffer.write

    def counting(self, data, offset=0):
        written.append(np.asarray(data).nbytes)
        return write(self, data, offset)

    cfg = FrameConfig(decals="ray-query", lights="ray-query", motion=motion,
                      decal_params={"layout": "instances", "update": "refit", "rebuild_every": 2})
    with Renderer(ctx, sc, cfg) as r:
        r.render(1)
        monkeypatch.setattr(Buffer, "write", counting)
        reported = []
        for _ in range(3):
            r.render(1)
            reported.append(r.updates.host_bytes)
        monkeypatch.setattr(Buffer, "write", write)
    assert len(set(reported)) == 1, reported  # rebuild and refit frames alike
    return reported[0], sum(written) // 3


def test_host_writes_per_frame_do_not_grow_with_the_items(ctx, monkeypatch):
    small, large = (_host_bytes_per_frame(ctx, n, "gpu", monkeypatch) for n in (100, 1000))
    assert small == large and small == (16, 16), (small, large)
    # the host path writes every item's records: ten times the items, ten times the bytes
    host_small, host_large = (_host_bytes_per_frame(ctx, n, "host", monkeypatch)[0] for n in (100, 1000))
    assert host_small > 100 * 64 and 9 * host_small < host_large < 11 * host_small


def test_gpu_motion_refuses_host_derived_arrays(ctx, moving, monkeypatch):
    """A technique that derives arrays on the host every frame cannot follow the motion pass:
    refused before anything is allocated."""
    cls = techniques.get("decals", "clustered")
    monkeypatch.setattr(cls, "follows_gpu_motion", False)
    before = ctx.live_resources
    with pytest.raises(TechniqueError, match="decals technique 'clustered' derives arrays .* motion = 'host'"):
        Renderer(ctx, moving, FrameConfig(decals="clustered", motion="gpu"))
    assert ctx.live_resources == before
    Renderer(ctx, moving, FrameConfig(decals="clustered", motion="host")).release()  # the host path follows it
