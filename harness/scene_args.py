"""The command-line flags that describe a scene and a frame, shared by the commands that build one
(harness.cli's render and compare, harness.refit_decay) and checked flags for any command (e.g.
harness.paper's), below all of them so none imports another command's module."""
from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from harness.run import SceneSpec

SCENE_KNOBS = ("scene", "up", "decals", "decal_size", "rotation_deg", "layers", "lights", "light_intensity",
               "light_height", "tau", "falloff", "resolution", "placement", "camera", "seed",
               "moving", "spawn_per_frame", "travel")


class _Checked(argparse.Action):
    """A flag parsed and checked by a harness.config Knob as it is parsed; a bad value raises
    ConfigError, which main() prints as one line."""

    def __init__(self, *args, knob, **kw):
        self.knob = knob
        super().__init__(*args, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, self.knob.from_text(values, option_string))


def add_checked(p: argparse.ArgumentParser, flag: str, convert, check, default=None, help: str = ""):
    """A flag checked by `check` (a harness.config check, e.g. config.at_least(1))."""
    from harness import config
    knob = config.Knob(flag.lstrip("-").replace("-", "_"), convert, default, help, check, flag=flag)
    p.add_argument(flag, action=_Checked, knob=knob, default=default, help=help)


def add_scene_args(p: argparse.ArgumentParser):
    """The flags of a command that builds a scene and renders it (render, compare, refit-decay)."""
    from harness import config
    config.add_arguments(p, SCENE_KNOBS)
    add_checked(p, "--frames", config.as_int, config.at_least(1), 5, "measured frames (after one warm-up frame)")
    p.add_argument("--device", default=None, help="substring of the Vulkan device name to use")
    p.add_argument("--param", action="append", default=[], metavar="KIND.TECH.KEY=VALUE",
                   help="technique parameter, e.g. lights.clustered.capacity=512 (repeatable; "
                        "`decalbench techniques` lists them)")
    p.add_argument("--reflections", action="store_true",
                   help="ray-traced reflections (ray queries, or a ray-tracing pipeline where there are none)")
    from harness.render.frame_config import MAX_REFLECTION_BOUNCES
    add_checked(p, "--reflection-roughness", config.as_float,
                lambda v: None if 0 < v <= 1 else "must be in (0, 1]", 0.1, "surfaces below this roughness reflect")
    add_checked(p, "--reflection-bounces", config.as_int, config.in_range(1, MAX_REFLECTION_BOUNCES), 2,
                "reflection rays per pixel at most")


def scene_spec(a) -> "SceneSpec":
    """The scene a command's parsed flags describe."""
    from harness.run import SceneSpec, parse_resolution
    w, h = parse_resolution(a.resolution)
    return SceneSpec(scene=a.scene, up=a.up, decals=a.decals, decal_size=a.decal_size, rotation_deg=a.rotation_deg,
                     layers=a.layers, lights=a.lights, light_height=a.light_height,
                     light_intensity=a.light_intensity, width=w, height=h, seed=a.seed, placement=a.placement,
                     camera=a.camera, moving=a.moving, spawn_per_frame=a.spawn_per_frame, travel=a.travel)
