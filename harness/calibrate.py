"""Device calibration: what the shared machinery costs on this device, so that a table of
technique times can be read. Four numbers, each GPU-timed (median of the later half of
`frames`, past any clock ramp); the shaders are in shaders/calibrate/:

  compute_alu     a fixed ALU loop in a compute dispatch: GFLOP/s of multiply-adds.
  fragment_alu    the same loop in the fragment shader of a full-screen triangle at the run's
                  resolution, one invocation per pixel: GFLOP/s. The lent NVIDIA GPU was seen to
                  run fragment arithmetic far slower than compute; this says by how much.
  fragment_fill   the full-screen triangle writing the four G-buffer targets with no arithmetic:
                  Gpixel/s, the fill rate that bounds every full-screen raster pass.
  gbuffer_empty   the frame's own G-buffer pass of the built-in `floor` scene with no decals
                  and no lights (frame/gbuffer): the floor that every deferred frame pays.

`decalbench doctor --calibrate` prints them; every sweep writes them into run.json.
"""
from __future__ import annotations

import numpy as np

YARD_INVOCATIONS = 16384
ALU_GROUP = 64  # calibrate/alu.comp's workgroup (CALIBRATE_ALU_WG)
# Frames each calibration measurement times (the median of their later half is kept): a
# yardstick's own count, not the [protocol]'s measured frames.
YARDSTICK_FRAMES = 30
FLOPS_PER_ITER = 8  # two pairs of multiply-add on two values (shaders/calibrate/alu_loop.glsl)


class Yardstick:
    """The fixed compute ALU kernel, timed with GPU timestamps."""

    def __init__(self, ctx, iters: int):
        from harness import gpu
        self.ctx, self.iters = ctx, int(iters)
        self.res = []
        own = self.res.append
        self.buf = ctx.buffer(YARD_INVOCATIONS * 4)
        own(self.buf)
        spv = gpu.compile_file("calibrate/alu.comp", {"ITERS": self.iters})
        layout, group = gpu.declared_group(ctx, "calibration", {"calibrate/alu.comp": spv}, 0, {"Out": self.buf})
        own(layout)
        own(group)
        pipe = gpu.ComputePipeline(ctx, spv, [layout])
        own(pipe)
        self.ts = gpu.TimestampPool(ctx, 4)
        own(self.ts)
        cmd = self.cmd = ctx.commands()
        own(cmd)
        cmd.begin()
        cmd.reset_queries(self.ts)
        cmd.timestamp(self.ts, "begin")
        cmd.bind(pipe, [group])
        cmd.dispatch(YARD_INVOCATIONS // ALU_GROUP)
        cmd.barrier()
        cmd.timestamp(self.ts, "end")
        cmd.end()

    def measure(self, frames: int) -> list[float]:
        out = []
        for _ in range(frames):
            self.ctx.submit(self.cmd, wait=True)
            out.append(self.ts.read()["end"] / 1e6)
        return out

    def release(self):
        for r in reversed(self.res):
            r.release()
        self.res = []


def _fullscreen_ms(ctx, width: int, height: int, iters: int, frames: int) -> float:
    from harness import gpu
    from harness.render.frame import GBUFFER_FORMATS as formats  # the frame's own targets
    res = []
    try:
        targets = [ctx.image(width, height, f) for f in formats]
        res += targets
        pipe = gpu.GraphicsPipeline(ctx, gpu.compile_file("calibrate/fullscreen.vert"),
                                    gpu.compile_file("calibrate/fullscreen.frag", {"ITERS": int(iters)}),
                                    [], color_formats=formats, depth_format=None, depth_test=False,
                                    depth_write=False, cull="none")
        res.append(pipe)
        ts = gpu.TimestampPool(ctx, 4)
        res.append(ts)
        cmd = ctx.commands()
        res.append(cmd)
        cmd.begin()
        cmd.reset_queries(ts)
        cmd.timestamp(ts, "begin")
        cmd.begin_rendering(width, height, targets, None, clear_colors=[(0, 0, 0, 0)] * 4)
        cmd.bind(pipe, [])
        cmd.draw(3)
        cmd.end_rendering()
        cmd.barrier()
        cmd.timestamp(ts, "end")
        cmd.end()
        out = []
        for _ in range(frames):
            ctx.submit(cmd, wait=True)
            out.append(ts.read()["end"] / 1e6)
        return float(np.median(out[len(out) // 2:]))  # the later half: past any clock ramp
    finally:
        for r in reversed(res):
            r.release()


def calibrate(ctx, width: int, height: int, frames: int = YARDSTICK_FRAMES, iters: int = 2000) -> dict:
    """The calibration record (see the module docstring); times in ms, rates as named."""
    from harness.measure import Protocol, timed
    from harness.scene import load_scene
    y = Yardstick(ctx, iters)
    try:
        comp = y.measure(frames)
    finally:
        y.release()
    comp_ms = float(np.median(comp[len(comp) // 2:]))
    frag_ms = _fullscreen_ms(ctx, width, height, iters, frames)
    fill_ms = _fullscreen_ms(ctx, width, height, 0, frames)
    scene = load_scene("floor", width=width, height=height)
    empty = timed(ctx, scene, dict(decals="none", lights="none"), Protocol(warmup=0, frames=frames))
    g = [f["frame/gbuffer"] for f in empty["samples"]]
    gb_ms = float(np.median(g[len(g) // 2:]))
    px = width * height
    return {"resolution": f"{width}x{height}", "frames": frames, "alu_iters": iters,
            "compute_alu_ms": round(comp_ms, 4),
            "compute_alu_gflops": round(YARD_INVOCATIONS * iters * FLOPS_PER_ITER / comp_ms / 1e6, 2),
            "fragment_alu_ms": round(frag_ms, 4),
            "fragment_alu_gflops": round(px * iters * FLOPS_PER_ITER / frag_ms / 1e6, 2),
            "fragment_fill_ms": round(fill_ms, 4),
            "fragment_fill_gpixels": round(px / fill_ms / 1e6, 3),
            "gbuffer_empty_ms": round(gb_ms, 4)}


def format_calibration(c: dict) -> str:
    return (f"calibration at {c['resolution']} (median of the later half of {c['frames']} frames):\n"
            f"  compute ALU     {c['compute_alu_ms']:.3f} ms  ({c['compute_alu_gflops']:.0f} GFLOP/s)\n"
            f"  fragment ALU    {c['fragment_alu_ms']:.3f} ms  ({c['fragment_alu_gflops']:.0f} GFLOP/s; "
            f"{c['compute_alu_gflops'] / max(c['fragment_alu_gflops'], 1e-9):.1f}x below compute)\n"
            f"  fragment fill   {c['fragment_fill_ms']:.3f} ms  ({c['fragment_fill_gpixels']:.2f} Gpixel/s, "
            f"4 targets)\n"
            f"  empty G-buffer  {c['gbuffer_empty_ms']:.3f} ms  (built-in floor scene, frame/gbuffer)")
