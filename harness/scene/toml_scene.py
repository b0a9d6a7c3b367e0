"""TOML scene files: a built-in scene or a mesh, with the camera, lighting, decals and lights
set in the file.

Top level: exactly one of ``base`` (a built-in scene name) or ``mesh`` (a .glb/.gltf/.obj path,
relative to the TOML file); optional ``seed`` (integer; default the caller's), ``scale`` (the
scene's size in the built-in scenes' units: generated decal sizes, light heights and radii, the
file's own and a run's, are multiplied by it; default 1 for a built-in base, measured from the
view for a mesh), ``name`` (default the file stem), ``sun_direction`` (3 numbers, normalised
here), ``sun_color`` (3 numbers), ``ambient`` and ``angle_fade`` (true / false). A mesh is
turned +y up like any loaded mesh (harness.scene.up_axis; the caller's ``up``), and every
position and direction in the file is in that turned world.

``[camera]``: ``position``, ``target``, ``up`` (3 numbers each), ``fov_y_deg``, ``near``,
``far``; keys left out keep the base scene's camera. ``[cameras.NAME]``: named viewpoints with
the same keys, chosen with ``--camera NAME`` (or a sweep's ``camera`` axis).

``[decals]`` is either generated, ``count`` with the scatter_decals parameters ``size``,
``size_jitter``, ``rotation_deg``, ``thickness``, ``layers``, ``seed``, ``visible_only``; or
explicit, ``center`` (N x 3) with ``half_extents``, ``layer``, ``weight``, ``material``,
``opacity`` (one per decal or one for all) and either ``rotation`` (3 x 3, columns = local x, y, z)
or ``normal``, ``spin_deg`` and ``rotation_deg``.

``[lights]`` likewise: generated, ``count`` with ``height``, ``intensity``, ``intensity_jitter``,
``seed``, ``visible_only``; or explicit, ``position`` (N x 3) with ``color`` and ``intensity``.

Generated items are placed when the scene is built (harness.workload.build_scene), not when the file
loads: this function checks the table and keeps it as a recipe (``Scene.placement[OWN_ITEMS]``),
and the scene it returns has none of them. They are placed like the command line's ``--decals N``
/ ``--lights N``, after the viewpoint (``--camera``, or the automatic one of a mesh without a
camera) and the scale are known: ``size``, ``height`` and ``intensity`` (times the scale squared,
as a light's radius grows with the scale) are in the built-in scenes' units, multiplied by the
scale; with ``visible_only`` (the default) they land on what the camera sees, occluded surfaces
excluded when there is a device. Without a device a base scene or a declared ``scale`` keeps the
frustum test alone, and a mesh whose scale is measured is refused. A count given for the run
(``--decals N``, a sweep's count axis) replaces the file's generated items of that kind with N of
the run's own options (``--decal-size``, ...), and ``render`` says so.

Placement recipes (harness.raycast), used for the counts a run asks for (``--decals N``,
``--lights N``, a sweep's count axis) instead of the default surface scatter:
``[decals] placement = "raycast"`` with ``extents`` (3 numbers, the box's full size in world
units; local z is the projection depth): decals on the hits of camera rays, oriented to the hit
triangle; it needs a device, so such a table has no ``count``. ``[lights] box = [[x0, y0, z0],
[x1, y1, z1]]`` with ``seed``: lights uniformly in the box, of the run's intensity (with a
``count``, the file's own lights too, of the file's ``intensity``: world units, placed when the
file loads, as they depend on no view).

Unknown keys and values of the wrong type or shape raise SceneError naming the file, the key and
the value; the finished scene is validated before it is returned.
"""

from __future__ import annotations

import contextlib
import dataclasses
import tomllib
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from harness.constants import DEFAULT_SIZE

from harness.schema import Knob, as_bool, as_int

from . import item_knobs as K
from .budget import check_scatter_memory
from .builtin import BUILTIN_SCENES, builtin_scene
from .decals import MIN_HALF_EXTENT, Decals
from .lights import Lights
from .mesh import MESH_SUFFIXES, load_mesh_scene
from .model import Scene, with_decals, with_lights
from .scatter import check_decal_options, check_light_options, decal_frames
from .up_axis import UpError
from .validation import MAX_COORDINATE, SceneError, first_bad, format_value, read_scene_file
from .vectors import Y_AXIS

