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

from harness.config import KNOB, PROTOCOL
from harness.constants import SHADING_PATHS, SPREAD_MARK
from harness.metrics import BAD_FRACTION, BAD_STEP, MAX_ABS_TOL, agreement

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


def compare(ctx, scene, frames: int = PROTOCOL["frames"].default, warmup: int = PROTOCOL["warmup"].default, tau: float = KNOB["tau"].default, falloff: str = KNOB["falloff"].default,
            technique_params: dict | None = None, shading=("deferred",), reflections: bool = False,
            other: str = "none", on_image=None, motion: str = KNOB["motion"].default) -> list[dict]:
    """Every technique that can run here against the reference: one row per technique x mode x
    shading path (harness.measure: times, counters, error against brute force in the same mode,
    with the same technique of the other kind, and against the exact reference).
    technique_params: {(kind, technique): {param: value}}; other: see other_techniques;
    on_image(row, linear image): called for every row that rendered."""
    import techniques
    from harness.measure import Protocol, References, evaluate, render
    from harness.render.frame_config import FrameConfig, preflight
    from techniques.base import BLEND_MODES, SceneSize
    technique_params = technique_params or {}
    partner = other_techniques(other, scene)
    refs = References(ctx, size=16)
    common = dict(falloff=falloff, tau=tau, reflections=reflections, motion=motion)
    protocol = Protocol(warmup=warmup, frames=frames)
    pixels = scene.camera.width * scene.camera.height
    size = SceneSize.of(scene)
    rows = []

    def run_row(row, cls, **cfg):
        other_kind = "lights" if row["kind"] == "decals" else "decals"
        cfg = dict(common, shading=row["shading"], **cfg)
        cfg.setdefault(f"{other_kind.removesuffix('s')}_params", technique_params.get((other_kind, row["other"])))
        reason = preflight(FrameConfig(**cfg), ctx.info, size)[2]  # before anything is allocated
        if reason:
            return {**row, "status": f"unsupported: {reason}"}
        res = render(ctx, scene, protocol=protocol, **cfg)
        rec = evaluate(ctx, scene, cfg, refs, "scene", result=res, flip=True, focus=row["kind"])
        out = {**row, "status": "ok", **time_stats(res.samples, row["kind"]), **rec,
               "agreement": agreement(rec, pixels, row["mode"]), "frame_ms": [s["frame/total"] for s in res.samples]}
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
    return rank(rows)


def rank(rows: list[dict]) -> list[dict]:
    """Within each kind, the rows that ran by median frame/total, fastest first, then the others.
    Each gets its ratio to the kind's fastest with a bootstrap interval (the frames resampled as
    harness.resample draws them, each row on its own draws: rows are measured one after the
    other, not paired); `same_as_fastest` when that interval holds 1: the two cannot be told
    apart within this run's noise. The raw frame times (frame_ms) stay in the row."""
    from harness.resample import interval, resample
    out = []
    for kind in dict.fromkeys(r["kind"] for r in rows):
        ok = sorted((r for r in rows if r["kind"] == kind and r["status"] == "ok"), key=lambda r: r["total:median"])
        if ok:
            boots = [resample([[r["frame_ms"]]], "median", frames=True, seed=i)[1][0] for i, r in enumerate(ok)]
            fastest = ok[0]["total:median"]
            for r, boot in zip(ok, boots):
                with np.errstate(divide="ignore", invalid="ignore"):
                    value, lo, hi = interval(r["total:median"] / fastest if fastest > 0 else math.nan, boot / boots[0])
                r.update({"ratio_to_fastest": round(value, 4), "ratio_lo": round(lo, 4), "ratio_hi": round(hi, 4),
                          "same_as_fastest": bool(lo <= 1.0) if math.isfinite(lo) else r is ok[0]})
        out += ok + [r for r in rows if r["kind"] == kind and r["status"] != "ok"]
    return out


def sub_pixel_warnings(scene, rows: list[dict]) -> list[str]:
    """The sub-pixel work warnings of `render`, once per table: every row of a kind sees the same
    items, so the first row that counted them speaks for the kind."""
    from harness.measure import visible_work_warnings
    out = []
    for key in ("decal_work_per_item", "light_work_per_item"):
        row = next((r for r in rows if r.get("status") == "ok" and key in r), None)
        if row is not None:
            out += visible_work_warnings(scene, {key: row[key]})
    return out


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


def _time(r: dict, group: str, spread: bool = False) -> str:
    """A time cell: the median, `(p5–p95)` where asked, † where the frames disagree."""
    if f"{group}:median" not in r:
        return "-"
    med, p95 = r[f"{group}:median"], r[f"{group}:p95"]
    cell = _num(med) + (f" ({_num(r[group + ':p5'])}–{_num(p95)})" if spread else "")
    return cell + ("†" if med > 0 and p95 / med > SPREAD_MARK else "")


