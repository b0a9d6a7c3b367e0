"""The automatic viewpoint of a mesh with no authored camera: a level is seen from inside, an
object from outside.

A level (a building, closed rooms) is a place to stand in: its open space is enclosed by surfaces
that face it. An object (a box, a statue, a single quad) is seen from outside: inside its bounds
there is either nothing around (a quad, an open shell) or the back of its own surface (inside a
closed solid). The two are told apart on a voxel grid over the bounding box, with numpy only:
  - occupancy: every triangle is sampled on a barycentric lattice finer than a cell, and each
    cell holds the area-weighted sum of the normals that fall into it (oriented like the
    shading normals, as placement orients them);
  - for every empty cell and each of the six axis directions, the first occupied cell along
    it: none (open), its surface facing the other way (`back`: the cell is inside a solid), or
    else a surface that encloses it (it faces the cell, or is side-on or two-sided);
  - open space: empty cells with no back hit and an enclosing surface in at least
    ENCLOSED_DIRECTIONS of the six (one may be open: a courtyard under the sky). The scene is a
    level when open space is at least LEVEL_FRACTION of the empty cells outside solids (a level's
    rooms seen from between them show the backs of their walls: that space is not counted).
A level is viewed from the open-space cell farthest from any surface and from the bounds (the
middle of its largest open space), in the horizontal direction whose small render covers most
over the widest range of depths. An object is framed whole with a margin, looking at the centre
of its bounds from a raised diagonal (the one of four whose render covers the most).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

GRID = 64                 # cells along the bounding box's longest axis
ENCLOSED_DIRECTIONS = 5
LEVEL_FRACTION = 0.15
BACK_FACING = 0.5         # a hit cell whose mean normal points along the ray by more is a back face
MARGIN = 1.15             # the object's bounding sphere fills 1 / MARGIN of the narrower half view
ELEVATION_DEG = 30.0
RESOLUTION = (64, 36)     # the small renders that pick a direction
MAX_LATTICE = 256         # lattice subdivisions of a triangle at most (a huge quad: 33k points)


@dataclass
class Openness:
    """What the voxel grid says about a scene's bounds."""
    kind: str                  # "level" | "object"
    open_fraction: float       # open space / the empty cells not inside a solid
    enclosed_at_centre: int    # directions with an enclosing surface from the bounds' centre cell (-1: none empty)
    back_at_centre: int        # directions whose first surface faces away (inside a solid)
    stand: np.ndarray | None   # a level's largest open space (its middle), world
    clearance: float           # its distance to the nearest surface or bound, world units

    def reason(self) -> str:
        share = f"{100 * self.open_fraction:.0f} % of the empty space outside its solids is enclosed"
        if self.kind == "level":
            return f"a level ({share} by surfaces facing it in {ENCLOSED_DIRECTIONS} or more of 6 directions)"
        if self.enclosed_at_centre < 0:
            why = "a flat mesh: its bounds hold no empty space to stand in"
        elif self.back_at_centre >= 3:
            why = f"the camera inside would see the back of its surface in {self.back_at_centre} of 6 directions"
        else:
            why = f"the camera inside sees no enclosing surface in {6 - self.enclosed_at_centre} of 6 directions"
        return f"an object ({why}; {share})"


def _oriented_face_normals(g, a, b, c):
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    fn = cr / np.maximum(2 * area, 1e-30)[:, None]
    vn = g.normals[g.indices.astype(np.intp)].astype(np.float64).sum(axis=1)
    fn = np.where((np.einsum("ij,ij->i", fn, vn) < 0)[:, None], -fn, fn)
    return fn, area


