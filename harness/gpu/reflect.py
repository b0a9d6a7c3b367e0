"""What a SPIR-V module says about its memory layout: the members of every named struct (name,
byte offset, byte size, scalar kind), the strides of arrays of structs, and the descriptor
bindings with their kinds. Read straight from the binary (the SPIR-V specification's word
format), so checking host layouts against compiled shaders needs no tool beyond glslang, and
the host finds a descriptor by the name the shader gives it (`declared_set`): binding numbers
are written only in the shaders.
"""
from __future__ import annotations

import dataclasses
import struct
from collections.abc import Mapping

from .errors import GpuError

MAGIC = 0x07230203
# Opcodes (SPIR-V spec, section 3.52).
OP_NAME, OP_MEMBER_NAME, OP_DECORATE, OP_MEMBER_DECORATE = 5, 6, 71, 72
OP_TYPE_INT, OP_TYPE_FLOAT, OP_TYPE_VECTOR, OP_TYPE_MATRIX = 21, 22, 23, 24
OP_TYPE_IMAGE, OP_TYPE_SAMPLED_IMAGE, OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY = 25, 27, 28, 29
OP_TYPE_STRUCT, OP_TYPE_POINTER, OP_CONSTANT, OP_VARIABLE = 30, 32, 43, 59
OP_TYPE_ACCELERATION_STRUCTURE = 5341
# Decorations and storage classes.
DEC_ARRAY_STRIDE, DEC_MATRIX_STRIDE, DEC_BINDING, DEC_SET, DEC_OFFSET = 6, 7, 33, 34, 35
SC_UNIFORM_CONSTANT, SC_UNIFORM, SC_STORAGE_BUFFER = 0, 2, 12


@dataclasses.dataclass(frozen=True)
class Member:
    name: str
    offset: int
    size: int
    scalar: str  # numpy kind of the scalars: "f" float, "u" unsigned, "i" signed


@dataclasses.dataclass
class Layout:
    structs: dict[str, list[tuple[Member, ...]]]  # struct name -> the layouts of the types so named
    array_strides: dict[str, set[int]]            # struct name -> strides of the arrays of it
    bindings: dict[tuple[int, int], tuple[str, str]]  # (set, binding) -> (descriptor kind, name)


def _string(words: list[int]) -> str:
    raw = struct.pack(f"<{len(words)}I", *words)
    return raw.split(b"\0", 1)[0].decode()


def reflect(spirv: bytes) -> Layout:
    """The layout facts of a SPIR-V module (GpuError if it is not one)."""
    if len(spirv) % 4 or len(spirv) < 20:
        raise GpuError(f"not a SPIR-V module: {len(spirv)} bytes")
    words = struct.unpack(f"<{len(spirv) // 4}I", spirv)
    if words[0] != MAGIC:
        raise GpuError(f"not a SPIR-V module: magic {words[0]:#x}")
    names, member_names, types, constants = {}, {}, {}, {}
    deco: dict[tuple[int, int], int] = {}                 # (id, decoration) -> first literal
    member_deco: dict[tuple[int, int, int], int] = {}     # (struct, member, decoration) -> literal
    variables = []
    i = 5
    while i < len(words):
        count, op = words[i] >> 16, words[i] & 0xFFFF
        if count == 0:
            raise GpuError(f"malformed SPIR-V: zero-length instruction at word {i}")
        args = list(words[i + 1:i + count])
        i += count
        if op == OP_NAME:
            names[args[0]] = _string(args[1:])
        elif op == OP_MEMBER_NAME:
            member_names[(args[0], args[1])] = _string(args[2:])
        elif op == OP_DECORATE and len(args) > 2:
            deco[(args[0], args[1])] = args[2]
        elif op == OP_MEMBER_DECORATE and len(args) > 3:
            member_deco[(args[0], args[1], args[2])] = args[3]
        elif op == OP_CONSTANT:
            constants[args[1]] = args[2]
        elif op == OP_VARIABLE:
            variables.append((args[0], args[1], args[2]))
        elif op in (OP_TYPE_INT, OP_TYPE_FLOAT, OP_TYPE_VECTOR, OP_TYPE_MATRIX, OP_TYPE_IMAGE, OP_TYPE_SAMPLED_IMAGE,
                    OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY, OP_TYPE_STRUCT, OP_TYPE_POINTER,
                    OP_TYPE_ACCELERATION_STRUCTURE):
            types[args[0]] = (op, args[1:])

    def scalar(t: int) -> str:
        op, a = types[t]
        if op == OP_TYPE_FLOAT:
            return "f"
        if op == OP_TYPE_INT:
            return "i" if a[1] else "u"
        if op in (OP_TYPE_VECTOR, OP_TYPE_MATRIX, OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY):
            return scalar(a[0])
        return "struct"

    def size(t: int, matrix_stride: int | None = None) -> int:
        op, a = types[t]
        if op in (OP_TYPE_INT, OP_TYPE_FLOAT):
            return a[0] // 8
        if op == OP_TYPE_VECTOR:
            return a[1] * size(a[0])
        if op == OP_TYPE_MATRIX:
            return a[1] * (matrix_stride or size(a[0]))
        if op == OP_TYPE_ARRAY:
            return constants[a[1]] * deco.get((t, DEC_ARRAY_STRIDE), size(a[0]))
        if op == OP_TYPE_RUNTIME_ARRAY:
            return 0
        if op == OP_TYPE_STRUCT:
            return max((m.offset + m.size for m in members(t)), default=0)
        raise GpuError(f"SPIR-V type {t} (opcode {op}) has no size in a buffer")

    def members(t: int) -> tuple[Member, ...]:
        return tuple(Member(member_names.get((t, k), ""), member_deco[(t, k, DEC_OFFSET)],
                            size(m, member_deco.get((t, k, DEC_MATRIX_STRIDE))), scalar(m))
                     for k, m in enumerate(types[t][1]))

    structs: dict[str, list[tuple[Member, ...]]] = {}
    strides: dict[str, set[int]] = {}
    for t, (op, a) in types.items():
        laid_out = op == OP_TYPE_STRUCT and all((t, k, DEC_OFFSET) in member_deco for k in range(len(a)))
        if laid_out:  # structs of function-local copies carry no offsets: not a memory layout
            structs.setdefault(names.get(t, ""), []).append(members(t))
        if op in (OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY) and types[a[0]][0] == OP_TYPE_STRUCT \
                and (t, DEC_ARRAY_STRIDE) in deco:
            strides.setdefault(names.get(a[0], ""), set()).add(deco[(t, DEC_ARRAY_STRIDE)])

    bindings = {}
    for ptr_type, var, storage in variables:
        if (var, DEC_BINDING) not in deco:
            continue
        pointee = types[ptr_type][1][1]
        while types[pointee][0] in (OP_TYPE_ARRAY, OP_TYPE_RUNTIME_ARRAY):  # arrays of descriptors
            pointee = types[pointee][1][0]
        op = types[pointee][0]
        if storage == SC_STORAGE_BUFFER:
            kind, name = "storage_buffer", names.get(pointee, "")
        elif storage == SC_UNIFORM:
            kind, name = "uniform_buffer", names.get(pointee, "")
        elif op == OP_TYPE_SAMPLED_IMAGE:
            kind, name = "sampled_image", names.get(var, "")
        elif op == OP_TYPE_IMAGE:
            kind = "storage_image" if types[pointee][1][5] == 2 else "sampled_image"
            name = names.get(var, "")
        elif op == OP_TYPE_ACCELERATION_STRUCTURE:
            kind, name = "accel", names.get(var, "")
        else:
            kind, name = f"opcode {op}", names.get(var, "")
        bindings[(deco.get((var, DEC_SET), 0), deco[(var, DEC_BINDING)])] = (kind, name)
    return Layout(structs, strides, bindings)