def _verdict(r: dict) -> str:
    """The agreement verdict as short as a table cell (the row's `agreement` has it whole)."""
    v = r.get("agreement", "not checked")
    if v.startswith("differs"):
        return "differs " + v[v.index("(") + 1:].split(" over")[0].replace(" ", "")
    return v.split(" (")[0]


def format_table(rows: list[dict], width: int = WIDTH) -> str:
    """The rows as a table a terminal shows, fastest first within a kind: no column that no row
    filled, each pass group's median (the total with p5–p95), † on noisy cells, the ratio to the
    kind's fastest (≈: the same within noise), the verdict against the reference, and the reasons
    of unsupported rows as numbered notes below it."""
    ok = [r for r in rows if r.get("status") == "ok"]
    groups = [g for g in GROUPS if any(f"{g}:median" in r for r in ok)]
    ident = ["kind", "technique", "mode"] + (["shading"] if len({r["shading"] for r in rows}) > 1 else []) + ["other"]
    head = ident + [g if g != "own" else "own passes" for g in groups] + ["×fastest", "cand/ovl", "max_abs", "rmse",
                                                                          "verdict"]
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
        cells += [_time(r, g, spread=g == "total") for g in groups]
        ratio = r.get("ratio_to_fastest")
        cells.append("-" if ratio is None or not math.isfinite(ratio)
                     else f"{ratio:.2f}" + (" ≈" if r.get("same_as_fastest") else "  "))
        short = "decal" if r["kind"] == "decals" else "light"
        cand, ovl = r.get(f"{short}_candidates"), r.get(f"{short}_overlaps")
        cells.append(_num(cand / ovl) if cand is not None and ovl else "-")
        cells += [_err(r.get("max_abs")), _err(r.get("rmse")), _verdict(r)]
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
    notes = [f"GPU ms, median of {'/'.join(map(str, frames)) or '?'} frames timed with the counters off (the "
             "total with p5–p95): geometry = frame/gbuffer "
             "(depth_prepass, vbuffer on the other paths), own passes = the row technique's frame/KIND/* summed "
             "per frame, shading = frame/shading, "
             + ("rest = every other GPU pass, " if "rest" in groups else "") + "total = frame/total. "
             f"†: p95 more than {SPREAD_MARK:.2f}x the median (frames that disagree).",
             "×fastest: median frame/total over the fastest of its kind; ≈: the same as the fastest within noise "
             "(the 95 % bootstrap interval of the ratio, frames resampled, holds 1).",
             "other: the technique of the other kind in the row (--other). cand/ovl: candidates tested per true "
             "overlap. max_abs, rmse: display values against brute force in the same mode with the same other.",
             f"verdict: agrees = max_abs <= {MAX_ABS_TOL * 255:.0f}/255 and at most {BAD_FRACTION:.1%} of the pixels "
             f"off by more than {BAD_STEP * 255:.0f}/255 (the rule of the suite's tests); differs N px = N pixels "
             "over it; approximate = agrees with brute force in its own mode, a mode that is not the exact picture.",
             "The full rows (every pass, counter, error, the raw frame times) go to --json / --csv."]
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


def write_json(path, header: str, other: str, rows: list[dict], machine: dict | None = None,
               warnings: list[str] = ()) -> None:
    from harness.files import atomic_write
    doc = {"schema_version": SCHEMA_VERSION, "header": header, "other": other, "machine": machine or {},
           "commit": (machine or {}).get("commit"), "dirty": (machine or {}).get("dirty"), "warnings": list(warnings),
           "notes": {"times": "GPU milliseconds; PASS:median, PASS:p5, PASS:p95 per pass and per group "
                              "(geometry, own, shading, rest, total)",
                     "null": "a non-finite number: psnr null means the images are identical (infinite PSNR)",
                     "agreement": "agrees / differs (N px over the tolerance) / approximate (mode) / not checked: "
                                  "against brute force by harness.metrics' rule",
                     "ratio_to_fastest": "median frame/total over the fastest of the kind; ratio_lo, ratio_hi: its "
                                         "95 % bootstrap interval; same_as_fastest: the interval holds 1",
                     "frame_ms": "frame/total of every timed frame (counters off)"},
           "rows": finite(rows)}
    Path(path).parent.mkdir(parents=True, exist_ok=True)  # checked writable before the work
    atomic_write(Path(path), json.dumps(doc, indent=1, allow_nan=False) + "\n")


def write_csv(path, rows: list[dict]) -> None:
    import pandas as pd

    from harness.files import atomic_write
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    flat = [{k: (" ".join(map(repr, v)) if isinstance(v, list) else v) for k, v in r.items()} for r in rows]
    atomic_write(Path(path), pd.DataFrame(flat).to_csv(index=False))


def image_name(row: dict) -> str:
    """The file of a row's image: every identifying field, so no two rows share one."""
    return f"{row['kind']}-{row['technique']}-{row['mode']}-{row['shading']}-other-{row['other']}.png"
