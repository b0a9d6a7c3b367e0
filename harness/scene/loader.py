"""load_scene: one entry point for every scene source, chosen by name or file suffix."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from harness import paths
from harness.constants import DEFAULT_SIZE

from .builtin import BUILTIN_SCENES, builtin_scene
from .catalog import REPOSITORY, found_scenes
from .mesh import MESH_SUFFIXES, load_mesh_scene
from .model import Scene
from .toml_scene import load_toml_scene
from .up_axis import ROTATIONS, UpError, check_up
from .validation import SceneError

__all__ = ["REPOSITORY", "load_scene", "resolve_scene_path", "scene_file"]


def resolve_scene_path(spec: str) -> Path:
    """A scene file's path; `../shared/...` names the shared data beside the repository
    wherever the command runs from, `scenes/NAME.toml` a shipped scene recipe (the repository's
    or the installed package's) unless such a file is here, and a found scene's name
    (harness.scene.catalog) its file."""
    p = Path(spec)
    if not p.exists() and p.parts[:1] == ("scenes",) and p.suffix == ".toml":
        shipped = paths.scene_recipe_dir().joinpath(*p.parts[1:])
        if shipped.is_file():
            return shipped
    if not p.exists() and spec.startswith("../shared/"):
        q = (REPOSITORY / spec).resolve()
        if q.exists():
            return q
    if not p.exists() and not p.suffix and spec not in BUILTIN_SCENES:
        found = found_scenes().get(spec)
        if found is not None:
            return found
    return p


def scene_file(spec: str) -> Path | None:
    """The mesh file a scene spec loads, or None (a built-in or a .toml scene)."""
    if str(spec) in BUILTIN_SCENES:
        return None
    p = resolve_scene_path(str(spec))
    return p if p.suffix.lower() in MESH_SUFFIXES and p.is_file() else None


def _with_gltf_extras(scene: Scene, path: Path, up: str) -> Scene:
    """A glTF's perspective cameras (its named viewpoints, the first the default) and a line on its lights."""
    from .gltf_cameras import gltf_cameras, turned_camera
    from .gltf_document import gltf_json
    from .gltf_lights import describe, punctual_lights
    doc = gltf_json(path)
    R = ROTATIONS["y" if up == "auto" else up]  # the turn load_mesh_scene gave the geometry
    found, skipped = gltf_cameras(path, doc, scene.camera)
    cams = {k: turned_camera(c, R) for k, c in found.items()}
    notes = list(scene.notes) + skipped
    line = describe(path, punctual_lights(path, doc))
    if line:
        notes.append(line)
    if not cams:
        return dataclasses.replace(scene, notes=tuple(notes))
    first = next(iter(cams))
    notes.append(f"camera: {first} (the file's first of {len(cams)}{' perspective' if skipped else ''}: "
                 f"{', '.join(cams)})")
    return dataclasses.replace(scene, camera=cams[first], camera_authored=True, cameras=cams, notes=tuple(notes))


def load_scene(spec: str, seed: int = 0, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1], up: str = "auto") -> Scene:
    """A builtin name, a found scene's name (harness.scene.catalog), a mesh file
    (.glb/.gltf/.obj) or a .toml scene file. `up`: the up axis of a mesh file
    (harness.scene.up_axis); a built-in scene has none to choose."""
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
        scene = load_mesh_scene(p, width=width, height=height, up=up)
        return _with_gltf_extras(scene, p, up) if suf in (".glb", ".gltf") else scene
    from .fetch import fetch_hint
    found = ", ".join(found_scenes()) or "none found"
    raise SceneError(f"scene = {spec_s!r}: not a builtin ({', '.join(BUILTIN_SCENES)}), nor a scene found beside "
                     f"the repository ({found}), nor a {'/'.join(MESH_SUFFIXES)}/.toml file{fetch_hint(spec_s)}")
