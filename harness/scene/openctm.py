"""OpenCTM meshes to geometry-only GLB: how `scenes --fetch` makes sponza.glb from the only
complete public copy of its geometry (an OpenCTM MG2 file), exactly as the scene's README
records it: positions scaled to metres, the welded normals thrown away and recomputed with a
crease angle, vertices split where their corner normals differ, UVs dropped.

Decoding needs the OpenCTM library (libopenctm.so.1, Debian/Ubuntu package libopenctm1),
reached through ctypes; everything after the decode is numpy, and trimesh writes the GLB.
"""
from __future__ import annotations

import ctypes
import ctypes.util
from pathlib import Path

import numpy as np

from .validation import SceneError

# The conversion the sponza README's "How it was made" records.
SCALE = 0.01         # source units read as centimetres
CREASE_DEG = 60.0    # faces further apart than this keep their own normal at a shared corner

# OpenCTM's enums (openctm.h).
_CTM_IMPORT, _CTM_EXPORT = 0x0101, 0x0102
_CTM_METHOD_RAW = 0x0201
_CTM_VERTEX_COUNT, _CTM_TRIANGLE_COUNT = 0x0301, 0x0302
_CTM_INDICES, _CTM_VERTICES = 0x0601, 0x0602
LIBRARY = "libopenctm.so.1"
INSTALL = "apt-get install libopenctm1 (Debian, Ubuntu); elsewhere the OpenCTM library from openctm.sourceforge.net"


class OpenCTMMissing(SceneError):
    """The OpenCTM library is not installed: one line saying how to get it."""


def _library():
    name = ctypes.util.find_library("openctm") or LIBRARY
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        raise OpenCTMMissing(f"decoding OpenCTM needs the OpenCTM library ({LIBRARY}), which is not "
                             f"installed: {INSTALL}") from None
    vp, u = ctypes.c_void_p, ctypes.c_uint
    lib.ctmNewContext.restype, lib.ctmNewContext.argtypes = vp, [u]
    lib.ctmFreeContext.argtypes = [vp]
    lib.ctmLoad.argtypes = lib.ctmSave.argtypes = [vp, ctypes.c_char_p]
    lib.ctmGetError.restype, lib.ctmGetError.argtypes = u, [vp]
    lib.ctmGetInteger.restype, lib.ctmGetInteger.argtypes = u, [vp, u]
    lib.ctmGetFloatArray.restype, lib.ctmGetFloatArray.argtypes = ctypes.POINTER(ctypes.c_float), [vp, u]
    lib.ctmGetIntegerArray.restype, lib.ctmGetIntegerArray.argtypes = ctypes.POINTER(ctypes.c_uint), [vp, u]
    lib.ctmCompressionMethod.argtypes = [vp, u]
    lib.ctmDefineMesh.argtypes = [vp, ctypes.POINTER(ctypes.c_float), u, ctypes.POINTER(ctypes.c_uint), u,
                                  ctypes.POINTER(ctypes.c_float)]
    return lib


