"""Gas phase: staggered grid, drag laws, particle-grid mapping, volume-averaged solver."""

from .drag import (
    DRAG_LAW_REGISTRY,
    DRAG_LAWS,
    DragLaw,
    beta,
    beta_beetstra,
    beta_di_felice,
    beta_gidaspow,
    drag_coefficient_per_volume,
    drag_law_code,
    terminal_velocity,
)
from .grid import Grid2D, Grid3D
from .solver import GasSolver, GasSolverDivergence, face_void_fraction
from .solver3d import GasSolver3D, face_void_fraction_3d
from .void_fraction import (
    CellSmoother,
    interpolate_cells_to_particles,
    interpolate_faces_to_particles,
    particle_volume_to_grid,
    spread_particles_to_cells,
    spread_particles_to_faces,
    void_fraction,
)
from .void_fraction3d import (
    interpolate_cells_to_particles_3d,
    interpolate_faces_to_particles_3d,
    spread_particles_to_cells_3d,
    spread_particles_to_faces_3d,
    void_fraction_3d,
)

__all__ = [
    "CellSmoother",
    "DRAG_LAW_REGISTRY",
    "DRAG_LAWS",
    "DragLaw",
    "GasSolver",
    "GasSolver3D",
    "GasSolverDivergence",
    "Grid2D",
    "Grid3D",
    "beta",
    "beta_beetstra",
    "beta_di_felice",
    "beta_gidaspow",
    "drag_coefficient_per_volume",
    "drag_law_code",
    "face_void_fraction",
    "face_void_fraction_3d",
    "interpolate_cells_to_particles",
    "interpolate_cells_to_particles_3d",
    "interpolate_faces_to_particles",
    "interpolate_faces_to_particles_3d",
    "particle_volume_to_grid",
    "spread_particles_to_cells",
    "spread_particles_to_cells_3d",
    "spread_particles_to_faces",
    "spread_particles_to_faces_3d",
    "terminal_velocity",
    "void_fraction",
    "void_fraction_3d",
]
