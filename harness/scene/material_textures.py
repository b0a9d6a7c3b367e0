"""Which of a mesh file's materials carry textures. A surface material here is a base colour, a
roughness and a metalness (harness.scene.geometry.Materials), read from the file's factors, so a
textured file renders with its factors alone (often plain white): its load says so, once.

Read from the file as authored, not from what trimesh loaded: trimesh drops an OBJ texture
whose image is missing without a trace, and the author still meant a texture there.
"""
from __future__ import annotations

import re
from pathlib import Path

from .validation import SceneError, read_scene_file

# MTL statements naming an image (the Wavefront MTL format's texture maps, and the PBR extension's).
_MTL_MAP = re.compile(r"^[ \t]*(map_\w+|bump|disp|decal|refl|norm)[ \t]", re.IGNORECASE | re.MULTILINE)
_MTLLIB = re.compile(r"^[ \t]*mtllib[ \t]+(.+?)[ \t]*$", re.MULTILINE)


def _gltf_textured(material) -> bool:
    """A glTF material refers to a texture where any of its objects (pbrMetallicRoughness, the
    material itself, its extensions) has a "...Texture" member: baseColorTexture, normalTexture..."""
    if isinstance(material, dict):
        return any((k.endswith("Texture") and isinstance(v, dict)) or _gltf_textured(v) for k, v in material.items())
    if isinstance(material, list):
        return any(_gltf_textured(v) for v in material)
    return False


def _mtl_counts(obj: Path) -> tuple[int, int]:
    """(textured, all) materials of the MTL files an OBJ names (those that can be read)."""
    textured = total = 0
    text = read_scene_file(obj).decode("utf-8", "replace")
    for names in _MTLLIB.findall(text):
        # one file whose name has spaces, else the several files the statement may name
        files = [names] if (obj.parent / names).is_file() else names.split()
        for name in files:
            try:
                blocks = re.split(r"^[ \t]*newmtl\b", read_scene_file(obj.parent / name).decode("utf-8", "replace"),
                                  flags=re.MULTILINE)[1:]
            except SceneError:  # a missing MTL: trimesh loads the OBJ grey, and says nothing of textures either
                continue
            total += len(blocks)
            textured += sum(bool(_MTL_MAP.search(b)) for b in blocks)
    return textured, total


def texture_note(path: Path, doc: dict | None) -> str | None:
    """The scene note for a file whose materials have textures (None when none have).
    `doc`: a glTF's checked JSON document; None for an OBJ."""
    if doc is not None:
        materials = doc.get("materials", [])
        textured, total = sum(map(_gltf_textured, materials)), len(materials)
    else:
        textured, total = _mtl_counts(Path(path))
    if not textured:
        return None
    return (f"textures: {textured} of {total} materials have textures, not modelled: a surface is its material's "
            "colour, roughness and metalness factors")
