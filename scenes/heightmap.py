"""Heightmaps on regular grids in the cart frame, and the IPM grid."""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenes.constants import BUSHEL_M3
from scenes.specs import file_problem

#: The IPM reports a 32 × 18 grid over the cart interior: 32 cells along the cart, 18
#: across (seed section 5.2.1).
IPM_GRID_SHAPE = (32, 18)

#: Largest side of a heightmap read from a file, cells (chosen: the longest cart a
#: CartSpec allows, 30 m, at 1 cm cells is 3,000 cells; resampling onto the fill model's
#: grid builds (cells × model cells) weights, which this keeps within a few hundred MB).
MAX_HEIGHTMAP_SIDE_CELLS = 4096
#: Largest heightmap file, bytes (chosen: a float64 z of the largest side is 134 MB).
MAX_HEIGHTMAP_FILE_BYTES = 256 * 1024 * 1024
#: Allowed cell sizes of a heightmap read from a file, m (chosen: below the finest fill
#: model cell, 5 mm, and up to the longest cart, 30 m).
HEIGHTMAP_CELL_RANGE_M = (1e-3, 30.0)
_NPY_MAGIC = b"\x93NUMPY"


@dataclass(frozen=True, eq=False)
class Heightmap:
    """A surface height grid in the cart frame.

    Attributes
    ----------
    origin_xy_m:
        Cart-frame (x, y) of the centre of cell (0, 0), m.
    cell_xy_m:
        Cell size along x and along y, m (both > 0).
    z:
        (nx, ny) float32, surface height in the cart frame, m; NaN where not valid.
        Index i runs along x (cart length), j along y (cart width).
    valid:
        (nx, ny) bool, True where ``z`` holds a height.
    """

    origin_xy_m: tuple[float, float]
    cell_xy_m: tuple[float, float]
    z: np.ndarray
    valid: np.ndarray

    def __post_init__(self) -> None:
        z = np.asarray(self.z, dtype=np.float32)
        valid = np.asarray(self.valid, dtype=bool)
        if z.ndim != 2 or valid.shape != z.shape:
            raise ValueError(
                f"Heightmap z must be 2-D and valid the same shape, got z {z.shape} "
                f"and valid {valid.shape}"
            )
        if len(self.cell_xy_m) != 2 or not all(np.isfinite(c) and c > 0 for c in self.cell_xy_m):
            raise ValueError(
                f"Heightmap cell_xy_m must be two positive sizes, got {self.cell_xy_m}"
            )
        if len(self.origin_xy_m) != 2 or not all(np.isfinite(c) for c in self.origin_xy_m):
            raise ValueError(
                f"Heightmap origin_xy_m must be two finite values, got {self.origin_xy_m}"
            )
        if not np.all(np.isfinite(z[valid])):
            raise ValueError("Heightmap z must be finite wherever valid is True")
        z = np.where(valid, z, np.float32(np.nan)).astype(np.float32)
        z.setflags(write=False)
        valid = valid.copy()
        valid.setflags(write=False)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "valid", valid)
        object.__setattr__(
            self, "origin_xy_m", (float(self.origin_xy_m[0]), float(self.origin_xy_m[1]))
        )
        object.__setattr__(self, "cell_xy_m", (float(self.cell_xy_m[0]), float(self.cell_xy_m[1])))

    @classmethod
    def covering(
        cls, length_m: float, width_m: float, shape: tuple[int, int], z: np.ndarray | None = None
    ) -> Heightmap:
        """A grid of ``shape`` cells tiling the rectangle |x| <= L/2, |y| <= W/2 exactly."""
        nx, ny = shape
        cell = (length_m / nx, width_m / ny)
        origin = (-0.5 * length_m + 0.5 * cell[0], -0.5 * width_m + 0.5 * cell[1])
        if z is None:
            return cls(origin, cell, np.full(shape, np.nan, np.float32), np.zeros(shape, bool))
        z = np.asarray(z, dtype=np.float32)
        return cls(origin, cell, z, np.isfinite(z))

    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny)."""
        return self.z.shape  # type: ignore[return-value]

    @property
    def cell_area_m2(self) -> float:
        return self.cell_xy_m[0] * self.cell_xy_m[1]

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates: x (nx,) and y (ny,) float64, m in the cart frame."""
        nx, ny = self.shape
        x = self.origin_xy_m[0] + self.cell_xy_m[0] * np.arange(nx)
        y = self.origin_xy_m[1] + self.cell_xy_m[1] * np.arange(ny)
        return x, y

    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the cell edges, m."""
        nx, ny = self.shape
        x0 = self.origin_xy_m[0] - 0.5 * self.cell_xy_m[0]
        y0 = self.origin_xy_m[1] - 0.5 * self.cell_xy_m[1]
        return x0, x0 + nx * self.cell_xy_m[0], y0, y0 + ny * self.cell_xy_m[1]

    def volume_m3(self, base_z: np.ndarray | float = 0.0) -> float:
        """Volume between ``base_z`` (scalar or (nx, ny) m) and the surface over valid
        cells, m³ (negative thickness counts negative)."""
        thickness = np.asarray(self.z, np.float64) - np.asarray(base_z, np.float64)
        return float(np.sum(np.where(self.valid, thickness, 0.0)) * self.cell_area_m2)

    def volume_bu(self, base_z: np.ndarray | float = 0.0) -> float:
        """As :meth:`volume_m3`, in US bushels."""
        return self.volume_m3(base_z) / BUSHEL_M3

    def resample(
        self,
        origin_xy_m: tuple[float, float],
        cell_xy_m: tuple[float, float],
        shape: tuple[int, int],
        min_coverage: float = 0.5,
    ) -> Heightmap:
        """Area-weighted mean onto another grid.

        Each target cell takes the mean of the valid source area it overlaps, weighted by
        overlap area; it is valid when valid source cells cover at least ``min_coverage``
        of it.
        """
        x_lo, _, y_lo, _ = self.extent_m()
        wx = _overlap_weights(
            x_lo, self.cell_xy_m[0], self.shape[0], origin_xy_m[0], cell_xy_m[0], shape[0]
        )
        wy = _overlap_weights(
            y_lo, self.cell_xy_m[1], self.shape[1], origin_xy_m[1], cell_xy_m[1], shape[1]
        )
        valid = self.valid.astype(np.float64)
        z = np.where(self.valid, self.z.astype(np.float64), 0.0)
        area = wx @ valid @ wy.T
        summed = wx @ z @ wy.T
        target_area = cell_xy_m[0] * cell_xy_m[1]
        ok = (area > 0.0) & (area >= min_coverage * target_area * (1.0 - 1e-9))
        out = np.full(shape, np.nan)
        out[ok] = summed[ok] / area[ok]
        return Heightmap(origin_xy_m, cell_xy_m, out.astype(np.float32), ok)

    def to_ipm_grid(self, length_m: float, width_m: float, min_coverage: float = 0.5) -> Heightmap:
        """The 32 × 18 IPM grid tiling the cart interior (``length_m`` × ``width_m``),
        heights in the cart frame (not yet rim-relative)."""
        target = Heightmap.covering(length_m, width_m, IPM_GRID_SHAPE)
        return self.resample(target.origin_xy_m, target.cell_xy_m, IPM_GRID_SHAPE, min_coverage)


def _overlap_weights(
    src_lo: float, src_cell: float, n_src: int, dst_origin: float, dst_cell: float, n_dst: int
) -> np.ndarray:
    """(n_dst, n_src) float64: length of overlap of each target interval with each source
    interval along one axis, m."""
    s0 = src_lo + src_cell * np.arange(n_src)
    d0 = dst_origin - 0.5 * dst_cell + dst_cell * np.arange(n_dst)
    lo = np.maximum(d0[:, None], s0[None, :])
    hi = np.minimum(d0[:, None] + dst_cell, s0[None, :] + src_cell)
    return np.clip(hi - lo, 0.0, None)


def load_heightmap_npz(path: Path) -> Heightmap:
    """The heightmap in an ``.npz`` archive (``np.savez``) holding ``z`` (nx, ny) m,
    ``origin_xy_m`` (2,) and ``cell_xy_m`` (2,) m; NaN in ``z`` marks a cell without a
    value. Raises ValueError (one line, without the path) for a file that is not such an
    archive, arrays of the wrong shape or type, sides beyond
    :data:`MAX_HEIGHTMAP_SIDE_CELLS`, cell sizes outside :data:`HEIGHTMAP_CELL_RANGE_M`,
    an infinite height or no height at all. Array headers are checked before any array
    is read, so a file that declares a huge array is refused without reading it."""
    problem = file_problem(path)
    if problem:
        raise ValueError(problem)
    size = path.stat().st_size
    if size > MAX_HEIGHTMAP_FILE_BYTES:
        raise ValueError(f"{size:,} bytes: at most {MAX_HEIGHTMAP_FILE_BYTES:,} bytes")
    if not zipfile.is_zipfile(path):
        raise ValueError("not an .npz archive (a zip of .npy arrays, as np.savez writes)")
    # zipfile reports a corrupt, encrypted or oddly compressed archive by these types.
    try:
        with zipfile.ZipFile(path) as archive:
            z = _npz_array(archive, "z", 2)
            origin = _npz_array(archive, "origin_xy_m", 1, (2,))
            cell = _npz_array(archive, "cell_xy_m", 1, (2,))
    except (
        OSError,
        EOFError,
        RuntimeError,
        NotImplementedError,
        zipfile.BadZipFile,
        zlib.error,
    ) as exc:
        raise ValueError(f"cannot read the archive ({exc})") from exc
    if 0 in z.shape:
        raise ValueError(f"z must have at least one cell, got shape {z.shape}")
    if not np.all(np.isfinite(origin)):
        raise ValueError(f"origin_xy_m must be two finite values, m, got {origin.tolist()}")
    lo, hi = HEIGHTMAP_CELL_RANGE_M
    if not np.all((cell >= lo) & (cell <= hi)):
        raise ValueError(f"cell_xy_m must be two sizes in [{lo:g}, {hi:g}] m, got {cell.tolist()}")
    if np.issubdtype(z.dtype, np.floating):
        if np.any(np.isinf(z)):
            raise ValueError("z holds an infinite height (NaN marks a cell without a value)")
        if np.any(np.abs(z[np.isfinite(z)]) > np.finfo(np.float32).max):
            raise ValueError("z holds heights beyond the float32 range, m")
    z32 = np.asarray(z, dtype=np.float32)
    if not np.any(np.isfinite(z32)):
        raise ValueError("z holds no height (every cell is NaN)")
    return Heightmap(
        tuple(float(v) for v in origin),  # type: ignore[arg-type]
        tuple(float(v) for v in cell),  # type: ignore[arg-type]
        z32,
        np.isfinite(z32),
    )


def _npz_array(
    archive: zipfile.ZipFile, key: str, ndim: int, shape: tuple[int, ...] | None = None
) -> np.ndarray:
    """Array ``key`` of an ``.npz`` archive, as ``np.load`` finds it (a member named
    ``key``, else ``key.npy``), with ``ndim`` dimensions (and ``shape`` when given); its
    header is checked before the data is read."""
    names = set(archive.namelist())
    member = key if key in names else f"{key}.npy"
    if member not in names:
        shown = sorted(n.removesuffix(".npy") for n in names)
        listed = ", ".join(shown[:8]) + (", ..." if len(shown) > 8 else "")
        raise ValueError(f"no array {key!r} (arrays: {listed or 'none'})")
    with archive.open(member) as fh:
        if fh.read(len(_NPY_MAGIC)) != _NPY_MAGIC:
            raise ValueError(f"{key} is not a .npy array")
    with archive.open(member) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            header_shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            header_shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise ValueError(f"{key} is a .npy array of unknown version {version}")
    if dtype.kind not in "fiu" or dtype.fields is not None:
        raise ValueError(f"{key} must hold real numbers, got dtype {dtype}")
    if shape is not None and header_shape != shape:
        raise ValueError(f"{key} must have shape {shape}, got {header_shape}")
    if len(header_shape) != ndim:
        raise ValueError(f"{key} must be a {ndim}-D array, got shape {header_shape}")
    if any(n > MAX_HEIGHTMAP_SIDE_CELLS for n in header_shape):
        raise ValueError(
            f"{key} has shape {header_shape}: at most {MAX_HEIGHTMAP_SIDE_CELLS} cells a side"
        )
    with archive.open(member) as fh:
        return np.lib.format.read_array(fh, allow_pickle=False)
