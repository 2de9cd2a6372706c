"""Point clouds as PCD v0.7 files (the Point Cloud Library's format; Open3D reads them).

:func:`write_pcd` writes any set of per-point fields (``x``, ``y``, ``z`` first, so every
PCD reader finds the coordinates) as ``DATA binary`` (little-endian packed records) or
``DATA ascii``; :func:`read_pcd` reads both back exactly. Nothing in the header depends on
the time or the machine, so the same points give the same bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Literal

import numpy as np

from grainsim.errors import shown

#: PCD TYPE/SIZE of the numpy dtypes a field may have.
_PCD_TYPES: dict[np.dtype, tuple[str, int]] = {
    np.dtype(np.float32): ("F", 4),
    np.dtype(np.float64): ("F", 8),
    np.dtype(np.uint8): ("U", 1),
    np.dtype(np.uint16): ("U", 2),
    np.dtype(np.uint32): ("U", 4),
    np.dtype(np.int8): ("I", 1),
    np.dtype(np.int16): ("I", 2),
    np.dtype(np.int32): ("I", 4),
}
_NUMPY_TYPES = {v: k for k, v in _PCD_TYPES.items()}


def write_pcd(
    path: str | Path,
    fields: Mapping[str, np.ndarray],
    *,
    data: Literal["binary", "ascii"] = "binary",
    viewpoint: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0),
) -> Path:
    """Write an unorganised cloud (HEIGHT 1) of ``n`` points.

    Parameters
    ----------
    fields:
        Name → (n,) array, one of float32/float64/uint8/16/32/int8/16/32; must start with
        ``x``, ``y``, ``z`` (m, float32 or float64). Names are PCD field names
        (letters, digits, ``_``).
    data:
        ``"binary"`` (packed little-endian records) or ``"ascii"`` (floats written with
        ``repr`` precision, so they read back bit-identical).
    viewpoint:
        PCD VIEWPOINT: translation (3) and quaternion w x y z (4) of the sensor.
    """
    names = list(fields)
    if names[:3] != ["x", "y", "z"]:
        raise ValueError(f"fields must start with x, y, z, got {names[:3]}")
    arrays = [np.asarray(fields[n]) for n in names]
    n = len(arrays[0])
    for name, a in zip(names, arrays, strict=True):
        if not name.replace("_", "").isalnum():
            raise ValueError(f"field name {name!r} must be letters, digits and _")
        if a.ndim != 1 or len(a) != n:
            raise ValueError(f"field {name!r} must have shape ({n},), got {a.shape}")
        if a.dtype not in _PCD_TYPES:
            raise ValueError(
                f"field {name!r} has dtype {a.dtype}; allowed: "
                f"{', '.join(str(d) for d in _PCD_TYPES)}"
            )
    if data not in ("binary", "ascii"):
        raise ValueError(f"data must be 'binary' or 'ascii', got {data!r}")
    if len(viewpoint) != 7:
        raise ValueError(f"viewpoint must have 7 numbers (tx ty tz qw qx qy qz), got {viewpoint}")
    types = [_PCD_TYPES[a.dtype] for a in arrays]
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(names)}\n"
        f"SIZE {' '.join(str(s) for _, s in types)}\n"
        f"TYPE {' '.join(t for t, _ in types)}\n"
        f"COUNT {' '.join('1' for _ in names)}\n"
        f"WIDTH {n}\n"
        "HEIGHT 1\n"
        f"VIEWPOINT {' '.join(repr(float(v)) for v in viewpoint)}\n"
        f"POINTS {n}\n"
        f"DATA {data}\n"
    )
    path = Path(path)
    if data == "binary":
        record = np.dtype(
            [(name, a.dtype.newbyteorder("<")) for name, a in zip(names, arrays, strict=True)]
        )
        packed = np.empty(n, dtype=record)
        for name, a in zip(names, arrays, strict=True):
            packed[name] = a
        path.write_bytes(header.encode("ascii") + packed.tobytes())
        return path
    columns = [
        [repr(float(v)) for v in a.tolist()]
        if a.dtype.kind == "f"
        else [str(int(v)) for v in a.tolist()]
        for a in arrays
    ]
    rows = "".join(" ".join(cells) + "\n" for cells in zip(*columns, strict=True))
    path.write_text(header + rows, encoding="ascii")
    return path


def read_pcd(path: str | Path) -> dict[str, np.ndarray]:
    """The fields of a PCD file written as ``DATA binary`` or ``DATA ascii`` (COUNT 1 per
    field): name → (n,) array of the stored dtype (``binary_compressed`` is not read)."""
    raw = Path(path).read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    while True:
        end = raw.index(b"\n", offset)
        line = raw[offset:end].decode("ascii").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            break
    names = header["FIELDS"]
    if any(c != "1" for c in header.get("COUNT", ["1"] * len(names))):
        raise ValueError(f"{shown(path)}: only COUNT 1 fields are supported, got {header['COUNT']}")
    dtypes = [
        _NUMPY_TYPES[(t, int(s))] for t, s in zip(header["TYPE"], header["SIZE"], strict=True)
    ]
    n = int(header["POINTS"][0])
    kind = header["DATA"][0]
    if kind == "binary":
        record = np.dtype(
            [(name, d.newbyteorder("<")) for name, d in zip(names, dtypes, strict=True)]
        )
        packed = np.frombuffer(raw, dtype=record, count=n, offset=offset)
        return {name: packed[name].astype(d) for name, d in zip(names, dtypes, strict=True)}
    if kind == "ascii":
        text = raw[offset:].decode("ascii").split()
        table = (
            np.array(text, dtype=object).reshape(n, len(names)) if n else np.empty((0, len(names)))
        )
        return {
            name: np.array([float(v) if d.kind == "f" else int(v) for v in table[:, k]], dtype=d)
            for k, (name, d) in enumerate(zip(names, dtypes, strict=True))
        }
    raise ValueError(f"{shown(path)}: DATA {kind} is not supported (binary or ascii)")
