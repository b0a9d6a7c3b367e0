"""The workload: a generated benchmark scene declared by its knobs (SceneSpec) and built from
them (build_scene: the loaded scene, its viewpoint and scale, the decals and lights placed on what
the camera sees, the motion); the shared core of `render`, `compare`, sweeps and the tests."""
from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import field, fields, make_dataclass
from typing import Mapping

import numpy as np

from harness.config import KNOB, parse_resolution
from harness.scene import Scene, SceneError, load_scene, scatter_decals, scatter_lights, with_decals, with_lights
from harness.scene.budget import check_scatter_memory
from harness.scene.motion import check_motion, with_motion
from harness.scene.scatter import check_decal_options
from harness.scene.toml_scene import OWN_ITEMS
from harness.scene.up_axis import UpError
from harness.scene.validation import format_value


def _scene_fields() -> list:
    """SceneSpec's fields: the declared scene knobs (harness.config, Knob.scene), the resolution
    as its width and height."""
    out = []
    for k in KNOB.values():
        if not k.scene:
            continue
        if k.name == "resolution":
            w, h = parse_resolution(k.default)
            out += [("width", int, field(default=w)), ("height", int, field(default=h))]
        else:
            out.append((k.name, k.python_type, field(default=k.default)))
    return out


class _SceneSpecMethods:
    @classmethod
    def of(cls, values: Mapping) -> "SceneSpec":
        """The scene of a mapping of knob values (a sweep point, parsed flags): `resolution` as
        WIDTHxHEIGHT, the other scene knobs by name, defaults for the missing ones."""
        kw = {f.name: values[f.name] for f in fields(cls) if f.name in values}
        if "resolution" in values:
            kw["width"], kw["height"] = parse_resolution(values["resolution"])
        return cls(**kw)


SceneSpec = make_dataclass("SceneSpec", _scene_fields(), bases=(_SceneSpecMethods,), frozen=True,
                          namespace={"__module__": __name__})
SceneSpec.__doc__ = ("Everything that defines a generated benchmark scene; a plain record so it is data. Its "
                     "fields and defaults are the scene knobs of harness.config.")


def _camera(scene: Scene, text: str, label):
    """--camera: a name of the scene's [cameras.NAME], or position:target[:fov] as numbers."""
    if text in scene.cameras:
        return scene.cameras[text]
    parts = text.split(":")
    try:
        vecs = [np.array([float(x) for x in p.split(",")]) for p in parts[:2]]
        fov = float(parts[2]) if len(parts) > 2 else scene.camera.fov_y_deg
        if len(parts) not in (2, 3) or any(v.shape != (3,) for v in vecs):
            raise ValueError
    except ValueError:
        names = ", ".join(scene.cameras) or "none"
        raise SceneError(f"{label('camera', repr(text))}: neither a camera of {scene.name} (named: {names}) nor "
                         "px,py,pz:tx,ty,tz[:fov_deg]") from None
    return scene.camera.moved(label("camera", repr(text)), position=vecs[0], target=vecs[1], fov_y_deg=fov)


def _empty_view(scene: Scene, spec: SceneSpec, label) -> str:
    """Why a camera sees no surface, in words. A camera moved away from a mesh keeps the far plane
    it inherited (for a loaded mesh twice its diagonal): the geometry can lie wholly beyond it,
    and "give the scene a camera" would not help the one who gave it."""
    cam, p = scene.camera, scene.geometry.positions
    nearest = np.clip(cam.position, p.min(axis=0), p.max(axis=0))  # of the bounding box
    d = float(np.linalg.norm(nearest - cam.position))
    who = f"{label('camera', repr(spec.camera))}: the camera" if spec.camera else f"{scene.name}: the camera"
    if d >= cam.far:
        return (f"{who} is {d:.4g} from the scene's nearest surface, beyond its far plane at "
                f"{cam.far:.4g}: nothing is in view; move the camera closer, or give it a farther far "
                "plane (a TOML scene's [cameras.NAME] far = ...)")
    return f"{who} sees no surface (an empty view): " + ("point it at the scene" if spec.camera else "give the scene a camera")


def flag_label(name: str, value) -> str:
    """How the command line names a scene knob's value, e.g. `--decals 10`."""
    return f"{KNOB[name].cli_flag} {value}"


