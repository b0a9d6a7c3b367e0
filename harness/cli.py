"""The `decalbench` command line: doctor, scenes, render, compare."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from harness import gpu, provenance
from harness.constants import PAPER_RESOLUTION
from harness.scene import SceneError
from harness.scene_args import add_scene_args, scene_spec
from harness.schema import Checked


def cmd_doctor(a) -> int:
    import techniques
    devices = gpu.list_devices()
    print(f"Vulkan devices: {len(devices)}")
    for d in devices:
        print(f"  - {d.name} ({d.device_type}; {d.driver_name} {d.driver_info}; Vulkan {d.api_version})")
    with gpu.Context(device=a.device) as ctx:
        info = ctx.info
        print(f"\nSelected: {info.name}\n  driver: {info.driver_name} {info.driver_info}\n  Vulkan: {info.api_version}")
        for ext in ("VK_KHR_acceleration_structure", "VK_KHR_ray_query", "VK_KHR_ray_tracing_pipeline",
                    "VK_KHR_deferred_host_operations"):
            print(f"  {ext:36s} {'yes' if ext in info.extensions else 'no'}")
        for feat, ok in info.features.items():
            print(f"  feature {feat:28s} {'yes' if ok else 'no'}")
        print(f"  timestamps: period {info.timestamp_period_ns} ns, {info.timestamp_valid_bits} valid bits")
        print(f"  {gpu.shaders.compiler_status()}")
        for k in ("max_primitive_count", "max_instance_count", "max_storage_buffer_range"):
            if k in info.limits:
                print(f"  {k}: {info.limits[k]}")
        print("\nTechniques:")
        for cls in techniques.all_techniques():
            reason = cls.supports({}, info)
            status = "runs here" if reason is None else str(reason)
            print(f"  {cls.kind:6s} {cls.name:22s} {status}; modes {', '.join(cls.modes)}; "
                  f"shading paths {', '.join(cls.shading_paths)}")
        if a.calibrate:
            from harness.calibrate import calibrate, format_calibration
            from harness.config import parse_resolution
            print("\n" + format_calibration(calibrate(ctx, *parse_resolution(a.calibrate))))
    return 0


def _check_image_suffix(path, flag: str) -> None:
    """The image writers (Pillow for -o, matplotlib for the maps) know the file's extension."""
    from PIL import Image
    suffix = Path(path).suffix.lower()
    known = {e for e, fmt in Image.registered_extensions().items() if fmt in Image.SAVE}
    if flag != "-o":
        import matplotlib
        matplotlib.use("Agg")
        from matplotlib.backend_bases import FigureCanvasBase
        known = {"." + e for e in FigureCanvasBase.get_supported_filetypes()}
    if suffix not in known:
        raise ValueError(f"{flag} {path}: unknown image file extension {suffix or '(none)'!r}; "
                         f"use e.g. .png ({', '.join(sorted(known)[:8])}, ...)")


def _check_not_empty(path, flag: str) -> None:
    """An output flag given an empty string (an unset shell variable): said as such, not as an
    unknown extension or a silently skipped output."""
    if path is not None and not str(path).strip():
        raise ValueError(f"{flag} {path!r}: the output path is empty; name a file to write, e.g. out/render.png")


def _check_tau(scene, tau) -> None:
    """Before the rendering: every light's cut-off radius sqrt(I / tau) fits float32."""
    from harness.scene.lights import check_tau
    check_tau(scene.lights, tau, "--tau")


def cmd_scenes(a) -> int:
    from harness.scene.catalog import catalog, format_catalog, scene_dirs
    from harness.scene.fetch import fetch_cli, not_here_line
    if a.fetch:
        return fetch_cli(a.fetch)
    print(format_catalog(catalog()))
    print(f"(found in {', '.join(str(d) for d in scene_dirs())}; a file path works too)")
    if line := not_here_line():
        print(line)
    return 0


