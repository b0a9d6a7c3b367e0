"""brute-force: every decal and every light for every pixel, in order. The reference."""
from harness.constants import SHADING_PATHS

from . import register
from .base import Param, Technique


class _Everything(Technique):
    name = "brute-force"
    shading_paths = SHADING_PATHS
    capabilities = {"reflections": True}  # needs nothing of the pixel: any point, reflected ones too


@register
class BruteForceDecals(_Everything):
    kind = "decals"
    description = "every decal tested at every pixel in (layer, weight, index) order; the reference"
    gather_shader = "decals/brute_force.glsl"
    params = {"extra_work": Param(0, "dummy ALU iterations per pixel and decal, for what-if checks of the "
                                     "regression gate (0: none, the shader is unchanged)", low=0, high=1 << 16)}

    def defines(self):
        n = int(self.p["extra_work"])
        return {"BF_EXTRA_WORK": n} if n > 0 else {}


@register
class BruteForceLights(_Everything):
    kind = "lights"
    description = "every light evaluated at every pixel; the reference"
    gather_shader = "lights/brute_force.glsl"
