"""`decalbench compare`: every technique that runs here against the brute-force reference, one row
per technique x mode x shading path, each naming the technique that ran for the other kind.

The other kind is `none` by default: a light row renders no decals and a decal row no lights,
so a row's shading time is its own technique's work and not the reference's of the other kind.
`--other brute-force` (or any technique registered for that kind) puts it back in every row.

The terminal table is what fits in 160 columns: the pass groups that ran, median and p5-p95 of
each, candidates per true overlap and the error. The full row (every pass, every counter, every
error metric) goes to `--json` (strict JSON, `null` for a non-finite number) and `--csv`.
"""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np

from harness.config import KNOB
from harness.constants import SHADING_PATHS

# Version of the --json document; bumped when a key changes meaning or goes away.
SCHEMA_VERSION = 1
# The geometry pass is named by the shading path; one group for all.
GEOMETRY_PASSES = ("frame/gbuffer", "frame/depth_prepass", "frame/vbuffer")
GROUPS = ("geometry", "own", "shading", "rest", "total")
WIDTH = 160


def parse_shading(text: str) -> tuple[str, ...]:
    """--shading: a comma list of shading paths or `all`; ValueError naming the valid ones, so a
    typo is an error and not a table of "unsupported" rows."""
    if text == "all":
        return SHADING_PATHS
    paths = tuple(p.strip() for p in text.split(","))
    bad = [p for p in paths if p not in SHADING_PATHS]
    if bad or not paths:
        raise ValueError(f"--shading {text!r}: unknown shading path {', '.join(map(repr, bad)) or '(empty)'}; "
                         f"valid: {', '.join(SHADING_PATHS)} (comma-separated) or all")
    return tuple(dict.fromkeys(paths))


def other_techniques(other: str, scene) -> dict[str, str]:
    """{kind of the rows: technique of the other kind they run with}. `other` is `none`,
    `brute-force` or a registered technique; a kind the scene has no items of gets `none`.
    ValueError when a needed kind has no technique of that name."""
    import techniques
    has = {"decals": len(scene.decals) > 0, "lights": len(scene.lights) > 0}
    out = {}
    for rows_kind, other_kind in (("decals", "lights"), ("lights", "decals")):
        if not has[other_kind] or other == "none":
            out[rows_kind] = "none"
            continue
        if other not in techniques.names(other_kind):
            raise ValueError(f"--other {other}: not a {other_kind} technique, and the {rows_kind} rows run with "
                             f"the scene's {other_kind}; registered {other_kind}: "
                             f"{', '.join(techniques.names(other_kind))}")
        out[rows_kind] = other
    return out


def time_stats(samples: list[dict], kind: str) -> dict:
    """Median, p5 and p95 (ms) of every GPU pass and of the pass groups: geometry (the path's
    geometry pass), own (the row technique's passes, frame/KIND/*), shading, rest (every other
    GPU pass: the other kind's, uploads) and total. Groups are summed per frame before the
    statistics, so a group's p95 is a frame's and not a sum of p95s."""
    keys = [k for k in samples[0] if k.startswith("frame/")] if samples else []
    out: dict = {"frames": len(samples)}

    def put(name, values):
        v = np.asarray(values, dtype=np.float64)
        for stat, x in (("median", np.median(v)), ("p5", np.percentile(v, 5)), ("p95", np.percentile(v, 95))):
            out[f"{name}:{stat}"] = round(float(x), 4)

    for k in keys:
        put(k, [s[k] for s in samples])
    members = {"geometry": [k for k in keys if k in GEOMETRY_PASSES],
               "own": [k for k in keys if k.startswith(f"frame/{kind}/")],
               "shading": [k for k in keys if k == "frame/shading"],
               "total": [k for k in keys if k == "frame/total"]}
    taken = {k for ks in members.values() for k in ks}
    members["rest"] = [k for k in keys if k not in taken]
    for group, ks in members.items():
        if ks:
            put(group, [sum(s[k] for k in ks) for s in samples])
            out[f"{group}:passes"] = " ".join(k.removeprefix("frame/") for k in ks)
    return out


