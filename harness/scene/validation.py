"""SceneError and the checks behind every ``validate()`` in the scene model.

Messages are one line, ``<field> = <value>: <what is wrong>``, with ``[<index>]`` after the field
naming the first bad row of an array, so a user can find the offending entry in a large array or
a TOML file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

# Tolerances of the orthonormality (decal rotations) and unit-length (normals, sun
# direction) checks.
ORTHONORMAL_TOL = 1e-3
UNIT_TOL = 1e-3

# The largest coordinate (and distance, size, radius, intensity) a scene may hold. The GPU works in
# float32 (largest 3.4e38) and squares distances: differences of coordinates within +-1e18 square
# to at most 4e36, so nothing on the way overflows; float64 on the host holds it exactly enough.
MAX_COORDINATE = 1e18


class SceneError(ValueError):
    """Invalid scene data.  The message is one line naming the field and value."""


def format_value(value: Any) -> str:
    """Short human form of a scalar / array for error messages."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value)).lower()
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        s = f"{x:.7g}"
        if "e" not in s and "." not in s:
            s += ".0"
        return s
    return repr(value)


def read_scene_file(path: Path) -> bytes:
    """A scene file's bytes, or a SceneError naming it and why it cannot be read (missing, a
    directory, no permission): the loaders all read through here, so none of them raises an
    OSError of its own."""
    path = Path(path)
    if path.is_dir():
        raise SceneError(f"{path}: is a directory, not a scene file; name a file in it")
    if not path.exists():
        raise SceneError(f"{path}: scene file not found")
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read the scene file: {exc.strerror or exc}") from None


def check_magnitude(name: str, arr: np.ndarray, limit: float = MAX_COORDINATE) -> None:
    """Finite and within +-limit (MAX_COORDINATE by default), naming the first bad row."""
    a = np.asarray(arr)
    if a.dtype.kind != "f":
        return
    raise_at(name, a, ~np.isfinite(a), "must be finite")
    raise_at(name, a, np.abs(a) > limit, f"beyond +-{limit:g} (float32 on the GPU cannot hold its distances)")


def first_bad(bad: np.ndarray) -> int | None:
    """Index along axis 0 of the first row holding a True, or None."""
    if bad.size == 0:
        return None
    rows = bad.reshape(bad.shape[0], -1).any(axis=1) if bad.ndim > 1 else bad
    if not rows.any():
        return None
    return int(np.argmax(rows))


def raise_at(name: str, arr: np.ndarray, bad: np.ndarray, what: str) -> None:
    """Raise SceneError naming the first row of `arr` where `bad` holds."""
    i = first_bad(bad)
    if i is not None:
        raise SceneError(f"{name}[{i}] = {format_value(arr[i])}: {what}")


def check_array(name: str, arr: Any, shape: tuple, dtype) -> None:
    """shape entries: int (exact) or None (any)."""
    if not isinstance(arr, np.ndarray):
        raise SceneError(f"{name} = {type(arr).__name__}: must be a numpy array")
    if arr.dtype != np.dtype(dtype):
        raise SceneError(f"{name}.dtype = {arr.dtype}: must be {np.dtype(dtype)}")
    ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise SceneError(f"{name}.shape = {arr.shape}: must be {want}")


def check_finite(name: str, arr: np.ndarray) -> None:
    if arr.dtype.kind == "f":
        raise_at(name, arr, ~np.isfinite(arr), "must be finite")


def coerce(name: str, x: Any, dtype) -> np.ndarray:
    """np.asarray with a clear error for values the dtype cannot hold."""
    dtype = np.dtype(dtype)
    if isinstance(x, np.ndarray) and x.dtype == dtype:
        return x
    try:
        a = np.asarray(x)
        if dtype.kind == "u" and a.dtype.kind in "iu" and a.size and a.min() < 0:
            flat = a.reshape(a.shape[0], -1) if a.ndim > 1 else a
            raise_at(name, a, (flat < 0), "must be >= 0")
        return np.ascontiguousarray(a, dtype=dtype)
    except SceneError:
        raise
    except (TypeError, ValueError, OverflowError) as e:
        raise SceneError(f"{name} = {format_value(x)}: cannot convert to {dtype} ({e})") from None


class ItemArrays:
    """Items as parallel numpy arrays, one row per item (decals, lights): a dataclass subclass
    declares FIELDS = {name: (dtype, shape of one row)} and PREFIX, the name its errors use.
    Fields are coerced on construction; the count, the empty set, concatenation, subsets and
    the shape/finiteness checks are the same for every kind."""
    FIELDS: dict = {}
    PREFIX = ""

    def __post_init__(self) -> None:
        for nm, (dt, _) in self.FIELDS.items():
            setattr(self, nm, coerce(f"{self.PREFIX}.{nm}", getattr(self, nm), dt))

    def __len__(self) -> int:
        return int(getattr(self, next(iter(self.FIELDS))).shape[0])

    @classmethod
    def empty(cls):
        return cls(**{nm: np.zeros((0,) + tail, dt) for nm, (dt, tail) in cls.FIELDS.items()})

    @classmethod
    def concat(cls, *parts):
        """Kind.concat(a, b, c) or Kind.concat([a, b, c])."""
        if len(parts) == 1 and not isinstance(parts[0], cls):
            parts = tuple(parts[0])
        if not parts:
            return cls.empty()
        return cls(**{nm: np.concatenate([getattr(p, nm) for p in parts]) for nm in cls.FIELDS})

    def subset(self, idx: Any):
        idx = np.asarray(idx)
        return type(self)(**{nm: getattr(self, nm)[idx] for nm in self.FIELDS})

    def check_fields(self) -> None:
        """Every field of the first one's length, of its dtype and row shape, and finite."""
        first = next(iter(self.FIELDS))
        check_array(f"{self.PREFIX}.{first}", getattr(self, first), (None,) + self.FIELDS[first][1],
                    self.FIELDS[first][0])
        n = len(self)
        for nm, (dt, tail) in self.FIELDS.items():
            check_array(f"{self.PREFIX}.{nm}", getattr(self, nm), (n,) + tail, dt)
        for nm in self.FIELDS:
            check_finite(f"{self.PREFIX}.{nm}", getattr(self, nm))
