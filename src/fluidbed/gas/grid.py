"""The gas grid: a uniform, staggered finite-volume grid over the slab.

Conventions (SI units, metres):

* the domain is [0, lx] x [0, depth] x [0, lz]; x is the width, y the thin
  depth of the pseudo-2-D slab, z the height (gravity along -z);
* the gas is resolved in (x, z) only; every cell is dx x dz x depth, so its
  volume includes the slab depth;
* cell-centred arrays are indexed [i, k] with shape (nx, nz), i along x;
* the x-velocity u lives on x-faces, shape (nx + 1, nz), at
  (x_faces[i], z_centres[k]); the z-velocity w lives on z-faces, shape
  (nx, nz + 1), at (x_centres[i], z_faces[k]).

:class:`Grid3D` adds the y axis resolved with ny cells: cell arrays (nx, ny, nz), u on x-faces
(nx + 1, ny, nz), v on y-faces (nx, ny + 1, nz), w on z-faces (nx, ny, nz + 1).
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid2D:
    """Uniform 2-D (x, z) grid of nx x nz cells over a slab of thickness `depth`.

    nx, nz: number of cells along x (width) and z (height).
    lx, lz: domain width and height [m]; depth: slab thickness along y [m].
    """

    nx: int
    nz: int
    lx: float
    lz: float
    depth: float

    def __post_init__(self):
        if self.nx < 1 or self.nz < 1:
            raise ValueError(f"grid needs at least one cell per axis, got nx={self.nx}, nz={self.nz}")
        if not (self.lx > 0 and self.lz > 0 and self.depth > 0):
            raise ValueError(
                f"grid lengths must be positive, got lx={self.lx}, lz={self.lz}, depth={self.depth}"
            )

    axes = (0, 2)
    """The particle axes of the velocity components the gas solves: x and z."""
    velocity_names = ("u", "w")
    """The names of those components (and of their face arrays)."""

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of a cell-centred array, (nx, nz)."""
        return (self.nx, self.nz)

    @property
    def face_shapes(self) -> tuple[tuple[int, int], tuple[int, int]]:
        """Shapes of the x-face (u) and z-face (w) arrays, ((nx + 1, nz), (nx, nz + 1))."""
        return (self.nx + 1, self.nz), (self.nx, self.nz + 1)

    @property
    def dx(self) -> float:
        """Cell width [m]."""
        return self.lx / self.nx

    @property
    def dz(self) -> float:
        """Cell height [m]."""
        return self.lz / self.nz

    @property
    def spacing(self) -> tuple[float, float]:
        """Cell sizes along the grid's axes, (dx, dz) [m]."""
        return (self.dx, self.dz)

    def centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along the grid's axis ``axis`` (0: x, 1: z) [m]."""
        return self.x_centres if axis == 0 else self.z_centres

    def faces(self, axis: int) -> np.ndarray:
        """Face coordinates along the grid's axis ``axis`` (0: x, 1: z) [m]."""
        return self.x_faces if axis == 0 else self.z_faces

    def with_shape(self, shape: tuple[int, int]) -> "Grid2D":
        """The grid of ``shape`` (nx, nz) cells over the same slab."""
        return Grid2D(shape[0], shape[1], self.lx, self.lz, self.depth)

    @property
    def cell_volume(self) -> float:
        """Cell volume dx dz depth [m^3]."""
        return self.dx * self.dz * self.depth

    @property
    def x_centres(self) -> np.ndarray:
        """Cell-centre x coordinates, shape (nx,) [m]."""
        return (np.arange(self.nx) + 0.5) * self.dx

    @property
    def z_centres(self) -> np.ndarray:
        """Cell-centre z coordinates, shape (nz,) [m]."""
        return (np.arange(self.nz) + 0.5) * self.dz

    @property
    def x_faces(self) -> np.ndarray:
        """x-face coordinates, shape (nx + 1,) [m]; x_faces[0] = 0, x_faces[nx] = lx."""
        return np.arange(self.nx + 1) * self.dx

    @property
    def z_faces(self) -> np.ndarray:
        """z-face coordinates, shape (nz + 1,) [m]; z_faces[0] = 0, z_faces[nz] = lz."""
        return np.arange(self.nz + 1) * self.dz


