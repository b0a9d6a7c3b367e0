"""The technique interface. Techniques differ only in how they find and blend decals and
lights; what a decal or light looks like lives in the shared shader includes."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import numpy as np

from harness import gpu
from harness.constants import BLEND_MODES, FALLOFFS  # noqa: F401 (part of the technique interface)
from harness.schema import Knob, converter_for


class TechniqueError(ValueError):
    """A technique was asked for something it cannot do (unknown name, unsupported mode)."""


class Refusal(str):
    """Why a technique cannot run a configuration. `device` tells the two causes apart: the device
    lacks a feature (the same configuration runs elsewhere: gpu.UnsupportedError) or the
    technique never runs that mode or path (TechniqueError)."""
    device: bool = False

    @classmethod
    def of_device(cls, text: str) -> "Refusal":
        r = cls(text)
        r.device = True
        return r


class _per_class:
    """A read-only attribute computed from the class, so it works on the class and its instances
    (the registry hands out classes; the renderer holds instances)."""
    def __init__(self, f):
        self.f = f

    def __get__(self, obj, owner):
        return self.f(owner)


@dataclass(frozen=True)
class SceneSize:
    """What a pre-flight check may know of a scene before it is built (and before anything is
    allocated): a sweep point says as much, a built scene says it exactly (`of`)."""
    width: int
    height: int
    decals: int = 0
    lights: int = 0
    moving: bool = False

    @classmethod
    def of(cls, scene) -> "SceneSize":
        return cls(scene.camera.width, scene.camera.height, len(scene.decals), len(scene.lights),
                   scene.motion is not None)

    def items(self, kind: str) -> int:
        return self.decals if kind == "decals" else self.lights


def setting(config, key: str, default=None):
    """A setting of a configuration given as a mapping (a sweep point) or an object (FrameConfig)."""
    if isinstance(config, dict):
        return config.get(key, default)
    return getattr(config, key, default)


class Param(Knob):
    """A technique parameter: its default, what it means, and the values it may take (the type
    of the default; `low`/`high` inclusive bounds for numbers unless `low_open`/`high_open`, or
    `choices`). Declared once on the technique; a harness.schema Knob, so `render`, `compare`,
    sweeps and the spec reference check and describe it as they do every other knob."""

    def __init__(self, default: Any, help: str, low: float | None = None, high: float | None = None,
                 choices: tuple | None = None, high_open: bool = False, low_open: bool = False):
        super().__init__("", converter_for(default), default, help, low=low, high=high, low_open=low_open,
                         high_open=high_open, choices=tuple(choices) if choices is not None else None)

    def check(self, owner: str, key: str, v):
        """The value to use; TechniqueError naming the technique, the parameter and the value."""
        return self.validate(v, f"{owner}: parameter {key} =", TechniqueError)


class CheckedParams(Mapping):
    """A technique's parameters as its declarations took them: every key known, every value checked
    and typed, the defaults completed; read-only. Only Technique.checked_params makes one, so a
    layer handed one (the pre-flight, supports, the constructor) takes it without checking again."""
    __slots__ = ("owner", "_values")

    def __init__(self, owner: str, values: dict):
        self.owner = owner      # "kind/technique": whose declarations checked them
        self._values = dict(values)

    def __getitem__(self, key):
        return self._values[key]

    def __iter__(self) -> Iterator:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"CheckedParams({self.owner}, {self._values!r})"


@dataclass(frozen=True)
class FrameInputs:
    """What a technique may use of the frame it is plugged into; made by the renderer before the
    techniques, read by them (and nothing else of the renderer)."""
    ctx: Any                      # harness.gpu.Context
    scene: Any                    # harness.scene.Scene
    cfg: Any                      # harness.render.frame_config.FrameConfig (which imports this module)
    width: int
    height: int
    packed_decals: np.ndarray     # (n,) layout.DECAL records in blend order
    decal_order: np.ndarray       # packed index -> original decal index
    packed_lights: np.ndarray     # (n,) layout.LIGHT records
    frame_layout: Any             # descriptor set 0 of every pass (frame uniforms, scene, G-buffer)
    frame_group: Any
    gbuffer: tuple                # the G-buffer images (albedo, normal, material, position)
    depth: Any                    # the depth image of the geometry pass
    output: Any                   # the shaded image (rgba32f)
    defines: dict                 # the frame's shader defines (blend, falloff, counters)
    own: Callable                 # own(resource) -> resource, released with the frame
    hit_group: int | None = None  # raygen techniques: this technique's hit group in the shading pipeline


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
    glsl_extensions: tuple[str, ...] = ()  # GLSL extensions its gather and hit shaders need
    # Parameters the technique accepts (a configuration is data): name -> Param.
    params: dict[str, Param] = {}
    # With motion = "gpu" the items move on the GPU: a technique whose dynamic_arrays derive
    # something on the host every frame cannot follow them and says False here.
    follows_gpu_motion: bool = True

    def __init__(self, frame: FrameInputs, params: CheckedParams):
        self.frame = frame
        self.ctx = frame.ctx
        # checked where the configuration was made (FrameConfig): taken as it is
        assert self._checked(params), f"{self.owner}: parameters not checked by their declarations: {params!r}"
        self.p = params

    owner = _per_class(lambda cls: f"{cls.kind}/{cls.name}")

    @classmethod
    def _checked(cls, params) -> bool:
        return isinstance(params, CheckedParams) and params.owner == cls.owner

    @classmethod
    def checked_params(cls, params: Mapping | None) -> CheckedParams:
        """The one check of a technique's parameters: defaults completed and every value checked
        against its declaration (TechniqueError naming the technique, the parameter and the
        value). Parameters it made already are returned as they are."""
        if cls._checked(params):
            return params
        unknown = set(params or {}) - set(cls.params)
        if unknown:
            raise TechniqueError(f"{cls.owner}: unknown parameter(s) {', '.join(sorted(unknown))}; "
                                 f"known: {', '.join(sorted(cls.params)) or 'none'}")
        out = {k: p.default for k, p in cls.params.items()}
        for k, v in (params or {}).items():
            out[k] = cls.params[k].check(cls.owner, k, v)
        return CheckedParams(cls.owner, out)

    # The configuration key of this kind's mode, and the modes this technique supports.
    mode_key = _per_class(lambda cls: "blend" if cls.kind == "decals" else "falloff")
    modes = _per_class(lambda cls: cls.blend_modes if cls.kind == "decals" else cls.falloffs)

    @classmethod
    def supports(cls, config, device_info=None, scene: SceneSize | None = None) -> Refusal | None:
        """None when this technique can run `config` on the device, else why not, naming the
        technique. config: a mapping or object with the frame's `blend`, `falloff`, `shading`,
        `motion` and this kind's parameters (a missing one is not checked, except shading:
        deferred); device_info: the context's info (None: the device is not asked); scene: its
        size (None: not known, so nothing that depends on it is checked). The one place that
        decides it, before anything is allocated: the renderer, sweeps, compare and the hard
        cases all ask here (through harness.render.frame_config.preflight for a whole frame)."""
        who = f"{cls.kind} technique {cls.name!r}"
        for feature in cls.requires if device_info is not None else ():
            reason = device_info.why_not(feature)
            if reason:
                return Refusal.of_device(f"{who} cannot run here: {reason}")
        mode = setting(config, cls.mode_key)
        if mode is not None and mode not in cls.modes:
            what = "blend mode" if cls.kind == "decals" else "falloff"
            return Refusal(f"{who} does not support {what} {mode!r} (supports: {', '.join(cls.modes)})")
        shading = setting(config, "shading", "deferred")
        if shading not in cls.shading_paths:
            return Refusal(f"{who} does not support shading path {shading!r} "
                           f"(supports: {', '.join(cls.shading_paths)})")
        if (scene is not None and scene.moving and setting(config, "motion") == "gpu"
                and not cls.follows_gpu_motion):
            return Refusal(f"motion = 'gpu': {who} derives arrays from the items on the host every frame "
                           "(dynamic_arrays); use motion = 'host'")
        # a FrameConfig's are checked (taken as they are); a mapping's are checked here, its edge
        params = cls.checked_params(setting(config, f"{cls.kind[:-1]}_params"))
        return cls.refuses(params, config, device_info, scene)

    @classmethod
    def refuses(cls, params: dict, config, device_info, scene: SceneSize | None) -> Refusal | None:
        """What this technique's own parameters cannot do in this frame (a buffer past the
        device's range, a bit order the blend mode forbids...), decided from the configuration,
        the scene's size and the device's limits alone. `params`: checked, defaults completed;
        `config`: as for supports (read it with `setting`: a missing key is not checked);
        device_info / scene: None when not known (skip what needs them). The constructor may
        then assume it holds."""
        return None

    # -- what the shading pass needs -------------------------------------------------------------
    def bindings(self) -> dict[str, object]:
        """This technique's resources in the shading pass (set 1 for decals, 2 for lights), by the
        GLSL names its gather (and hit) shaders declare them: a buffer's block name, an image's,
        sampler's or acceleration structure's variable name. The binding numbers and descriptor
        kinds come from the compiled shaders (`shading_set`), so they are written only there."""
        return {}

    def shading_set(self, shaders: dict[str, bytes], index: int) -> tuple:
        """(layout, group) of this technique's set `index` in the shading pass compiled as `shaders`
        (label -> SPIR-V), holding bindings(); gpu.BindingError where they disagree."""
        return own_set(self.frame, self.owner, shaders, index, self.bindings())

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

    # -- moving scenes (harness.render.dynamic) ---------------------------------------------
    # Which recorded form of the frame is being recorded: the renderer sets it before each
    # recording, for every variant the technique lists (e.g. ray-query: rebuild or refit).
    variant: int = 0

    def variants(self) -> tuple[int, ...]:
        """The variants this technique's frames use; the renderer records a frame for each."""
        return (0,)

    def frame_variant(self, frame: int) -> int:
        """The variant frame `frame` (1, 2, ... after the set-up's frame 0) runs."""
        return 0

    def dynamic_arrays(self, scene, packed_decals: np.ndarray, packed_lights: np.ndarray, frame: int) -> list:
        """(buffer, array) pairs for frame `frame` of a moving scene (`scene`: that frame, static),
        which the frame's upload pass copies from the upload ring into the buffers: what the
        technique derives on the host from the items, e.g. AABBs (same buffers and sizes every
        frame). The packed decal and light buffers themselves are uploaded for every technique;
        a technique that builds everything on the GPU from them needs nothing here. With
        motion = "gpu" nothing comes from the host: a technique that returns arrays there says
        follows_gpu_motion = False and is refused on that path (better: derive them on the GPU,
        as ray-query does)."""
        return []

    def release(self):
        pass


