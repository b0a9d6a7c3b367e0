"""One configuration to measure, typed: a Point has a field per declared knob (harness.config
KNOB) and the two techniques' parameters, and knows its scene, its frame configuration, its
label and its id. Sweeps keep points as plain dicts (their tables and files are dicts of
columns); Point.of reads one.

The id is a hash of the knobs and parameters (not of the protocol: more rounds extend a point).
A knob of a later axis schema (Knob.since > 1) is left out while at its default, so a point that
an older schema could have had keeps the id it had then: committed output folders resume by it.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import field, fields, make_dataclass
from typing import Any, Iterable, Mapping

from harness.config import KNOB, parse_resolution
from harness.schema import Knob


def omitted(knob: Knob, value) -> bool:
    """A knob of a later schema at its default: what a point of an older schema had."""
    return knob.since > 1 and value == knob.default


def point_id(p: Mapping) -> str:
    """Stable hash of a point's knobs and technique parameters (a mapping: a sweep's point dict)."""
    key = {k: p[k] for k, knob in KNOB.items() if not omitted(knob, p[k])}
    key["decal_params"] = p.get("decal_params") or {}
    key["light_params"] = p.get("light_params") or {}
    text = json.dumps(key, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


class _PointMethods:
    @classmethod
    def of(cls, p: Mapping) -> "Point":
        """The point of a mapping (a sweep's point dict): its declared keys, each checked by its
        knob (the spec parser's check and message: a mapping made by hand gets the same answer),
        defaults for the rest."""
        return cls(**{f.name: KNOB[f.name].validate(p[f.name], f"point: {f.name} =") if f.name in KNOB
                      else p[f.name] for f in fields(cls) if f.name in p})

    def to_dict(self) -> dict:
        """The sweep's point dict (with its point_id)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["point_id"] = point_id(d)
        return d

    @property
    def point_id(self) -> str:
        return point_id({f.name: getattr(self, f.name) for f in fields(self)})

    def scene_spec(self):
        """The scene this point measures (harness.workload.SceneSpec)."""
        from harness.workload import SceneSpec
        return SceneSpec.of({f.name: getattr(self, f.name) for f in fields(self)})

    def frame_config(self, counters: bool, **override) -> dict:
        """FrameConfig(**this) of the point. A knob of a later schema at its default stays out, so
        the configuration of a point an older schema could have had is the same dict as then."""
        cfg = {}
        for knob in KNOB.values():
            v = getattr(self, knob.name)
            if knob.frame and not omitted(knob, v):
                cfg[knob.frame] = v
        cfg.update(counters=counters, decal_params=self.decal_params or None, light_params=self.light_params or None)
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

    @property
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


Point = point_class(KNOB.values())
Point.__doc__ = "One configuration to measure: a field per declared knob and the techniques' parameters."
