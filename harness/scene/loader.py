"""load_scene: one entry point for every scene source, chosen by name or file suffix."""

from __future__ import annotations

from pathlib import Path

from .builtin import BUILTIN_SCENES, builtin_scene
from .mesh import MESH_SUFFIXES, load_mesh_scene
from .model import Scene
from .toml_scene import load_toml_scene
from .up_axis import UpError, check_up
from .validation import SceneError

# The repository root: shared scene data lives beside it (../shared/scenes/...).
REPOSITORY = Path(__file__).resolve().parents[2]


def resolve_scene_path(spec: str) -> Path:
    """A scene file's path; `../shared/...` names the shared data beside the repository
    wherever the command runs from."""
    p = Path(spec)
    if not p.exists() and spec.startswith("../shared/"):
        q = (REPOSITORY / spec).resolve()
        if q.exists():
            return q
    return p


def load_scene(spec: str, seed: int = 0, width: int = 320, height: int = 180, up: str = "auto") -> Scene:
    """A builtin name, a mesh file (.glb/.gltf/.obj) or a .toml scene file. `up`: the up axis of
    a mesh file (harness.scene.up_axis); a built-in scene has none to choose."""
    spec_s = str(spec)
    check_up(up)
    if spec_s in BUILTIN_SCENES:
        if up != "auto":
            raise UpError(up, f"{spec_s} is a built-in scene, +y up: an up axis is chosen for mesh files only")
        return builtin_scene(spec_s, seed=seed, width=width, height=height)
    p = resolve_scene_path(spec_s)
    suf = p.suffix.lower()
    if suf == ".toml":
        return load_toml_scene(p, seed=seed, width=width, height=height, up=up)
    if suf in MESH_SUFFIXES:
        return load_mesh_scene(p, width=width, height=height, up=up)
    raise SceneError(f"scene = {spec_s!r}: not a builtin ({', '.join(BUILTIN_SCENES)}) "
                     f"nor a {'/'.join(MESH_SUFFIXES)}/.toml file")
