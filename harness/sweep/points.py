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


def why_not(p: dict, info, protocol: dict) -> str | None:
    """None when the point can run on this device, else the status to record."""
    import techniques
    for kind, key in (("decals", "decal_technique"), ("lights", "light_technique")):
        try:
            cls = techniques.get(kind, p[key])
        except ValueError as exc:
            return f"unsupported: {exc}"
        reason = cls.supports(p, info)
        if reason:
            return f"unsupported: {reason}"
    mw = protocol.get("max_work")
    if mw is not None:
        work = brute_force_work(p, p["decal_technique"], p["light_technique"])
        if work > mw:
            return f"skipped: brute-force work {work:.3g} pixel x items > max_work {mw:.3g}"
    return None
