"""Technique registry. A technique is one module here plus its shaders: importing the module
registers it; this package imports every module it holds, so adding one needs no other edit."""
from __future__ import annotations

import importlib
import pkgutil

from .base import BLEND_MODES, FALLOFFS, Technique, TechniqueError

REGISTRY: dict[tuple[str, str], type[Technique]] = {}


def register(cls: type[Technique]) -> type[Technique]:
    key = (cls.kind, cls.name)
    if key in REGISTRY:
        raise TechniqueError(f"technique {cls.kind}/{cls.name} registered twice")
    REGISTRY[key] = cls
    return cls


def get(kind: str, name: str) -> type[Technique]:
    _load_all()
    try:
        return REGISTRY[(kind, name)]
    except KeyError:
        names = ", ".join(sorted(n for k, n in REGISTRY if k == kind))
        raise TechniqueError(f"unknown {kind} technique {name!r}; registered: {names}") from None


def names(kind: str) -> list[str]:
    _load_all()
    return sorted(n for k, n in REGISTRY if k == kind)


def all_techniques() -> list[type[Technique]]:
    _load_all()
    return [REGISTRY[k] for k in sorted(REGISTRY)]


_loaded = False


def _load_all():
    global _loaded
    if _loaded:
        return
    _loaded = True
    for mod in pkgutil.iter_modules(__path__):
        if mod.name != "base":
            importlib.import_module(f"{__name__}.{mod.name}")
