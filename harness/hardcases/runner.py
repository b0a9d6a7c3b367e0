"""The hard-case runner: renders every variant of a case (harness.hardcases.cases) with every
registered technique that can run and measures it against brute force (same blend mode /
falloff), against brute force `ordered`, and against the float64 CPU evaluation
(harness.reference64); formats the rows as the markdown table of docs/hard_cases.md; the command
line (python -m harness.hardcases).
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from harness.hardcases.cases import CASE_BY_KEY, CASES, H, W, Case, Variant
from harness.metrics import BAD_FRACTION, MAX_ABS_TOL, agrees, image_error  # noqa: F401 (re-exported)
from harness.reference64 import flip_available, flip_error, read_gbuffer, shade64
from harness.scene import Decals, Lights, with_decals, with_lights



# -- runner -------------------------------------------------------------------------------------------
def techniques_for(kind: str, info, mode: str, extra: dict) -> list[tuple[str, dict | None, str | None]]:
    """(name, params, reason-not-run) for every registered technique of `kind` and its extra params."""
    import techniques
    out = []
    for name in techniques.names(kind):
        if name == "none":  # the undecorated baseline (vs_plain), not a technique to compare
            continue
        try:
            cls = techniques.get(kind, name)
            reason = cls.supports({cls.mode_key: mode}, info)
        except Exception as e:  # a module landing while we run: say so, do not hide it
            reason = f"cannot load: {type(e).__name__}: {e}"
        for params in [None] + list(extra.get(name, [])):
            out.append((name, params, reason))
    return out


def _label(name, params):
    if not params:
        return name
    return name + "[" + ",".join(f"{k}={v}" for k, v in params.items()) + "]"


def _render(ctx, scene, kind, name, mode, params):
    import techniques
    from harness.measure import one_frame
    cfg = dict(decals="none", lights="none", counters=True)
    cfg[kind] = name
    cfg[techniques.get(kind, name).mode_key] = mode
    cfg["decal_params" if kind == "decals" else "light_params"] = params
    res = one_frame(ctx, scene, **cfg)
    return res.image, res.counter_image, res.counters


def _stats_note(kind, totals) -> dict:
    keys = ("dropped", "overflow_clusters", "kbuffer_overflow_pixels", "kbuffer_dropped")
    return {k[len(kind) + 1:]: v for k, v in totals.items()
            if k.startswith(kind + "_") and k[len(kind) + 1:] in keys}


def run_case(ctx, case: Case, keep_images: bool = False, flip: bool = True) -> list[dict]:
    """Render every variant of `case` with every technique that can run; one row a render.
    flip: also the mean FLIP error against brute force (when flip-evaluator is installed)."""
    rows = []
    for var in case.build():
        base = {"case": case.key, "variant": var.label, "kind": var.kind}
        if var.expect_error is not None:
            import techniques
            from harness.measure import one_frame
            for name in techniques.names(var.kind):
                before = ctx.live_resources
                row = dict(base, technique=name, mode="-")
                try:
                    one_frame(ctx, var.scene, **{"decals": "none", "lights": "none", var.kind: name})
                    row.update(status="NOT rejected", wrong=True, note="rendered a scene that must be rejected")
                except var.expect_error as e:
                    row.update(status="rejected", error=str(e), wrong=False,
                               leaked=ctx.live_resources - before, note=f"{type(e).__name__}: {e}")
                except Exception as e:
                    row.update(status="error", error=str(e), wrong=True, note=f"{type(e).__name__}: {e}")
                rows.append(row)
            continue
        try:
            rows += _run_variant(ctx, var, base, keep_images, flip)
        except Exception as e:  # the reference itself failed: one row says so
            rows.append(dict(base, technique="(all)", mode="-", status="error", wrong=True,
                             note=f"{type(e).__name__}: {' '.join(str(e).split())[:160]}"))
            print(f"[hardcases] {case.key} / {var.label}: {rows[-1]['note']}", file=sys.stderr)
    return rows


def _run_variant(ctx, var: Variant, base: dict, keep_images: bool, flip: bool) -> list[dict]:
    rows = []
    gb = read_gbuffer(ctx, var.scene)
    npix = var.scene.camera.width * var.scene.camera.height
    bf_ordered = None
    plain = None
    for mode in var.modes:
        ref, ref_cnt, ref_tot = _render(ctx, var.scene, var.kind, "brute-force", mode, None)
        if var.kind == "decals" and mode == "ordered":
            bf_ordered = ref
        f64, f64_cnt = shade64(var.scene, gb, **({"blend": mode} if var.kind == "decals" else {"falloff": mode}))
        origin = None
        if var.reference_scene is not None:
            origin = _render(ctx, var.reference_scene, var.kind, "brute-force", mode, None)[0]
        if plain is None:
            empty = with_decals(var.scene, Decals.empty()) if var.kind == "decals" else \
                with_lights(var.scene, Lights.empty())
            plain = _render(ctx, empty, var.kind, "none", mode if var.kind == "decals" else "windowed", None)[0]
        cidx = 1 if var.kind == "decals" else 3
        for name, params, reason in techniques_for(var.kind, ctx.info, mode, var.extra_params):
            row = dict(base, technique=_label(name, params), mode=mode)
            if reason:
                row.update(status="skipped", note=reason, wrong=False)
                rows.append(row)
                continue
            try:
                img, cnt, tot = (ref, ref_cnt, ref_tot) if (name == "brute-force" and not params) else \
                    _render(ctx, var.scene, var.kind, name, mode, params)
            except Exception as e:
                row.update(status="error", note=f"{type(e).__name__}: {e}", wrong=True)
                print(f"[hardcases] {base['case']} / {var.label} / {row['technique']} {mode}: {row['note']}",
                      file=sys.stderr)
                rows.append(row)
                continue
            e = image_error(img, ref)
            row.update(status="ok", rmse=e["rmse"], max_abs=e["max_abs"], psnr=e["psnr"],
                       bad_pixels=e["bad_pixels"], nan_inf=bool(not np.all(np.isfinite(img))),
                       f64_max_abs=image_error(img, f64)["max_abs"],
                       f64_bad_pixels=image_error(img, f64)["bad_pixels"],
                       overlaps=int(cnt[..., cidx].sum()), candidates=int(cnt[..., cidx - 1].sum()),
                       overlap_mismatch=int((cnt[..., cidx] != ref_cnt[..., cidx]).sum()),
                       f64_overlap_mismatch=int((cnt[..., cidx] != f64_cnt[..., 0 if var.kind == "decals" else 1]).sum()),
                       vs_plain_max_abs=image_error(img, plain)["max_abs"],
                       stats=_stats_note(var.kind, tot))
            if var.kind == "decals" and bf_ordered is not None:
                row["vs_ordered_max_abs"] = image_error(img, bf_ordered)["max_abs"]
            if origin is not None:
                row["vs_origin_max_abs"] = image_error(img, origin)["max_abs"]
            if flip and flip_available():
                row["flip"] = 0.0 if e["max_abs"] == 0 else flip_error(img, ref)[0]
            if keep_images:
                row["image"], row["counters"] = img, cnt
            problems = []
            if row["nan_inf"]:
                problems.append("NaN/inf in the output")
            if not agrees(e, npix):
                problems.append(f"image differs from brute force (max_abs {e['max_abs']:.3g}, "
                                f"{e['bad_pixels']} px > 1/255)")
            if row["overlap_mismatch"]:
                problems.append(f"{row['overlap_mismatch']} px with other "
                                f"{'true-overlap' if var.kind == 'decals' else 'lights-applied'} counts")
            if origin is not None and row["vs_origin_max_abs"] > MAX_ABS_TOL:
                problems.append(f"differs from the scene at the origin ({row['vs_origin_max_abs']:.3g})")
            reported = {k: v for k, v in row["stats"].items() if v}
            row["wrong"] = bool(problems) and not (reported and not row["nan_inf"])
            row["note"] = "; ".join(problems) + (f" (reported: {reported})" if problems and reported else "")
            rows.append(row)
    return rows


# -- output ---------------------------------------------------------------------------------------------
def _f(x, spec=".2e"):
    if x is None:
        return ""
    if isinstance(x, float):
        if math.isinf(x):
            return "inf"
        return format(x, spec)
    return str(x)


def format_rows(rows: list[dict]) -> str:
    out = []
    by_case: dict[str, list[dict]] = {}
    for r in rows:
        by_case.setdefault(r["case"], []).append(r)
    for key, rs in by_case.items():
        c = CASE_BY_KEY.get(key)
        out.append(f"\n## {c.title if c else key}\n\nExpected: {c.expectation if c else ''}.\n")
        if all(r["status"] in ("rejected", "NOT rejected", "error") and r["mode"] == "-" for r in rs):
            out.append("| variant | technique | result |\n|---|---|---|")
            for r in rs:
                out.append(f"| {r['variant']} | {r['technique']} | {r['status']}: {r.get('error', r.get('note', ''))} |")
            continue
        hdr = ("| variant | technique | mode | RMSE | max_abs | PSNR | >1/255 px | vs f64 max | vs ordered | "
               "vs origin | FLIP | NaN/inf | overlaps | candidates | notes |")
        out.append(hdr + "\n" + "|---" * 15 + "|")
        for r in rs:
            if r["status"] != "ok":
                out.append(f"| {r['variant']} | {r['technique']} | {r['mode']} | " + " | " * 11 +
                           f"{r['status']}: {r.get('note', '')} |")
                continue
            note = r.get("note", "")
            if r.get("wrong"):
                note = "**WRONG**: " + note
            st = {k: v for k, v in r["stats"].items() if v}
            if st and not note:
                note = f"stats {st}"
            out.append("| " + " | ".join([
                r["variant"], r["technique"], r["mode"], _f(r["rmse"]), _f(r["max_abs"]), _f(r["psnr"], ".1f"),
                str(r["bad_pixels"]), _f(r["f64_max_abs"]), _f(r.get("vs_ordered_max_abs")),
                _f(r.get("vs_origin_max_abs")), _f(r.get("flip")), "yes" if r["nan_inf"] else "no",
                str(r["overlaps"]), str(r["candidates"]), note]) + " |")
    return "\n".join(out) + "\n"


NOTES = """## Notes (what the numbers say)