class StructureTechnique(Technique):
    """A technique whose work is one structure built on the GPU every frame (a cluster grid, an
    implicit grid, z-bins): the technique interface forwards to it. The structure has
    bindings(), passes() and stats(), and may have gather_defines() and record_reset(cmd)."""
    structure: Any = None

    def bindings(self):
        return self.structure.bindings()

    def defines(self):
        return getattr(self.structure, "gather_defines", dict)()

    def record_reset(self, cmd):
        if hasattr(self.structure, "record_reset"):
            self.structure.record_reset(cmd)

    def passes_before_shading(self):
        return self.structure.passes()

    def stats(self):
        return self.structure.stats()


def own_set(frame: FrameInputs, owner: str, shaders: dict[str, bytes], index: int, resources: dict) -> tuple:
    """(layout, group) of descriptor set `index` as the SPIR-V `shaders` (label -> module) declare
    it, holding `resources` by GLSL name, released with the frame: how a technique binds its own
    passes' resources without writing a binding number (`owner` names the errors)."""
    return tuple(frame.own(r) for r in gpu.declared_group(frame.ctx, owner, shaders, index, resources))


def list_stats(counts: np.ndarray, capacity: int, unit: str) -> dict[str, int]:
    """What per-`unit` lists of at most `capacity` entries held, from their counts (which go on
    counting past it): the entries dropped, the overflowing units, all entries and the largest."""
    c = counts.astype(np.int64)
    over = np.maximum(c - capacity, 0)
    return {"dropped": int(over.sum()), f"overflow_{unit}s": int((over > 0).sum()),
            "binned_entries": int(c.sum()), f"max_{unit}_count": int(c.max(initial=0))}