def key_label(name: str, value) -> str:
    """How a sweep spec names it, e.g. `decals = 10`."""
    return f"{name} = {value}"


def check_decal_size(size: float, scale: float, label=flag_label) -> None:
    """Decals of `size` at the scene's `scale` are boxes the scene model takes (half extents in
    [MIN_HALF_EXTENT, MAX_COORDINATE]), else a SceneError naming the knob, not the half extents
    that scatter_decals would make of it."""
    from harness.scene import MIN_HALF_EXTENT
    from harness.scene.item_knobs import THICKNESS
    from harness.scene.validation import MAX_COORDINATE
    half, depth = size * scale / 2, THICKNESS.default
    if not (half * depth >= MIN_HALF_EXTENT and half <= MAX_COORDINATE):
        at = f" at the scene's scale {scale:.3g}" if scale != 1 else ""
        raise SceneError(f"{label('decal_size', size)}: decals of this size{at} have half extents "
                         f"{half:.3g} x {half * depth:.3g}, outside [{MIN_HALF_EXTENT:g}, "
                         f"{MAX_COORDINATE:g}]; use a size between {2 * MIN_HALF_EXTENT / depth / scale:.3g} "
                         f"and {2 * MAX_COORDINATE / scale:.3g}")


def _check_device_counts(ctx, counts) -> None:
    """Before placement: a count (label, kind, n) that no storage buffer of this device holds is an
    error naming it; without a device nothing is checked."""
    if ctx is None:
        return
    from harness.render.packing import item_limits
    lim = item_limits(ctx.info.limits)
    for text, name, n in counts:
        most = lim[f"max_{name}"]
        if n > most:
            raise SceneError(f"{text}: more than one storage buffer of {ctx.info.name} holds "
                             f"({most} {name}; maxStorageBufferRange "
                             f"{ctx.info.limits['max_storage_buffer_range'] / 2**20:.0f} MiB): use a smaller count")


def _check_own_decal_size(source: str, opts: dict, scale: float) -> None:
    """A scene file's generated decals make boxes the scene model takes at the scene's scale, else
    a SceneError naming the file, its size and the scale."""
    try:
        check_decal_options(opts["size"] * scale, opts["size_jitter"], opts["thickness"], opts["layers"])
    except SceneError as exc:
        raise SceneError(f"{source}: decals.size = {format_value(opts['size'])} at the scene's scale "
                         f"{scale:.3g}: {exc}") from None


@contextlib.contextmanager
def _named(prefix: str):
    """A SceneError raised inside (placement finding too little visible surface) names the
    file's table and count that asked for the items."""
    try:
        yield
    except SceneError as exc:
        raise SceneError(f"{prefix}: {exc}") from None


def _seen(visible_only: bool, visible, sampler) -> dict:
    """Where a file's generated items may land: with visible_only on what the camera sees (the
    occlusion test and the pixel sampler of this run), else anywhere on the surface."""
    return {"visible_only": True, "visible": visible, "sampler": sampler} if visible_only else {"visible_only": False}


def _noted(notes: tuple, prefix: str, line: str) -> tuple:
    """The notes with those starting with `prefix` replaced by `line`."""
    return tuple(n for n in notes if not n.startswith(prefix)) + (line,)


_last_view: list = []  # [(context, key, (view, visible))]: the last scene geometry's view


def _placement_view(ctx, scene: Scene, spec: SceneSpec, mode: str, render, test):
    """The visible surface of the scene's geometry at its camera and its visibility test. They do
    not depend on the items, so the next scene of a count or size sweep reuses them rather than
    rendering the same view again and rerunning the test's neighbourhood pass (at 1920x1017 on
    lavapipe about 1 s of every scene's build). One entry: a view at 1080p is ~50 MB."""
    c = scene.camera
    key = (spec.scene, spec.seed, spec.up, spec.camera, mode, tuple(np.concatenate([c.position, c.target, c.up])),
           (c.fov_y_deg, c.near, c.far, c.width, c.height))
    if _last_view and _last_view[0][0] is ctx and _last_view[0][1] == key:
        return _last_view[0][2]
    view = render(ctx, scene)
    _last_view[:] = [(ctx, key, (view, test(view, c)))]
    return _last_view[0][2]


