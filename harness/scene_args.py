"""The command-line flags that describe a scene and a frame, shared by the commands that build one
(harness.cli's render and compare, harness.refit_decay) and checked flags for any command (e.g.
harness.paper's), below all of them so none imports another command's module. Every flag is a
harness.config declaration, parsed and checked by harness.schema's one argparse action."""
from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from harness.workload import SceneSpec


# The frame knobs every command that renders a scene takes beside the scene's own.
SCENE_FRAME_KNOBS = ("tau", "falloff")


def scene_knobs() -> list[str]:
    """The knobs of a command that builds a scene: the declared scene knobs and the light cut-off."""
    from harness.config import KNOB
    return [k.name for k in KNOB.values() if k.scene or k.name in SCENE_FRAME_KNOBS]


def add_checked(p: argparse.ArgumentParser, flag: str, convert, bounds: dict | None = None, default=None,
                help: str = ""):
    """A flag of a command's own, declared in place: a harness.schema Knob of type `convert`
    (config.as_int, ...) with `bounds` (config.at_least(1), config.in_range(1, 8), ...)."""
    from harness.schema import Knob, add_flag
    knob = Knob(flag.lstrip("-").replace("-", "_"), convert, default, help, flag=flag, **(bounds or {}))
    add_flag(p, knob, help=help)


def add_scene_args(p: argparse.ArgumentParser, frames: str = "frames"):
    """The flags of a command that builds a scene and renders it (render, compare, refit-decay).
    frames: the declared knob of its --frames (default the protocol's measured frames)."""
    from harness import config
    config.add_arguments(p, scene_knobs())
    config.add_arguments(p, (frames, "device"))
    p.add_argument("--param", action="append", default=[], metavar="KIND.TECH.KEY=VALUE",
                   help="technique parameter, e.g. lights.clustered.capacity=512 (repeatable; "
                        "`decalbench techniques` lists them)")
    p.add_argument("--reflections", action="store_true",
                   help="ray-traced reflections (ray queries, or a ray-tracing pipeline where there are none)")
    config.add_arguments(p, ("reflection_roughness", "reflection_bounces"))


def scene_spec(a) -> "SceneSpec":
    """The scene a command's parsed flags describe."""
    from harness.workload import SceneSpec
    return SceneSpec.of(vars(a))
