"""The motion pass (harness/render/gpu_motion.py, shaders/motion.comp) against the host's motion:
the same frames, the same work counters, the same images."""
import numpy as np
import pytest

from harness.gpu.resources import Buffer
from harness.workload import SceneSpec, build_scene
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer
from harness.render.gpu_motion import PERIOD, decal_items, light_items, motion_frame

W, H = 96, 64
FRAMES = (1, 9, 119)
COUNTERS = ("decal_candidates", "decal_overlaps", "light_candidates", "light_overlaps")


@pytest.fixture(scope="module")
def moving(ctx):
    """Floor: 300 decals, 200 lights, half of them moving (travel 2), nothing re-placed."""
    return build_scene(SceneSpec(decals=300, lights=200, width=W, height=H, moving=0.5, travel=2.0), ctx)


def _frames(ctx, scene, cfg):
    out = {}
    with Renderer(ctx, scene, cfg) as r:
        for f in FRAMES:
            r.seek(f)
            times = r.render(1)[0]
            out[f] = (r.counter_totals(), r.image(), r.decals.read(np.float32).reshape(-1, 20),
                      r.lights.read(np.float32).reshape(-1, 8), times)
    return out


def _host_and_gpu(ctx, scene, cfg: dict):
    """The FRAMES of `scene` with motion host and gpu, checked equal: counters identical, images
    and the packed arrays themselves within 1e-5 (positions a float32 ulp or two from the
    host's), the GPU path with its motion pass and no upload. (host, gpu) as _frames gives them."""
    host = _frames(ctx, scene, FrameConfig(**cfg))
    dev = _frames(ctx, scene, FrameConfig(**cfg, motion="gpu"))
    for f in FRAMES:
        (hc, hi, hd, hl, ht), (gc, gi, gd, gl, gt) = host[f], dev[f]
        for k in COUNTERS:
            assert hc[k] == gc[k], (f, k)
        assert np.abs(hi - gi).max() < 1e-5, f
        assert np.abs(hd - gd).max() < 1e-5 and np.abs(hl - gl).max() < 1e-5, f
        assert "frame/motion" in gt and "frame/motion" not in ht and "frame/upload" not in gt
    return host, dev


@pytest.mark.parametrize("cfg", [dict(decals="clustered", lights="clustered", blend="ordered"),
                                 dict(decals="z-binning", lights="implicit-grid", blend="layered-wboit"),
                                 dict(decals="brute-force", lights="brute-force")],
                         ids=lambda c: f"{c['decals']}+{c['lights']}")
def test_gpu_motion_renders_the_host_frames(ctx, moving, cfg):
    host, dev = _host_and_gpu(ctx, moving, cfg)
    for f in FRAMES:
        assert dev[f][4]["host/update"] < host[f][4]["host/update"]
    # the frames moved: decals and lights are elsewhere on frame 9 than on frame 1
    assert np.abs(dev[1][2] - dev[9][2]).max() > 1e-3 and np.abs(dev[1][3] - dev[9][3]).max() > 1e-3
    assert dev[1][0]["decal_overlaps"] != dev[9][0]["decal_overlaps"]


def test_items_are_the_moving_ones_in_packed_order(moving):
    from harness.render.packing import pack_decals
    _, order = pack_decals(moving)
    d, li = decal_items(moving, order), light_items(moving)
    m = moving.motion
    assert len(d) == m.decal_moves.sum() and len(li) == m.light_moves.sum()
    slots = d["y"][:, 3].view(np.uint32)
    assert np.array_equal(m.decal_moves[order[slots]], np.ones(len(d), bool))
    # hi + lo is the float64 camera-relative centre to far better than float32
    base = d["base_hi"][:, :3].astype(np.float64) + d["base_lo"][:, :3]
    want = m.decals.center[order[slots]] - moving.camera.position
    assert np.abs(base - want).max() < 1e-12 * max(1.0, np.abs(want).max())


@pytest.fixture(scope="module", params=[0.0, 0.5, 1.0], ids=lambda m: f"moving {m:g}")
def spawning(request, ctx):
    """Floor: 300 decals, 7 re-placed a frame from the pool (frame 119: every slot re-placed,
    most twice or more), and a `moving` fraction of them moving; 100 lights."""
    return build_scene(SceneSpec(decals=300, lights=100, width=W, height=H, moving=request.param, travel=2.0,
                                 spawn_per_frame=7), ctx)


@pytest.mark.parametrize("cfg", [dict(decals="clustered", lights="clustered", blend="ordered"),
                                 dict(decals="ray-query", lights="clustered", blend="layered-wboit",
                                      decal_params={"update": "refit", "rebuild_every": 2})],
                         ids=lambda c: c["decals"])
def test_gpu_motion_replaces_decals_from_the_pool(ctx, spawning, cfg, monkeypatch):
    _, dev = _host_and_gpu(ctx, spawning, cfg)
    # re-placed: frame 119's boxes are not frame 1's, also where nothing moves; where nothing
    # moves, frame 1 has re-placed the scene's first 7 decals only
    assert np.abs(dev[1][2][:, :3] - dev[119][2][:, :3]).max() > 1e-3
    with Renderer(ctx, spawning, FrameConfig(**cfg, motion="gpu")) as r:
        frame0 = r.decals.read(np.float32).reshape(-1, 20)
        if not spawning.motion.decal_moves.any():
            changed = r.decal_order[np.any(dev[1][2][:, :3] != frame0[:, :3], axis=1)]
            assert sorted(changed) == list(range(7)), changed
        # the host writes the one record a frame, whatever the frame re-places
        written, reported, write = [], [], Buffer.write

        def counting(self, data, offset=0):
            written.append(np.asarray(data).nbytes)
            return write(self, data, offset)

        monkeypatch.setattr(Buffer, "write", counting)
        for f in FRAMES:
            r.seek(f)
            r.render(1)
            reported.append(r.updates.host_bytes)
        monkeypatch.setattr(Buffer, "write", write)
    assert reported == [16] * len(FRAMES) and sum(written) == 16 * len(FRAMES), (reported, written)


