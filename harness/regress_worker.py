"""One side of the A/B regression gate: measures the gate's matrix with the code of the tree
it is imported from. `decalbench regress` starts one worker in the baseline commit's tree and
one in the candidate's (`python -m harness.regress_worker`, PYTHONPATH = that tree) and drives
both over stdin/stdout, one JSON object a line, so the two trees never share a process and
their rounds can be interleaved:

  {"cmd": "setup", "matrix": {...}, "params": [[kind, technique, {key: value}], ...]}
      -> {"points": {key: {"point", "counters", "errors"}}, "notes": [...], "device": {...},
          "setup_s": s}   counters and image errors from one untimed render per point; every
                          point's renderer is built and kept for the timing requests
  {"cmd": "time", "key": KEY, "warmup": n, "frames": n}
      -> {"frame_ms": [...], "pass_ms": {pass: [...]}}    GPU timestamps, counters off
  {"cmd": "quit"}
Errors come back as {"error": "..."}; validation errors as {"validation": [...]}.

The matrix is the dict harness.regress_matrix derives from the gate's spec files
(harness/specs/regress-full.toml, regress-quick.toml); its keys are documented there. The
candidate sends it to the baseline's worker too, an older commit's, so it stays this dict.

This protocol is the contract between trees: a baseline commit measures itself with its own
worker, so changing the worker changes what both sides of later comparisons measure.
"""
from __future__ import annotations

import json
import os
import sys
import time
from contextlib import ExitStack
from dataclasses import astuple


def _point(**kw) -> dict:
    from harness.sweep import AXES, point_id
    p = {k: knob.default for k, knob in AXES.items()}
    p.update({k: v for k, v in kw.items() if k in AXES})
    p["decal_params"] = dict(kw.get("decal_params") or {})
    p["light_params"] = dict(kw.get("light_params") or {})
    p["point_id"] = point_id(p)
    return p


def point_key(p: dict) -> str:
    """The stable name of a point (independent of injected technique parameters)."""
    if p["decals"]:
        rot = f" rot{p['rotation_deg']:g}" if p["rotation_deg"] else ""
        return f"decals/{p['decal_technique']}/{p['blend']} {p['decals']}@{p['decal_size']:g}{rot}" + \
            p.get("key_suffix", "")
    if p["lights"]:
        return f"lights/{p['light_technique']}/{p['falloff']} {p['lights']}"
    return "frame/empty"


def spec_points(m: dict, info, params: dict) -> tuple[list[dict], list[str]]:
    """A user's spec (`regress --spec`): its points as the sweep made them, each named by its
    key; the candidate's injected parameters on the points of that technique."""
    from harness.sweep import why_not
    pts, notes = [], []
    for p in m["points"]:
        p = dict(p)
        for kind, tkey, pkey in (("decals", "decal_technique", "decal_params"), ("lights", "light_technique",
                                                                                  "light_params")):
            if (kind, p[tkey]) in params:
                p[pkey] = {**(p.get(pkey) or {}), **params[(kind, p[tkey])]}
        reason = why_not(p, info, {"max_work": m.get("max_work")})
        if reason:
            notes.append(f"{p['key']}: {reason}")
        else:
            pts.append(p)
    return pts, notes


def matrix_points(m: dict, info, params: dict | None = None) -> tuple[list[dict], list[str]]:
    """(points that run here, notes on registered techniques that cannot): the gate's matrix, or
    the points of a user's spec when `m` carries them."""
    import techniques
    from harness.sweep import why_not
    params = params or {}
    if "points" in m:
        return spec_points(m, info, params)
    res = m["resolution"]
    pts = [_point(resolution=res, decal_technique="none", light_technique="none")]
    notes = []
    for kind in ("decals", "lights"):
        names = m[f"{kind[:-1]}_techniques"]
        names = [n for n in techniques.names(kind) if n != "none"] if names is None else names
        for name in names:
            cls = techniques.get(kind, name)
            reason = cls.supports({cls.mode_key: m[cls.mode_key]}, info)
            if reason:  # names the technique and why
                notes.append(reason)
                continue
            if kind == "decals":
                is_as = "acceleration_structure" in cls.requires
                for rot in (m["as_rotations"] if is_as else m["rotations"]):
                    for n in m["decal_counts"]:
                        pts.append(_point(resolution=res, decals=n, decal_size=m["decal_size"],
                                          rotation_deg=rot or None, decal_technique=name, light_technique="none",
                                          blend=m["blend"], decal_params=params.get(("decals", name))))
            else:
                for n in m["light_counts"]:
                    pts.append(_point(resolution=res, lights=n, decal_technique="none", light_technique=name,
                                      falloff=m["falloff"], light_params=params.get(("lights", name))))
    mv = m.get("moving")
    for name in (mv or {}).get("techniques", ()):
        if techniques.get("decals", name).supports({"blend": m["blend"]}, info):
            continue  # its note is made above
        for update in mv["updates"]:
            p = _point(resolution=res, decals=mv["decals"], decal_size=m["decal_size"], decal_technique=name,
                       light_technique="none", blend=m["blend"], moving=mv["moving"],
                       spawn_per_frame=mv["spawn_per_frame"],
                       decal_params={**(params.get(("decals", name)) or {}), "update": update})
            p["key_suffix"] = f" moving{mv['moving']:g}+{mv['spawn_per_frame']}/frame {update}"
            pts.append(p)
    runnable = []
    for p in pts:
        reason = why_not(p, info, {"max_work": None})
        if reason:
            notes.append(f"{point_key(p)}: {reason}")
        else:
            runnable.append(p)
    return runnable, notes


