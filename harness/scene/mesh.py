"""Mesh files as scenes: .glb / .gltf / .obj loaded through trimesh (world transforms applied,
one surface material per distinct file material), turned so that the file's up axis is +y
(harness.scene.up_axis), and a camera placed from the mesh bounds. A glTF's own point lights
(KHR_lights_punctual, harness.scene.gltf_lights) and its decals and lights authored as named
nodes (harness.scene.gltf_authored) come with it. Textures are not modelled: a load whose
materials have some says so (harness.scene.material_textures)."""

from __future__ import annotations

import dataclasses
import io
import re
from pathlib import Path

import numpy as np

from harness.constants import DEFAULT_SIZE

from .builtin import _scene_common
from .camera import Camera
from .decals import DEFAULT_DECAL_MATERIALS, Decals
from .geometry import Geometry, Materials
from .lights import Lights
from .material_textures import texture_note
from .model import Scene
from .up_axis import check_up, choose_up, turned_decals, turned_geometry, turned_lights
from .validation import MAX_COORDINATE, SceneError, read_scene_file
from .vectors import Y_AXIS

MESH_SUFFIXES = (".glb", ".gltf", ".obj")


def camera_for_bounds(lo: np.ndarray, hi: np.ndarray, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1]) -> Camera:
    """Camera near an upper corner of the bounding box, INSIDE it, looking at the centre.

    (Inside rather than outside: maps such as zdm2 have an enclosing hull.)
    near/far scale with the bounding-box diagonal.
    """
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    ext = hi - lo
    diag = float(np.linalg.norm(ext)) or 1.0
    centre = (lo + hi) / 2
    pos = centre + ext * np.array([0.35, 0.3, 0.35])
    tgt = centre - ext * np.array([0.0, 0.2, 0.0])
    if ext[1] < 1e-3 * diag:  # a flat, horizontal mesh: from its plane the camera would see only edges
        pos[1] += 0.15 * diag
    return Camera(pos, tgt, fov_y_deg=60.0, near=diag * 1e-3, far=diag * 2.0, width=width, height=height)


def _mesh_material(geom) -> tuple[str, np.ndarray, float, float]:
    """(key, albedo rgb, roughness, metalness) from a trimesh visual."""
    vis = getattr(geom, "visual", None)
    mat = getattr(vis, "material", None)
    grey = np.array([0.6, 0.6, 0.6])
    if mat is None:
        return "default", grey, 0.8, 0.0
    key = getattr(mat, "name", None) or f"material_{id(mat)}"
    col = None
    rough, metal = 0.8, 0.0
    bcf = getattr(mat, "baseColorFactor", None)
    if bcf is not None:
        col = np.asarray(bcf, np.float64)[:3]
        col = col / 255.0 if col.max() > 1.0 else col
        rf = getattr(mat, "roughnessFactor", None)
        mf = getattr(mat, "metallicFactor", None)
        rough = 1.0 if rf is None else float(rf)
        metal = 1.0 if mf is None else float(mf)
    else:
        d = getattr(mat, "diffuse", None)
        if d is not None:
            col = np.asarray(d, np.float64)[:3] / 255.0
    if col is None or col.shape != (3,) or not np.all(np.isfinite(col)):
        col = grey
    return key, np.clip(col, 0, 1), float(np.clip(rough, 0.02, 1)), float(np.clip(metal, 0, 1))


def _area_weighted_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(V,3) vertex normals = normalised sum of adjacent face cross products (vectorised)."""
    cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    out = np.zeros((len(V), 3))
    flat = F.ravel()
    for k in range(3):  # 3 components, not a loop over elements
        out[:, k] = np.bincount(flat, weights=np.repeat(cr[:, k], 3), minlength=len(V))
    return out


def _stored_normals(geom) -> np.ndarray | None:
    """The vertex normals the file stores, when trimesh read some (None: the file has none)."""
    cache = getattr(geom, "_cache", None)
    try:
        has = cache is not None and "vertex_normals" in cache
    except Exception:
        has = False
    if has:
        n = np.asarray(geom.vertex_normals, np.float64)
        if n.shape == np.shape(geom.vertices):
            return n
    return None


_SMOOTHING = re.compile(rb"^[ \t]*s[ \t]+(?!off\b|0\b)\S", re.MULTILINE)


def _declares_smoothing(path: Path) -> bool:
    """An OBJ with a smoothing group other than off / 0 (`s 1`): its authors meant smooth faces."""
    return bool(_SMOOTHING.search(read_scene_file(path)))


def _flat(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, normals, faces) with three vertices of its own per face and its face normal:
    shared vertices averaged over a cube's corner make it bulge, with a dark rim."""
    tri = V[F].reshape(-1, 3)
    n = np.repeat(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), 3, axis=0)
    return tri, n, np.arange(len(tri), dtype=np.int64).reshape(-1, 3)


