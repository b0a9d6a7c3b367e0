"""Shared fixtures. Every GPU test runs under the Khronos validation layers; any validation
error fails the test that caused it."""
import os

import pytest

os.environ.setdefault("DECALBENCH_VALIDATION", "1")

from harness import gpu  # noqa: E402
from harness.scene import builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights  # noqa: E402,F401


@pytest.fixture(scope="session")
def ctx():
    with gpu.Context(validation=True) as c:
        yield c


@pytest.fixture(autouse=True)
def _no_validation_errors(request):
    yield
    if "ctx" in request.fixturenames:
        c = request.getfixturevalue("ctx")
        errors, c.validation_errors[:] = list(c.validation_errors), []
        assert not errors, "validation errors:\n" + "\n".join(errors[:5])


def render(ctx, scene, **cfg):
    """Render one frame; returns (linear image, counter totals, renderer-free)."""
    from harness.render.frame import FrameConfig, Renderer
    with Renderer(ctx, scene, FrameConfig(**cfg)) as r:
        r.render(1)
        return r.image(), r.counter_totals(), (r.counter_image() if r.cfg.counters else None)
