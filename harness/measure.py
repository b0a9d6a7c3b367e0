"""Measuring one configuration: the one place that renders a (scene, frame configuration),
times it under a protocol, reads its work counters and compares its image with the brute-force
references. `render`, `compare`, sweeps, the regression gate's workers and the error maps of
the CLI are thin drivers of what is here.

Every render goes through `renderer`, the one place a Renderer is built (a test holds the rest
of the code to it), released on leaving, error or not:
  renderer(ctx, scene, **cfg)       the Renderer itself, for callers that step frames

A configuration is FrameConfig keyword arguments (checked when the FrameConfig is made), or a
FrameConfig already checked (a sweep point's: harness.point.Point.frame), taken as it is.
  timed                             timed frames, counters off, with the code version: the one
                                    timing path (every command that prints a time uses it)
  render                            `timed`, then one untimed frame for image and counters
  one_frame                         one untimed frame: image, counters, masks (no times)
  read_targets                      one untimed frame's render targets (G-buffer, triangle ids)

References: brute force on the deferred path, with the configuration's reflections,
  same mode   the configuration's blend mode / falloff (what the technique approximates);
  exact       `ordered` blending and, where lights are on, the `physical` falloff (every light,
              no cut-off): what the picture should be.
"""
from __future__ import annotations

import time
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.config import PROTOCOL
from harness.metrics import display_error, flip_error, tonemap
from harness import timing

ERROR_KEYS = ("rmse", "max_abs", "psnr", "bad_pixels")


@dataclass
class RenderResult:
    image: np.ndarray
    times: dict[str, float]          # median ms per pass over the measured frames
    samples: list[dict[str, float]]  # every measured frame
    counters: dict[str, int]
    counter_image: np.ndarray | None = None
    config: dict = field(default_factory=dict)
    reflective_mask: np.ndarray | None = None  # pixels that traced a reflection ray
    frame: int = 1                   # the frame index of `image` (moving scenes: which frame it shows)
    left_out: list = field(default_factory=list)  # what the frame did not build for this scene, and why
    _display: np.ndarray | None = field(default=None, repr=False)

    def display(self) -> np.ndarray:
        """The image tone-mapped (harness.metrics.tonemap), made once: a reference is compared with
        every technique of its workload."""
        if self._display is None:
            self._display = tonemap(self.image)
        return self._display


@dataclass(frozen=True)
class Protocol:
    """How the frames of one measurement are taken (see harness/timing.py); the defaults are the
    declared [protocol] keys' (harness.config PROTOCOL).
    warmup_tol = 0: a fixed count of `warmup` frames; else warm up until steady."""
    warmup: int = PROTOCOL["warmup"].default
    frames: int = PROTOCOL["frames"].default
    warmup_tol: float = PROTOCOL["warmup_tol"].default
    warmup_ms: float = PROTOCOL["warmup_ms"].default
    warmup_max_s: float = PROTOCOL["warmup_max_s"].default
    max_point_s: float | None = PROTOCOL["max_point_s"].default

    @classmethod
    def from_dict(cls, d: dict) -> "Protocol":
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


def time_frames(r, protocol: Protocol) -> tuple[list[dict], int, bool]:
    """Warm-up, then the measured frames of Renderer `r`: (per-frame pass times, warm-up frames,
    converged). Converged is True by definition for a fixed-count warm-up."""
    if protocol.warmup_tol > 0:
        w = timing.warm_up(lambda: r.render(1)[0], min_frames=protocol.warmup, min_ms=protocol.warmup_ms,
                    tol=protocol.warmup_tol, max_s=protocol.warmup_max_s)
        n_warm, converged = w.frames, w.converged
    else:
        n_warm, converged = protocol.warmup, True
        if n_warm:
            r.render(n_warm)
    return timing.measured_frames(r.render, protocol.frames, protocol.max_point_s), n_warm, converged


def frame_config(cfg=None, **kw):
    """The FrameConfig of a configuration: `cfg` when it is one (checked when it was made, so not
    again), else FrameConfig(**cfg, **kw)."""
    from harness.render.frame_config import FrameConfig
    if isinstance(cfg, FrameConfig):
        assert not kw, "a checked FrameConfig is taken as it is: override nothing of it"
        return cfg
    return FrameConfig(**(cfg or {}), **kw)


