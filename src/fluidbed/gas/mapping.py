"""The particle-grid mappings the coupling uses, behind one interface for the 2-D and the 3-D grid.

:func:`grid_mapping` gives, for a :class:`fluidbed.gas.grid.Grid2D` (x, z over a slab) or a
:class:`fluidbed.gas.grid.Grid3D`, an object with

* ``void_fraction(pos, radius, eps_min)``: the cells' void fraction [-];
* ``cells_to_particles(field, pos)``: a cell field at the particles, (N,);
* ``faces_to_particles(faces, pos)``: a staggered field (one face array per solved velocity
  component, in the order of ``grid.axes``) at the particles, (N, len(grid.axes));
* ``particles_to_faces(columns, pos)``: the transpose, per-particle values (one (N,) column per
  component) summed onto the faces, a tuple of face arrays.

The mappings themselves are those of :mod:`fluidbed.gas.void_fraction` (bilinear) and
:mod:`fluidbed.gas.void_fraction3d` (trilinear); this module only gives them one shape, so that the
coupling is written once for both grids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import Grid2D, Grid3D
from .void_fraction import (interpolate_cells_to_particles, interpolate_faces_to_particles, spread_particles_to_faces,
                            void_fraction)
from .void_fraction3d import (interpolate_cells_to_particles_3d, interpolate_faces_to_particles_3d,
                              spread_particles_to_faces_3d, void_fraction_3d)

__all__ = ["grid_mapping", "PlaneMapping", "VolumeMapping"]


@dataclass(frozen=True)
class PlaneMapping:
    """The mappings of a 2-D (x, z) grid: components (x, z)."""

    grid: Grid2D

    def void_fraction(self, pos, radius, eps_min: float) -> np.ndarray:
        return void_fraction(pos, radius, self.grid, eps_min)

    def cells_to_particles(self, field, pos) -> np.ndarray:
        return interpolate_cells_to_particles(field, pos, self.grid)

    def faces_to_particles(self, faces, pos) -> np.ndarray:
        return interpolate_faces_to_particles(*faces, pos, self.grid)

    def particles_to_faces(self, columns, pos) -> tuple[np.ndarray, ...]:
        return spread_particles_to_faces(*columns, pos, self.grid)


@dataclass(frozen=True)
class VolumeMapping:
    """The mappings of a 3-D grid: components (x, y, z)."""

    grid: Grid3D

    def void_fraction(self, pos, radius, eps_min: float) -> np.ndarray:
        return void_fraction_3d(pos, radius, self.grid, eps_min)

    def cells_to_particles(self, field, pos) -> np.ndarray:
        return interpolate_cells_to_particles_3d(field, pos, self.grid)

    def faces_to_particles(self, faces, pos) -> np.ndarray:
        return interpolate_faces_to_particles_3d(*faces, pos, self.grid)

    def particles_to_faces(self, columns, pos) -> tuple[np.ndarray, ...]:
        return spread_particles_to_faces_3d(np.stack(columns, axis=1), pos, self.grid)


def grid_mapping(grid: Grid2D | Grid3D) -> PlaneMapping | VolumeMapping:
    """The mappings of ``grid``."""
    if isinstance(grid, Grid3D):
        return VolumeMapping(grid)
    if isinstance(grid, Grid2D):
        return PlaneMapping(grid)
    raise TypeError(f"not a gas grid: {type(grid).__name__}")
