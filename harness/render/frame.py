"""The shared passes: scene upload, the geometry pass and the shading pass, with a decal
technique and a light technique plugged in. The frame's command buffer is recorded once and
re-submitted; GPU timestamps name every pass as a path (frame/gbuffer, frame/decals/...).

Shading paths (FrameConfig.shading):
  "deferred": G-buffer pass (frame/gbuffer), then a full-screen compute (or ray-generation) pass
      that shades from the G-buffer (frame/shading).
  "forward": depth pre-pass (frame/depth_prepass), then the geometry again with depth test EQUAL
      and a fragment shader that applies decals and lights per fragment (frame/shading): the same
      generated source as the compute pass with a fragment main (shaders/forward.glsl).
  "visibility-buffer" (Burns & Hunt 2013): a pass writing only triangle id + 1 and depth
      (frame/vbuffer), then a full-screen pass that fetches the triangle's vertices, intersects the
      camera ray with its plane for barycentrics and shades with the same code (frame/shading).
A technique lists the paths it supports in `shading_paths`; other combinations are refused.

Shading stage (FrameConfig.shading_stage, the result in Renderer.shading_stage): the deferred and
visibility-buffer shading pass is a compute dispatch ("compute") or a ray-generation shader of a
ray-tracing pipeline ("raygen"; the same shade_pixel, shaders/rt/shade_raygen.glsl). "auto" picks
raygen when a technique needs it (ray-tracing-pipeline techniques, `shading_stage = "raygen"`) or
when reflections are on and the device has no ray queries (the H100); "raygen" forces it (tests
on lavapipe); "compute" refuses techniques that need raygen. The forward path shades in a
fragment shader ("fragment") and cannot be raygen.

Reflections (FrameConfig.reflections): a triangle acceleration structure of the scene (built
once), and in the shading pass surfaces with roughness below reflection_roughness trace up to
reflection_bounces reflection rays (shaders/include/reflect.glsl): with a ray query in a compute
or fragment pass, or with traceRayEXT from the ray-generation pass (REFL_RT_PIPELINE 1; the
pipeline's hit groups and miss shaders are numbered in harness/render/rt_shading.py). Only the
closest-hit query differs between the two; the shading of the hit is the same code. At a hit,
decals and lights come from the same techniques where their capabilities["reflections"] says they
can find items at an arbitrary point; otherwise the hit gets none (the error that shows in the
reflective pixels, `reflective_mask()`).
"""
from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np

from harness import gpu
from harness.scene import MAX_LAYERS, Scene

from techniques.base import SceneSize, TechniqueError
from harness.constants import SKY
from .frame_config import FrameConfig, check_frame, preflight
from harness.layout import DECAL_MATERIAL, FRAME_IMAGE_FORMATS, FRAME_SET, MATERIAL, REFLECTION_BINDINGS
from .packing import frame_uniforms, item_limits, pack_decals, pack_geometry, pack_lights
from . import rt_shading

FALLOFF_IDS = {"paper": 0, "windowed": 1, "physical": 2}
BLEND_IDS = {"ordered": 0, "layered-wboit": 1}
GBUFFER_TARGETS = ("albedo", "normal", "material", "position")
GBUFFER_FORMATS = tuple(FRAME_IMAGE_FORMATS[f"gb_{t}"] for t in GBUFFER_TARGETS)
SHADE_PATH_IDS = {"deferred": 0, "forward": 1, "visibility-buffer": 2}
# The compute shading pass runs in square workgroups of SHADE_GROUP x SHADE_GROUP pixels (SHADE_WG).
SHADE_GROUP = 8


