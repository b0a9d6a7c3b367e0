"""none: the shading pass applies no decals / no local lights (for isolating the other half)."""
from harness.constants import SHADING_PATHS

from . import register
from .base import Technique


class _Nothing(Technique):
    name = "none"
    shading_paths = SHADING_PATHS


@register
class NoDecals(_Nothing):
    kind, description = "decals", "no decals"
    gather_shader = "decals/none.glsl"


@register
class NoLights(_Nothing):
    kind, description = "lights", "no local lights (sun and ambient only)"
    gather_shader = "lights/none.glsl"
