"""brute-force: every decal and every light for every pixel, in order. The reference."""
from . import register
from .base import Param, Technique


@register
class BruteForceDecals(Technique):
    name, kind = "brute-force", "decals"
    description = "every decal tested at every pixel in (layer, weight, index) order; the reference"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    capabilities = {"reflections": True}
    gather_shader = "decals/brute_force.glsl"
    params = {"extra_work": Param(0, "dummy ALU iterations per pixel and decal, for what-if checks of the "
                                     "regression gate (0: none, the shader is unchanged)", low=0, high=1 << 16)}

    def defines(self):
        n = int(self.p["extra_work"])
        return {"BF_EXTRA_WORK": n} if n > 0 else {}


@register
class BruteForceLights(Technique):
    name, kind = "brute-force", "lights"
    description = "every light evaluated at every pixel; the reference"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    capabilities = {"reflections": True}
    gather_shader = "lights/brute_force.glsl"
