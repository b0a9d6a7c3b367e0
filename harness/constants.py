"""Constants every layer shares (harness.scene, the techniques, the harness; the shaders get
them as defines or uniforms). Defined once, here at the bottom so every layer can import them."""

BLEND_MODES = ("ordered", "layered-wboit")
FALLOFFS = ("paper", "windowed", "physical")
# The falloffs with a cut-off radius: physical reaches every point, so a structure that bounds
# each light (a cluster, a cell, a bin, a box) cannot serve it.
BOUNDED_FALLOFFS = ("paper", "windowed")
SHADING_PATHS = ("deferred", "forward", "visibility-buffer")
DEPTH_FORMATS = ("d32", "d24s8", "d16")
# What the shading pass of the deferred and visibility-buffer paths runs in (auto: compute, or a
# ray-generation shader where a technique or the reflections need one).
SHADING_STAGES = ("auto", "compute", "raygen")
MAX_REFLECTION_BOUNCES = 8
# Where a moving scene's items move: the host (numpy, uploaded) or a compute pass (frame/motion).
MOTION_PATHS = ("host", "gpu")
# The light cut-off threshold: a light's radius is r = sqrt(I / tau). The poster's value.
PAPER_TAU = 5 / 256
# (width, height) of a frame when none is asked for: the resolution knob's default (harness.config),
# which the scene loaders take too.
DEFAULT_SIZE = (320, 180)
# The poster's frame size (its experiments in harness/specs say it too): the calibration's default.
PAPER_RESOLUTION = "1920x1017"
# Warm-up until this many consecutive frames agree (harness/timing.py, the warmup_tol key).
WARMUP_WINDOW = 4
# d^2 is clamped to (1 cm)^2 in scene units: a light on a surface stays finite.
D2_CLAMP = 1e-4
# shade_main.glsl sky_color() at sky brightness 1.
SKY = (0.55, 0.65, 0.8)
# A time whose p95 is this far above its median is marked noisy (†): its frames disagree (other
# load, a clock change), so its median moves more from run to run than its neighbours'.
SPREAD_MARK = 1.10