@contextmanager
def renderer(ctx, scene, frame=None, **cfg):
    """The Renderer of `scene` with `frame` (a checked FrameConfig) or FrameConfig(**cfg), released
    when the block ends, error or not: the one place a Renderer is built (tests/test_render_core.py)."""
    from harness.render.frame import Renderer
    r = Renderer(ctx, scene, frame_config(frame, **cfg))
    try:
        yield r
    finally:
        r.release()


def render(ctx, scene, frames: int = PROTOCOL["frames"].default, warmup: int = PROTOCOL["warmup"].default,
           protocol: Protocol | None = None, first_frame: int = 1, image_frame: int | None = None,
           **cfg) -> RenderResult:
    """Timed frames of `scene` with FrameConfig(**cfg) from frame `first_frame` on (`timed`:
    counters off, like every sweep), then one untimed frame with the configuration's counters for
    the image, the counters and the masks: frame `image_frame`, by default the frame a sweep
    judges (motion.EVAL_FRAME in a moving scene, else `first_frame`). Times are medians per pass,
    each over the frames that ran the pass (a refit frame builds nothing)."""
    from harness.scene.motion import EVAL_FRAME
    protocol = protocol or Protocol(warmup=warmup, frames=frames)
    frame = frame_config(cfg)  # checked once for the timed frames and the image
    t = timed(ctx, scene, frame, protocol, first_frame=first_frame)
    if image_frame is None:
        image_frame = EVAL_FRAME if scene.motion is not None else first_frame
    res = one_frame(ctx, scene, first_frame=image_frame, frame=frame)
    res.samples = t["samples"]
    res.times = pass_medians(t["samples"])
    return res


def pass_medians(samples: list[dict]) -> dict[str, float]:
    """The median of every pass over the frames that ran it."""
    passes = dict.fromkeys(k for s in samples for k in s)
    return {k: float(np.median([s[k] for s in samples if k in s])) for k in passes}


def one_frame(ctx, scene, first_frame: int = 1, frame=None, **cfg) -> RenderResult:
    """Frame `first_frame` of `scene` alone, no warm-up, untimed: its image, counters and masks.
    It carries no times (its frame may run the counters passes): a time comes only from `timed`.
    `frame`: a checked FrameConfig, else FrameConfig(**cfg)."""
    asked = frame_config(frame, **cfg)  # reflections asked for: a mask, all False where the scene left them out
    with renderer(ctx, scene, asked) as r:
        r.seek(first_frame)
        r.render(1)
        counts = r.counter_image() if asked.counters else None  # read back once: totals and image
        return RenderResult(r.image(), {}, [], r.counter_totals(counts), counts, config=cfg or asked,
                            reflective_mask=r.reflective_mask() if asked.reflections else None,
                            frame=r.frame_index, left_out=list(r.left_out))


def read_targets(ctx, scene, names: tuple[str, ...], **cfg) -> dict[str, np.ndarray]:
    """The render targets `names` (Renderer.target) of one untimed frame, as read back."""
    with renderer(ctx, scene, **cfg) as r:
        r.render(1)
        return {name: r.target(name).read() for name in names}


def reference_configs(cfg, focus: str | None = None) -> tuple[dict, dict]:
    """(same-mode, exact) brute-force configurations (FrameConfig keyword arguments) for a FrameConfig.
    focus "decals" / "lights": the exact reference changes only that kind's mode (a decal row
    over brute-force lights keeps their falloff), so the error is the technique's own."""
    decals_on = (cfg.decals or "none") != "none"
    lights_on = (cfg.lights or "none") != "none"
    keep = {k: getattr(cfg, k) for k in ("tau", "reflections", "reflection_roughness", "reflection_bounces")}
    base = dict(keep, decals="brute-force" if decals_on else "none", lights="brute-force" if lights_on else "none")
    same = dict(base, blend=cfg.blend, falloff=cfg.falloff)
    exact_falloff = "physical" if lights_on and focus != "decals" else same["falloff"]
    exact = dict(base, blend="ordered" if focus != "lights" else same["blend"], falloff=exact_falloff)
    return same, exact


