"""brute-force: every decal and every light for every pixel, in order. The reference."""
from . import register
from .base import Technique


@register
class BruteForceDecals(Technique):
    name, kind = "brute-force", "decals"
    description = "every decal tested at every pixel in (layer, weight, index) order; the reference"
    shading_paths = ("deferred",)
    capabilities = {"reflections": True}
    gather_shader = "decals/brute_force.glsl"


@register
class BruteForceLights(Technique):
    name, kind = "brute-force", "lights"
    description = "every light evaluated at every pixel; the reference"
    shading_paths = ("deferred",)
    capabilities = {"reflections": True}
    gather_shader = "lights/brute_force.glsl"
