"""Binary PLY point clouds in the KITTI-360 layout, read and written with numpy."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from text2pos.errors import InputError
from text2pos.io import write_bytes

# The vertex properties of KITTI-360's accumulated static windows, in file order.
KITTI360_VERTEX = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("red", "u1"),
        ("green", "u1"),
        ("blue", "u1"),
        ("semantic", "<i4"),
        ("instance", "<i4"),
        ("visible", "u1"),
        ("confidence", "<f4"),
    ]
)
REQUIRED = ("x", "y", "z", "red", "green", "blue", "semantic", "instance")
# The numpy kinds a property may have in a file (floats for coordinates, bytes for colours,
# integers for labels); a value of another kind is refused, not silently converted.
_KINDS = {
    **dict.fromkeys(("x", "y", "z", "confidence"), ("f4", "f8")),
    **dict.fromkeys(("red", "green", "blue"), ("u1",)),
    **dict.fromkeys(("semantic", "instance", "visible"), ("i1", "u1", "i2", "u2", "i4")),
}
_EXPECTED = {
    **dict.fromkeys(("x", "y", "z", "confidence"), "float or double"),
    **dict.fromkeys(("red", "green", "blue"), "uchar"),
    **dict.fromkeys(("semantic", "instance", "visible"), "an integer of at most 32 bits"),
}

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_NUMPY_TO_PLY = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int"}
_NUMPY_TO_PLY.update({"u4": "uint", "f4": "float", "f8": "double"})
_MAX_HEADER = 1 << 16


def read_ply(path: Path) -> np.ndarray:
    """Read the vertex element of a binary PLY file as a ``KITTI360_VERTEX`` array.

    Properties are read by name, so files that list them in another order or carry extra
    ones (as point-cloud tools write them when they re-save a window) read the same;
    ``visible`` and ``confidence`` default to 1 when absent.

    Raises:
        InputError: naming the file, when it is not a PLY, is ASCII, truncated, lacks one of
            the required KITTI-360 properties, has one of the wrong type, or holds
            non-finite coordinates.
    """
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(_MAX_HEADER)
    if not head.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (does not start with 'ply')")
    end = head.find(b"end_header")
    newline = head.find(b"\n", end)
    if end < 0 or newline < 0:
        raise InputError(f"{path}: PLY header has no 'end_header' (truncated or corrupt)")
    body_start = newline + 1
    lines = head[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements = None, []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1] if len(words) > 1 else ""
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements and len(words) >= 3:
            if words[1] == "list":
                if not elements[-1][0] == "vertex":
                    continue  # faces and the like: not read
                raise InputError(f"{path}: list properties are not supported in point clouds")
            if words[1] not in _PLY_TYPES:
                raise InputError(f"{path}: unknown PLY property type {words[1]!r}")
            elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
        else:
            raise InputError(f"{path}: malformed PLY header line {line!r}")
    if fmt not in ("binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: PLY format {fmt!r} is not supported; expected binary")
    if not elements or elements[0][0] != "vertex":
        raise InputError(f"{path}: PLY has no leading 'vertex' element")
    _, count, props = elements[0]
    names = [name for name, _ in props]
    if len(set(names)) != len(names):
        raise InputError(f"{path}: PLY lists a vertex property twice")
    missing = [name for name in REQUIRED if name not in names]
    if missing:
        raise InputError(f"{path}: PLY lacks the property(ies) {', '.join(missing)}")
    kinds = dict(props)
    for name in KITTI360_VERTEX.names:
        if name in kinds and kinds[name] not in _KINDS[name]:
            raise InputError(
                f"{path}: PLY property {name} is {_NUMPY_TO_PLY[kinds[name]]}, expected "
                + _EXPECTED[name]
            )
    order = "<" if fmt == "binary_little_endian" else ">"
    dtype = np.dtype([(name, order + kind) for name, kind in props])
    expected = body_start + count * dtype.itemsize
    size = os.path.getsize(path)
    if size < expected:
        raise InputError(
            f"{path}: truncated PLY: header announces {count} vertices "
            f"({expected} bytes) but the file has {size} bytes"
        )
    raw = np.fromfile(path, dtype=dtype, count=count, offset=body_start)
    vertices = np.empty(count, KITTI360_VERTEX)
    vertices["visible"], vertices["confidence"] = 1, 1.0
    for name in KITTI360_VERTEX.names:
        if name in kinds:
            vertices[name] = raw[name]
    for axis in "xyz":
        if not np.isfinite(vertices[axis]).all():
            bad = int((~np.isfinite(vertices[axis])).sum())
            raise InputError(f"{path}: {bad} vertices have a non-finite {axis} coordinate")
    return vertices


def write_ply(path: Path, vertices: np.ndarray) -> None:
    """Write a structured array as a binary little-endian PLY, atomically."""
    path = Path(path)
    dtype = vertices.dtype
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vertices)}"]
    for name in dtype.names:
        kind = dtype[name].str[1:]
        header.append(f"property {_NUMPY_TO_PLY[kind]} {name}")
    header.append("end_header\n")
    le = vertices.astype(dtype.newbyteorder("<"), copy=False)
    write_bytes(path, "\n".join(header).encode("ascii") + le.tobytes())
