"""What one sweep point needs: its scene, its frame configuration, whether it can run on a
device, and the commit it was measured at."""
from __future__ import annotations

from harness.point import Point
from harness.provenance import git_commit  # noqa: F401  (re-exported: the sweep records it)


# -- what a point needs: the typed Point (harness.point) of the sweep's point dict ----------------
def scene_spec(p: dict):
    """The point's scene (harness.workload.SceneSpec)."""
    return Point.of(p).scene_spec()


def _frame_config(p: dict, counters: bool, **override) -> dict:
    """The point's FrameConfig keyword arguments."""
    return Point.of(p).frame_config(counters, **override)


def label(p: dict) -> str:
    """The point in one line for a person."""
    return Point.of(p).label()


def brute_force_work(p: dict, decal_technique: str, light_technique: str) -> float:
    """Pixel x item evaluations of the brute-force parts of a configuration."""
    from harness.config import parse_resolution
    w, h = parse_resolution(p["resolution"])
    n = (p["decals"] if decal_technique == "brute-force" else 0) + \
        (p["lights"] if light_technique == "brute-force" else 0)
    return float(w) * h * n


def scene_size(p: dict):
    """What the point says of its scene's size before it is built (techniques.base.SceneSize); a
    scene file's own items are not counted (build_scene places them: the built scene says)."""
    from techniques.base import SceneSize
    pt = Point.of(p)
    return SceneSize(*pt.size, decals=pt.decals, lights=pt.lights, moving=bool(pt.moving or pt.spawn_per_frame))


def refusal(p: dict, info, size=None) -> str | None:
    """"unsupported: why" when the pre-flight check (harness.render.frame_config.preflight)
    refuses the point on this device at `size` (default: what the point says), else None."""
    import techniques
    from harness.render.frame_config import FrameConfig, preflight
    for kind, key in (("decals", "decal_technique"), ("lights", "light_technique")):
        try:
            techniques.get(kind, p[key])
        except ValueError as exc:  # a technique this tree does not have (a spec of another version)
            return f"unsupported: {exc}"
    reason = preflight(FrameConfig(**_frame_config(p, counters=False)), info, size or scene_size(p))[2]
    return f"unsupported: {reason}" if reason else None


def why_not(p: dict, info, protocol: dict) -> str | None:
    """None when the point can run on this device, else the status to record; decided before
    anything is allocated."""
    reason = refusal(p, info)
    if reason:
        return reason
    mw = protocol.get("max_work")
    if mw is not None:
        work = brute_force_work(p, p["decal_technique"], p["light_technique"])
        if work > mw:
            return f"skipped: brute-force work {work:.3g} pixel x items > max_work {mw:.3g}"
    return None