_TOP_KEYS = {"base", "mesh", "seed", "name", "camera", "cameras", "decals", "lights",
             "sun_direction", "sun_color", "ambient", "angle_fade", "scale"}
_CAMERA_KEYS = {"position", "target", "up", "fov_y_deg", "near", "far"}
_DECAL_GEN_KEYS = set(K.GENERATED_DECALS)
_DECAL_RAYCAST_KEYS = {"placement", "extents", "seed"}
# [decals] placement values: cast from the camera by harness.raycast, which is above the scene package.
DECAL_PLACEMENTS = ("raycast",)
# The Scene.placement key of a file's generated [decals] / [lights] tables: {"source": the file,
# "decals": {"count": N, scatter_decals' options}, "lights": {"count": N, scatter_lights' options}},
# placed by harness.workload.build_scene, which knows the viewpoint, the scale and what is visible.
OWN_ITEMS = "own"
_LIGHT_BOX_KEYS = {"box", "count", "intensity", "seed"}
_DECAL_EXPLICIT_KEYS = {"center", "half_extents", "normal", "spin_deg", "rotation_deg", "rotation",
                        "layer", "weight", "material", "opacity"}
_LIGHT_GEN_KEYS = set(K.GENERATED_LIGHTS)
_LIGHT_EXPLICIT_KEYS = {"position", "color", "intensity"}