def build_scene(spec: SceneSpec, ctx=None, *, label=flag_label) -> Scene:
    """The scene of a spec with its decals and lights scattered on visible surfaces; errors name
    a value by `label(name, value)` (flags by default).
    With a context (`ctx`), placement sees what the camera sees (harness.placement): occluded
    surface gets nothing, a mesh with no authored camera gets a viewpoint that sees the level,
    and a mesh with no declared scale is measured, so sizes, heights and radii follow it.
    Without one, placement keeps the frustum test only (no occlusion) and the scale 1.
    A TOML scene's generated [decals] / [lights] counts (its Scene.placement[OWN_ITEMS]) are
    placed here the same way, with the file's options; a count in the spec replaces them. Without
    a context they need a built-in or declared scale: a mesh whose scale is measured is refused."""
    for f in fields(spec):  # the declared checks, named as the caller names the knob
        knob = KNOB.get(f.name)
        msg = knob.problem(getattr(spec, f.name)) if knob is not None else None
        if msg:
            raise SceneError(f"{label(f.name, getattr(spec, f.name))}: {msg}")
    if spec.decals:  # at the declared scale now; at the measured one below, before the scatter
        check_decal_size(spec.decal_size, 1.0, label)
    # Before anything is allocated: a count the host cannot hold fails now, with a message.
    check_scatter_memory(" ".join(label(n, getattr(spec, n)) for n in ("decals", "lights") if getattr(spec, n)),
                         decals=spec.decals, lights=spec.lights)
    _check_device_counts(ctx, [(label(n, getattr(spec, n)), n, getattr(spec, n)) for n in ("decals", "lights")])
    try:
        scene = load_scene(spec.scene, seed=spec.seed, width=spec.width, height=spec.height, up=spec.up)
    except UpError as exc:
        raise SceneError(f"{label('up', repr(spec.up))}: {exc.reason}") from None
    # The file's generated [decals] / [lights] (a TOML scene's recipe), placed below like the
    # counts asked for; a count asked for replaces them.
    own_recipe = scene.placement.get(OWN_ITEMS, {})
    source = own_recipe.get("source", scene.name)
    own = {k: own_recipe[k] for k in ("decals", "lights") if k in own_recipe and not getattr(spec, k)}
    _check_device_counts(ctx, [(f"{source}: {k}.count = {o['count']}", k, o["count"]) for k, o in own.items()])
    if own and ctx is None and scene.scale is None:
        kind = next(iter(own))
        raise SceneError(f"{source}: {kind}.count = {own[kind]['count']}: the file's generated {kind} are sized "
                         "by the mesh's scale, which is measured from a render and needs a device; declare the "
                         "scene's 'scale' in the file to place them without one")
    if spec.camera:
        which = spec.camera if spec.camera in scene.cameras else "as given"
        scene = dataclasses.replace(scene, camera=_camera(scene, spec.camera, label), camera_authored=True,
                                    notes=_noted(scene.notes, "camera:", f"camera: {which} ({label('camera', spec.camera)})"))
    visible, sampler, scale = None, None, scene.scale or 1.0
    auto_framed = scene.scale is None  # a loaded mesh: no declared scale (and maybe no camera)
    if spec.placement == "pixels" and ctx is None:
        raise SceneError("placement 'pixels' samples the pixels of a rendered view: it needs a device")
    framing = None  # the scene cache's entry for a mesh file (harness.scene.cache)
    if ctx is not None and (spec.decals or spec.lights or own or not scene.camera_authored):
        from harness.placement import View, scene_scale, visibility_test
        from harness.viewpoint import choose_viewpoint
        mode = spec.placement if spec.placement != "auto" else ("pixels" if auto_framed else "area")
        from harness.scene.cache import Framing
        from harness.scene.loader import scene_file
        framing = Framing(scene_file(spec.scene), scene, up=spec.up, mode=mode, camera=spec.camera)
        if not scene.camera_authored:
            cam, line = framing.camera(scene.camera), framing.viewpoint()
            if cam is None or line is None:
                cam, line = choose_viewpoint(ctx, scene)
            framing.computed["camera"] = cam
            framing.viewpoint_line = line
            notes = _noted(scene.notes, "camera:", "camera: automatic viewpoint")
            scene = dataclasses.replace(scene, camera=cam, camera_authored=True, notes=_noted(notes, "viewpoint:", line))
        view, visible = _placement_view(ctx, scene, spec, mode, View.render, visibility_test)
        if not view.covered.any():
            raise SceneError(_empty_view(scene, spec, label))
        sampler = view.pixel_sampler(scene.camera) if mode == "pixels" else None
        if scene.scale is None:
            from harness.placement import calibrated_scale
            scale = framing.scale()
            if scale is None:
                scale = calibrated_scale(ctx, scene, visible, scene_scale(scene, visible), mode)
            framing.computed["scale"] = scale
        framing.store(scene)
    scene = dataclasses.replace(scene, scale=scale)
    if framing is not None and framing.note:
        scene = dataclasses.replace(scene, notes=scene.notes + (framing.note,))
    check_motion(spec.moving, spec.spawn_per_frame, spec.travel, label)

    if spec.decals:
        check_decal_size(spec.decal_size, scale, label)
    if "decals" in own:
        _check_own_decal_size(source, own["decals"], scale)

    recipe = scene.placement  # the scene's own placement (harness.raycast), for the counts asked for
    if spec.decals and "decals" in recipe and ctx is None:
        raise SceneError(f"{scene.name}: its decals are placed by casting rays from the camera: that needs a device")
    rays = []  # one ray-cast view for every scatter of this scene

    def decals(seed, n):
        if spec.decals and "decals" in recipe:
            from harness.raycast import RaycastSampler, raycast_decals
            rays.append(rays[0] if rays else RaycastSampler(ctx, scene))
            r = recipe["decals"]
            return raycast_decals(ctx, scene, n, r["extents"], seed=seed if r.get("seed") is None else r["seed"],
                                  sampler=rays[0])
        if spec.decals:
            return scatter_decals(scene, n, size=spec.decal_size * scale, rotation_deg=spec.rotation_deg,
                                  layers=spec.layers, seed=seed, visible=visible, sampler=sampler)
        o = own["decals"]
        with _named(f"{source}: decals.count = {o['count']}"):
            return scatter_decals(scene, n, size=o["size"] * scale, size_jitter=o["size_jitter"],
                                  rotation_deg=o["rotation_deg"], thickness=o["thickness"], layers=o["layers"],
                                  seed=seed, **_seen(o["visible_only"], visible, sampler))
    for kind, n in (("decals", spec.decals), ("lights", spec.lights)):
        had = len(getattr(scene, kind)) + own_recipe.get(kind, {}).get("count", 0)
        if n and had:  # said, so that a count given for a level with its own items is not a surprise
            scene = dataclasses.replace(scene, notes=_noted(
                scene.notes, f"{kind}:", f"{kind}: {label(kind, n)} generated, replacing the scene's own {had}"))
    n_decals, decal_seed = ((spec.decals, spec.seed) if spec.decals else
                            (own["decals"]["count"], own["decals"]["seed"]) if "decals" in own else (0, spec.seed))
    if n_decals:
        scene = with_decals(scene, decals(decal_seed, n_decals))
    if spec.lights and "lights" in recipe:
        from harness.scene.scatter import box_lights
        r = recipe["lights"]
        # the run's intensity (its knob, as in every row's light_radius), not the file's own
        scene = with_lights(scene, box_lights(spec.lights, *r["box"], intensity=spec.light_intensity * scale * scale,
                                              seed=spec.seed if r.get("seed") is None else r["seed"]))
    elif spec.lights:
        scene = with_lights(scene, scatter_lights(scene, spec.lights, height=spec.light_height * scale,
                                                  intensity=spec.light_intensity * scale * scale, seed=spec.seed,
                                                  visible=visible, sampler=sampler))
    elif "lights" in own:
        o = own["lights"]
        with _named(f"{source}: lights.count = {o['count']}"):
            scene = with_lights(scene, scatter_lights(
                scene, o["count"], height=o["height"] * scale, intensity=o["intensity"] * scale * scale,
                intensity_jitter=o["intensity_jitter"], seed=o["seed"], **_seen(o["visible_only"], visible, sampler)))
    if spec.moving or spec.spawn_per_frame:
        # re-placed decals take the placements of a second scatter, as visible as the first; one
        # more than the decals, so that a slot takes another placement on every pass (motion.py)
        pool = decals(decal_seed + 1, n_decals + 1) if spec.spawn_per_frame and n_decals else None
        scene = with_motion(scene, spec.moving, spec.spawn_per_frame, spec.travel, spec.seed, pool, label)
    return scene

