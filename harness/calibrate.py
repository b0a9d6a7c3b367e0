"""Device calibration: what the shared machinery costs on this device, so that a table of
technique times can be read. Three numbers, each GPU-timed (median of `frames`):

  compute_alu     a fixed ALU kernel in a compute dispatch (the regression gate's yardstick):
                  GFLOP/s of fused multiply-adds.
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

ALU_SRC = """
float alu_loop(float a, float b) {
    for (int k = 0; k < ITERS; ++k) {
        a = a * 0.99990 + b * 1e-3;
        b = b * 0.99995 - a * 1e-3;
    }
    return a + b;
}
"""
YARDSTICK_SRC = """#version 460
// decalbench regress yardstick: fixed ALU work that no project code touches.
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) buffer Out { float v[]; } o;
void main() {
    uint i = gl_GlobalInvocationID.x;
    float a = float(i) * 1e-4, b = 1.0;
    for (int k = 0; k < ITERS; ++k) {
        a = a * 0.99990 + b * 1e-3;
        b = b * 0.99995 - a * 1e-3;
    }
    o.v[i] = a + b;
}
"""
YARD_INVOCATIONS = 16384
FLOPS_PER_ITER = 8  # two pairs of multiply-add on two values

FULLSCREEN_VERT = """#version 460
void main() {  // one triangle covering the viewport
    vec2 p = vec2((gl_VertexIndex << 1) & 2, gl_VertexIndex & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.5, 1.0);
}
"""
FULLSCREEN_FRAG = """#version 460
layout(location = 0) out vec4 o0;
layout(location = 1) out vec4 o1;
layout(location = 2) out vec4 o2;
layout(location = 3) out vec4 o3;
""" + ALU_SRC + """
void main() {
    float v = ITERS > 0 ? alu_loop(gl_FragCoord.x * 1e-4, 1.0) : gl_FragCoord.x;
    o0 = vec4(v); o1 = vec4(0.5); o2 = vec4(0.25); o3 = vec4(gl_FragCoord.xy, 0.0, 1.0);
}
"""


class Yardstick:
    """A fixed compute kernel timed with GPU timestamps (also the regression gate's time unit)."""

    def __init__(self, ctx, iters: int):
        from harness import gpu
        self.ctx, self.iters = ctx, int(iters)
        src = YARDSTICK_SRC.replace("#version 460\n", f"#version 460\n#define ITERS {self.iters}\n", 1)
        self.res = []
        own = self.res.append
        self.buf = ctx.buffer(YARD_INVOCATIONS * 4)
        own(self.buf)
        layout = gpu.SetLayout(ctx, [(0, "storage_buffer")])
        own(layout)
        group = gpu.BindGroup(layout, {0: self.buf})
        own(group)
        pipe = gpu.ComputePipeline(ctx, gpu.compile_source(src, "comp", "regress_yardstick"), [layout])
        own(pipe)
        self.ts = gpu.TimestampPool(ctx, 4)
        own(self.ts)
        cmd = self.cmd = ctx.commands()
        own(cmd)
        cmd.begin()
        cmd.reset_queries(self.ts)
        cmd.timestamp(self.ts, "begin")
        cmd.bind(pipe, [group])
        cmd.dispatch(YARD_INVOCATIONS // 64)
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
    defs = {"ITERS": int(iters)}
    formats = ["rgba16f", "rgba16f", "rgba16f", "rgba32f"]
    res = []
    try:
        targets = [ctx.image(width, height, f) for f in formats]
        res += targets
        pipe = gpu.GraphicsPipeline(ctx, gpu.compile_source(FULLSCREEN_VERT, "vert", "calibrate_fullscreen"),
                                    gpu.compile_source(_with_defines(FULLSCREEN_FRAG, defs), "frag",
                                                       f"calibrate_fragment_{iters}"),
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


def _with_defines(src: str, defs: dict) -> str:
    head = "".join(f"#define {k} {v}\n" for k, v in defs.items())
    return src.replace("#version 460\n", "#version 460\n" + head, 1)


def calibrate(ctx, width: int = 1920, height: int = 1017, frames: int = 30, iters: int = 2000) -> dict:
    """The calibration record (see the module docstring); times in ms, rates as named."""
    from harness.scene import load_scene
    from techniques.frame import FrameConfig, Renderer
    y = Yardstick(ctx, iters)
    try:
        comp = y.measure(frames)
    finally:
        y.release()
    comp_ms = float(np.median(comp[len(comp) // 2:]))
    frag_ms = _fullscreen_ms(ctx, width, height, iters, frames)
    fill_ms = _fullscreen_ms(ctx, width, height, 0, frames)
    scene = load_scene("floor", width=width, height=height)
    with Renderer(ctx, scene, FrameConfig(decals="none", lights="none", counters=False)) as r:
        g = [f["frame/gbuffer"] for f in r.render(frames)]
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