class BindingError(GpuError, ValueError):
    """A descriptor set and the shaders that use it disagree: a name no shader declares, a declared
    binding left unbound, or two shaders declaring one binding differently."""


@dataclasses.dataclass(frozen=True)
class Declared:
    """One binding of a descriptor set as the shaders declare it."""
    binding: int
    kind: str                    # descriptor kind, as Layout.bindings says it
    shaders: tuple[str, ...]     # the shaders (their labels) that declare it


def declared_set(owner: str, shaders: Mapping[str, bytes], index: int) -> dict[str, Declared]:
    """Descriptor set `index` as the SPIR-V modules `shaders` (label -> module) declare it, by
    GLSL name (a buffer's block name, an image's, sampler's or acceleration structure's variable
    name). The shaders that share a set must agree on each binding's name and kind: a resource is
    then bound by one name in all of them (BindingError naming `owner` where they do not)."""
    out: dict[str, Declared] = {}
    numbers: dict[int, str] = {}
    for label, spv in shaders.items():
        for (s, b), (kind, name) in sorted(reflect(spv).bindings.items()):
            if s != index:
                continue
            seen = out.get(name)
            if (seen and (seen.binding, seen.kind) != (b, kind)) or numbers.get(b, name) != name:
                other = seen.shaders[0] if seen else out[numbers[b]].shaders[0]
                raise BindingError(f"{owner}: {label} and {other} declare set {index} differently at "
                                   f"{name!r} (binding {b}, {kind}): shaders sharing a set must agree")
            numbers[b] = name
            out[name] = Declared(b, kind, (*seen.shaders, label) if seen else (label,))
    return out


def resolve(owner: str, declared: Mapping[str, Declared], index: int, resources: Mapping[str, object],
            shaders: tuple[str, ...]) -> dict[int, object]:
    """binding -> resource of set `index`, from `resources` by name: every name must be declared,
    every declared binding bound (BindingError naming `owner`, the shaders and the name)."""
    unknown = sorted(set(resources) - set(declared))
    if unknown:
        raise BindingError(f"{owner}: {', '.join(map(repr, unknown))} not declared in set {index} of "
                           f"{', '.join(shaders)} (it declares: {', '.join(sorted(declared)) or 'nothing'})")
    unbound = sorted(set(declared) - set(resources))
    if unbound:
        raise BindingError(f"{owner}: nothing bound to " + "; ".join(
            f"{name!r} (set {index}, binding {declared[name].binding}, declared by {', '.join(declared[name].shaders)})"
            for name in unbound))
    return {declared[name].binding: res for name, res in resources.items()}
