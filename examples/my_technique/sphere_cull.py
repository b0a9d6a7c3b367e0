"""sphere-cull: every decal at every pixel, like brute force, but a point outside the sphere
around a decal's box is rejected before the box test. The example of docs/adding-a-technique.md:
copied to techniques/ (and its shader to shaders/decals/), it is registered by that alone."""
from . import register
from .base import Param, Technique


@register
class SphereCullDecals(Technique):
    name, kind = "sphere-cull", "decals"
    description = "every decal in blend order, rejected by its bounding sphere before the box test"
    # Its gather function walks the decal buffer, which is in blend order: both modes are exact.
    blend_modes = ("ordered", "layered-wboit")
    # It needs nothing but the surface point, so it runs wherever the shading pass runs.
    shading_paths = ("deferred", "forward", "visibility-buffer")
    gather_shader = "decals/sphere_cull.glsl"
    params = {"radius_scale": Param(1.0, "bounding sphere radius over the box's half diagonal (1 is tight; "
                                         "larger only tests more candidates)", low=1.0, high=8.0)}

    # It reads only set 0 (the frame's decals), so it has no set of its own: bindings() stays {}.
    # A technique with buffers returns them by the names its gather shader declares them.

    def defines(self):
        # A shader constant: a recompiled shader per value, no uniform to bind.
        return {"SPHERE_CULL_SCALE": f"{float(self.p['radius_scale']):.6f}"}