def read(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(positions (n, 3) float64, triangles (m, 3) int64) of an OpenCTM file."""
    lib = _library()
    ctx = lib.ctmNewContext(_CTM_IMPORT)
    try:
        lib.ctmLoad(ctx, str(path).encode())
        if lib.ctmGetError(ctx):
            raise SceneError(f"{path}: not a readable OpenCTM file (OpenCTM error {lib.ctmGetError(ctx):#x})")
        nv, nt = lib.ctmGetInteger(ctx, _CTM_VERTEX_COUNT), lib.ctmGetInteger(ctx, _CTM_TRIANGLE_COUNT)
        v = np.ctypeslib.as_array(lib.ctmGetFloatArray(ctx, _CTM_VERTICES), shape=(nv * 3,)).reshape(nv, 3)
        f = np.ctypeslib.as_array(lib.ctmGetIntegerArray(ctx, _CTM_INDICES), shape=(nt * 3,)).reshape(nt, 3)
        return v.astype(np.float64), f.astype(np.int64)
    finally:
        lib.ctmFreeContext(ctx)


def write(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """An OpenCTM file (RAW method) of a mesh: what tests serve in place of a real source."""
    lib = _library()
    v = np.ascontiguousarray(vertices, np.float32)
    f = np.ascontiguousarray(triangles, np.uint32)
    ctx = lib.ctmNewContext(_CTM_EXPORT)
    try:
        lib.ctmCompressionMethod(ctx, _CTM_METHOD_RAW)
        lib.ctmDefineMesh(ctx, v.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), len(v),
                          f.ctypes.data_as(ctypes.POINTER(ctypes.c_uint)), len(f), None)
        lib.ctmSave(ctx, str(path).encode())
        if lib.ctmGetError(ctx):
            raise SceneError(f"{path}: OpenCTM could not write it (error {lib.ctmGetError(ctx):#x})")
    finally:
        lib.ctmFreeContext(ctx)


def _corner_angles(v, f):
    out = np.zeros(f.shape)
    for k in range(3):
        a, b = v[f[:, (k + 1) % 3]] - v[f[:, k]], v[f[:, (k + 2) % 3]] - v[f[:, k]]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        c = np.einsum("ij,ij->i", a, b) / np.maximum(na * nb, 1e-300)
        out[:, k] = np.arccos(np.clip(c, -1, 1)) * ((na > 0) & (nb > 0))
    return out


def crease_normals(v: np.ndarray, f: np.ndarray, angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """((m, 3, 3) unit corner normals, the position id of each vertex): each corner's normal is
    the angle-weighted mean of the normals of the faces at its position within `angle_deg` of
    its own face. Corners of degenerate faces take the mean over all faces there; a corner with
    no neighbour at all gets +Y."""
    _, pid = np.unique(v, axis=0, return_inverse=True)
    pid = pid.ravel()
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ln = np.linalg.norm(cr, axis=1)
    unit = cr / np.where(ln > 0, ln, 1.0)[:, None]    # zero for degenerate faces
    weight = _corner_angles(v, f).ravel()
    nf = len(f)
    cface, cpos = np.repeat(np.arange(nf), 3), pid[f].ravel()
    order = np.argsort(cpos, kind="stable")
    sp = cpos[order]
    starts = np.flatnonzero(np.r_[True, sp[1:] != sp[:-1]])
    sizes = np.diff(np.r_[starts, len(sp)])
    sq = sizes * sizes                                 # every ordered pair of corners at a position
    base, s_rep = np.repeat(starts, sq), np.repeat(sizes, sq)
    loc = np.arange(sq.sum()) - np.repeat(np.cumsum(sq) - sq, sq)
    i, j = order[base + loc // s_rep], order[base + loc % s_rep]
    keep = np.einsum("ij,ij->i", unit[cface[i]], unit[cface[j]]) >= np.cos(np.radians(angle_deg))
    acc = np.zeros((3 * nf, 3))
    np.add.at(acc, i[keep], unit[cface[j[keep]]] * weight[j[keep], None])
    la = np.linalg.norm(acc, axis=1)
    bad = la < 1e-12
    if bad.any():
        every = np.zeros((3 * nf, 3))
        np.add.at(every, i, unit[cface[j]] * weight[j, None])
        acc[bad] = every[bad]
        la = np.linalg.norm(acc, axis=1)
    acc[la < 1e-12], la[la < 1e-12] = (0.0, 1.0, 0.0), 1.0
    return (acc / la[:, None]).reshape(nf, 3, 3), pid


def to_glb(source: Path, out: Path, name: str) -> tuple[int, int]:
    """Converts an OpenCTM file into a geometry-only GLB (one mesh called `name`); returns
    (vertices, triangles) of what was written."""
    import trimesh
    v, f = read(source)
    v *= SCALE
    cn, pid = crease_normals(v, f, CREASE_DEG)
    keys = np.column_stack([pid[f].ravel().astype(np.float64), np.round(cn.reshape(-1, 3), 6)])
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    v2, n2, f2 = v[f.ravel()[first]], cn.reshape(-1, 3)[first], inv.ravel().reshape(-1, 3)
    mesh = trimesh.Trimesh(vertices=v2.astype(np.float32), faces=f2, vertex_normals=n2.astype(np.float32),
                           process=False)
    scene = trimesh.Scene()
    scene.add_geometry(mesh, geom_name=name, node_name=name)
    out.write_bytes(scene.export(file_type="glb", include_normals=True))
    return len(v2), len(f2)