@dataclass(frozen=True)
class Grid3D:
    """Uniform 3-D grid of nx x ny x nz cells over the box [0, lx] x [0, ly] x [0, lz] [m]."""

    nx: int
    ny: int
    nz: int
    lx: float
    ly: float
    lz: float

    def __post_init__(self):
        if min(self.nx, self.ny, self.nz) < 1:
            raise ValueError(f"grid needs at least one cell per axis, got nx={self.nx}, ny={self.ny}, nz={self.nz}")
        if not (self.lx > 0 and self.ly > 0 and self.lz > 0):
            raise ValueError(f"grid lengths must be positive, got lx={self.lx}, ly={self.ly}, lz={self.lz}")

    axes = (0, 1, 2)
    """The particle axes of the velocity components the gas solves: x, y and z."""
    velocity_names = ("u", "v", "w")
    """The names of those components (and of their face arrays)."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """Shape of a cell-centred array, (nx, ny, nz)."""
        return (self.nx, self.ny, self.nz)

    @property
    def face_shapes(self) -> tuple[tuple[int, int, int], ...]:
        """Shapes of the x-, y- and z-face arrays (u, v, w): :meth:`face_shape` of each axis."""
        return tuple(self.face_shape(axis) for axis in range(3))

    @property
    def spacing(self) -> tuple[float, float, float]:
        """Cell sizes (dx, dy, dz) [m]."""
        return (self.lx / self.nx, self.ly / self.ny, self.lz / self.nz)

    @property
    def cell_volume(self) -> float:
        """Cell volume dx dy dz [m^3]."""
        dx, dy, dz = self.spacing
        return dx * dy * dz

    def face_shape(self, axis: int) -> tuple[int, int, int]:
        """Shape of the array of the faces normal to ``axis`` (0 x, 1 y, 2 z): one more along ``axis``."""
        shape = list(self.shape)
        shape[axis] += 1
        return tuple(shape)

    def centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along ``axis`` [m]."""
        n, h = self.shape[axis], self.spacing[axis]
        return (np.arange(n) + 0.5) * h

    def faces(self, axis: int) -> np.ndarray:
        """Face coordinates along ``axis``, from 0 to the box length [m]."""
        n, h = self.shape[axis], self.spacing[axis]
        return np.arange(n + 1) * h

    def with_shape(self, shape: tuple[int, int, int]) -> "Grid3D":
        """The grid of ``shape`` (nx, ny, nz) cells over the same box."""
        return Grid3D(shape[0], shape[1], shape[2], self.lx, self.ly, self.lz)


def interpolate_on_grid(values: np.ndarray, points, new_points) -> np.ndarray:
    """Multilinear interpolation of ``values`` (len(points[0]), len(points[1]), ...) at the grid of points
    ``new_points`` (one 1-D array per axis, as ``points``).

    Linear along the last axis, then along each axis before it (the tensor product is the multilinear
    interpolant). Points outside the old points' range take the value at the nearest edge (no
    extrapolation); linear fields are reproduced exactly inside it.
    """
    out = np.asarray(values, dtype=np.float64)
    for axis in reversed(range(out.ndim)):
        old, new = points[axis], new_points[axis]
        out = np.apply_along_axis(lambda line: np.interp(new, old, line), axis, out)
    return out


def sum_to_nearest(values: np.ndarray, points, new_points, keep) -> np.ndarray:
    """Each value at the grid of ``points`` (one 1-D array per axis) added to the nearest of the grid of
    ``new_points``, restricted to the index ranges ``keep`` (one (first, last) per axis, inclusive): a remap
    that keeps the total sum exactly."""
    def nearest(old, new, kept):
        j = np.searchsorted(new, old)
        j = np.clip(j, 1, new.size - 1)
        j -= (old - new[j - 1]) < (new[j] - old)
        return np.clip(j, kept[0], kept[1])

    index = np.meshgrid(*(nearest(o, n, k) for o, n, k in zip(points, new_points, keep)), indexing="ij")
    out = np.zeros(tuple(n.size for n in new_points))
    np.add.at(out, tuple(index), values)
    return out