class _Toml:
    """Typed reads from a parsed TOML document; every failure names the file, key and value."""

    def __init__(self, path: Path):
        self.path = path

    def err(self, key: str, value: Any, what: str) -> SceneError:
        shown = format_value(value)
        if len(shown) > 160:  # a whole array of a thousand decals would be pages long
            shown = shown[:157] + "..."
        return SceneError(f"{self.path}: {key} = {shown}: {what}")

    def check_keys(self, tbl: dict, allowed: set, where: str) -> None:
        for k in tbl:
            if k not in allowed:
                full = f"{where}.{k}" if where else k
                raise self.err(full, tbl[k], f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def num(self, tbl: dict, key: str, where: str, default=None, integer=False):
        if key not in tbl:
            return default
        v = tbl[key]
        full = f"{where}.{key}" if where else key
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(full, v, "must be an integer" if integer else "must be a number")
        if integer and not isinstance(v, int):
            raise self.err(full, v, "must be an integer")
        if not integer and not abs(v) <= MAX_COORDINATE:  # TOML writes inf and nan as inf, nan
            raise self.err(full, v, f"must be a finite number within +-{MAX_COORDINATE:g}")
        return v

    def knob(self, tbl: dict, key: str, where: str, knob: Knob):
        """A key a declared knob reads (harness.scene.item_knobs): the knob's default when left
        out; else read as a TOML value of the knob's type, then held to the knob's bounds."""
        if key not in tbl:
            return knob.default
        if knob.convert is as_bool:
            v = self.boolean(tbl, key, where)
        else:
            v = self.num(tbl, key, where, integer=knob.convert is as_int)
        typed, problem = knob.coerce(v)
        if problem:
            raise self.err(f"{where}.{key}" if where else key, v, problem)
        return typed

    def seed(self, tbl: dict, where: str, default=None):
        """A placement seed, the run's seed knob's bounds; `default` (the caller's) when left out."""
        return self.knob(tbl, "seed", where, K.SEED) if "seed" in tbl else default

    def boolean(self, tbl: dict, key: str, where: str, default=None):
        if key not in tbl:
            return default
        v = tbl[key]
        if not isinstance(v, bool):
            raise self.err(f"{where}.{key}" if where else key, v, "must be true or false")
        return v

    def string(self, tbl: dict, key: str, default=None):
        if key not in tbl:
            return default
        v = tbl[key]
        if not isinstance(v, str):
            raise self.err(key, v, "must be a string")
        return v

    def array(self, tbl: dict, key: str, where: str, tails: Sequence[tuple], dtype=np.float64,
              default=None) -> np.ndarray | None:
        """Numeric array whose shape is one of `tails` (None = any length)."""
        if key not in tbl:
            return default
        v = tbl[key]
        full = f"{where}.{key}"
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.err(full, v, "must be a (nested) list of numbers") from None
        if a.dtype == object or _has_bool(v):
            raise self.err(full, v, "must be a (nested) list of numbers")
        if not np.all(np.abs(a) <= MAX_COORDINATE):  # a coordinate, size or intensity float32 cannot hold
            raise self.err(full, v, f"must be finite numbers within +-{MAX_COORDINATE:g} (float32 on the GPU "
                                    "cannot hold larger ones)")
        for tail in tails:
            if a.ndim == len(tail) and all(t is None or t == s for t, s in zip(tail, a.shape)):
                break
        else:
            want = " or ".join("(" + ", ".join("N" if t is None else str(t) for t in tl) + ")"
                               for tl in tails)
            raise self.err(full, v, f"shape {a.shape} must be {want}")
        if np.dtype(dtype).kind in "iu":
            if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
                raise self.err(full, v, "must be integers")
            if np.any(a < 0):
                raise self.err(full, v, "must be >= 0")
        return a.astype(dtype)

    def table(self, doc: dict, key: str) -> dict:
        v = doc.get(key, {})
        if not isinstance(v, dict):
            raise self.err(key, v, "must be a table")
        return v


@contextlib.contextmanager
def _in_file(path: Path):
    """A SceneError raised inside names the file, once (the typed reads name it already)."""
    try:
        yield
    except SceneError as exc:
        msg = str(exc)
        raise SceneError(msg if msg.startswith(f"{path}: ") else f"{path}: {msg}") from None


def _generated(t: _Toml, table: dict, kind: str, explicit_key: str, seed: int) -> dict:
    """A generated [decals] / [lights] table: its count and scatter_decals / scatter_lights options
    (sizes in the built-in scenes' units), each read by its declaration (the file's seed, else the
    run's), checked now so that a bad value names the file."""
    if "count" not in table:
        raise SceneError(f"{t.path}: {kind}: needs 'count' (generated) or '{explicit_key}' (explicit)")
    knobs = K.GENERATED_DECALS if kind == "decals" else K.GENERATED_LIGHTS
    opts = {key: t.seed(table, kind, seed) if key == "seed" else t.knob(table, key, kind, knob)
            for key, knob in knobs.items()}
    check_scatter_memory(f"{t.path}: {kind}.count = {opts['count']}", **{kind: opts["count"]})
    with _in_file(t.path):  # what no one key's bound says (a decal box's smallest half extent)
        if kind == "decals":
            check_decal_options(opts["size"], opts["size_jitter"], opts["thickness"], opts["layers"])
        else:
            check_light_options(opts["height"], opts["intensity"], opts["intensity_jitter"])
    return opts


def _has_bool(v: Any) -> bool:
    if isinstance(v, bool):
        return True
    if isinstance(v, list):
        return any(_has_bool(x) for x in v)
    return False


def load_toml_scene(path: str | Path, seed: int = K.SEED.default, width: int = DEFAULT_SIZE[0],
                    height: int = DEFAULT_SIZE[1], up: str = "auto") -> Scene:
    """The scene a TOML file describes (format in the module docstring), at width x height;
    `up` is passed to its mesh (harness.scene.up_axis), and a built-in base has none to choose."""
    path = Path(path)
    t = _Toml(path)
    data = read_scene_file(path)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text file (not UTF-8): a scene file is TOML") from None
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: invalid TOML: {e}") from None
    t.check_keys(doc, _TOP_KEYS, "")
    seed = t.seed(doc, "", seed)
    base = t.string(doc, "base")
    mesh = t.string(doc, "mesh")
    if (base is None) == (mesh is None):
        raise SceneError(f"{path}: base = {format_value(base)}, mesh = {format_value(mesh)}: "
                         f"exactly one of 'base' or 'mesh' is required")
    if base is not None:
        if base not in BUILTIN_SCENES:
            raise t.err("base", base, f"unknown builtin scene (known: {', '.join(BUILTIN_SCENES)})")
        if up != "auto":
            raise UpError(up, f"{path}: base = {base!r} is a built-in scene, +y up: an up axis is chosen for "
                              "mesh files only")
        scene = builtin_scene(base, seed=seed, width=width, height=height)
    else:
        mp = (path.parent / mesh) if not Path(mesh).is_absolute() else Path(mesh)
        if mp.suffix.lower() not in MESH_SUFFIXES:
            raise t.err("mesh", mesh, f"must be a {'/'.join(MESH_SUFFIXES)} file")
        if not mp.is_file():
            raise t.err("mesh", mesh, f"file not found ({mp})")
        try:
            scene = load_mesh_scene(mp, width=width, height=height, up=up)
        except SceneError as e:
            raise SceneError(f"{path}: mesh: {e}") from None
    name = t.string(doc, "name", path.stem)
    scene = dataclasses.replace(scene, name=name)

    # camera, and named viewpoints ([cameras.NAME], chosen with --camera NAME)
    def camera_from(ct: dict, where: str):
        t.check_keys(ct, _CAMERA_KEYS, where)
        kw: dict[str, Any] = {}
        for k in ("position", "target", "up"):
            a = t.array(ct, k, where, [(3,)])
            if a is not None:
                kw[k] = a
        for k in ("fov_y_deg", "near", "far"):
            v = t.num(ct, k, where)
            if v is not None:
                kw[k] = float(v)
        if not kw:
            return None
        return scene.camera.moved(f"{path}: [{where}]", **kw)
    cam = camera_from(t.table(doc, "camera"), "camera")
    extra_cam = {"camera_authored": True} if cam is not None else {}
    cam = cam or scene.camera
    named = {}
    for cname, ct in t.table(doc, "cameras").items():
        if not isinstance(ct, dict):
            raise t.err(f"cameras.{cname}", ct, "must be a table (position, target, up, fov_y_deg, near, far)")
        c = camera_from(ct, f"cameras.{cname}")
        if c is None:
            raise t.err(f"cameras.{cname}", ct, "needs at least a position or a target")
        named[cname] = c
    if named:
        extra_cam["cameras"] = named
    scale = t.num(doc, "scale", "")
    if scale is not None:
        if not (scale > 0 and np.isfinite(scale)):
            raise t.err("scale", doc["scale"], "must be a positive number (the scene's size in the built-in "
                                               "scenes' units)")
        extra_cam["scale"] = float(scale)

    # global lighting
    extra: dict[str, Any] = {}
    sd = t.array(doc, "sun_direction", "scene", [(3,)])
    if sd is not None:
        nrm = np.linalg.norm(sd)
        if not (nrm > 0):
            raise t.err("sun_direction", doc["sun_direction"], "must be non-zero")
        extra["sun_direction"] = sd / nrm
    sc = t.array(doc, "sun_color", "scene", [(3,)])
    if sc is not None:
        extra["sun_color"] = sc.astype(np.float32)
    amb = t.num(doc, "ambient", "")
    if amb is not None:
        extra["ambient"] = float(amb)
    af = t.boolean(doc, "angle_fade", "")
    if af is not None:
        extra["angle_fade"] = af
    scene = dataclasses.replace(scene, camera=cam, **extra, **extra_cam)

    # decals
    dt = t.table(doc, "decals")
    recipe: dict[str, Any] = {}
    own: dict[str, dict] = {}  # generated [decals] / [lights] counts, placed by harness.workload.build_scene
    if dt:
        if "placement" in dt:
            t.check_keys(dt, _DECAL_RAYCAST_KEYS, "decals")
            if dt["placement"] not in DECAL_PLACEMENTS:
                raise t.err("decals.placement", dt["placement"], f"must be one of {', '.join(DECAL_PLACEMENTS)}")
            ext = t.array(dt, "extents", "decals", [(3,)])
            if ext is None or not np.all(ext > 0):
                raise t.err("decals.extents", dt.get("extents"), "needs 3 positive numbers (the box's full size)")
            if not np.all(ext / 2 >= MIN_HALF_EXTENT):  # the bound every decal box keeps (Decals.validate)
                raise t.err("decals.extents", ext, f"the box's half extents {format_value(ext / 2)} are below "
                                                   f"{MIN_HALF_EXTENT:g}: each full size must be at least "
                                                   f"{2 * MIN_HALF_EXTENT:g} (world units)")
            recipe["decals"] = {"placement": dt["placement"], "extents": ext.tolist(),
                                "seed": t.seed(dt, "decals", None)}
        elif "center" in dt:
            t.check_keys(dt, _DECAL_EXPLICIT_KEYS, "decals")
            scene = with_decals(scene, _explicit_decals(t, dt))
        else:
            t.check_keys(dt, _DECAL_GEN_KEYS, "decals")
            own["decals"] = _generated(t, dt, "decals", "center", seed)

    # lights
    lt = t.table(doc, "lights")
    if lt:
        if "box" in lt:
            from .scatter import box_lights
            t.check_keys(lt, _LIGHT_BOX_KEYS, "lights")
            box = t.array(lt, "box", "lights", [(2, 3)])
            if not np.all(box[1] > box[0]):
                raise t.err("lights.box", lt["box"], "needs [low, high] with high > low on every axis")
            rec = {"box": box.tolist(), "intensity": t.knob(lt, "intensity", "lights", K.LIGHT_INTENSITY),
                   "seed": t.seed(lt, "lights", None)}
            recipe["lights"] = rec
            count = t.knob(lt, "count", "lights", K.LIGHTS)
            if count:
                check_scatter_memory(f"{path}: lights.count = {count}", lights=count)
                scene = with_lights(scene, box_lights(count, box[0], box[1], rec["intensity"],
                                                      seed if rec["seed"] is None else rec["seed"]))
        elif "position" in lt:
            t.check_keys(lt, _LIGHT_EXPLICIT_KEYS, "lights")
            pos = t.array(lt, "position", "lights", [(None, 3)])
            n = len(pos)
            col = t.array(lt, "color", "lights", [(n, 3), (3,)], default=np.full(3, K.COLOR.default))
            inten = t.array(lt, "intensity", "lights", [(n,), ()], default=np.array(K.LIGHT_INTENSITY.default))
            lights = Lights(pos, np.broadcast_to(col, (n, 3)).astype(np.float32),
                            np.broadcast_to(inten, (n,)).astype(np.float32))
            scene = with_lights(scene, lights)
        else:
            t.check_keys(lt, _LIGHT_GEN_KEYS, "lights")
            own["lights"] = _generated(t, lt, "lights", "position", seed)
    if own:
        recipe[OWN_ITEMS] = {"source": str(path), **own}
    if recipe:
        scene = dataclasses.replace(scene, placement=recipe)
    try:
        scene.validate()
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None
    return scene


def _explicit_decals(t: _Toml, dt: dict) -> Decals:
    c = t.array(dt, "center", "decals", [(None, 3)])
    n = len(c)
    he = t.array(dt, "half_extents", "decals", [(n, 3), (3,)], default=np.array(K.default_half_extents()))
    he = np.broadcast_to(he, (n, 3))
    if "rotation" in dt:
        for k in ("normal", "spin_deg", "rotation_deg"):
            if k in dt:
                raise t.err(f"decals.{k}", dt[k], "cannot be combined with decals.rotation")
        R = t.array(dt, "rotation", "decals", [(n, 3, 3), (3, 3)])
        R = np.broadcast_to(R, (n, 3, 3))
    else:
        nrm = t.array(dt, "normal", "decals", [(n, 3), (3,)], default=Y_AXIS)
        nrm = np.broadcast_to(nrm, (n, 3))
        ln = np.linalg.norm(nrm, axis=1)
        i = first_bad(~(ln > 0))
        if i is not None:
            raise t.err(f"decals.normal[{i}]", nrm[i], "must be non-zero")
        spin = t.array(dt, "spin_deg", "decals", [(n,), ()], default=np.array(0.0))
        tilt = t.array(dt, "rotation_deg", "decals", [(n,), ()])  # left out: on the surface, as the knob's none
        R = decal_frames(nrm, np.radians(spin), 0.0 if tilt is None else np.radians(tilt))

    def col(key, dtype):
        a = t.array(dt, key, "decals", [(n,), ()], dtype=dtype, default=np.array(K.DECAL_COLUMNS[key].default, dtype))
        return np.broadcast_to(a, (n,)).astype(dtype)

    return Decals(
        center=c,
        rotation=R.astype(np.float32),
        half_extents=he.astype(np.float32),
        layer=col("layer", np.uint32),
        weight=col("weight", np.float32),
        material=col("material", np.uint32),
        opacity=col("opacity", np.float32),
    )