- **light-volumes, intensity 1e6 (case 9)**: the cut-off radius sqrt(I/tau) = 7155 is far beyond
  the far plane (200) and the camera is inside the proxy. It used to light nothing (the drawn back
  faces were clipped at the far plane); proxies (and deferred-decal boxes) now draw with depth
  clamp, and the case equals brute force.
- **single decal material (case 8, last variant)**: a one-layer texture array used to get a 2D view
  while the shaders sample a sampler2DArray (VUID-vkCmdDispatch-viewType-07752, caught by the
  validation layers); texture arrays now always get an array view.
- **Overflow, reported (case 6, case 7)**: clustered with capacity < the overlaps of a cluster
  (default 64, and 16) drops entries and says so (`dropped`, `overflow_clusters`); ray-query
  `ordered` keeps only the k topmost hits (k = 8 default, 32) and says so
  (`kbuffer_overflow_pixels`). Their images differ from brute force by up to ~0.27; these rows are
  not counted as wrong because the technique reports the loss. clustered[capacity=256] and
  ray-query layered-wboit equal brute force.
- **layered-wboit vs float64 with weights 1e-6..1e6 in ONE layer (case 7)**: brute force and every
  technique agree exactly, but all differ from float64 by up to 0.25. The weighted average is
  ill-conditioned there: at the worst pixel the w = 1 decal has alpha ~7e-4 (a texel edge of the
  stripes texture) and outweighs a w = 1e-3 decal with alpha 0.15; lavapipe's 8-bit fixed-point
  bilinear weights move that tiny alpha, which flips the average between two materials. With the
  weights spread over four layers the error is 3e-3. Not a technique bug; a property of the mode.