class References:
    """Reference renders, made once per (scene, configuration) and kept for a few uses."""

    def __init__(self, ctx, size: int = 8):
        self.ctx, self.size = ctx, size
        self.cache: OrderedDict = OrderedDict()

    def get(self, scene, scene_key, cfg: dict) -> RenderResult:
        key = (scene_key, tuple(sorted((k, repr(v)) for k, v in cfg.items())))
        if key in self.cache:
            self.cache.move_to_end(key)
            return self.cache[key]
        res = one_frame(self.ctx, scene, counters=False, **cfg)
        self.cache[key] = res
        while len(self.cache) > self.size:
            self.cache.popitem(last=False)
        return res


def _is_reference(cfg, ref: dict) -> bool:
    """Is the FrameConfig cfg the reference configuration itself (technique parameters at their
    defaults, default path)? Its checked parameters hold every default, so they are compared with those."""
    import techniques
    if any(dict(getattr(cfg, f"{kind[:-1]}_params")) != dict(techniques.get(kind, getattr(cfg, kind) or "none")
                                                              .checked_params(None)) for kind in ("decals", "lights")):
        return False
    if cfg.depth_format != "d32" or cfg.shading != "deferred":
        return False
    return all(getattr(cfg, k) == v for k, v in ref.items())


def evaluate(ctx, scene, cfg, refs: References, scene_key, error: bool = True,
             max_reference_work: float = float("inf"), flip: bool = False,
             result: RenderResult | None = None, focus: str | None = None, counters: bool = True) -> dict:
    """Untimed: the configuration's work counters and its image error against the references.
    `result`: an untimed render with counters that was already made (else one is made here).
    Returns counters (unless `counters` is False), visible work per item, rmse/max_abs/psnr/bad_pixels (same mode), *_vs_exact, and with
    reflections the error on reflective and primary pixels; `note` when the reference was skipped.
    A moving scene is evaluated on a moving frame (motion.EVAL_FRAME unless `result` shows
    another), against references rendered from that frame as a static scene."""
    from harness.scene.motion import EVAL_FRAME, scene_at
    moving = scene.motion is not None
    cfg = frame_config(cfg)
    res = result or one_frame(ctx, scene, first_frame=EVAL_FRAME if moving else 1, frame=cfg.with_counters(True))
    counted = {k: (float(v) if isinstance(v, float) else int(v)) for k, v in res.counters.items()}
    rec: dict = dict(counted) if counters else {}
    rec.update(visible_work(scene, counted))
    if not error:
        return rec
    same, exact = reference_configs(cfg, focus)
    pixels = scene.camera.width * scene.camera.height
    work = pixels * ((len(scene.decals) if same["decals"] != "none" else 0) +
                     (len(scene.lights) if same["lights"] != "none" else 0))
    if work > max_reference_work:
        rec["note"] = (f"reference skipped: {work:.3g} pixel x items > max_reference_work {max_reference_work:.3g}")
        return rec
    if moving:  # the frame as a static scene: also checks the moving frame's own updates
        ref_scene, ref_key = scene_at(scene, res.frame), (scene_key, res.frame)
        rec["eval_frame"] = res.frame
    else:
        ref_scene, ref_key = scene, scene_key
    ref = res if not moving and _is_reference(cfg, same) else refs.get(ref_scene, ref_key, same)
    e = display_error(res.display(), ref.display())
    rec.update({k: e[k] for k in ERROR_KEYS})
    ex = res if not moving and _is_reference(cfg, exact) else refs.get(ref_scene, ref_key, exact)
    if ex is not ref:  # one render when the modes agree (ordered decals, no lights): the same error, not
        e = display_error(res.display(), ex.display())  # a second pass over the image (~0.15 s at 1080p)
    rec.update({"rmse_vs_exact": e["rmse"], "max_abs_vs_exact": e["max_abs"], "psnr_vs_exact": e["psnr"]})
    if flip:
        rec["flip"] = flip_error(res.image, ref.image)[0]
    mask = ref.reflective_mask
    if mask is not None:
        shown, wanted = res.display(), ref.display()
        refl, prim = display_error(shown, wanted, mask), display_error(shown, wanted, ~mask)
        rec.update({"reflective_pixels": int(mask.sum()), "rmse_reflective": refl["rmse"],
                    "max_abs_reflective": refl["max_abs"], "rmse_primary": prim["rmse"]})
    return rec