def voxelize(geometry, grid: int = GRID):
    """(occupied (X,Y,Z) bool, normal sums (X,Y,Z,3), origin, cell size): the bounds padded by a
    cell on every side, so that every ray out of the bounds leaves through empty cells."""
    a, b, c = (v.astype(np.float64) for v in geometry.triangle_vertices())
    lo = geometry.positions.min(0).astype(np.float64)
    hi = geometry.positions.max(0).astype(np.float64)
    cell = max(float((hi - lo).max()) / grid, 1e-9)
    origin = lo - cell
    shape = tuple(int(s) for s in np.ceil((hi - lo) / cell).astype(int) + 3)
    fn, area = _oriented_face_normals(geometry, a, b, c)
    longest = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                      np.linalg.norm(a - c, axis=1)], axis=0)
    # lattice points at most half a cell apart, so no cell a triangle crosses is skipped
    k = np.minimum(np.ceil(2 * longest / cell), MAX_LATTICE).astype(int)
    k = np.maximum(1, 2 ** np.ceil(np.log2(np.maximum(k, 1))).astype(int))  # a few lattice sizes
    occ = np.zeros(int(np.prod(shape)), bool)
    nsum = np.zeros((occ.size, 3))
    for kk in np.unique(k):
        t = np.flatnonzero(k == kk)
        i, j = np.meshgrid(np.arange(kk + 1), np.arange(kk + 1), indexing="ij")
        keep = (i + j) <= kk
        u, v = (i[keep] / kk)[None, :, None], (j[keep] / kk)[None, :, None]
        for s in range(0, len(t), max(1, 2_000_000 // u.shape[1])):  # bounded memory per batch
            tt = t[s:s + max(1, 2_000_000 // u.shape[1])]
            p = a[tt, None] + u * (b[tt, None] - a[tt, None]) + v * (c[tt, None] - a[tt, None])
            ijk = np.clip(((p - origin) / cell).astype(int), 0, np.array(shape) - 1)
            flat = np.ravel_multi_index(ijk.reshape(-1, 3).T, shape)
            occ[flat] = True
            w = np.repeat(area[tt] / u.shape[1], u.shape[1])
            nt = np.repeat(fn[tt], u.shape[1], axis=0)
            for d in range(3):
                nsum[:, d] += np.bincount(flat, weights=w * nt[:, d], minlength=occ.size)
    return occ.reshape(shape), nsum.reshape(shape + (3,)), origin, cell


def _first_hits(occ, nsum):
    """Per cell and direction (+x, -x, +y, -y, +z, -z): 0 no surface, 1 an enclosing surface,
    2 a back face (the first occupied cell's mean normal points along the ray)."""
    norm = np.linalg.norm(nsum, axis=-1)
    out = np.zeros((6,) + occ.shape, np.int8)
    for axis in range(3):
        n = occ.shape[axis]
        pos = np.arange(n).reshape([-1 if d == axis else 1 for d in range(3)])
        facing = np.where(norm > 0, nsum[..., axis] / np.maximum(norm, 1e-30), 0.0)
        for sign in (1, -1):
            big = n if sign > 0 else -1
            idx = np.where(occ, np.broadcast_to(pos, occ.shape), big)
            if sign > 0:  # the nearest occupied index at or beyond each cell, along +axis
                hit = np.flip(np.minimum.accumulate(np.flip(idx, axis), axis=axis), axis)
            else:
                hit = np.maximum.accumulate(idx, axis=axis)
            found = (hit != big)
            f = np.take_along_axis(facing, np.clip(hit, 0, n - 1), axis=axis)
            back = found & (sign * f > BACK_FACING)
            out[2 * axis + (sign < 0)] = np.where(back, 2, found.astype(np.int8))
    return out


def _clearance(blocked):
    """Steps (6-neighbour, at most half the grid) from each cell to the nearest blocked cell."""
    dist = np.where(blocked, 0, -1).astype(np.int32)
    front = blocked.copy()
    for step in range(1, max(blocked.shape) // 2 + 1):
        grown = front.copy()
        for axis in range(3):
            for shift in (1, -1):
                grown |= np.roll(front, shift, axis=axis)
        new = grown & (dist < 0)
        if not new.any():
            break
        dist[new] = step
        front = grown
    dist[dist < 0] = max(blocked.shape)
    return dist


def openness(geometry, grid: int = GRID) -> Openness:
    occ, nsum, origin, cell = voxelize(geometry, grid)
    hits = _first_hits(occ, nsum)
    empty = ~occ
    inner = np.zeros_like(occ)
    inner[1:-1, 1:-1, 1:-1] = True  # the padding is outside the bounds
    enclosed = (hits == 1).sum(0)
    backs = (hits == 2).any(0)
    space = empty & inner & ~backs & (enclosed >= ENCLOSED_DIRECTIONS)
    outside = empty & inner & ~backs  # empty and not inside a solid: where a camera could stand
    frac = float(space.sum() / max(1, outside.sum()))
    # the empty cell nearest the bounds' centre: where "the camera inside" of the reason stands
    free = np.argwhere(empty & inner)
    mid = (np.array(occ.shape) - 1) / 2
    c = tuple(free[np.argmin(np.abs(free - mid).sum(1))]) if len(free) else tuple(int(m) for m in mid)
    kind = "level" if frac >= LEVEL_FRACTION and space.any() else "object"
    stand, clear = None, 0.0
    if kind == "level":
        dist = _clearance(occ | ~inner)
        score = np.where(space, dist, -1)
        best = int(score.max())
        # among the cells of the largest clearance, the one nearest the bounds' centre
        cand = np.argwhere(score == best)
        pick = cand[np.argmin(np.linalg.norm(cand - np.array(c), axis=1))]
        stand, clear = origin + (pick + 0.5) * cell, best * cell
    return Openness(kind, frac, int((hits[:, c[0], c[1], c[2]] == 1).sum()) if len(free) else -1,
                    int((hits[:, c[0], c[1], c[2]] == 2).sum()), stand, clear)


def _render_small(ctx, scene, cam):
    from harness.placement import View
    w, h = RESOLUTION
    return View.render(ctx, replace(scene, camera=cam.with_resolution(w, h)))


def _depth_score(view) -> float:
    d = view.distances
    return view.covered_fraction * (float(np.subtract(*np.percentile(d, [90, 10]))) if d.size else 0.0)


def level_camera(ctx, scene, stand, diag):
    cam0, best, best_score = scene.camera, None, -1.0
    for k in range(8):
        a = 2 * math.pi * k / 8
        cam = replace(cam0, position=stand, target=stand + np.array([math.cos(a), -0.15, math.sin(a)]) * diag * 0.1,
                      near=min(cam0.near, 1e-3 * diag), far=max(cam0.far, 2 * diag))
        s = _depth_score(_render_small(ctx, scene, cam))
        if s > best_score:
            best, best_score = cam, s
    return best


def _framed(cam, centre, direction, corners, far_dist, r):
    """The camera on the ray from `centre` along `direction` nearest it that still holds every
    corner of the bounds inside 1 / MARGIN of the image: the bounding sphere alone leaves a long
    flat object small in the middle of the frame."""
    def at(t):
        return replace(cam, position=centre + t * direction, near=max(1e-4 * r, 0.5 * (t - r)) if t > r else 1e-4 * r,
                       far=2 * (t + r))

    def fits(t):
        v = at(t).to_view(corners)
        if np.any(v[:, 2] <= 0):
            return False
        ty = math.tan(math.radians(cam.fov_y_deg) / 2)
        return bool(np.all(np.abs(v[:, 0]) <= v[:, 2] * ty * cam.aspect / MARGIN) and
                    np.all(np.abs(v[:, 1]) <= v[:, 2] * ty / MARGIN))
    lo, hi = 0.0, far_dist
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return at(hi)


def object_camera(ctx, scene):
    cam0, g = scene.camera, scene.geometry
    lo, hi = g.positions.min(0).astype(np.float64), g.positions.max(0).astype(np.float64)
    centre, r = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    half_y = math.radians(cam0.fov_y_deg) / 2
    half = min(half_y, math.atan(math.tan(half_y) * cam0.aspect))
    dist = MARGIN * r / math.sin(half)  # the bounding sphere fits: the farthest framing needed
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    el = math.radians(ELEVATION_DEG)
    best, best_cover = None, -1.0
    for k in range(4):
        az = math.radians(45 + 90 * k)
        d = np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])
        cam = _framed(replace(cam0, target=centre), centre, d, corners, dist, r)
        cover = _render_small(ctx, scene, cam).covered_fraction
        if cover > best_cover + 1e-9:
            best, best_cover = cam, cover
    return best


def choose_viewpoint(ctx, scene):
    """(camera at the scene camera's resolution, the line `render` prints about it)."""
    o = openness(scene.geometry)
    g = scene.geometry
    diag = max(float(np.linalg.norm(g.positions.max(0) - g.positions.min(0))), 1e-6)
    if o.kind == "level":
        cam = level_camera(ctx, scene, o.stand, diag)
        where = f"from inside its largest open space ({o.clearance:.3g} from the nearest surface)"
    else:
        cam = object_camera(ctx, scene)
        where = "from outside, framed whole"
    pos = ", ".join(f"{v:.3g}" for v in cam.position)
    tgt = ", ".join(f"{v:.3g}" for v in cam.target)
    line = f"viewpoint: {o.reason()}: {where} at ({pos}) looking at ({tgt})"
    return cam.with_resolution(scene.camera.width, scene.camera.height), line