def cmd_render(a) -> int:
    from harness.metrics import save_heatmap, save_png
    from harness.measure import render
    from harness.workload import build_scene
    from harness.files import check_output_path
    from harness.config import parse_params
    outputs = {}
    for flag, path in (("-o", a.output), ("--heatmap", a.heatmap), ("--error-map", a.error_map)):
        _check_not_empty(path, flag)
        if path:  # before the work: an unwritable output fails now, not after the rendering
            check_output_path(path, flag)
            _check_image_suffix(path, flag)
            key = Path(path).resolve()
            if key in outputs:
                raise ValueError(f"{flag} {path}: the same file as {outputs[key]}: one would overwrite the other")
            outputs[key] = f"{flag} {path}"
    with gpu.Context(device=a.device) as ctx:
        t0 = time.perf_counter()
        scene = build_scene(scene_spec(a), ctx)
        _check_tau(scene, a.tau)
        t_scene = time.perf_counter() - t0
        params = parse_params(a.param)
        known = {("decals", a.decal_technique), ("lights", a.light_technique)}
        unused = [f"{k}.{t}" for k, t in params if (k, t) not in known]
        if unused:
            raise ValueError(f"--param {', '.join(unused)}: not the technique of this render "
                             f"(decals {a.decal_technique}, lights {a.light_technique})")
        res = render(ctx, scene, frames=a.frames, decals=a.decal_technique, lights=a.light_technique,
                     blend=a.blend, falloff=a.falloff, tau=a.tau, shading=a.shading, depth_format=a.depth_format,
                     reflections=a.reflections, reflection_roughness=a.reflection_roughness,
                     reflection_bounces=a.reflection_bounces, motion=a.motion,
                     decal_params=params.get(("decals", a.decal_technique)),
                     light_params=params.get(("lights", a.light_technique)))
        out = Path(a.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        save_png(out, res.image)
        if a.heatmap:
            base = Path(a.heatmap)
            base.parent.mkdir(parents=True, exist_ok=True)
            ci = res.counter_image
            save_heatmap(base, ci[..., 0], "decal candidates tested per pixel")
            save_heatmap(base.with_name(base.stem + "-false-positives" + base.suffix), ci[..., 0] - ci[..., 1],
                         "decal false positives per pixel")
            print(f"heatmaps: {base} and {base.with_name(base.stem + '-false-positives' + base.suffix)}")
        print(f"{ctx.info.name} ({ctx.info.driver_info}); scene {scene.name} {scene.camera.width}x"
              f"{scene.camera.height}, {len(scene.decals)} decals, {len(scene.lights)} lights "
              f"(built in {t_scene * 1e3:.0f} ms; scale {scene.scale:.3g}; camera at "
              f"{np.array2string(scene.camera.position, precision=2)})")
        for line in provenance.machine_lines(provenance.machine_info(ctx)):
            print(line)
        for note in scene.notes:
            print(note)
        if scene.motion is not None:
            print(f"{scene.motion.describe()}; the image is frame {res.frame}")
        print(f"decals: {a.decal_technique} ({a.blend}); lights: {a.light_technique} ({a.falloff}, tau={a.tau:g}); "
              f"shading path {a.shading}{', reflections' if a.reflections else ''}")
        for line in res.left_out:
            print(f"left out: {line}")
        print(f"GPU time per pass, median of {len(res.samples)} frames timed with the counters off "
              "(counters from one more, untimed frame):")
        for k, v in res.times.items():
            print(f"  {k:28s} {v:10.3f} ms")
        for k, v in res.counters.items():
            print(f"  {k:28s} {v:>12d}")
        from harness.measure import visible_work, visible_work_warnings
        work = visible_work(scene, res.counters)
        for k, v in work.items():
            print(f"  {k:28s} {v:>12.3f}")
        for w in visible_work_warnings(scene, work):
            print(f"warning: {w}", file=sys.stderr)
        if a.error_map:
            _write_error_maps(ctx, scene, res, a)
        print(f"wrote {out}")
    return 0


def _write_error_maps(ctx, scene, res, a):
    """The error against brute force in the same mode: |difference| and FLIP maps as PNGs."""
    import numpy as np
    from harness.metrics import flip_error, image_error, save_heatmap, tonemap
    from harness.measure import one_frame
    ref = one_frame(ctx, scene, decals="brute-force", lights="brute-force", blend=a.blend,
                 falloff=a.falloff, tau=a.tau, shading="deferred", reflections=a.reflections,
                 reflection_roughness=a.reflection_roughness, reflection_bounces=a.reflection_bounces)
    err = image_error(res.image, ref.image)
    mean_flip, fmap = flip_error(res.image, ref.image)
    base = Path(a.error_map)
    base.parent.mkdir(parents=True, exist_ok=True)
    save_heatmap(base, np.abs(tonemap(res.image) - tonemap(ref.image)).max(-1), "|display value - reference|")
    flip_path = base.with_name(base.stem + "-flip" + base.suffix)
    save_heatmap(flip_path, fmap, "FLIP error")
    print(f"error against brute force ({a.blend}, {a.falloff}): rmse {err['rmse']:.3g}, max_abs "
          f"{err['max_abs']:.3g}, psnr {err['psnr']:.1f} dB, FLIP {mean_flip:.3g}; maps: {base}, {flip_path}")


def cmd_techniques(a) -> int:
    """Every registered technique with what it supports and its parameters."""
    import techniques
    for cls in techniques.all_techniques():
        print(f"{cls.kind}/{cls.name}: {cls.description or '(no description)'}")
        print(f"  modes {', '.join(cls.modes)}; shading paths {', '.join(cls.shading_paths)}; "
              f"needs {', '.join(cls.requires) or 'nothing special'}")
        for k, prm in cls.params.items():
            allowed = prm.allowed_text()
            print(f"  --param {cls.kind}.{cls.name}.{k}={prm.default!r}  {prm.help}"
                  + (f" ({allowed})" if allowed else ""))
    return 0


def cmd_compare(a) -> int:
    from harness import compare as cmp
    from harness.metrics import save_png
    from harness.workload import build_scene
    from harness.files import check_output_path
    from harness.config import parse_params
    _check_not_empty(a.json, "--json")
    _check_not_empty(a.csv, "--csv")
    paths = cmp.parse_shading(a.shading)
    outputs = {}
    for flag, path in (("--json", a.json), ("--csv", a.csv)):
        if path:  # before the work: an unwritable output fails now, not after the rendering
            check_output_path(path, flag)
            key = Path(path).resolve()
            if key in outputs:
                raise ValueError(f"{flag} {path}: the same file as {outputs[key]}: one would overwrite the other")
            outputs[key] = f"{flag} {path}"
    if a.images:
        check_output_path(a.images, "--images", folder=True)
    params = parse_params(a.param)
    for kind in {k for k, _ in params}:
        if not getattr(a, kind):
            raise ValueError(f"--param {kind}.*: the scene has no {kind} (--{kind} N)")

    def on_image(row, image):
        folder = Path(a.images)
        folder.mkdir(parents=True, exist_ok=True)
        save_png(folder / cmp.image_name(row), image)

    with gpu.Context(device=a.device) as ctx:
        scene = build_scene(scene_spec(a), ctx)
        _check_tau(scene, a.tau)
        cmp.other_techniques(a.other, scene)  # a wrong --other fails before the first render
        rows = cmp.compare(ctx, scene, frames=a.frames, tau=a.tau, falloff=a.falloff, shading=paths,
                           reflections=a.reflections, technique_params=params, other=a.other, motion=a.motion,
                           on_image=on_image if a.images else None)
        machine = provenance.machine_info(ctx)
        header = (f"{ctx.info.name} ({ctx.info.driver_info}), scene {scene.name} {scene.camera.width}x"
                  f"{scene.camera.height}, {len(scene.decals)} decals, {len(scene.lights)} lights\nother kind: "
                  + (f"{a.other} (decal rows with lights {a.other}, light rows with decals {a.other})"
                     if a.other != "none" else "none (decal rows render no lights, light rows no decals)"))
        header += "".join("\n" + line for line in provenance.machine_lines(machine))
        for line in scene.notes + ((scene.motion.describe(),) if scene.motion is not None else ()):
            header += "\n" + line
        warnings = cmp.sub_pixel_warnings(scene, rows)
    import textwrap
    for line in header.splitlines():
        print(textwrap.fill(line, cmp.WIDTH, subsequent_indent="    ", break_on_hyphens=False))
    print(cmp.format_table(rows))
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    if a.json:
        cmp.write_json(a.json, header, a.other, rows, machine=machine, warnings=warnings)
        print(f"wrote {a.json}")
    if a.csv:
        cmp.write_csv(a.csv, rows)
        print(f"wrote {a.csv}")
    if a.images:
        print(f"images: {a.images}/ (one PNG per row that rendered)")
    return 0


class _Version(argparse.Action):
    """--version, told when asked: the commit is read from git, which no other command should wait for."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        print("\n".join(provenance.version_lines()))
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The `decalbench` parser with every command's flags (each module adds its own command)."""
    from harness import config
    parser = argparse.ArgumentParser(prog="decalbench", description=__doc__)
    parser.add_argument("--version", action=_Version, help="the version, the commit and the folder the code runs from")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("doctor", help="the device, driver, extensions, and which techniques can run")
    config.add_arguments(p, ("device",))
    p.add_argument("--calibrate", nargs="?", const=PAPER_RESOLUTION, default=None, metavar="WxH",
                   action=Checked, knob=config.KNOB["resolution"],
                   help="also time compute ALU, fragment ALU, fill rate and the empty G-buffer at WxH "
                        f"(default {PAPER_RESOLUTION}, the paper's; use e.g. 320x180 on a CPU device)")
    p.set_defaults(fn=cmd_doctor)
    p = sub.add_parser("techniques", help="the registered techniques, their modes and parameters")
    p.set_defaults(fn=cmd_techniques)
    p = sub.add_parser("scenes", help="the scenes --scene takes by name: built-in ones and those found beside "
                                      "the repository, with triangles, scale, up axis and cameras",
                       description="The scenes --scene takes by name: the built-in ones, then those found in "
                                   "the folders $DECALBENCH_SCENES lists (separated by the path separator, "
                                   f"{os.pathsep!r} here), in ../shared/scenes beside the repository, and in the "
                                   "folder --fetch downloads into; the first folder holding a name wins it.")
    p.add_argument("--fetch", action="append", default=[], metavar="NAME|all",
                   help="download a shared scene (or all) from its public source into the user's cache, "
                        "hash checked, making it a --scene name (repeatable)")
    p.set_defaults(fn=cmd_scenes)
    p = sub.add_parser("render", help="render one scene with one technique; prints GPU time per pass")
    add_scene_args(p)
    config.add_arguments(p, ("decal_technique", "light_technique", "blend", "shading", "depth_format", "motion"))
    p.add_argument("--heatmap", default=None, help="write per-pixel candidate / false-positive heatmaps here")
    p.add_argument("--error-map", default=None,
                   help="also render the reference and write |difference| and FLIP error maps here")
    p.add_argument("-o", "--output", default="out/render.png",
                   help="the rendered image (default %(default)s; its suffix picks the format: .png, .jpg, ...)")
    p.set_defaults(fn=cmd_render)
    p = sub.add_parser("compare", help="every technique that runs here against the reference")
    add_scene_args(p)
    p.add_argument("--json", default=None, help="also write the full rows as JSON (strict: null for inf/NaN)")
    p.add_argument("--csv", default=None, help="also write the full rows as CSV")
    p.add_argument("--images", default=None, metavar="DIR", help="write each row's image into DIR as PNG")
    p.add_argument("--other", default="none", metavar="none|brute-force|TECH",
                   help="technique of the other kind in every row (default none: decal rows render no lights, "
                        "light rows no decals, so each row times only its own kind)")
    p.add_argument("--shading", default="deferred",
                   help="comma list of shading paths (deferred, forward, visibility-buffer) or 'all'")
    config.add_arguments(p, ("motion",))
    p.set_defaults(fn=cmd_compare)
    from harness import dynamic_report, gpu_fold, ikkala, paper, plots, refit_decay, regress, report, slurm, sweep
    from harness.sweep import merge, migrate
    sweep.add_cli(sub)
    merge.add_cli(sub)
    gpu_fold.add_cli(sub)
    migrate.add_cli(sub)
    slurm.add_cli(sub)
    plots.add_cli(sub)
    paper.add_cli(sub)
    ikkala.add_cli(sub)
    regress.add_cli(sub)
    refit_decay.add_cli(sub)
    dynamic_report.add_cli(sub)
    report.add_cli(sub)
    return parser


def main(argv=None) -> int:
    from harness import config, stops
    from harness.stops import exit_status, install_stop_handlers
    install_stop_handlers()
    parser = build_parser()
    try:
        a = parser.parse_args(argv)
    except config.ConfigError as exc:
        print(f"decalbench: error: {exc}", file=sys.stderr)
        return 2
    try:
        rc = a.fn(a)
        stops.check()  # a stop that Python dropped on the way still ends the command as a stop
        return rc
    except (SceneError, gpu.GpuError, ValueError) as exc:
        print(f"decalbench {a.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, an unreadable path: one line naming the file
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"decalbench {a.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # what was measured is on disk (sweeps resume from it)
        stops.handled()
        print(f"decalbench {a.command}: {'terminated' if exit_status(exc) != 130 else 'interrupted'}"
              + ("; rerun the same command to continue" if a.command in ("sweep", "paper", "ikkala") else ""), file=sys.stderr)
        return exit_status(exc)


if __name__ == "__main__":
    sys.exit(main())
