"""Every render of harness/ and techniques/ goes through harness.measure: `renderer` is the one
place a Renderer is built (and released), and the rest of the code asks it, through `render`,
`one_frame`, `read_targets` or `timed`, or takes the Renderer from it."""
import ast
from pathlib import Path

import numpy as np
import pytest

from harness.measure import one_frame, read_targets, render, renderer
from harness.workload import SceneSpec, build_scene
from techniques.base import TechniqueError

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harness", "techniques")
THE_CONSTRUCTION_SITE = ("harness/measure.py", "renderer")


def renderer_constructions(source: str, filename: str) -> list[tuple[str, int]]:
    """(enclosing function, line) of every call of a name `Renderer`, plain or as an attribute
    (frame.Renderer), and of every name a `from ... import Renderer as X` binds it to."""
    tree = ast.parse(source, filename)
    names = {"Renderer"} | {a.asname for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                            for a in n.names if a.name == "Renderer" and a.asname}
    found = []

    def visit(node, where):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            where = node.name
        if isinstance(node, ast.Call):
            f = node.func
            if (isinstance(f, ast.Name) and f.id in names) or (isinstance(f, ast.Attribute) and f.attr == "Renderer"):
                found.append((where, node.lineno))
        for child in ast.iter_child_nodes(node):
            visit(child, where)
    visit(tree, "<module>")
    return found


def test_the_finder_sees_every_spelling():
    src = ("from harness.render.frame import Renderer as R\nimport harness.render.frame as frame\n"
           "def a():\n    with Renderer(1, 2) as r: pass\n"
           "def b():\n    return frame.Renderer(1, 2), R(3, 4)\n"
           "Renderer.render\n")
    assert renderer_constructions(src, "x.py") == [("a", 4), ("b", 6), ("b", 6)]
    assert renderer_constructions("def f(renderer): renderer.render(1)\n", "y.py") == []


def test_one_construction_site_outside_the_tests():
    sites = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            sites += [(rel, fn, line) for fn, line in renderer_constructions(path.read_text(), rel)]
    assert [(rel, fn) for rel, fn, _ in sites] == [THE_CONSTRUCTION_SITE], (
        "a Renderer is built only by harness.measure.renderer (use it, or render / one_frame / "
        "read_targets / timed); found:\n" + "\n".join(f"{rel}:{line} in {fn}" for rel, fn, line in sites))


@pytest.fixture(scope="module")
def scene():
    return build_scene(SceneSpec(decals=20, lights=10, width=48, height=32))


def test_the_renderer_is_released_on_error(ctx, scene):
    before = ctx.live_resources
    with pytest.raises(RuntimeError, match="inside the block"):
        with renderer(ctx, scene) as r:
            r.render(1)
            assert ctx.live_resources > before
            raise RuntimeError("inside the block")
    assert ctx.live_resources == before
    assert r.techniques == {}  # released, not just forgotten


def test_one_frame_is_the_renderers_first_frame(ctx, scene):
    res = one_frame(ctx, scene, decals="brute-force", lights="brute-force")
    with renderer(ctx, scene, decals="brute-force", lights="brute-force") as r:
        r.render(1)
        assert np.array_equal(res.image, r.image())
        assert res.counters == r.counter_totals() and res.counters["decal_overlaps"] > 0
        assert np.array_equal(res.counter_image, r.counter_image())
    assert res.frame == 1 and res.samples == [] and res.times == {}  # untimed: no time to print


def test_read_targets_reads_the_gbuffer_and_the_triangle_ids(ctx, scene):
    g = read_targets(ctx, scene, ("albedo", "position"), decals="none", lights="none", counters=False)
    assert set(g) == {"albedo", "position"} and g["position"].shape == (32, 48, 4)
    covered = g["position"][..., 3] > 0.5
    assert covered.any() and not covered.all()  # the floor and the sky
    ids = read_targets(ctx, scene, ("triangle_ids",), decals="none", lights="none", counters=False,
                       shading="visibility-buffer")["triangle_ids"].reshape(32, 48)
    assert np.array_equal(ids > 0, covered)  # a triangle exactly where the G-buffer has a surface
    with pytest.raises(TechniqueError, match="'triangle_ids'.*only with shading = visibility-buffer"):
        read_targets(ctx, scene, ("triangle_ids",), decals="none", lights="none")


def test_render_takes_each_pass_over_the_frames_that_ran_it(ctx):
    """A refit that rebuilds every other frame: build frames and refit frames time different
    passes, and each median is over its own frames."""
    moving = build_scene(SceneSpec(decals=50, lights=0, width=48, height=32, moving=1.0))
    res = render(ctx, moving, frames=4, warmup=0, decals="ray-query", lights="none",
                 decal_params={"update": "refit", "rebuild_every": 2})
    ran = [{k for k in s if k.startswith("frame/decals/")} for s in res.samples]
    assert {"frame/decals/build"} in ran and {"frame/decals/refit"} in ran
    for name in ("frame/decals/build", "frame/decals/refit"):
        assert res.times[name] == float(np.median([s[name] for s in res.samples if name in s]))