@pytest.mark.parametrize("frame", [0, 1, 42, 43, 85, 86, 500, 10**9])
def test_the_frame_record_finds_each_slots_latest_replacement(frame):
    """The shader's integer selection from the frame record, run in numpy, against motion.py's
    floor division: slot i's latest event mod P, or its own placement."""
    n, k, pool = 7, 3, 8
    rec = motion_frame(frame, n, k, pool)["frame"][0].astype(np.int64)
    i = np.arange(n)
    this_pass = i < rec[1]
    back = np.where(this_pass, 0, pool - n % pool)
    picked = np.where(this_pass | (rec[3] != 0), (i + rec[2] + back) % pool, -1)
    last = i + n * np.floor_divide(frame * k - 1 - i, n)
    assert np.array_equal(picked, np.where(last >= 0, last % pool, -1))
    assert rec[0] == frame % PERIOD


def test_unknown_motion_is_refused(ctx, moving):
    with pytest.raises(TechniqueError, match="motion = 'cpu'"):
        Renderer(ctx, moving, FrameConfig(motion="cpu"))


# The point id of a moving clustered point before `motion` was a knob: it must not change, so that
# existing output folders keep their ids (and resume).
MOVING_POINT_ID = "f43fdd6f2ab6"


def _motion_spec(axes):
    from harness import sweep
    return sweep.parse_spec({
        "name": "motion", "protocol": {"warmup": 0, "frames": 1, "rounds": 1, "error": False},
        "fixed": {"resolution": "32x18", "decals": 8, "lights": 0, "light_technique": "none",
                  "decal_technique": "clustered", "moving": 1.0},
        "axes": axes})


def test_motion_is_a_late_axis():
    from harness.sweep import _frame_config
    (p,) = _motion_spec({"seed": [0]}).points()
    assert p["point_id"] == MOVING_POINT_ID and p["motion"] == "host"
    assert "motion" not in _frame_config(p, counters=False)  # the default stays out of the FrameConfig
    host, gpu = _motion_spec({"motion": ["host", "gpu"]}).points()
    assert host["point_id"] == MOVING_POINT_ID and gpu["point_id"] != MOVING_POINT_ID
    assert _frame_config(gpu, counters=False)["motion"] == "gpu"


def test_a_sweep_runs_both_motion_paths(ctx, tmp_path):
    import pandas as pd

    from harness import sweep
    spec = _motion_spec({"motion": ["host", "gpu"]})
    df = pd.read_csv(sweep.run_sweep(spec, tmp_path, ctx=ctx, progress=False, make_plots=False, log=lambda *a: None))
    ok = df[df["status"] == "ok"]
    assert set(ok["motion"]) == {"host", "gpu"} and len(ok["point_id"].unique()) == 2
    passes = {m: set(ok[ok["motion"] == m]["pass"]) for m in ("host", "gpu")}
    assert "frame/motion" in passes["gpu"] and "frame/motion" not in passes["host"]
    assert "frame/upload" in passes["host"] and "host/update" in passes["gpu"]


def test_motion_flag_of_render_and_compare(tmp_path, capsys):
    from harness.cli import main as cli
    base = ["--decals", "8", "--resolution", "32x18", "--frames", "1", "--moving", "1"]
    assert cli(["render", *base, "--technique", "clustered", "--motion", "gpu", "-o", str(tmp_path / "r.png")]) == 0
    assert "frame/motion" in capsys.readouterr().out
    assert cli(["compare", *base]) == 0
    assert "motion" not in capsys.readouterr().out.split("rest passes:")[1]
    assert cli(["compare", *base, "--motion", "gpu"]) == 0
    assert "motion" in capsys.readouterr().out.split("rest passes:")[1]
    assert cli(["render", *base, "--motion", "cpu"]) == 2
    assert "--motion 'cpu': must be one of host, gpu" in capsys.readouterr().err


FOLLOW_THE_MOTION_PASS = ("ray-query", "ray-tracing-pipeline", "clustered", "implicit-grid", "z-binning")


@pytest.mark.parametrize("spec", ["dynamic-gpu", "dynamic-lavapipe"])
@pytest.mark.parametrize("kind", ["decals", "lights"])
def test_the_dynamic_sweeps_measure_both_motion_paths(spec, kind):
    """Every technique that can follow the motion pass runs both ways, at every count and moving
    fraction; dynamic-gpu.toml up to 1M moving items."""
    from harness import sweep
    pts = sweep.load_spec(f"harness/specs/{spec}.toml#{kind}").points()
    tcol = "decal_technique" if kind == "decals" else "light_technique"
    by_tech = {}
    for p in pts:
        by_tech.setdefault(p[tcol], set()).add((p["motion"], p[kind], p["moving"]))
    counts = {p[kind] for p in pts}
    for tech in FOLLOW_THE_MOTION_PASS:
        assert {(m, n, 1.0) for m in ("host", "gpu") for n in counts} <= by_tech[tech], tech
    for tech in set(by_tech) - set(FOLLOW_THE_MOTION_PASS):
        assert {m for m, _, _ in by_tech[tech]} == {"host"}, tech
    if spec == "dynamic-gpu":
        assert max(counts) == 1_000_000
