"""One configuration to measure, typed and immutable: a Point has a field per declared knob
(harness.config KNOB) and the two techniques' parameters (read-only Params), and knows its scene,
its checked frame configuration, its label and its id. Point.of is the edge: it checks a mapping
(a hand-made point, a parsed flag set) by the declarations once; the layers below take the Point
as it is. A Point also reads as a read-only mapping of its columns (point_id included), so the
tables and files that hold points as columns take it unchanged.

The id is a hash of the knobs and parameters (not of the protocol: more rounds extend a point).
A knob of a later axis schema (Knob.since > 1) is left out while at its default, so a point that
an older schema could have had keeps the id it had then: committed output folders resume by it.
"""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import field, fields, make_dataclass
from functools import cached_property
from typing import Any, Iterable

from harness.config import KNOB, parse_resolution
from harness.schema import Knob


def omitted(knob: Knob, value) -> bool:
    """A knob of a later schema at its default: what a point of an older schema had."""
    return knob.since > 1 and value == knob.default


class Params(dict):
    """A technique's parameters as a point names them (only those given, not the defaults: the
    point id hashes these), read-only. A dict underneath, so json writes it as it wrote the plain
    dict a point held before (ids and files unchanged), and hashable, so a Point is."""

    def _read_only(self, *args, **kw):
        raise TypeError("a point's parameters are read-only: make another Point (dataclasses.replace)")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _read_only

    def __hash__(self):
        return hash(tuple(sorted(self.items(), key=repr)))

    def __reduce__(self):  # copies and pickles (a worker process) stay Params
        return (Params, (dict(self),))


def point_id(p: Mapping) -> str:
    """Stable hash of a point's knobs and technique parameters (a mapping: a sweep's point dict)."""
    key = {k: p[k] for k, knob in KNOB.items() if not omitted(knob, p[k])}
    key["decal_params"] = p.get("decal_params") or {}
    key["light_params"] = p.get("light_params") or {}
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


class _PointMethods(Mapping):
    def __post_init__(self):
        for name in ("decal_params", "light_params"):
            object.__setattr__(self, name, Params(getattr(self, name) or {}))

    # -- the read-only mapping of the point's columns (what a sweep's tables and files hold)
    def __getitem__(self, key):
        if key == "point_id":
            return self.point_id
        if key not in self.__dataclass_fields__:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        yield from self.__dataclass_fields__
        yield "point_id"

    def __len__(self) -> int:
        return len(self.__dataclass_fields__) + 1

    @classmethod
    def of(cls, p: Mapping) -> "Point":
        """The point of a mapping (a sweep's point dict): its declared keys, each checked by its
        knob (the spec parser's check and message: a mapping made by hand gets the same answer),
        defaults for the rest. A Point is returned as it is: it was checked when it was made."""
        if isinstance(p, PointBase):
            return p
        return cls(**{f.name: KNOB[f.name].validate(p[f.name], f"point: {f.name} =") if f.name in KNOB
                      else p[f.name] for f in fields(cls) if f.name in p})

    def to_dict(self) -> dict:
        """The sweep's point dict (with its point_id)."""
        return dict(self)

    # The derived values are made once, on first use (the object is immutable, so they never go
    # stale); cached_property writes the instance's __dict__, which a frozen dataclass allows.
    @cached_property
    def point_id(self) -> str:
        return point_id({f.name: getattr(self, f.name) for f in fields(self)})

    @cached_property
    def _scene_spec(self):  # not `scene`: that is a knob, the scene's name
        from harness.workload import SceneSpec
        return SceneSpec.of(self)

    def scene_spec(self):
        """The scene this point measures (harness.workload.SceneSpec)."""
        return self._scene_spec

    @cached_property
    def _frame(self):
        """The checked FrameConfig of the point (counters off): its one check, technique
        parameters become CheckedParams."""
        from harness.render.frame_config import FrameConfig
        return FrameConfig(**self.frame_config(counters=False))

    def frame(self, counters: bool):
        """The point's FrameConfig, checked once; counters on or off is no value to check again."""
        return self._frame.with_counters(counters)

    def frame_config(self, counters: bool, **override) -> dict:
        """FrameConfig(**this) of the point. A knob of a later schema at its default stays out, so
        the configuration of a point an older schema could have had is the same dict as then."""
        cfg = {}
        for knob in KNOB.values():
            v = getattr(self, knob.name)
            if knob.frame and not omitted(knob, v):
                cfg[knob.frame] = v
        cfg.update(counters=counters, decal_params=dict(self.decal_params) or None,
                   light_params=dict(self.light_params) or None)
        cfg.update(override)
        return cfg

    def label(self) -> str:
        """One line naming the point for a person (progress, dry runs, errors)."""
        parts = []
        if self.decals:
            parts.append(f"{self.decal_technique}/{self.blend} {self.decals}d@{self.decal_size:g}")
        if self.lights:
            parts.append(f"{self.light_technique}/{self.falloff} {self.lights}l@r"
                         f"{math.sqrt(self.light_intensity / self.tau):.2g}")
        if not parts:
            parts.append(f"{self.decal_technique}+{self.light_technique} (empty)")
        for params in (self.decal_params, self.light_params):
            if params:
                parts.append(json.dumps(params, sort_keys=True))
        if self.depth_format != KNOB["depth_format"].default:
            parts.append(self.depth_format)
        if self.moving or self.spawn_per_frame:
            parts.append(f"moving {self.moving:g}" + (f" +{self.spawn_per_frame}/frame" if self.spawn_per_frame else ""))
        if self.motion != KNOB["motion"].default:
            parts.append(f"motion {self.motion}")
        return f"{self.resolution} " + ", ".join(parts)

    @cached_property
    def size(self) -> tuple[int, int]:
        """(width, height) of the resolution."""
        return parse_resolution(self.resolution)


def point_class(knobs: Iterable[Knob]) -> type:
    """A frozen dataclass with a field per knob (typed by its converter, defaulted by its
    declaration) and the two techniques' parameters."""
    specs: list[tuple[str, Any, Any]] = [(k.name, k.python_type, field(default=k.default)) for k in knobs]
    specs += [("decal_params", dict, field(default_factory=dict)), ("light_params", dict, field(default_factory=dict))]
    return make_dataclass("Point", specs, bases=(_PointMethods,), frozen=True,
                          namespace={"__module__": __name__})


PointBase = _PointMethods  # what every Point class derives from (isinstance checks)
Point = point_class(KNOB.values())
Point.__doc__ = "One configuration to measure: a field per declared knob and the techniques' parameters."
_current = [Point]


def current_point_class() -> type:
    """The Point class of the knobs declared now: Point, unless a knob was declared after this
    module was imported (a plug-in's or a test's), when a class with its field is made once."""
    names = tuple(KNOB)
    if tuple(_current[0].__dataclass_fields__)[:-2] != names:
        _current[0] = point_class(KNOB.values())
    return _current[0]
