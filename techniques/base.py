"""The technique interface. Techniques differ only in how they find and blend decals and
lights; what a decal or light looks like lives in the shared shader includes."""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from .frame import Renderer

from .constants import BLEND_MODES, FALLOFFS  # noqa: F401 (part of the technique interface)


class TechniqueError(ValueError):
    """A technique was asked for something it cannot do (unknown name, unsupported mode)."""


class Technique:
    name: str = ""
    kind: str = ""                      # "decals" or "lights"
    description: str = ""
    requires: tuple[str, ...] = ()      # device features (see harness.gpu DeviceInfo.features)
    blend_modes: tuple[str, ...] = BLEND_MODES   # decal techniques: blend modes supported
    falloffs: tuple[str, ...] = FALLOFFS         # light techniques: falloff modes supported
    shading_paths: tuple[str, ...] = ("deferred",)
    capabilities: dict[str, bool] = {}  # e.g. {"reflections": False}
    # Shader file (under shaders/) defining gather_decals / gather_lights for the shading pass.
    gather_shader: str = ""
    # "compute": gather functions run in the compute shading pass; "raygen": the shading pass is a
    # ray-generation shader of a ray-tracing pipeline, with this technique's hit shaders.
    shading_stage: str = "compute"
    hit_shaders: dict[str, str] = {}
    # Parameters the technique accepts, with defaults (a configuration is data).
    params: dict[str, object] = {}

    def __init__(self, renderer: "Renderer", params: dict | None = None):
        self.r = renderer
        self.ctx = renderer.ctx
        unknown = set(params or {}) - set(self.params)
        if unknown:
            raise TechniqueError(f"{self.kind}/{self.name}: unknown parameter(s) {sorted(unknown)}; "
                                 f"known: {sorted(self.params)}")
        self.p = {**self.params, **(params or {})}

    @classmethod
    def why_not(cls, info) -> str | None:
        """None when this technique can run on the device, else the reason."""
        for f in cls.requires:
            reason = info.why_not(f)
            if reason:
                return reason
        return None

    # -- what the shading pass needs -------------------------------------------------------------
    def bindings(self) -> list[tuple[int, str, object]]:
        """(binding, kind, resource) of this technique's own descriptor set."""
        return []

    def defines(self) -> dict[str, object]:
        return {}

    # -- passes: (name, record(cmd)) ------------------------------------------------------------
    def record_reset(self, cmd):
        """Per-frame resets at the start of the frame (e.g. fill list counters with 0)."""

    def passes_before_shading(self) -> list[tuple[str, Callable]]:
        return []

    def passes_after_shading(self) -> list[tuple[str, Callable]]:
        return []

    def stats(self) -> dict[str, float]:
        """Counters of the technique's own (e.g. list overflows), read after a frame."""
        return {}

    def release(self):
        pass
