"""What one sweep point needs: its scene, its frame configuration, whether it can run on a
device, and the commit it was measured at. Each takes the point as the sweep made it (a checked,
immutable harness.point.Point), or a mapping of its keys (a hand-made point, checked here once)."""
from __future__ import annotations

from typing import Mapping

from harness.point import Point
from harness.provenance import git_commit  # noqa: F401  (re-exported: the sweep records it)


def scene_spec(p: Point | Mapping):
    """The point's scene (harness.workload.SceneSpec)."""
    return Point.of(p).scene_spec()


def _frame_config(p: Point | Mapping, counters: bool, **override) -> dict:
    """The point's FrameConfig keyword arguments (for a caller that adds its own)."""
    return Point.of(p).frame_config(counters, **override)


def label(p: Point | Mapping) -> str:
    """The point in one line for a person."""
    return Point.of(p).label()


def brute_force_work(p: Point | Mapping, decal_technique: str, light_technique: str) -> float:
    """Pixel x item evaluations of the brute-force parts of a configuration."""
    pt = Point.of(p)
    w, h = pt.size
    n = (pt.decals if decal_technique == "brute-force" else 0) + (pt.lights if light_technique == "brute-force" else 0)
    return float(w) * h * n


def scene_size(p: Point | Mapping):
    """What the point says of its scene's size before it is built (techniques.base.SceneSize); a
    scene file's own items are not counted (build_scene places them: the built scene says)."""
    from techniques.base import SceneSize
    pt = Point.of(p)
    return SceneSize(*pt.size, decals=pt.decals, lights=pt.lights, moving=bool(pt.moving or pt.spawn_per_frame))


def refusal(p: Point | Mapping, info, size=None) -> str | None:
    """"unsupported: why" when the pre-flight check (harness.render.frame_config.preflight)
    refuses the point on this device at `size` (default: what the point says), else None."""
    import techniques
    from harness.render.frame_config import preflight
    pt = Point.of(p)
    for kind, name in (("decals", pt.decal_technique), ("lights", pt.light_technique)):
        try:
            techniques.get(kind, name)
        except ValueError as exc:  # a technique this tree does not have (a spec of another version)
            return f"unsupported: {exc}"
    reason = preflight(pt.frame(counters=False), info, size or scene_size(pt))[2]
    return f"unsupported: {reason}" if reason else None


def why_not(p: Point | Mapping, info, protocol: dict) -> str | None:
    """None when the point can run on this device, else the status to record; decided before
    anything is allocated."""
    pt = Point.of(p)
    reason = refusal(pt, info)
    if reason:
        return reason
    mw = protocol.get("max_work")
    if mw is not None:
        work = brute_force_work(pt, pt.decal_technique, pt.light_technique)
        if work > mw:
            return f"skipped: brute-force work {work:.3g} pixel x items > max_work {mw:.3g}"
    return None
