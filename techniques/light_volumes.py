"""light-volumes: classic deferred light volumes. After the shading pass (sun + ambient, decals
applied and the decorated surface written back into the G-buffer) each light's proxy is
rasterised in ONE instanced draw (instance = light) and its contribution added with hardware
additive blending into the output image. No full-screen pass per light: fragments are bounded by
the proxies' screen footprints.

Proxy: a convex polyhedron that CIRCUMSCRIBES the light's cut-off volume, scaled a little more
(params) so rasterisation is conservative: windowed falloff (sphere of radius r) -> an
icosahedron whose in-radius is r (60 vertices; projected area ~1.5x the sphere's, vs ~1.9x
for the box) or the box; paper falloff (the axis-aligned cube of half-size r) -> the box.
The exact test (light_inside) runs per fragment.

Depth: test on, write off, BACK faces only with a greater_equal compare: a back face passes
where the scene surface lies in front of it. That handles the camera inside a volume, and since
a convex proxy has exactly one back face over each pixel, each pixel gets each light at most
once. Caveat: back faces beyond the far plane are clipped (lights near the far plane).

Counters: the shading pass writes counters[] first; this pass atomically adds light candidates
(fragments that passed the depth test) to .z and lights applied to .w.
"""
from __future__ import annotations

import numpy as np

from harness import gpu
from harness.constants import BOUNDED_FALLOFFS

from . import register
from .base import Param, Refusal, Technique, own_set, setting

PROXIES = ("auto", "box", "icosahedron")

# Corner c: bit 0 -> +x, bit 1 -> +y, bit 2 -> +z; triangles CCW around the outward normal.
_BOX = np.array([1, 3, 7, 1, 7, 5, 0, 4, 6, 0, 6, 2, 2, 6, 7, 2, 7, 3,
                 0, 1, 5, 0, 5, 4, 4, 5, 7, 4, 7, 6, 0, 2, 3, 0, 3, 1])


def box_proxy() -> np.ndarray:
    """(36, 3) unit cube (half-size 1) as a triangle list, CCW around outward normals."""
    c = np.arange(8)
    corners = np.stack([(c & 1) > 0, (c & 2) > 0, (c & 4) > 0], 1) * 2.0 - 1.0
    return corners[_BOX]


def icosahedron_proxy() -> np.ndarray:
    """(60, 3) icosahedron with in-radius 1 (circumscribes the unit sphere), CCW outward."""
    t = (1.0 + 5 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", n, a + b + c) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    inradius = (np.einsum("ij,ij->i", n, a) / np.linalg.norm(n, axis=1)).min()
    return (v / inradius)[f.reshape(-1)]


@register
class LightVolumes(Technique):
    name, kind = "light-volumes", "lights"
    description = ("deferred light volumes: one instanced draw of convex proxies (icosahedron / box) "
                   "circumscribing each light's cut-off volume, back faces + greater_equal depth, additive blend")
    requires = ("fragment_stores_and_atomics",)
    falloffs = BOUNDED_FALLOFFS
    shading_paths = ("deferred",)
    capabilities = {"reflections": False}
    gather_shader = "lights/none.glsl"
    params = {"proxy": Param("auto", "proxy mesh: auto (icosahedron for windowed, box for paper)", choices=PROXIES),
              "inflate": Param(0.01, "relative proxy inflation (conservative rasterisation)", low=0, high=1,
                               high_open=True),
              "inflate_abs": Param(1e-3, "absolute proxy inflation (scene units)", low=0, high=1, high_open=True)}

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        if params["proxy"] not in ("auto", "box") and setting(config, "falloff") == "paper":
            return Refusal(f"lights/{cls.name}: proxy {params['proxy']!r} does not contain the paper falloff's "
                           "cube; use proxy 'box'")
        return None

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        frame, ctx = self.frame, self.ctx
        proxy = self.p["proxy"]
        if proxy == "auto":
            proxy = "box" if frame.cfg.falloff == "paper" else "icosahedron"
        self.proxy = proxy
        verts = box_proxy() if proxy == "box" else icosahedron_proxy()
        arr = np.zeros((len(verts), 4), np.float32)
        arr[:, :3] = verts
        self.proxy_vertices = len(verts)
        self.n = len(frame.packed_lights)
        self.proxy_buf = frame.own(ctx.array_buffer(arr))
        defs = dict(frame.defines)
        defs.update(INFLATE_REL=f"float({float(self.p['inflate'])!r})",
                    INFLATE_ABS=f"float({float(self.p['inflate_abs'])!r})")
        vert, frag = gpu.compile_file("light_volumes.vert", defs), gpu.compile_file("light_volumes.frag", defs)
        self.layout, self.group = own_set(frame, self.owner, {"light_volumes.vert": vert, "light_volumes.frag": frag},
                                          1, {"Proxy": self.proxy_buf})
        self.pipeline = frame.own(gpu.GraphicsPipeline(
            ctx, vert, frag,
            [frame.frame_layout, self.layout], color_formats=[frame.output.fmt], depth_format=frame.cfg.depth_format,
            blend=["add"], depth_test=True, depth_write=False, depth_compare="greater_equal", cull="front",
            depth_clamp=ctx.info.has("depth_clamp")))

    def passes_after_shading(self):
        return [("volumes", self._record)]

    def _record(self, cmd):
        frame = self.frame
        if not self.n:
            return
        cmd.begin_rendering(frame.width, frame.height, [frame.output], frame.depth, clear_colors=None, clear_depth=None)
        cmd.bind(self.pipeline, [frame.frame_group, self.group])
        cmd.draw(self.proxy_vertices, self.n)
        cmd.end_rendering()

    def stats(self):
        return {"proxy_vertices": self.proxy_vertices * self.n}