class Renderer:
    """Renders one scene with one decal technique and one light technique."""

    def __init__(self, ctx: gpu.Context, scene: Scene, cfg: FrameConfig | None = None):
        self.ctx, self.scene = ctx, scene
        cfg = cfg or FrameConfig()
        size = SceneSize.of(scene)
        check_frame(ctx, cfg, size)  # what was asked for can run here (else the error says why) ...
        cfg, self.left_out = self._what_the_scene_needs(scene, cfg)
        self.cfg = cfg
        # ... so what the scene needs of it (less of the same) can: nothing below refuses
        classes, stage, reason = preflight(cfg, ctx.info, size)
        assert reason is None, reason
        self.shading_stage = stage
        self.hit_groups = rt_shading.hit_groups(classes)  # of the raygen shading pipeline
        # the accumulators of layered-wboit hold only the layers the decals use
        self.decal_layers = _layers(scene) if cfg.blend == "layered-wboit" and len(scene.decals) else MAX_LAYERS
        scene.validate(item_limits(ctx.info.limits))
        self._owned: list = []
        self.width, self.height = scene.camera.width, scene.camera.height
        self.techniques = {}
        try:
            self._upload()
            for kind, params in (("decals", cfg.decal_params), ("lights", cfg.light_params)):
                self.techniques[kind] = classes[kind](self._inputs(kind), params)
            self._build_pipelines()
            self.updates = None
            if scene.motion is not None:
                # the frame updates of a moving scene, as cfg.motion asks: the host's or the GPU's pass
                if cfg.motion == "gpu":
                    from .gpu_motion import GpuMotion
                    self.updates = GpuMotion(self)
                else:
                    from .dynamic import FrameUpdates
                    self.updates = FrameUpdates(self)
            self.frame_index = 0  # the last frame rendered; 0: the set-up's (the scene as placed)
            self._record()
        except BaseException:
            self.release()
            raise

    @staticmethod
    def _what_the_scene_needs(scene: Scene, cfg: FrameConfig) -> tuple[FrameConfig, list[str]]:
        """The configuration less what this scene cannot use, and a line for each thing left out:
        a kind with no items gets no technique (no passes, no structures, no gather), reflections
        with no surface smooth enough to reflect get no scene structure and no rays."""
        left_out = []
        for kind, n in (("decals", len(scene.decals)), ("lights", len(scene.lights))):
            name = getattr(cfg, kind) or "none"
            if n == 0 and name != "none":
                left_out.append(f"{kind}: none in the scene, so {kind}/{name} builds and records nothing")
                cfg = dataclasses.replace(cfg, **{kind: "none", f"{kind[:-1]}_params": None})
        if cfg.blend == "layered-wboit" and len(scene.decals) and _layers(scene) < MAX_LAYERS:
            left_out.append(f"layers: the decals use {_layers(scene)} of {MAX_LAYERS} blend layers, so layered-wboit "
                            f"accumulates {_layers(scene)}")
        if cfg.reflections:
            rough = [scene.materials.roughness] + ([scene.decal_materials.roughness] if len(scene.decals) else [])
            if not any(np.any(r < cfg.reflection_roughness) for r in rough):
                left_out.append(f"reflections: no scene or decal material has roughness below "
                                f"{cfg.reflection_roughness:g}, so no scene acceleration structure and no rays")
                cfg = dataclasses.replace(cfg, reflections=False)
        return cfg, left_out

    def _inputs(self, kind: str):
        """What the technique of `kind` may use (techniques.base.FrameInputs), raygen techniques
        with their hit group."""
        from techniques.base import FrameInputs
        return FrameInputs(ctx=self.ctx, scene=self.scene, cfg=self.cfg, width=self.width, height=self.height,
                           packed_decals=self.decals_np, decal_order=self.decal_order, packed_lights=self.lights_np,
                           frame_layout=self.frame_layout, frame_group=self.frame_group,
                           gbuffer=tuple(self.gbuffer), depth=self.depth, output=self.output,
                           defines=self.shader_defines(), own=self.own,
                           hit_group=self.hit_groups.get(kind))

    # -- resources -----------------------------------------------------------------------------
    def own(self, res):
        self._owned.append(res)
        return res

    def _upload(self):
        ctx, s, cfg = self.ctx, self.scene, self.cfg
        self.uniforms = self.own(ctx.uniform_buffer(frame_uniforms(s, cfg)))
        self.vertices_np = pack_geometry(s)
        self.vertex_count = len(self.vertices_np)
        self.vertices = self.own(ctx.array_buffer(self.vertices_np))
        m = s.materials
        mats = np.zeros(len(m.albedo), MATERIAL)
        mats["albedo_rough"][:, :3], mats["albedo_rough"][:, 3], mats["metal"][:, 0] = m.albedo, m.roughness, m.metalness
        self.materials = self.own(ctx.array_buffer(mats))
        self.decals_np, self.decal_order = pack_decals(s)
        self.decals = self.own(ctx.array_buffer(self.decals_np))
        dm = s.decal_materials
        dmat = np.zeros(len(dm.roughness), DECAL_MATERIAL)
        dmat["rough_metal"][:, 0], dmat["rough_metal"][:, 1] = dm.roughness, dm.metalness
        self.decal_materials = self.own(ctx.array_buffer(dmat))
        normal_rgba = np.concatenate([dm.normal * 0.5 + 0.5, np.ones(dm.normal.shape[:-1] + (1,), np.float32)], -1)
        self.decal_albedo = self.own(ctx.texture_array(dm.albedo))
        self.decal_normal = self.own(ctx.texture_array(normal_rgba))
        self.sampler = self.own(ctx.sampler(linear=True))
        self.lights_np = pack_lights(s, cfg.tau)
        self.lights = self.own(ctx.array_buffer(self.lights_np))
        self.counters = self.own(ctx.buffer(self.width * self.height * 16 if cfg.counters else 16))
        w, h = self.width, self.height
        self.gbuffer = [self.own(ctx.image(w, h, f)) for f in GBUFFER_FORMATS]
        self.depth = self.own(ctx.image(w, h, cfg.depth_format))
        self.output = self.own(ctx.image(w, h, FRAME_IMAGE_FORMATS["out_color"]))
        vb = cfg.shading == "visibility-buffer"
        self.vbuffer = self.own(ctx.image(w if vb else 1, h if vb else 1, FRAME_IMAGE_FORMATS["vb_id"]))
        rw, rh = (w, h) if cfg.reflections else (1, 1)
        self.refl_mask = self.own(ctx.image(rw, rh, FRAME_IMAGE_FORMATS["refl_mask"]))
        bindings = [(b, kind) for b, (kind, _) in FRAME_SET.items() if b not in REFLECTION_BINDINGS]
        resources = {
            0: self.uniforms, 1: self.vertices, 2: self.materials, 3: self.decals, 4: self.decal_materials,
            5: (self.decal_albedo, self.sampler), 6: (self.decal_normal, self.sampler), 7: self.lights,
            8: self.counters, 9: self.gbuffer[0], 10: self.gbuffer[1], 11: self.gbuffer[2], 12: self.gbuffer[3],
            13: self.output, 14: self.vbuffer, 15: self.refl_mask}
        self.scene_blas = self.scene_tlas = None
        if cfg.reflections:
            from harness.gpu.accel import IDENTITY_3x4, instance_records, instance_tlas
            from harness.gpu.accel_triangles import triangle_blas
            self.scene_blas = self.own(triangle_blas(ctx, self.vertices_np["pos_mat"][:, :3])).build_now()
            self.scene_tlas = self.own(instance_tlas(ctx, instance_records(IDENTITY_3x4, self.scene_blas))).build_now()
            bindings += [(b, FRAME_SET[b][0]) for b in REFLECTION_BINDINGS]
            resources[REFLECTION_BINDINGS[0]] = self.scene_tlas
        self.frame_layout = self.own(gpu.SetLayout(ctx, bindings))
        self.frame_group = self.own(gpu.BindGroup(self.frame_layout, resources))
        self.timestamps = self.own(gpu.TimestampPool(ctx, 32))
        self.statistics = self.own(gpu.StatisticsPool(ctx)) if ctx.info.has("pipeline_statistics") else None

    def shader_defines(self) -> dict:
        return {"BLEND_MODE": BLEND_IDS[self.cfg.blend], "FALLOFF": FALLOFF_IDS[self.cfg.falloff],
                "COUNTERS": int(self.cfg.counters), "DECAL_LAYERS": self.decal_layers}

    def _shading_defines(self) -> dict:
        """Defines of the shading pass only: path, reflections, and what techniques do at reflection hits."""
        cfg = self.cfg
        defs = {"SHADE_PATH": SHADE_PATH_IDS[cfg.shading], "REFLECTIONS": int(bool(cfg.reflections))}
        if cfg.reflections:
            caps = {k: bool(t.capabilities.get("reflections", False)) for k, t in self.techniques.items()}
            defs.update(REFL_ROUGHNESS=f"float({float(cfg.reflection_roughness)!r})",
                        REFL_BOUNCES=int(cfg.reflection_bounces),
                        DECALS_AT_HITS=int(caps["decals"]), LIGHTS_AT_HITS=int(caps["lights"]),
                        REFL_RT_PIPELINE=int(self.shading_stage == "raygen"))
            if self.shading_stage == "raygen":
                defs.update(rt_shading.reflection_defines(self.hit_groups))
        return defs

    # The sets the shading pass binds the decal and the light technique's resources to (the
    # gathers' `set =` says the same).
    TECHNIQUE_SETS = {"decals": 1, "lights": 2}

    def _build_pipelines(self):
        ctx = self.ctx
        defs = self.shader_defines()
        shading = self.cfg.shading
        vert = gpu.compile_file("gbuffer.vert", defs)
        if shading == "deferred":
            self.gbuffer_pipeline = self.own(gpu.GraphicsPipeline(
                ctx, vert, gpu.compile_file("gbuffer.frag", defs), [self.frame_layout],
                color_formats=list(GBUFFER_FORMATS), depth_format=self.cfg.depth_format, cull="none"))
        elif shading == "forward":
            self.gbuffer_pipeline = self.own(gpu.GraphicsPipeline(
                ctx, vert, gpu.compile_file("forward.depth.frag", defs), [self.frame_layout],
                color_formats=[], depth_format=self.cfg.depth_format, cull="none"))
        else:
            self.gbuffer_pipeline = self.own(gpu.GraphicsPipeline(
                ctx, vert, gpu.compile_file("vbuffer.frag", defs), [self.frame_layout],
                color_formats=[self.vbuffer.fmt], depth_format=self.cfg.depth_format, cull="none"))
        for t in self.techniques.values():
            defs.update(t.defines())
        defs.update(self._shading_defines())
        exts = [e for t in self.techniques.values() for e in t.glsl_extensions]
        if self.cfg.reflections and self.shading_stage != "raygen":
            exts = list(dict.fromkeys([*exts, "GL_EXT_ray_query"]))
        name = f"shade-{self.techniques['decals'].name}-{self.techniques['lights'].name}-{shading}"
        if self.shading_stage == "raygen":
            name += "-raygen"
        # Compiled first: the techniques' sets are laid out as these modules declare them.
        if shading == "forward":  # ray-tracing-pipeline techniques are refused by their shading_paths
            assert all(t.shading_stage != "raygen" for t in self.techniques.values())
            frag = gpu.compile_source(self._shading_source(defs, exts, tail='#include "forward.glsl"\n'),
                                      "frag", name)
            modules = {"gbuffer.vert": vert, name: frag}
        elif self.shading_stage == "compute":
            modules = {name: gpu.compile_source(self._shading_source(defs, exts), "comp", name)}
        else:  # a ray-generation shader (ray-tracing-pipeline techniques, reflections without ray queries, or forced)
            stages = rt_shading.raygen_stages(self.techniques, defs, exts, self.cfg.reflections, name,
                                              self._shading_source)
            modules = stages.modules
        sets = [self.techniques[kind].shading_set(modules, index) for kind, index in self.TECHNIQUE_SETS.items()]
        self.layouts = [self.frame_layout, *(layout for layout, _ in sets)]
        self.groups = [self.frame_group, *(group for _, group in sets)]
        if shading == "forward":
            self.shading_pipeline = self.own(gpu.GraphicsPipeline(
                ctx, vert, frag, self.layouts, color_formats=[self.output.fmt], depth_format=self.cfg.depth_format,
                depth_test=True, depth_write=False, depth_compare="equal", cull="none"))
        elif self.shading_stage == "compute":
            self.shading_pipeline = self.own(gpu.ComputePipeline(ctx, modules[name], self.layouts))
        else:
            self.shading_pipeline = self.own(stages.pipeline(ctx, self.layouts))

    def _shading_source(self, defs: dict, extensions: list[str], gather: bool = True,
                        tail: str = "") -> str:
        gathers = (self.techniques["decals"].gather_shader, self.techniques["lights"].gather_shader)
        return shading_source(defs, extensions, gathers if gather else None, tail)

    # -- the frame -----------------------------------------------------------------------------
    def _record(self):
        """One command buffer per upload-ring slot (moving scenes) and per combination of the
        techniques' variants (e.g. ray-query's refit and rebuild frames)."""
        kinds = list(self.techniques)
        from .dynamic import SLOTS
        slots = range(SLOTS) if self.updates else [None]
        self.cmds = {}
        for combo in itertools.product(*(self.techniques[k].variants() for k in kinds)):
            for k, v in zip(kinds, combo):
                self.techniques[k].variant = v
            for slot in slots:
                cmd = self._record_frame(slot)
                self.cmds[(slot, combo)] = (cmd, list(self.timestamps.labels))

    def _record_frame(self, slot: int | None):
        cmd = self.own(self.ctx.commands())
        ts = self.timestamps
        cmd.begin()
        cmd.reset_queries(ts)
        if self.statistics is not None:
            cmd.begin_statistics(self.statistics)
        cmd.timestamp(ts, "frame/begin")
        if slot is not None:
            self.updates.record(cmd, slot, ts)  # frame/upload (motion = "host") or frame/motion ("gpu")
        if self.cfg.counters:
            cmd.fill(self.counters, 0)
        for t in self.techniques.values():
            t.record_reset(cmd)
        if self.cfg.reflections:
            cmd.clear_color(self.refl_mask, (0, 0, 0, 0))  # forward: sky pixels run no fragment
        cmd.barrier()
        shading = self.cfg.shading
        colors = {"deferred": self.gbuffer, "forward": [], "visibility-buffer": [self.vbuffer]}[shading]
        cmd.begin_rendering(self.width, self.height, colors, self.depth,
                            clear_colors=[(0, 0, 0, 0)] * len(colors), clear_depth=1.0)
        cmd.bind(self.gbuffer_pipeline, [self.frame_group])
        cmd.draw(self.vertex_count)
        cmd.end_rendering()
        cmd.barrier()
        cmd.timestamp(ts, {"deferred": "frame/gbuffer", "forward": "frame/depth_prepass",
                           "visibility-buffer": "frame/vbuffer"}[shading])
        for kind, t in self.techniques.items():
            for pname, rec in t.passes_before_shading():
                rec(cmd)
                cmd.barrier()
                cmd.timestamp(ts, f"frame/{kind}/{pname}")
        if shading == "forward":
            cmd.begin_rendering(self.width, self.height, [self.output], self.depth,
                                clear_colors=[(*SKY, 1.0)], clear_depth=None)
            cmd.bind(self.shading_pipeline, self.groups)
            cmd.draw(self.vertex_count)
            cmd.end_rendering()
        elif self.shading_pipeline.bind_point == gpu.ComputePipeline.bind_point:
            cmd.bind(self.shading_pipeline, self.groups)
            g = SHADE_GROUP
            cmd.dispatch((self.width + g - 1) // g, (self.height + g - 1) // g)
        else:
            from harness.gpu.rt_pipeline import trace_rays
            cmd.bind(self.shading_pipeline, self.groups)
            trace_rays(cmd, self.shading_pipeline, self.width, self.height)
        cmd.barrier()
        cmd.timestamp(ts, "frame/shading")
        for kind, t in self.techniques.items():
            for pname, rec in t.passes_after_shading():
                rec(cmd)
                cmd.barrier()
                cmd.timestamp(ts, f"frame/{kind}/{pname}")
        if self.statistics is not None:
            cmd.end_statistics(self.statistics)
        cmd.end()
        return cmd

    def seek(self, frame: int):
        """The next frame rendered is `frame` (>= 1). A moving scene's frames are a closed form of
        their index, and a refit's result depends only on the last build and the current boxes,
        so a frame rendered after a seek is the frame rendered after all those before it."""
        if frame < 1:
            raise TechniqueError(f"seek({frame}): frames after set-up are numbered from 1")
        self.frame_index = frame - 1

    def _submit_next(self) -> float:
        """The next frame: its host work (a moving scene's update), then submit and wait.
        Returns the host's update time in ms."""
        f = self.frame_index + 1
        t0 = time.perf_counter()
        slot = self.updates.prepare(f) if self.updates else None
        cmd, self._labels = self.cmds[(slot, tuple(t.frame_variant(f) for t in self.techniques.values()))]
        host_ms = (time.perf_counter() - t0) * 1e3
        self.ctx.submit(cmd, wait=True)
        self.frame_index = f
        return host_ms

    def target(self, name: str):
        """A render target of the last frame: a G-buffer image (GBUFFER_TARGETS, rgba) or
        "triangle_ids" (the visibility buffer: triangle id + 1, 0 where no triangle)."""
        if name in GBUFFER_TARGETS:
            return self.gbuffer[GBUFFER_TARGETS.index(name)]
        if name == "triangle_ids" and self.cfg.shading == "visibility-buffer":
            return self.vbuffer
        raise TechniqueError(f"render target {name!r}: this frame has {', '.join(GBUFFER_TARGETS)}"
                             + (", triangle_ids" if self.cfg.shading == "visibility-buffer" else
                                " (triangle_ids only with shading = visibility-buffer)"))

    def _pass_times(self) -> dict[str, float]:
        return pass_times(self.timestamps.read(self._labels))

    def render(self, frames: int) -> list[dict[str, float]]:
        """Render the next `frames` frames; returns per-frame pass times in ms (moving scenes:
        with host/update, the host's time to make the frame's data)."""
        out = []
        for _ in range(frames):
            host_ms = self._submit_next()
            times = self._pass_times()
            if self.updates:
                times["host/update"] = host_ms
            out.append(times)
        return out

    def render_host_overhead(self, frames: int) -> dict[str, float]:
        """Host time between frames against GPU frame time (Python must stay off the hot path)."""
        gpu_ms, host_gaps = [], []
        t_prev = None
        for _ in range(frames):
            t0 = time.perf_counter()
            if t_prev is not None:
                host_gaps.append((t0 - t_prev) * 1e3)
            self._submit_next()
            t1 = time.perf_counter()
            gpu_ms.append(self._pass_times()["frame/total"])
            t_prev = t1
        return {"frame_ms": float(np.median(gpu_ms)), "host_gap_ms": float(np.median(host_gaps)) if host_gaps else 0.0}

    def image(self) -> np.ndarray:
        """The last frame's linear radiance, (h, w, 3) float32."""
        return self.output.read()[..., :3].copy()

    def reflective_mask(self) -> np.ndarray:
        """(h, w) bool: pixels whose shading traced at least one reflection ray (last frame)."""
        if not self.cfg.reflections:
            return np.zeros((self.height, self.width), bool)
        return self.refl_mask.read().reshape(self.height, self.width) > 0

    def reflection_rays(self) -> np.ndarray:
        """(h, w) uint32: reflection rays traced per pixel (0 .. reflection_bounces), last frame."""
        if not self.cfg.reflections:
            return np.zeros((self.height, self.width), np.uint32)
        return self.refl_mask.read().reshape(self.height, self.width).copy()

    def counter_image(self) -> np.ndarray:
        """(h, w, 4) uint32: decal candidates, decal true overlaps, light candidates, lights applied."""
        if not self.cfg.counters:
            raise TechniqueError("counters were switched off for this render (counters=False)")
        return self.counters.read(np.uint32).reshape(self.height, self.width, 4)

    def counter_totals(self, counts: np.ndarray | None = None) -> dict[str, int]:
        """The frame's work counters summed, and the techniques' stats; `counts`: the counter
        image when the caller has read it already (at 1080p it is 33 MB)."""
        out = {}
        if self.cfg.counters:
            counts = self.counter_image() if counts is None else counts
            c = counts.reshape(-1, 4).sum(0, dtype=np.int64)
            out = {"decal_candidates": int(c[0]), "decal_overlaps": int(c[1]),
                   "decal_false_positives": int(c[0] - c[1]),
                   "light_candidates": int(c[2]), "light_overlaps": int(c[3]),
                   "light_false_positives": int(c[2] - c[3])}
        if self.statistics is not None:
            out.update(self.statistics.read())
        for kind, t in self.techniques.items():
            out.update({f"{kind}_{k}": v for k, v in t.stats().items()})
        return out

    def release(self):
        self.ctx.idle()  # a stop can come between a frame's submit and its wait
        for t in self.techniques.values():
            t.release()
        self.techniques = {}
        for res in reversed(getattr(self, "_owned", [])):
            res.release()
        self._owned = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def _layers(scene: Scene) -> int:
    """Blend layers the scene's decals use: 1 + the highest layer index."""
    return int(scene.decals.layer.max()) + 1 if len(scene.decals) else 1


def shading_source(defs: dict, extensions: list[str], gathers: tuple[str, str] | None, tail: str = "") -> str:
    """The generated shading source: defines, extensions, the shared includes, then (with
    `gathers`, the decal and light techniques' gather_shader files) both gather functions and
    shade_main.glsl, then `tail`."""
    source = gpu.preamble(defs, extensions)
    source += '#include "frame.glsl"\n#include "gbuffer_io.glsl"\n#include "blend.glsl"\n#include "light.glsl"\n'
    if gathers:
        source += "".join(f'#include "{g}"\n' for g in gathers) + '#include "shade_main.glsl"\n'
    return source + tail


def pass_times(stamps: dict[str, float]) -> dict[str, float]:
    """Timestamps (ns since frame/begin) -> per-pass milliseconds plus frame/total."""
    out, prev = {}, 0.0
    for label, t in stamps.items():
        if label == "frame/begin":
            continue
        out[label] = (t - prev) / 1e6
        prev = t
    out["frame/total"] = prev / 1e6
    return out