def compare(ctx, scene, frames: int = 3, tau: float = KNOB["tau"].default, falloff: str = KNOB["falloff"].default,
            technique_params: dict | None = None, shading=("deferred",), reflections: bool = False,
            other: str = "none", on_image=None, motion: str = KNOB["motion"].default) -> list[dict]:
    """Every technique that can run here against the reference: one row per technique x mode x
    shading path (harness.measure: times, counters, error against brute force in the same mode,
    with the same technique of the other kind, and against the exact reference).
    technique_params: {(kind, technique): {param: value}}; other: see other_techniques;
    on_image(row, linear image): called for every row that rendered."""
    import techniques
    from harness import gpu
    from harness.measure import Protocol, References, evaluate, render
    from techniques.base import BLEND_MODES, TechniqueError
    technique_params = technique_params or {}
    partner = other_techniques(other, scene)
    refs = References(ctx, size=16)
    common = dict(falloff=falloff, tau=tau, reflections=reflections, motion=motion)
    protocol = Protocol(warmup=1, frames=frames)
    rows = []

    def run_row(row, cls, **cfg):
        other_kind = "lights" if row["kind"] == "decals" else "decals"
        other_cls = techniques.get(other_kind, row["other"])
        cfg = dict(common, shading=row["shading"], **cfg)
        for c in (cls, other_cls):
            reason = c.supports(cfg, ctx.info)
            if reason:
                return {**row, "status": f"unsupported: {reason}"}
        cfg.setdefault(f"{other_kind.removesuffix('s')}_params", technique_params.get((other_kind, row["other"])))
        try:
            res = render(ctx, scene, protocol=protocol, **cfg)
            rec = evaluate(ctx, scene, cfg, refs, "scene", result=res, flip=True, focus=row["kind"])
        except (gpu.UnsupportedError, TechniqueError) as exc:
            return {**row, "status": f"unsupported: {exc}"}
        out = {**row, "status": "ok", **time_stats(res.samples, row["kind"]), **rec}
        if on_image is not None:
            on_image(out, res.image)
        return out

    has_decals, has_lights = len(scene.decals) > 0, len(scene.lights) > 0
    if has_decals or not has_lights:
        for cls in techniques.all_techniques():
            if cls.kind != "decals" or cls.name == "none":
                continue
            for mode in (m for m in BLEND_MODES if m in cls.modes):
                for path in shading:
                    row = {"kind": "decals", "technique": cls.name, "mode": mode, "shading": path,
                           "other": partner["decals"], "decals": cls.name, "lights": partner["decals"]}
                    rows.append(run_row(row, cls, decals=cls.name, lights=row["lights"], blend=mode,
                                        decal_params=technique_params.get(("decals", cls.name))))
    if has_lights:
        for cls in techniques.all_techniques():
            if cls.kind != "lights" or cls.name == "none":
                continue
            for path in shading:
                row = {"kind": "lights", "technique": cls.name, "mode": falloff, "shading": path,
                       "other": partner["lights"], "decals": partner["lights"], "lights": cls.name}
                rows.append(run_row(row, cls, decals=row["decals"], lights=cls.name,
                                    light_params=technique_params.get(("lights", cls.name))))
    return rows


# -- output ----------------------------------------------------------------------------------------
def _num(v: float) -> str:
    """Three significant digits, never an exponent for a time."""
    if v >= 100:
        return f"{v:.0f}"
    return f"{v:.3g}" if v >= 0.001 else ("0" if v == 0 else f"{v:.1g}")


