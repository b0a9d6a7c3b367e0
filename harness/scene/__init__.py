"""Scene description for decalbench: geometry, camera, decals, lights.

Everything here is host-side numpy (no Vulkan).  All per-element work is
vectorised; building a scene with 1e5 decals and 1e5 lights takes well under
a second.

Modules
-------
* ``validation``: SceneError and the array checks behind every ``validate()``.
* ``vectors``: normalisation and the world axes.
* ``camera``, ``geometry``, ``decals``, ``lights``, ``model``: the scene model
  (Camera; Geometry, Materials; Decals, DecalMaterials; Lights; Scene).
* ``textures``: the procedural textures of the default decal materials.
* ``builtin``: the built-in procedural scenes.
* ``scatter``: random placement of decals and lights on visible surfaces.
* ``mesh``: .glb / .gltf / .obj scenes through trimesh.
* ``material_textures``: which of a mesh file's materials have textures (not modelled).
* ``up_axis``: a loaded mesh's up axis (glTF's, chosen, or detected for OBJ) and its turn to +y.
* ``gltf_lights``, ``gltf_authored``: a glTF's own point lights (KHR_lights_punctual) and its
  decals and lights authored as named nodes (DECAL..., POINT_LIGHT...).
* ``gltf_cameras``: a glTF's perspective cameras, the scene's named viewpoints.
* ``catalog``: scenes by name (built-in, and found beside the repository) for `decalbench scenes`.
* ``cache``: the on-disk cache of a level's automatic viewpoint and measured scale.
* ``toml_scene``: TOML scene files (format in its docstring).
* ``loader``: load_scene, the entry point for all of the above.

Conventions
-----------
* World space is right-handed with +y up.
* View space: x right, y DOWN, z forward (right-handed).  ``Camera.view_rotation``
  returns the rows (right, down, forward); ``p_view = R @ (p - position)``.
* Clip space is Vulkan's: ``x_ndc = f/aspect * x/z``, ``y_ndc = f * y/z`` (y is
  already down, no flip), depth ``z_ndc = far*(z-near)/(z*(far-near))`` in
  [0, 1] (near -> 0, far -> 1, not reversed), ``w_clip = z``.
* Triangles are counter-clockwise around their normal: for a triangle (a, b, c),
  ``cross(b - a, c - a)`` points along the surface normal (front face).
* A decal is an oriented box.  ``rotation[n]`` has the decal's local x, y, z
  axes in world space as its COLUMNS; z is the projection axis and points out
  of the decorated surface.  ``p_local = R^T (p - center) / half_extents``;
  the point is inside when every ``|p_local| <= 1``.
* Decal textures: ``albedo[k, j, i]`` with i the column (u) and j the row (v);
  ``u = (x_local + 1)/2`` and ``v = (y_local + 1)/2``; texel centres at
  ``(i + 0.5)/S``.  Tangent-space normals have x along +u (local x), y along +v
  (local y) and z along the projection axis (z up = unperturbed).
"""

from __future__ import annotations

from .builtin import BUILTIN_SCENES, builtin_scene
from .camera import Camera
from .decals import MAX_LAYERS, MIN_HALF_EXTENT, DecalMaterials, Decals
from .geometry import Geometry, Materials
from .lights import Lights
from .loader import load_scene
from .mesh import camera_for_bounds, load_mesh_scene
from .model import Scene, with_decals, with_lights
from .scatter import decal_frames, sample_surface, scatter_decals, scatter_lights
from .toml_scene import load_toml_scene
from .validation import SceneError

# Importable but outside __all__: the material indices and box / floor builders that tests and
# hand-built scenes use, and the validation tolerances.
from .builtin import (MAT_FLOOR, MAT_MIRROR, MAT_PILLAR, MAT_STEP, MAT_STONE, MAT_WALL,  # noqa: F401
                      _box, _floor_grid, _scene_common)
from .validation import ORTHONORMAL_TOL, UNIT_TOL  # noqa: F401

__all__ = [
    "SceneError",
    "Camera",
    "Geometry",
    "Materials",
    "DecalMaterials",
    "Decals",
    "Lights",
    "Scene",
    "MAX_LAYERS",
    "MIN_HALF_EXTENT",
    "BUILTIN_SCENES",
    "builtin_scene",
    "sample_surface",
    "scatter_decals",
    "scatter_lights",
    "decal_frames",
    "with_decals",
    "with_lights",
    "load_scene",
    "load_mesh_scene",
    "load_toml_scene",
    "camera_for_bounds",
]
