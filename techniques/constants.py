"""Constants every layer shares, defined once in harness.constants (below harness.scene, which
needs them too, and below the techniques); re-exported here for the techniques and the shaders'
defines."""
from harness.constants import (BLEND_MODES, D2_CLAMP, DEPTH_FORMATS, FALLOFFS, MOTION_PATHS,  # noqa: F401
                               PAPER_TAU, SHADING_PATHS, SKY)
