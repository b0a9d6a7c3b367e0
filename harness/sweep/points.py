"""What one sweep point needs: its scene, its frame configuration, whether it can run on a
device, and the commit it was measured at."""
from __future__ import annotations


from harness.provenance import git_commit  # noqa: F401  (re-exported: the sweep records it)


# -- what a point needs --------------------------------------------------------------------------
def scene_spec(p: dict):
    from harness.run import SceneSpec, parse_resolution
    w, h = parse_resolution(p["resolution"])
    return SceneSpec(scene=p["scene"], up=p.get("up", "auto"), decals=p["decals"], decal_size=p["decal_size"],
                     rotation_deg=p["rotation_deg"], layers=p["layers"], lights=p["lights"],
                     light_height=p["light_height"], light_intensity=p["light_intensity"],
                     width=w, height=h, seed=p["seed"], placement=p.get("placement", "auto"),
                     camera=p.get("camera", ""), moving=p.get("moving", 0.0),
                     spawn_per_frame=p.get("spawn_per_frame", 0), travel=p.get("travel", 1.0))


def brute_force_work(p: dict, decal_technique: str, light_technique: str) -> float:
    """Pixel x item evaluations of the brute-force parts of a configuration."""
    from harness.run import parse_resolution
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


def _frame_config(p: dict, counters: bool, **override) -> dict:
    cfg = dict(decals=p["decal_technique"], lights=p["light_technique"], blend=p["blend"], falloff=p["falloff"],
               tau=p["tau"], counters=counters, decal_params=p["decal_params"] or None,
               light_params=p["light_params"] or None)
    if p.get("depth_format", "d32") != "d32":  # only when set: FrameConfig before depth_format still works
        cfg["depth_format"] = p["depth_format"]
    if p.get("shading", "deferred") != "deferred":
        cfg["shading"] = p["shading"]
    if p.get("motion", "host") != "host":
        cfg["motion"] = p["motion"]
    cfg.update(override)
    return cfg
