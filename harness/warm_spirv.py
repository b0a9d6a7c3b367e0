"""Compile every shader variant the registered techniques use into the SPIR-V cache, by
rendering a tiny scene with every decal × light technique, blend mode and falloff that runs
here. `scripts/pack_offline.sh` runs it to carry SPIR-V to machines without glslang.

`--defaults`: only the variants `decalbench render` and `compare` use at their defaults (every
technique and mode, one partner of the other kind), by running those two commands on a tiny
scene: what the wheel carries (`make spirv`), in a minute instead of several.
`--one-kind`: every technique, mode and falloff beside `none` of the other kind, as the experiment
specs run them (a tenth of the variants of every pair): what `scripts/pack_offline.sh` carries."""
from __future__ import annotations

import itertools
import sys
import tempfile

import techniques
from harness import gpu
from harness.measure import render
from harness.workload import SceneSpec, build_scene
from techniques.base import BLEND_MODES, FALLOFFS, TechniqueError


def defaults() -> int:
    from harness import cli
    tiny = ["--scene", "floor", "--decals", "8", "--lights", "8", "--resolution", "16x16", "--frames", "1"]
    with tempfile.TemporaryDirectory() as tmp:
        for argv in (["render", *tiny, "-o", f"{tmp}/x.png"], ["compare", *tiny]):
            rc = cli.main(argv)
            if rc:
                return rc
    return 0


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--defaults"]:
        return defaults()
    # --one-kind: each technique beside `none` of the other kind, as every experiment spec pairs
    # them (a tenth of the variants of every decal x light pair, and of the pack's size).
    one_kind = args == ["--one-kind"]
    scene = build_scene(SceneSpec(decals=4, lights=4, decal_size=2.0, width=16, height=16))
    done = failed = 0
    with gpu.Context() as ctx:
        dec = [techniques.get("decals", n) for n in techniques.names("decals")]
        lig = [techniques.get("lights", n) for n in techniques.names("lights")]
        for d, l, blend, falloff, counters in itertools.product(dec, lig, BLEND_MODES, FALLOFFS, (True, False)):
            if one_kind and "none" not in (d.name, l.name):
                continue
            cfg = {"blend": blend, "falloff": falloff}
            if d.supports(cfg, ctx.info) or l.supports(cfg, ctx.info):
                continue
            try:
                render(ctx, scene, frames=1, warmup=0, decals=d.name, lights=l.name, blend=blend,
                       falloff=falloff, counters=counters)
                done += 1
            except TechniqueError:
                continue  # a combination the renderer refuses by design (e.g. mixing AS flavours)
            except Exception as exc:  # report and go on: one broken variant must not stop the rest
                failed += 1
                print(f"warm-up {d.name}/{l.name}/{blend}/{falloff}: {exc}", file=sys.stderr)
    print(f"compiled the shaders of {done} configurations ({failed} failed)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