- **deferred-decals** differs from brute force by <= 1.3e-3 everywhere (fp16 attachment blending,
  one rounding per "over" step), far inside the tolerance; every other technique is bit-exact or
  within 2e-7 of brute force (outside the rows above).
- **vs ordered** of layered-wboit rows is the approximation error of the blend mode (up to ~0.25
  with 256 overlapping decals), not a bug.
- Far from the origin (case 1) every technique gives the same image at offsets 1e3..1e5 as at the
  origin (max_abs 0): positions are camera-relative on the host in float64.
"""


def write_table(rows: list[dict], path, header: str = "") -> None:
    from pathlib import Path
    wrong = [r for r in rows if r.get("wrong")]
    text = ("# Hard cases: measured errors per case and technique\n\n"
            "Generated by `python -m harness.hardcases --out docs/hard_cases.md` (do not edit by hand).\n\n"
            + header +
            f"Resolution {W}x{H}. Errors are on tone-mapped display values (harness.metrics): RMSE, max_abs, "
            "PSNR (dB, peak 1) and pixels off by more than 1/255, against **brute force with the same blend "
            "mode / falloff**; `vs f64` against the float64 CPU evaluation (harness.reference64) of the same "
            "mode; `vs ordered` against brute force `ordered` (for layered-wboit this is the approximation "
            "error of the mode, not a bug); `vs origin` (case 1) against brute force of the same scene at "
            "the origin; FLIP = mean NVIDIA FLIP (flip-evaluator, LDR) against brute force. A row is "
            f"**WRONG** when its image differs from brute force (max_abs > {MAX_ABS_TOL:.4f} or more than "
            f"{BAD_FRACTION:.1%} of pixels off by > 1/255), its true-overlap / lights-applied counters differ "
            "per pixel, or NaN/inf reaches the output, and the technique does not report an overflow.\n\n"
            "## Techniques that are wrong\n\n"
            + ("\n".join(f"- {r['case']} / {r['variant']} / {r['technique']} {r['mode']}: {r['note']}" for r in wrong)
               if wrong else "None: every technique matches brute force in every case (or reports its overflow).")
            + "\n\n" + NOTES + format_rows(rows))
    from harness.files import atomic_write
    atomic_write(Path(path), text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m harness.hardcases",
                                 description="Render the hard cases with every technique that can run and "
                                             "measure each against brute force and the float64 reference.")
    ap.add_argument("--out", help="write the markdown table here (default: stdout)")
    ap.add_argument("--case", action="append", choices=list(CASE_BY_KEY), help="only these cases")
    ap.add_argument("--no-validation", action="store_true",
                    help="without the Khronos validation layers (on by default: a validation error is a finding)")
    a = ap.parse_args(argv)
    from harness import gpu
    if a.out:  # before minutes of rendering: an output that cannot be written fails now
        from harness.files import check_output_path
        try:
            check_output_path(a.out, "--out")
        except ValueError as exc:
            print(f"hardcases: error: {exc}", file=sys.stderr)
            return 2
    rows = []
    t0 = time.perf_counter()
    with gpu.Context(validation=not a.no_validation) as ctx:
        for c in CASES:
            if a.case and c.key not in a.case:
                continue
            t = time.perf_counter()
            rows += run_case(ctx, c)
            print(f"[hardcases] {c.key}: {time.perf_counter() - t:.1f} s", file=sys.stderr)
        dev = f"Device: {ctx.info.name}. " if hasattr(ctx.info, "name") else ""
    header = dev + f"Run time {time.perf_counter() - t0:.0f} s.\n\n"
    if a.out:
        from harness.files import FileError
        try:
            write_table(rows, a.out, header)
        except FileError as exc:  # a full disk after minutes of work: one line, not a traceback
            print(f"hardcases: error: {exc}", file=sys.stderr)
            return 2
    else:
        print(format_rows(rows))
    return 1 if any(r.get("wrong") for r in rows) else 0

