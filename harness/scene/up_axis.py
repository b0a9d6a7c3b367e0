"""The up axis of a loaded mesh: which file axis points up, and the rotation that makes it the
scene's +y (world space is +y up, see the package docstring).

glTF is +y up by its specification. OBJ has no convention (many exporters write +z up), so with
``up = "auto"`` an OBJ's up axis is detected from its geometry: levels are mostly floors,
ceilings and walls, and floors and ceilings face the up axis. The axis (x, y or z) whose
near-perpendicular faces (|n . axis| > 0.9) carry the largest share of the surface area is up
when it is clearly ahead: at least HORIZONTAL_MIN of the whole area and HORIZONTAL_LEAD times the
runner-up's. Otherwise, or when the mesh is flat along that axis (a lone floor and a lone wall
look alike), the file is kept as written, +y (the usual OBJ convention), and the note says so. The sign is
always positive: a closed level has as much floor facing up as ceiling facing down, so its
geometry cannot tell up from down; ask for "-y" etc. to turn a file upside down.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .decals import Decals
from .geometry import Geometry
from .lights import Lights
from .validation import SceneError

UP_CHOICES = ("auto", "x", "y", "z", "-x", "-y", "-z")

# A face is horizontal for an axis when its normal is within ~26 degrees of it.
HORIZONTAL_COS = 0.9
# The detected axis must carry this many times the horizontal area of the runner-up: real levels
# lead by about 2x (zdm2 1.9, steelribs 2.7), while a model whose flat parts are few can lead by
# 1.4x with its up axis second (a creature standing on +y, its flank facing +x).
HORIZONTAL_LEAD = 1.5
# ...and at least this share of the whole surface: where most of the area is curved, the few
# flat faces say little about which way is up (levels have 40 % or more).
HORIZONTAL_MIN = 0.25
# A mesh thinner than this fraction of its diagonal along an axis is flat along it.
FLAT = 1e-6

# Proper rotations (det +1, so triangle winding is kept) taking each file axis to +y. The one
# for +z is Blender's own z-up to glTF conversion: (x, y, z) -> (x, z, -y).
ROTATIONS = {
    "x": np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], np.float64),
    "y": np.eye(3),
    "z": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], np.float64),
    "-x": np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], np.float64),
    "-y": np.diag([1.0, -1.0, -1.0]),
    "-z": np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], np.float64),
}


class UpError(SceneError):
    """An up axis that cannot be used: an unknown value, or asked of a scene with none to choose
    (a built-in scene). `reason` is the message without the value, for callers that name the
    flag or key that gave it."""

    def __init__(self, up, reason: str):
        super().__init__(f"up = {up!r}: {reason}")
        self.reason = reason


def check_up(up) -> str:
    if up not in UP_CHOICES:
        raise UpError(up, f"must be one of {', '.join(UP_CHOICES)}")
    return up


def horizontal_shares(geom: Geometry) -> np.ndarray:
    """(3,) fractions of the surface area whose faces are near-perpendicular to x, y and z."""
    area = geom.triangle_areas()
    total = area.sum()
    if not total > 0:
        return np.zeros(3)
    facing = np.abs(geom.face_normals()) > HORIZONTAL_COS  # (T,3)
    return (area[:, None] * facing).sum(axis=0) / total


def _shares_text(shares: np.ndarray) -> str:
    order = np.argsort(-shares, kind="stable")
    return ", ".join(f"{round(100 * shares[k])} %" + (" of the surface area faces" if i == 0 else "")
                     + f" ±{'xyz'[k]}" for i, k in enumerate(order))


KEPT = "kept as written, +y as OBJ files usually are"


def detect_up(geom: Geometry) -> tuple[str, str]:
    """(axis, why) for a mesh of no declared convention: "x", "y" or "z" (see the module
    docstring) and the reason, for the scene's notes."""
    shares = horizontal_shares(geom)
    best, second = np.argsort(-shares, kind="stable")[:2]
    axis = "xyz"[best]
    others = " or ".join(f"--up {a}" for a in "xz")
    if not (shares[best] >= HORIZONTAL_MIN and shares[best] >= HORIZONTAL_LEAD * shares[second]):
        return "y", f"not detected: no axis clearly ahead, {_shares_text(shares)}; {KEPT}; {others} to turn it"
    lo, hi = geom.bounds()
    if hi[best] - lo[best] <= FLAT * max(float(np.linalg.norm(hi - lo)), 1e-30):
        return "y", (f"not detected: the mesh is flat along {axis}, so a floor and a wall look alike; "
                     f"{KEPT}; --up {axis} to turn it")
    if axis == "y":
        return "y", f"detected: {_shares_text(shares)}"
    return axis, f"detected: {_shares_text(shares)}; --up y keeps the file as written"


def choose_up(up: str, convention: tuple[str, str] | None, geom: Geometry) -> tuple[np.ndarray, str]:
    """The rotation taking the mesh's up axis to +y, and the note saying which axis and why.
    `convention`: the file format's own (axis, why), e.g. glTF's ("y", "glTF's convention");
    None for a format without one (OBJ), whose axis is detected."""
    if up != "auto":
        axis, why = up, "as asked"
    elif convention is not None:
        axis, why = convention
    else:
        axis, why = detect_up(geom)
    sign = "" if axis.startswith("-") else "+"
    turned = "" if axis == "y" else ", turned to +y"
    return ROTATIONS[axis], f"up: {sign}{axis}{turned} ({why})"


def turned_geometry(geom: Geometry, R: np.ndarray) -> Geometry:
    """`geom` rotated by the proper rotation R (positions and normals; the winding stays)."""
    return Geometry(geom.positions @ R.T, (geom.normals.astype(np.float64) @ R.T).astype(np.float32),
                    geom.indices, geom.material)


def turned_decals(decals: Decals, R: np.ndarray) -> Decals:
    return dataclasses.replace(decals, center=decals.center @ R.T,
                               rotation=(R @ decals.rotation.astype(np.float64)).astype(np.float32))


def turned_lights(lights: Lights, R: np.ndarray) -> Lights:
    return dataclasses.replace(lights, position=lights.position @ R.T)
