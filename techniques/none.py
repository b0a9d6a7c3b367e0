"""none: the shading pass applies no decals / no local lights (for isolating the other half)."""
from . import register
from .base import Technique


@register
class NoDecals(Technique):
    name, kind = "none", "decals"
    description = "no decals"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    gather_shader = "decals/none.glsl"


@register
class NoLights(Technique):
    name, kind = "none", "lights"
    description = "no local lights (sun and ambient only)"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    gather_shader = "lights/none.glsl"