def _normal_matrix(m3: np.ndarray) -> np.ndarray:
    """The matrix taking row-vector normals through the transform m3: the inverse (n @ inv(m3) is
    the inverse transpose on column vectors), up to a positive factor. Written as the cofactor
    matrix over the sign of the determinant, which stays defined for a singular transform (a zero
    scale flattens a mesh: its normals are then the flattened plane's)."""
    c0, c1, c2 = m3[:, 0], m3[:, 1], m3[:, 2]
    cof = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=1)  # det * inv(m3).T
    return cof.T * (-1.0 if np.linalg.det(m3) < 0 else 1.0)


def _check_raw(path: Path, ts) -> None:
    """Non-finite vertices and out-of-range face indices, named by mesh and index."""
    import trimesh
    for name, geom in ts.geometry.items():
        if not isinstance(geom, trimesh.Trimesh):
            continue
        v, f = np.asarray(geom.vertices), np.asarray(geom.faces)
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        if bad.size:
            raise SceneError(f"{path}: mesh {name!r}: vertex {int(bad[0])} = {v[bad[0]].tolist()} is not finite "
                             f"({bad.size} such vertices)")
        far = np.flatnonzero((np.abs(v) > MAX_COORDINATE).any(axis=1))
        if far.size:
            raise SceneError(f"{path}: mesh {name!r}: vertex {int(far[0])} = {v[far[0]].tolist()} is beyond "
                             f"+-{MAX_COORDINATE:g} (float32 on the GPU cannot hold its distances; "
                             f"{far.size} such vertices)")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            i = int(np.flatnonzero((f < 0) | (f >= len(v))).min() // 3)
            raise SceneError(_obj_face_error(path) or f"{path}: mesh {name!r}: face {i} = {f[i].tolist()} refers "
                                                      f"to a vertex past its {len(v)} vertices")


def _obj_face_error(path: Path) -> str | None:
    """For an OBJ: the first face (or line, or point) referring to a vertex the file does not
    have, by its line and the file's own 1-based index (trimesh reports 0-based ones); else None."""
    if path.suffix.lower() != ".obj":
        return None
    lines = read_scene_file(path).decode("utf-8", "replace").splitlines()
    total = sum(1 for ln in lines if ln.split()[:1] == ["v"])
    so_far = 0
    for number, line in enumerate(lines, 1):
        tokens = line.split()
        if tokens[:1] == ["v"]:
            so_far += 1
        elif tokens[:1] in (["f"], ["l"], ["p"]):
            for ref in tokens[1:]:
                try:
                    k = int(ref.split("/")[0])
                except ValueError:
                    continue
                # positive: 1-based over the file (trimesh reads every vertex first); negative:
                # counted back from the vertices defined so far
                if not (1 <= k <= total if k > 0 else 1 <= so_far + k + 1 <= so_far):
                    return (f"{path}: line {number}: {line.strip()[:80]!r} refers to vertex {k}; the file has "
                            f"{total} vertices")
    return None


def _authored(path: Path, names: tuple[str, ...]):
    """A glTF's JSON, its named-node decals and lights, and the bytes for trimesh to read in
    place of the file when marker meshes must be left out (else None)."""
    from .gltf_authored import authored_items, without_meshes
    from .gltf_lights import gltf_json
    doc = gltf_json(path)
    items = authored_items(path, doc, names)
    nodes = doc.get("nodes", [])
    with_mesh = [i for i in items.markers if "mesh" in nodes[i]]
    return doc, items, (without_meshes(path, doc, with_mesh) if with_mesh else None)


def load_mesh_scene(path: str | Path, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1], up: str = "auto") -> Scene:
    """.glb / .gltf / .obj through trimesh: all meshes with world transforms applied, turned so
    that `up` (harness.scene.up_axis.UP_CHOICES; "auto": glTF +y, OBJ detected) becomes +y.
    The scene's notes say which up axis was taken and why."""
    import trimesh  # local import: loading is optional for builtin scenes

    path = Path(path)
    check_up(up)
    gltf = path.suffix.lower() in (".glb", ".gltf")
    if not gltf:  # missing, a directory, unreadable, not text: named here, not by trimesh
        try:
            read_scene_file(path).decode("utf-8")
        except UnicodeDecodeError:
            raise SceneError(f"{path}: not a text file (not UTF-8): an OBJ file is text") from None
    # (mesh scenes have the default decal materials: _scene_common)
    doc, authored, data = _authored(path, DEFAULT_DECAL_MATERIALS) if gltf else (None, None, None)

    def load(**kw):
        if data is None:
            return trimesh.load(str(path), force="scene", **kw)
        return trimesh.load(io.BytesIO(data), file_type=path.suffix.lower()[1:], force="scene",
                            resolver=trimesh.resolvers.FilePathResolver(path), **kw)
    try:
        # First as written: trimesh's processing drops non-finite vertices and the faces using
        # them without a word, so the file is checked before it is processed.
        _check_raw(path, load(process=False))
        ts = load()
    except SceneError:
        raise
    except IndexError as e:  # a face index past the vertices (trimesh's OBJ reader)
        raise SceneError(_obj_face_error(path) or f"{path}: cannot load mesh: an index past its array ({e})") from None
    except Exception as e:  # trimesh raises many kinds
        raise SceneError(f"{path}: cannot load mesh: {type(e).__name__}: {e}") from None
    parts: list[Geometry] = []
    smooth = not gltf and _declares_smoothing(path)
    flat_meshes = 0
    mat_keys: dict[str, int] = {}
    mat_rows: list[tuple[np.ndarray, float, float]] = []
    for node in ts.graph.nodes_geometry:  # loop over meshes (few), not triangles
        T, gname = ts.graph[node]
        geom = ts.geometry.get(gname)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        T = np.asarray(T, np.float64)
        M3 = T[:3, :3]
        V = np.asarray(geom.vertices, np.float64) @ M3.T + T[:3, 3]
        far = np.flatnonzero(~(np.abs(V) <= MAX_COORDINATE).all(axis=1))
        if far.size:  # each vertex was within bounds: the node's transform took it out
            raise SceneError(f"{path}: mesh {gname!r} (node {node!r}): vertex {int(far[0])} is at "
                             f"{V[far[0]].tolist()} after its node's transform, beyond +-{MAX_COORDINATE:g}")
        F = np.asarray(geom.faces, np.int64)
        stored = _stored_normals(geom)
        if stored is None and not smooth:
            # glTF without NORMAL means flat shading (glTF 2.0, 3.7.2.1); an OBJ face without
            # normals and without a smoothing group is flat too. Winding after the transform's
            # flip, so the face normal points the way the stored one would have.
            V, nrm, F = _flat(V, F[:, ::-1] if np.linalg.det(M3) < 0 else F)
            flat_meshes += 1
        else:
            # trimesh's own fallback without scipy is very slow and noisy: area-weighted here
            nrm = (stored if stored is not None else _area_weighted_normals(np.asarray(geom.vertices, np.float64), F)) \
                @ _normal_matrix(M3)
            if np.linalg.det(M3) < 0:
                F = F[:, ::-1]
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 1e-12, nrm / np.where(ln > 1e-12, ln, 1), Y_AXIS)
        key, col, rough, metal = _mesh_material(geom)
        if key not in mat_keys:
            mat_keys[key] = len(mat_rows)
            mat_rows.append((col, rough, metal))
        mid = mat_keys[key]
        parts.append(Geometry(V, nrm.astype(np.float32), F.astype(np.uint32),
                              np.full(len(F), mid, np.uint32)))
    if not parts:
        raise SceneError(f"{path}: no triangle meshes found")
    geom = Geometry.concat(parts)
    a, b, c = geom.triangle_vertices()
    if not np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() > 0:
        raise SceneError(f"{path}: every triangle has zero area (a zero scale on its nodes, or coincident "
                         "vertices): there is no surface to render")
    mats = Materials(
        albedo=np.array([r[0] for r in mat_rows], np.float32),
        roughness=np.array([r[1] for r in mat_rows], np.float32),
        metalness=np.array([r[2] for r in mat_rows], np.float32),
        names=tuple(mat_keys),
    )
    decals, lights = Decals.empty(), Lights.empty()
    if gltf:  # the level's own decals and point lights, if it has any
        from .gltf_lights import punctual_lights
        decals, lights = authored.decals, Lights.concat(punctual_lights(path, doc), authored.lights)
    notes = (f"normals: {flat_meshes} of {len(parts)} meshes have none in the file: shaded flat, a normal "
             "per face",) if flat_meshes else ()
    notes += tuple(filter(None, [texture_note(path, doc)]))
    R, note = choose_up(up, ("y", "glTF's convention") if gltf else None, geom)
    geom, decals, lights = turned_geometry(geom, R), turned_decals(decals, R), turned_lights(lights, R)
    lo, hi = geom.bounds()
    sc = _scene_common(path.stem, geom, camera_for_bounds(lo, hi, width, height))
    return dataclasses.replace(sc, materials=mats, camera_authored=False, scale=None, decals=decals,
                               lights=lights, notes=sc.notes + (note,) + notes)