ERROR_KEYS = ("rmse", "max_abs", "rmse_vs_exact")


class Worker:
    def __init__(self):
        self.ctx = None
        self.renderers: dict = {}
        self._held = ExitStack()  # the renderers, released on close

    def setup(self, matrix: dict, params: list, device: str | None = None) -> dict:
        from harness import gpu
        from harness.measure import References, evaluate, renderer
        from harness.workload import build_scene
        from harness.sweep import _frame_config, scene_spec
        t0 = time.perf_counter()
        self.ctx = ctx = gpu.Context(device=device)
        info = ctx.info
        injected = {(k, t): d for k, t, d in params}
        points, notes = matrix_points(matrix, info, injected)
        scenes: dict = {}
        refs = References(ctx, size=16)
        out = {}
        for p in points:
            key = p.get("key") or point_key(p)
            skey = astuple(scene_spec(p))
            if skey not in scenes:
                scenes[skey] = build_scene(scene_spec(p), ctx)
            metrics = evaluate(ctx, scenes[skey], _frame_config(p, counters=True), refs, skey)
            counters = {k: int(v) for k, v in metrics.items() if isinstance(v, int) and not isinstance(v, bool)}
            errors = {k: float(metrics[k]) for k in ERROR_KEYS if k in metrics}
            out[key] = {"point": {k: v for k, v in p.items() if k != "point_id"}, "counters": counters,
                        "errors": errors}
            self.renderers[key] = self._held.enter_context(
                renderer(ctx, scenes[skey], **_frame_config(p, counters=False)))
        device_rec = {"name": info.name, "driver_name": info.driver_name, "driver_info": info.driver_info,
                      "api_version": info.api_version, "device_type": info.device_type,
                      "lp_num_threads": os.environ.get("LP_NUM_THREADS")}
        return {"points": out, "notes": notes, "device": device_rec,
                "setup_s": round(time.perf_counter() - t0, 3)}

    def time(self, key: str, warmup: int, frames: int) -> dict:
        from harness.measure import Protocol, time_frames
        samples, _, _ = time_frames(self.renderers[key], Protocol(warmup=warmup, frames=frames))
        passes: dict = {}
        for f in samples:
            for k, v in f.items():
                passes.setdefault(k, []).append(v)
        return {"frame_ms": passes.pop("frame/total"), "pass_ms": passes}

    def close(self):
        self._held.close()
        self.renderers = {}
        if self.ctx is not None:
            self.ctx.release()
            self.ctx = None


def main() -> int:
    # Replies go to the real stdout; anything the code under test prints goes to stderr.
    reply_to = os.fdopen(os.dup(sys.stdout.fileno()), "w")
    sys.stdout = sys.stderr
    w = Worker()

    def reply(obj):
        reply_to.write(json.dumps(obj, default=float) + "\n")
        reply_to.flush()

    try:
        for line in sys.stdin:
            req = json.loads(line)
            cmd = req.get("cmd")
            if cmd == "quit":
                break
            try:
                if cmd == "setup":
                    res = w.setup(req["matrix"], req.get("params", []), req.get("device"))
                elif cmd == "time":
                    res = w.time(req["key"], int(req["warmup"]), int(req["frames"]))
                else:
                    res = {"error": f"unknown command {cmd!r}"}
                if w.ctx is not None and w.ctx.validation_errors:
                    res = {"validation": list(w.ctx.validation_errors[:5])}
                    w.ctx.validation_errors.clear()
            except Exception as exc:  # reported to the controller, which names the tree
                res = {"error": f"{type(exc).__name__}: {exc}"}
            reply(res)
    finally:
        w.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