# Below this many true overlaps (pixels) per item, a run measures mostly empty work.
MIN_VISIBLE_WORK = 1.0


def visible_work(scene, counters: dict) -> dict:
    """True overlaps per decal / light: what each item costs in pixels. A technique that finds
    every overlap reports the scene's visible work, so an empty scene never passes unnoticed."""
    out = {}
    for kind, n in (("decal", len(scene.decals)), ("light", len(scene.lights))):
        if n and f"{kind}_overlaps" in counters:
            out[f"{kind}_work_per_item"] = round(counters[f"{kind}_overlaps"] / n, 3)
    return out


def visible_work_warnings(scene, rec: dict) -> list[str]:
    return [f"{scene.name}: {rec[k]:.3g} true overlaps per {k.split('_')[0]} (below {MIN_VISIBLE_WORK:g} pixel "
            "an item): the timing measures mostly empty work; use larger items, a closer camera or "
            "another viewpoint" for k in ("decal_work_per_item", "light_work_per_item")
            if k in rec and rec[k] < MIN_VISIBLE_WORK]


def timed(ctx, scene, cfg, protocol: Protocol, first_frame: int = 1) -> dict:
    """Timed frames of one configuration, counters off: samples, warm-up and set-up cost. The one
    timing path: `render`, `compare`, sweeps, the paper and the regression gate's workers all take
    their times from `time_frames` on a Renderer built here (or, for the gate, built the same way:
    counters off), never from a frame that ran the counters passes."""
    from harness.gpu.shaders import recording_sources
    t0 = time.perf_counter()
    frame = frame_config(cfg).with_counters(False)
    with recording_sources() as shader_keys, renderer(ctx, scene, frame) as r:
        r.seek(first_frame)
        build_s = time.perf_counter() - t0
        samples, n_warm, converged = time_frames(r, protocol)
    return {"samples": samples, "warmup_frames": n_warm, "converged": converged, "build_s": build_s,
            "code_version": code_version(frame, shader_keys)}


def code_files(cfg) -> list[Path]:
    """The Python files whose code a measurement of `cfg` ran: its techniques' modules and every
    module of their bases (ray-tracing-pipeline runs ray-query's code), the techniques' shared
    modules, the renderer, the Vulkan door (harness/gpu), the measuring and timing loops, the
    constants and the layout. Another registered plug-in is not in it: adding a technique leaves
    the others' versions alone."""
    import inspect

    import techniques
    from harness import constants, gpu, layout, render, timing
    # a FrameConfig, or its keyword arguments (a test names only the techniques)
    names = cfg if isinstance(cfg, dict) else vars(cfg)
    used = [techniques.get(kind, names.get(kind) or "none") for kind in ("decals", "lights")]
    mods = {Path(inspect.getsourcefile(base)) for cls in used for base in inspect.getmro(cls)
            if base.__module__.split(".")[0] == "techniques"}
    plugins = {Path(inspect.getsourcefile(c)) for c in techniques.all_techniques()}
    framework = [p for p in Path(techniques.__file__).parent.glob("*.py") if p not in plugins]
    for pkg in (render, gpu):
        framework += Path(pkg.__file__).parent.glob("*.py")
    framework += [Path(m.__file__) for m in (constants, layout, timing)] + [Path(__file__)]
    return sorted(mods | set(framework))


def code_version(cfg, shader_keys) -> str:
    """A short hash of the code a measurement ran: every shader source it compiled (keyed with its
    includes) and the Python files of `code_files`. Rows of one point with two code versions come
    from two versions of the code."""
    import hashlib
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for k in sorted(shader_keys):
        h.update(k.encode())
    for p in code_files(cfg):
        rel = p.resolve().relative_to(root) if p.resolve().is_relative_to(root) else Path(p.name)
        h.update(str(rel).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:12]