def _err(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return "0" if v == 0 else f"{v:.2g}"


def format_table(rows: list[dict], width: int = WIDTH) -> str:
    """The rows as a table a terminal shows: no column that no row filled, times as
    `median p5-p95`, and the reasons of unsupported rows as numbered notes below it."""
    ok = [r for r in rows if r.get("status") == "ok"]
    groups = [g for g in GROUPS if any(f"{g}:median" in r for r in ok)]
    ident = ["kind", "technique", "mode"] + (["shading"] if len({r["shading"] for r in rows}) > 1 else []) + ["other"]
    head = ident + [g if g != "own" else "own passes" for g in groups] + ["cand/ovl", "max_abs", "rmse"]
    reasons: list[str] = []
    body = []
    for r in rows:
        cells = [str(r[c]) for c in ident]
        if r.get("status") != "ok":
            reason = r.get("status", "")
            if reason not in reasons:
                reasons.append(reason)
            body.append(cells + [f"unsupported [{reasons.index(reason) + 1}]"])
            continue
        for g in groups:
            cells.append(f"{_num(r[g + ':median'])} {_num(r[g + ':p5'])}-{_num(r[g + ':p95'])}"
                         if f"{g}:median" in r else "-")
        short = "decal" if r["kind"] == "decals" else "light"
        cand, ovl = r.get(f"{short}_candidates"), r.get(f"{short}_overlaps")
        cells.append(_num(cand / ovl) if cand is not None and ovl else "-")
        cells += [_err(r.get("max_abs")), _err(r.get("rmse"))]
        body.append(cells)
    widths = [max(len(h), *(len(b[i]) for b in body if i < len(b) and len(b) == len(head))) if body else len(h)
              for i, h in enumerate(head)]
    left = len(ident)

    def line(cells):
        out = []
        for i, c in enumerate(cells):
            if len(cells) < len(head) and i == len(cells) - 1:
                out.append(c)  # an unsupported row's note spans the measurement columns
            else:
                out.append(c.ljust(widths[i]) if i < left else c.rjust(widths[i]))
        # two spaces after a name, one between right-aligned numbers (their padding separates them)
        return "".join(c + ("  " if i < left else " ") for i, c in enumerate(out)).rstrip()

    lines = [line(head)] + [line(b) for b in body]
    frames = sorted({r["frames"] for r in ok if "frames" in r})
    own = {}
    for r in ok:
        if r.get("own:passes"):
            own.setdefault(r["technique"], set()).update(p.split("/", 1)[1] for p in r["own:passes"].split())
    notes = [f"GPU ms, median p5-p95 of {'/'.join(map(str, frames)) or '?'} frames: geometry = frame/gbuffer "
             "(depth_prepass, vbuffer on the other paths), own passes = the row technique's frame/KIND/* summed "
             "per frame, shading = frame/shading, "
             + ("rest = every other GPU pass, " if "rest" in groups else "") + "total = frame/total.",
             "other: the technique of the other kind in the row (--other). cand/ovl: candidates tested per true "
             "overlap. max_abs, rmse: display values against brute force in the same mode with the same other.",
             "The full rows (every pass, counter and error) go to --json / --csv."]
    if own:
        notes.append("own passes (under frame/decals/ or frame/lights/): "
                     + "; ".join(f"{k} {'+'.join(sorted(v))}" for k, v in own.items()) + ".")
    rest = sorted({p for r in ok for p in r.get("rest:passes", "").split()})
    if rest:
        notes.append("rest passes: " + ", ".join(rest) + ".")
    notes += [f"[{i + 1}] {r}" for i, r in enumerate(reasons)]
    for n in notes:
        lines += textwrap.wrap(n, width, subsequent_indent="    ", break_on_hyphens=False)
    return "\n".join(lines)


def finite(obj):
    """`obj` with every non-finite float replaced by None (JSON's null) and numpy scalars made
    Python's: json.dumps would write Infinity and NaN, which no strict JSON parser reads."""
    if isinstance(obj, dict):
        return {str(k): finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path, header: str, other: str, rows: list[dict]) -> None:
    from harness.files import atomic_write
    doc = {"schema_version": SCHEMA_VERSION, "header": header, "other": other,
           "notes": {"times": "GPU milliseconds; PASS:median, PASS:p5, PASS:p95 per pass and per group "
                              "(geometry, own, shading, rest, total)",
                     "null": "a non-finite number: psnr null means the images are identical (infinite PSNR)"},
           "rows": finite(rows)}
    Path(path).parent.mkdir(parents=True, exist_ok=True)  # checked writable before the work
    atomic_write(Path(path), json.dumps(doc, indent=1, allow_nan=False) + "\n")


def write_csv(path, rows: list[dict]) -> None:
    import pandas as pd

    from harness.files import atomic_write
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write(Path(path), pd.DataFrame(rows).to_csv(index=False))


def image_name(row: dict) -> str:
    """The file of a row's image: every identifying field, so no two rows share one."""
    return f"{row['kind']}-{row['technique']}-{row['mode']}-{row['shading']}-other-{row['other']}.png"
