"""deferred-decals (Kim & Pope 2012, screen-space decals): after the G-buffer pass every decal's
box is rasterised into the G-buffer's albedo / normal / material attachments with hardware
"over" blending. One draw, 36 vertices per decal pulled from the decals[] buffer; primitive
order = buffer order = (layer, weight, index) order, so blending is the shared `ordered` mode.

Depth: test on, write off. Every box is drawn with BACK faces only (cull front) and the depth
compare reversed (greater_equal): a back face passes wherever the scene surface lies in front of
it. That is correct with the camera inside a box and for boxes crossing the near plane, and it
keeps all decals in ONE draw (splitting front-face and back-face boxes into two draws would
break the blend order). Caveat: a box whose back faces lie beyond the far plane is clipped there
(pixels behind the clipped part lose the decal); there is no depth clamp in our pipelines.

The fragment shader reads the camera-relative position from gb_position (param position =
"gbuffer", the default) or reconstructs it from the depth buffer with frame.inv_view_proj
(position = "depth", the classic Kim & Pope way; the depth image is this pass's read-only depth
attachment, in GENERAL layout, sampled with texelFetch: then FrameConfig.depth_format sets the
precision, docs/accuracy.md), and runs the exact oriented-box test + evaluation (decal_eval). The angle fade needs the undecorated G-buffer
normal, the same one brute force uses, but the normal image is an attachment being blended in
this pass (reading it would be a feedback loop), so a tiny compute pass ("normal_copy",
shaders/deferred_decals_normal_copy.comp) copies it to a scratch image of the normal's format
first (bit-exact). Only scenes with angle_fade run it.

Boxes are inflated by a small margin (params) so that rasterisation is conservative: every
pixel whose point the exact test accepts is covered by a back face that lies measurably behind
the point (depth precision). The exact test decides; the margin only costs a few fragments.

Counters: the shading pass overwrites counters[] after this pass, so the fragment shader counts
into a buffer of its own (x: fragments = candidates, y: true overlaps) and a pass after shading
("counters", shaders/deferred_decals_counters.comp) adds it into counters[].xy.
"""
from __future__ import annotations

from harness import gpu

from . import register
from .base import Param, Technique, own_set

# Workgroups of the normal copy (COPY_GROUP x COPY_GROUP pixels) and of the counter merge (one
# invocation a pixel); contract.glsl gives them to the shaders.
COPY_GROUP, COUNTERS_GROUP = 8, 64


@register
class DeferredDecals(Technique):
    name, kind = "deferred-decals", "decals"
    description = ("screen-space decal boxes rasterised into the G-buffer with hardware 'over' blending "
                   "(Kim & Pope 2012); back faces + greater_equal depth, one draw in blend order")
    requires = ("fragment_stores_and_atomics",)
    blend_modes = ("ordered",)
    shading_paths = ("deferred",)
    capabilities = {"reflections": False}  # decals live in the G-buffer only: reflections can't see them
    gather_shader = "decals/none.glsl"     # decals are already in the G-buffer at shading time
    POSITIONS = ("gbuffer", "depth")
    params = {"inflate": Param(0.01, "relative box inflation (conservative rasterisation)", low=0, high=1,
                               high_open=True),
              "inflate_abs": Param(1e-3, "absolute box inflation (scene units)", low=0, high=1, high_open=True),
              "position": Param("gbuffer", "where the decal pass gets the surface point: gbuffer (the fp32 "
                                           "camera-relative position image) or depth (reconstructed from the "
                                           "depth buffer, Kim & Pope)", choices=POSITIONS)}

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        frame, ctx = self.frame, self.ctx
        self.from_depth = self.p["position"] == "depth"
        w, h = frame.width, frame.height
        self.n = len(frame.packed_decals)
        self.counting = bool(frame.cfg.counters)
        self.ng = frame.own(ctx.image(w, h, frame.gbuffer[1].fmt))  # a copy of the normal target
        self.counts = frame.own(ctx.buffer(w * h * 8 if self.counting else 16))
        resources = {"ng_copy": self.ng, "DecalCounts": self.counts}
        if self.from_depth:  # the pass's own (read-only) depth attachment, sampled with texelFetch
            self.depth_sampler = frame.own(ctx.sampler(linear=False))
            resources["depth_tex"] = (frame.depth, self.depth_sampler)
        defs = dict(frame.defines)
        defs.update(INFLATE_REL=f"float({float(self.p['inflate'])!r})",
                    INFLATE_ABS=f"float({float(self.p['inflate_abs'])!r})",
                    POSITION_FROM_DEPTH=int(self.from_depth))
        frame_defs = frame.defines
        shaders = {"deferred_decals.vert": gpu.compile_file("deferred_decals.vert", defs),
                   "deferred_decals.frag": gpu.compile_file("deferred_decals.frag", defs),
                   "deferred_decals_normal_copy.comp": gpu.compile_file("deferred_decals_normal_copy.comp", frame_defs)}
        if self.counting:
            shaders["deferred_decals_counters.comp"] = gpu.compile_file("deferred_decals_counters.comp", frame_defs)
        self.layout, self.group = own_set(frame, self.owner, shaders, 1, resources)
        layouts = [frame.frame_layout, self.layout]
        self.draw_pipeline = frame.own(gpu.GraphicsPipeline(
            ctx, shaders["deferred_decals.vert"], shaders["deferred_decals.frag"],
            layouts, color_formats=[img.fmt for img in frame.gbuffer[:3]], depth_format=frame.cfg.depth_format,
            blend=["over", "over", "over"], depth_test=True, depth_write=False, depth_compare="greater_equal",
            cull="front", depth_clamp=ctx.info.has("depth_clamp")))
        self.copy_pipeline = frame.own(gpu.ComputePipeline(ctx, shaders["deferred_decals_normal_copy.comp"], layouts))
        self.merge_pipeline = None
        if self.counting:
            self.merge_pipeline = frame.own(gpu.ComputePipeline(ctx, shaders["deferred_decals_counters.comp"], layouts))

    # -- passes ------------------------------------------------------------------------------------
    def record_reset(self, cmd):
        if self.counting:
            cmd.fill(self.counts, 0)

    def passes_before_shading(self):
        out = []
        if self.frame.scene.angle_fade and self.n:
            out.append(("normal_copy", self._record_copy))
        out.append(("draw", self._record_draw))
        return out

    def passes_after_shading(self):
        return [("counters", self._record_merge)] if self.counting else []

    def _record_copy(self, cmd):
        frame = self.frame
        cmd.bind(self.copy_pipeline, [frame.frame_group, self.group])
        g = COPY_GROUP
        cmd.dispatch((frame.width + g - 1) // g, (frame.height + g - 1) // g)

    def _record_draw(self, cmd):
        frame = self.frame
        if not self.n:
            return
        cmd.begin_rendering(frame.width, frame.height, list(frame.gbuffer[:3]), frame.depth, clear_colors=None, clear_depth=None)
        cmd.bind(self.draw_pipeline, [frame.frame_group, self.group])
        cmd.draw(36 * self.n)
        cmd.end_rendering()

    def _record_merge(self, cmd):
        frame = self.frame
        cmd.bind(self.merge_pipeline, [frame.frame_group, self.group])
        cmd.dispatch((frame.width * frame.height + COUNTERS_GROUP - 1) // COUNTERS_GROUP)

    def stats(self):
        return {"vertices": 36 * self.n}
