"""Scenes by name: the built-in ones and those found in the scene folders beside the repository
(../shared/scenes: zdm2, steelribs, sponza), and what `decalbench scenes` says of each.

A found scene is a folder holding a mesh file, named by the folder (``zdm2/zdm2.glb`` is
``zdm2``), or a mesh file directly in a scene folder, named by its stem. Where a folder holds
several, a glTF is taken before an OBJ (it carries cameras, lights and its up axis). The
folders, in order, the first holding a name winning it: those $DECALBENCH_SCENES lists
(separated by the path separator, ':' on POSIX), the user's own; ../shared/scenes beside the
repository (none for an installed package); and last the folder `decalbench scenes --fetch`
downloads into (harness.scene.fetch), so a fetched scene is a name wherever the command runs.
A listed folder that does not exist, or is a file, is an error naming it: a mistyped path must
not look like a folder without scenes.

The listing reads what each file says (the glTF JSON, the OBJ's face lines) without loading
the mesh or placing anything, so it stays fast; the scale and an OBJ's up axis are measured
when the scene is rendered, and shown from the scene cache (harness.scene.cache) once it has.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from harness import paths

# The repository root: shared scene data lives beside it (../shared/scenes/...).
REPOSITORY = Path(__file__).resolve().parents[2]
MESH_PREFERENCE = (".glb", ".gltf", ".obj")


SCENES_ENV = "DECALBENCH_SCENES"


def shared_scene_dir() -> Path | None:
    """../shared/scenes beside the checkout; None for an installed package, whose parent
    folder is site-packages, where nothing is shared."""
    repo = paths.repository()
    return repo.parent / "shared" / "scenes" if repo else None


def _listed_dirs() -> list[Path]:
    """The folders $DECALBENCH_SCENES lists. Each must be a folder: a file or a missing folder
    there is a typo, and leaving it out would list fewer scenes with no word why."""
    env = os.environ.get(SCENES_ENV, "")
    out = [Path(entry).expanduser() for entry in env.split(os.pathsep) if entry]
    for d in out:
        if not d.is_dir():
            from .validation import SceneError
            why = "is a file" if d.exists() else "no such folder"
            raise SceneError(f"{SCENES_ENV} = {env!r}: {d}: {why}, not a folder of scenes; set it to "
                             f"folders of scenes separated by {os.pathsep!r}, or unset it")
    return out


def scene_dirs() -> list[Path]:
    dirs = _listed_dirs() + [d for d in (shared_scene_dir(), paths.fetched_scene_dir()) if d is not None]
    unique: dict[Path, Path] = {}  # the shared folder listed again is searched once
    for d in dirs:
        unique.setdefault(d.resolve(), d)
    return list(unique.values())


def _mesh_in(folder: Path) -> Path | None:
    files = [p for p in folder.iterdir() if p.is_file()]
    for suffix in MESH_PREFERENCE:
        own = folder / f"{folder.name}{suffix}"
        if own.is_file():
            return own
        some = sorted(p for p in files if p.suffix.lower() == suffix)
        if some:
            return some[0]
    return None


def found_scenes() -> dict[str, Path]:
    """{name: mesh file} of every scene folder's scenes (the first folder wins a name)."""
    out: dict[str, Path] = {}
    for d in scene_dirs():
        if not d.is_dir():
            continue
        for entry in sorted(d.iterdir()):
            mesh = _mesh_in(entry) if entry.is_dir() else (entry if entry.suffix.lower() in MESH_PREFERENCE else None)
            name = entry.name if entry.is_dir() else entry.stem
            if mesh is not None and name not in out:
                out[name] = mesh
    return out


@dataclass
class Entry:
    name: str
    source: str       # "built-in" or the file
    triangles: int
    scale: str
    up: str
    cameras: str
    problem: str = ""  # why the file could not be described (the listing goes on without it)


def _gltf_facts(path: Path) -> tuple[int, list[str]]:
    """(triangles, camera names) from a glTF's JSON: each mesh's triangle primitives counted
    once per node that places it (indices, else POSITION, count / 3)."""
    from .gltf_cameras import camera_names, is_perspective
    from .gltf_document import gltf_json
    doc = gltf_json(path)
    acc = doc.get("accessors", [])
    per_mesh = []
    for mesh in doc.get("meshes", []):
        n = 0
        for prim in mesh.get("primitives", []) if isinstance(mesh, dict) else []:
            if not isinstance(prim, dict) or prim.get("mode", 4) != 4:
                continue
            a = prim.get("indices", prim.get("attributes", {}).get("POSITION"))
            if isinstance(a, int) and 0 <= a < len(acc) and isinstance(acc[a], dict):
                n += int(acc[a].get("count", 0)) // 3
        per_mesh.append(n)
    nodes = doc.get("nodes", [])
    tris = sum(per_mesh[n["mesh"]] for n in nodes if "mesh" in n and n["mesh"] < len(per_mesh))
    placed = [(i, n["camera"]) for i, n in enumerate(nodes) if "camera" in n]
    # the others are skipped when the scene loads (keeping their names)
    cams = [name for (_, ci), name in zip(placed, camera_names(doc, placed)) if is_perspective(doc, ci)]
    return tris, cams


def _obj_triangles(path: Path) -> int:
    """Triangles of an OBJ's faces (a polygon of n corners is n - 2), counted from its lines."""
    tris = 0
    with open(path, "rb") as f:
        for line in f:
            if line.startswith(b"f ") or line.startswith(b"f\t"):
                tris += max(len(line.split()) - 3, 0)
    return tris


def describe_found(name: str, path: Path) -> Entry:
    from .cache import file_entry
    gltf = path.suffix.lower() in (".glb", ".gltf")
    if gltf:
        tris, cams = _gltf_facts(path)
    else:
        tris, cams = _obj_triangles(path), []
    seen = file_entry(path) or {}
    scale = f"{seen['scale']:.3g} (measured)" if "scale" in seen else "measured when rendered"
    up = "+y (glTF's convention)" if gltf else seen.get("up", "detected when loaded")
    cameras = ", ".join(cams) if cams else "automatic"
    return Entry(name, str(path), tris, scale, up, cameras)


def describe_builtin(name: str) -> Entry:
    from .builtin import builtin_scene
    sc = builtin_scene(name, width=64, height=36)
    cams = ", ".join(["default", *sc.cameras]) if sc.cameras else "default"
    return Entry(name, "built-in", sc.geometry.num_triangles, f"{sc.scale:g}", "+y", cams)


def _described(name: str, path: Path) -> Entry:
    """describe_found, or an entry saying why the file cannot be read: one broken file must not
    hide every other scene of the listing."""
    try:
        return describe_found(name, path)
    except (ValueError, OSError, KeyError, IndexError, TypeError, AttributeError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        return Entry(name, str(path), 0, "-", "-", "-", problem=why.removeprefix(f"{path}: ")[:200])


def catalog() -> list[Entry]:
    from .builtin import BUILTIN_SCENES
    return [describe_builtin(n) for n in BUILTIN_SCENES] + [_described(n, p) for n, p in found_scenes().items()]


def format_catalog(entries: list[Entry]) -> str:
    rows = [("scene", "triangles", "scale", "up", "cameras", "source")]
    rows += [(e.name, "?" if e.problem else f"{e.triangles:,}", e.scale, e.up, e.cameras,
              e.source + (f" (cannot be read: {e.problem})" if e.problem else "")) for e in entries]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1] for r in rows)
