"""CFD-DEM coupling: the gas-particle force exchange and the time loop of a :class:`Simulation`.

One gas step of length n dt_DEM (docs/method.md, "One coupled step"; n from the gas step's stability
bound, :meth:`GasCoupling.substeps`):

1. void fraction eps from the particles (CIC, :mod:`fluidbed.gas.void_fraction`), smoothed over the
   case's ``gas.smoothing_length`` when it is > 0 (:class:`fluidbed.gas.void_fraction.CellSmoother`);
2. per particle the drag coefficient c_i = beta/(1 - eps) V_p (paper eq. 10, with the gas
   velocity and eps interpolated to the particle), spread onto the faces as the implicit
   coefficient B = sum w c / V_cell and target B V = sum w c v / V_cell;
3. the gas step (drag implicit), with the explicit correction of the previous interval;
4. n DEM steps, each particle feeling F = c_i (u_p - v_i) - V_p grad p (the gas velocity and
   pressure gradient of the new gas state at the particle);
5. the drag impulse the particles actually received is spread back to the faces: what the gas
   booked in step 3 and what the particles got differ only because v changed during the
   sub-steps, and that difference enters the next gas step as an explicit source, so the
   momentum exchanged balances to round-off over the run. The share that falls on faces of
   fixed velocity (the distributor, the side walls) is supplied by those boundaries and
   booked separately.

An advance may stop after some of the n DEM steps (a run's end, a frame's time): the gas step is
then in progress (:attr:`GasCoupling.in_gas_step`), and what it needs is part of the state.
"""

from __future__ import annotations

import time

import numpy as np

from .dem.system import DEMSystem
from .gas.drag import drag_law_code
from .gas.grid import Grid2D, Grid3D, interpolate_on_grid, sum_to_nearest
from .gas.mapping import grid_mapping
from .gas.particle_forces import apply_gas_forces, particle_drag_coefficients
from .gas.solver import GasSolver, face_void_fraction
from .gas.solver3d import GasSolver3D, face_void_fraction_3d
from .gas.void_fraction import CellSmoother

GAS_CFL = 0.5
"""Fraction of the explicit gas step's monotonicity bound that a gas step takes (see GasSolver.max_stable_dt)."""

__all__ = ["GasCoupling", "GAS_CFL", "CpuParticles"]


class CpuParticles:
    """The particle side of the coupling on the CPU: per-particle arrays attached to the DEM system
    (permuted with it at each rebuild) and the grid mappings of :mod:`fluidbed.gas.mapping` (the 2-D or
    the 3-D grid's).

    :class:`fluidbed.cuda.coupling.CudaParticles` is the same interface on the GPU. Per-particle
    arrays are whatever the backend holds (NumPy here); grid fields are always NumPy. A face field is a
    tuple of face arrays, one per velocity component the gas solves (``grid.axes``).
    """

    def __init__(self, dem: DEMSystem, grid: Grid2D | Grid3D):
        self.dem = dem
        self.grid = grid

    def array(self, name: str, shape: tuple[int, ...]):
        """A zeroed per-particle array of ``shape`` (first axis N) that follows the particles."""
        return self.dem.attach(name, np.zeros(shape))

    def void_fraction(self, eps_min: float) -> np.ndarray:
        return grid_mapping(self.grid).void_fraction(self.dem.pos, self.dem.radius, eps_min)

    def cells_to_particles(self, field: np.ndarray, out) -> None:
        """out (N,) = the cell-centred field at the particles (bi- or trilinear)."""
        out[:] = grid_mapping(self.grid).cells_to_particles(field, self.dem.pos)

    def faces_to_particles(self, faces, out, scale_by_volume: bool = False, divide_by=None) -> None:
        """out (N, components) = the face field at the particles, times V_p if ``scale_by_volume``, / ``divide_by``."""
        out[:] = grid_mapping(self.grid).faces_to_particles(faces, self.dem.pos)
        if scale_by_volume:
            out *= (4.0 / 3.0 * np.pi * self.dem.radius**3)[:, None]
        if divide_by is not None:
            out /= divide_by[:, None]

    def drag_coefficients(self, law, eps_p, u_p, factor, rho_f, mu, out) -> None:
        particle_drag_coefficients(law, eps_p, u_p, self.dem.vel, self.dem.radius, factor, rho_f, mu, out)

    def spread_drag(self, coef):
        """(B, BV): sums of w c and of w c v over the particles onto the faces of each component [kg/s, N]."""
        dem, mapping = self.dem, grid_mapping(self.grid)
        axes = self.grid.axes
        return (mapping.particles_to_faces([coef] * len(axes), dem.pos),
                mapping.particles_to_faces([coef * dem.vel[:, a] for a in axes], dem.pos))

    def spread_impulse(self, impulse):
        """The per-particle impulse [N s] on the faces of each component, and its total (3,)."""
        got = grid_mapping(self.grid).particles_to_faces([impulse[:, a] for a in self.grid.axes], self.dem.pos)
        return got, impulse.sum(axis=0)

    def zero(self, array) -> None:
        array[:] = 0.0

    def to_host(self, array) -> np.ndarray:
        """A NumPy copy of a per-particle array."""
        return np.array(array)

    def set(self, array, values) -> None:
        """Fill a per-particle array with ``values`` (a NumPy array of its shape)."""
        array[:] = values

    def gas_forces(self, coef, u_p, pressure_force, impulse) -> None:
        dem = self.dem
        apply_gas_forces(coef, u_p, pressure_force, dem.vel, dem.dt, dem.external_force, impulse)


class GasCoupling:
    """The gas phase of a run and its two-way coupling with a :class:`DEMSystem`.

    Parameters: the DEM system, the gas grid (a :class:`Grid2D` over a slab or a :class:`Grid3D`), the
    gas solver of that grid (:class:`GasSolver`, :class:`GasSolver3D`), the drag law name, the
    diameter ratio d_drag/d, the void-fraction floor, the number of DEM steps per gas
    step (0: from the gas step's stability bound at ``GAS_CFL``, at most ``max_substeps``),
    the void fraction's smoothing length [m] (0: the cloud-in-cell field as it is), and the
    particle side of the coupling (the device's, :meth:`fluidbed.device.Device.particles`; default
    :class:`CpuParticles`).

    Face quantities (the drag momentum booked, pending, per face) are tuples with one array per
    velocity component the gas solves, in the order of ``grid.axes``; the cumulative balances are
    vectors of those components.
    """

    def __init__(self, dem: DEMSystem, grid: Grid2D | Grid3D, solver: GasSolver | GasSolver3D, drag: str,
                 drag_diameter_factor: float, eps_min: float, coupling_interval: int = 0,
                 max_substeps: int = 100, smoothing_length: float = 0.0, particles=None):
        self.dem = dem
        self.grid = grid
        self.solver = solver
        self.law = drag_law_code(drag)
        self.drag_diameter_factor = float(drag_diameter_factor)
        self.eps_min = float(eps_min)
        self.coupling_interval = int(coupling_interval)
        self.max_substeps = int(max_substeps)
        self.smoothing_length = float(smoothing_length)
        self._smoother = None
        n = dem.n
        m = len(grid.axes)
        self.particles = CpuParticles(dem, grid) if particles is None else particles
        self.coef = self.particles.array("drag_coefficient", (n,))
        self.eps_p = self.particles.array("void_fraction", (n,))
        self.u_p = self.particles.array("gas_velocity", (n, m))
        self.pressure_force = self.particles.array("pressure_force", (n, m))
        self.impulse = self.particles.array("drag_impulse", (n, 3))
        self.correction = _zero_faces(grid)  # pending drag momentum for the gas [N s] per face
        self.steps_left = 0  # DEM steps left of the gas step in progress
        self.booked = _zero_faces(grid)  # drag momentum the gas took in the gas step in progress [N s]
        self.exchanged_particles = np.zeros(3)  # cumulative drag impulse on the particles [N s] (x, y, z)
        self.exchanged_gas = np.zeros(m)  # cumulative drag momentum given to the gas [N s] (grid.axes)
        self.exchanged_boundaries = np.zeros(m)  # taken by the fixed-velocity faces [N s] (grid.axes)
        self.solver.eps = self.void_fraction()
        self.timing = {"coupling": 0.0, "gas": 0.0, "dem": 0.0}  # wall-clock seconds spent in each part
        # faces the gas solver integrates: interior faces of each axis, z-faces above the distributor
        self.solved = _solved_faces(grid)
        self._step_grid = None  # the grid of the gas step in progress, when a branch changed the grid in it

    def void_fraction(self) -> np.ndarray:
        """The gas's void fraction of the particles as they are now, on the cells [-]: cloud in cell, smoothed
        over ``smoothing_length`` when it is > 0 (the smoothing keeps the solids volume; the floor
        ``eps_min`` comes after it)."""
        if self.smoothing_length == 0.0:
            return self.particles.void_fraction(self.eps_min)
        if self._smoother is None or self._smoother.shape != self.grid.shape:
            self._smoother = CellSmoother(self.grid, self.smoothing_length)
        return np.clip(self._smoother(self.particles.void_fraction(0.0)), self.eps_min, 1.0)

    def substeps(self) -> int:
        """DEM steps in the next gas step: the case's coupling interval, or as many as the gas step's
        stability bound :meth:`GasSolver.max_stable_dt` at ``GAS_CFL`` allows (1 to ``max_substeps``)."""
        if self.coupling_interval > 0:
            return self.coupling_interval
        n = int(self.solver.max_stable_dt(cfl=GAS_CFL) / self.dem.dt)
        return max(1, min(self.max_substeps, n))

    @property
    def in_gas_step(self) -> bool:
        """True between two gas steps' ends: :meth:`advance` stopped inside a gas step (``max_steps``)."""
        return self.steps_left > 0

    def advance(self, move_particles: bool = True, max_steps: int | None = None) -> float:
        """The rest of the gas step in progress, or one new gas step, with its DEM sub-steps -- at most
        ``max_steps`` of them (the gas step then stays in progress); returns the time advanced [s].

        ``move_particles=False`` holds the particles fixed (a frozen packed bed): the gas step
        is taken and the particle forces are computed, but the DEM is not advanced.
        """
        dem = self.dem
        clock = time.perf_counter()
        if self.steps_left == 0:
            clock = self._begin_gas_step(clock)
        n = self.steps_left if max_steps is None else max(1, min(self.steps_left, int(max_steps)))
        if move_particles:
            dem.step(n, external=(self.coef, self.u_p, self.pressure_force, self.impulse))
        else:
            for _ in range(n):
                self.particles.gas_forces(self.coef, self.u_p, self.pressure_force, self.impulse)
            dem.time += n * dem.dt
        self.steps_left -= n
        clock = self._tick("dem", clock)
        if self.steps_left == 0:
            self._end_gas_step(clock)
        return n * dem.dt

    def _begin_gas_step(self, clock: float) -> float:
        """Steps 1-3 of the module docstring and the particle forces of the new gas state."""
        dem, grid, solver = self.dem, self.grid, self.solver
        n_sub = self.substeps()
        dt_gas = n_sub * dem.dt
        volume = grid.cell_volume
        particles = self.particles
        eps = self.void_fraction()
        particles.cells_to_particles(eps, self.eps_p)
        self._gas_velocity_at_particles(self.u_p)
        particles.drag_coefficients(self.law, self.eps_p, self.u_p, self.drag_diameter_factor, solver.rho_f,
                                    solver.mu, self.coef)
        b, bv = particles.spread_drag(self.coef)
        b = tuple(f / volume for f in b)
        bv = tuple(f / volume for f in bv)
        source = tuple(f / (volume * dt_gas) for f in self.correction)
        clock = self._tick("coupling", clock)
        solver.step(dt_gas, eps, B=b, BV=bv, S=source)
        clock = self._tick("gas", clock)
        # what the gas took from the drag this step [N s per face], on the faces it solves
        self.booked = tuple(np.where(solved, (bv_c - b_c * q) * volume * dt_gas, 0.0)
                            for solved, b_c, bv_c, q in zip(self.solved, b, bv, solver.velocities))
        self.exchanged_gas += [(booked + np.where(solved, correction, 0.0)).sum()
                               for booked, solved, correction in zip(self.booked, self.solved, self.correction)]

        self._gas_velocity_at_particles(self.u_p)  # solver.eps is now eps, particles unmoved
        particles.faces_to_particles(solver.neg_grad_p_faces(), self.pressure_force, scale_by_volume=True)
        particles.zero(self.impulse)
        self.steps_left = n_sub
        return self._tick("coupling", clock)

    def _end_gas_step(self, clock: float) -> None:
        """Step 5 of the module docstring: the particles' drag impulse against what the gas booked (on the
        grid the gas step began on: a branch onto another grid finishes its source's step first)."""
        grid, step_grid = self.grid, self._step_grid or self.grid
        self.particles.grid = step_grid
        try:
            got, total = self.particles.spread_impulse(self.impulse)
        finally:
            self.particles.grid = grid
        self.exchanged_particles += total
        # the gas must lose what the particles gained: the residual goes into the next step.
        # On the faces of fixed velocity (walls, distributor) the boundary supplies it.
        solved = _solved_faces(step_grid)
        correction = tuple(np.where(s, -g - b, 0.0) for s, g, b in zip(solved, got, self.booked))
        self.exchanged_boundaries -= [g[~s].sum() for s, g in zip(solved, got)]
        if self._step_grid is not None:
            correction = _remap_faces(correction, step_grid, grid)
            self._step_grid = None
            self.booked = _zero_faces(grid)
        self.correction = correction
        self._tick("coupling", clock)

    def _tick(self, part: str, since: float) -> float:
        now = time.perf_counter()
        self.timing[part] += now - since
        return now

    def _gas_velocity_at_particles(self, out) -> None:
        """Interstitial gas velocity (the solved components) at the particles [m/s] into ``out``: the
        superficial velocity eps_f u interpolated from the faces, divided by the particle's void fraction.

        The superficial velocity is continuous where eps jumps (at the bed surface and bubble
        edges continuity keeps eps u smooth while u = U/eps jumps), so this gives the top layer
        of a bed the interstitial velocity U/eps of its own cell instead of a blend with the
        freeboard's.
        """
        solver = self.solver
        superficial = tuple(e * q for e, q in zip(solver.face_void_fractions(), solver.velocities))
        self.particles.faces_to_particles(superficial, out, divide_by=self.eps_p)

    def momentum_balance(self) -> dict[str, np.ndarray]:
        """Cumulative drag momentum of each solved component ((x, z) in 2-D, (x, y, z) in 3-D) [N s]: on
        the particles, to the gas, pending for the gas, and taken by the fixed-velocity boundary faces.
        The four sum to zero to round-off.

        Inside a gas step the particles' impulse so far counts as theirs, and what the gas booked for
        the whole step less that impulse is pending."""
        axes = list(self.grid.axes)
        particles = self.exchanged_particles[axes].copy()
        if self.in_gas_step:
            partial = self.particles.to_host(self.impulse).sum(axis=0)[axes]
            particles += partial
            pending = -np.array([b.sum() for b in self.booked]) - partial
        else:
            pending = np.array([c.sum() for c in self.correction])
        return {"particles": particles, "gas": self.exchanged_gas.copy(), "pending": pending,
                "boundaries": self.exchanged_boundaries.copy()}

    _IN_STEP = ("coef", "u_p", "pressure_force", "impulse")
    """Per-particle arrays a gas step in progress needs (with the booked momentum)."""

    def state_dict(self) -> dict:
        names = self.grid.velocity_names
        state = {**{f"correction_{c}": a.copy() for c, a in zip(names, self.correction)},
                 "exchanged_particles": self.exchanged_particles.copy(),
                 "exchanged_gas": self.exchanged_gas.copy(), "exchanged_boundaries": self.exchanged_boundaries.copy(),
                 "steps_left": self.steps_left,
                 **{f"gas_{k}": v for k, v in self.solver.state_dict().items()}}
        if self.in_gas_step:
            state.update({f"booked_{c}": a.copy() for c, a in zip(names, self.booked)})
            state.update({k: self.particles.to_host(getattr(self, k)) for k in self._IN_STEP})
        return state

    def load_state_dict(self, state: dict, regrid: bool = False) -> None:
        """Restore a :meth:`state_dict`. ``regrid``: a state of another grid over the same domain is moved
        onto this one (:func:`regrid_gas_state`; the pending drag momentum goes to the nearest solved face,
        so the momentum balance still closes); the particles must be loaded first."""
        names = self.grid.velocity_names
        if ("correction_v" in state) != (len(names) == 3):
            raise ValueError(f"the state is not of a {'3-D' if len(names) == 3 else '2-D'} gas")
        gas = {k[4:]: v for k, v in state.items() if k.startswith("gas_")}
        correction = tuple(np.array(state[f"correction_{c}"]) for c in names)
        old_shape = np.shape(gas["p"])
        self.steps_left = int(state.get("steps_left", 0))
        self._step_grid = None
        if regrid and old_shape != self.grid.shape:
            new = self.grid
            old = new.with_shape(old_shape)
            gas = regrid_gas_state(gas, old, new, self.void_fraction())
            if not self.in_gas_step:  # (a step in progress ends on the old grid; its correction moves then)
                correction = _remap_faces(correction, old, new)
        self.correction = correction
        if self.in_gas_step:
            self.booked = tuple(np.array(state[f"booked_{c}"]) for c in names)
            if self.booked[-1].shape != self.grid.face_shapes[-1]:  # begun on the grid of the branch's source
                *rest, nz1 = self.booked[-1].shape
                shape = (*rest, nz1 - 1)
                if not regrid:
                    raise ValueError(f"the state's gas step in progress is of a {' x '.join(map(str, shape))} grid")
                self._step_grid = self.grid.with_shape(shape)
            for k in self._IN_STEP:
                self.particles.set(getattr(self, k), state[k])
        self.exchanged_particles = np.array(state["exchanged_particles"])
        self.exchanged_gas = np.array(state["exchanged_gas"])
        self.exchanged_boundaries = np.array(state["exchanged_boundaries"])
        self.solver.load_state_dict(gas)


def _zero_faces(grid: Grid2D | Grid3D) -> tuple[np.ndarray, ...]:
    return tuple(np.zeros(shape) for shape in grid.face_shapes)


def _solved_ranges(grid: Grid2D | Grid3D, component: int) -> list[tuple[int, int]]:
    """The faces of velocity component ``component`` (its index among the grid's axes) that the gas solver
    integrates, as an inclusive index range along each axis: along its own axis the interior faces of a
    horizontal component, every face above the distributor (the outlet's included) of the vertical one;
    every face along the other axes."""
    last = len(grid.shape) - 1
    return [((1, n) if component == last else (1, n - 1)) if b == component else (0, n - 1)
            for b, n in enumerate(grid.shape)]


def _solved_faces(grid: Grid2D | Grid3D) -> tuple[np.ndarray, ...]:
    """Masks of the faces the gas solver integrates (:func:`_solved_ranges`), one per velocity component."""
    masks = []
    for c, shape in enumerate(grid.face_shapes):
        mask = np.zeros(shape, dtype=bool)
        mask[tuple(slice(first, last + 1) for first, last in _solved_ranges(grid, c))] = True
        masks.append(mask)
    return tuple(masks)


def _face_points(grid: Grid2D | Grid3D, component: int) -> tuple[np.ndarray, ...]:
    """The coordinates of the faces of velocity component ``component`` (its index among the grid's axes) along
    each of the grid's axes [m]: the faces along its own axis, the cell centres along the others."""
    return tuple(grid.faces(b) if b == component else grid.centres(b) for b in range(len(grid.shape)))


def _remap_faces(on_faces, old: Grid2D | Grid3D, new: Grid2D | Grid3D) -> tuple[np.ndarray, ...]:
    """Momentum per face [N s] of grid ``old`` summed onto the nearest solved face (:func:`_solved_ranges`) of grid
    ``new`` (totals kept)."""
    return tuple(sum_to_nearest(values, _face_points(old, c), _face_points(new, c), _solved_ranges(new, c))
                 for c, values in enumerate(on_faces))


def regrid_gas_state(gas: dict, old: Grid2D | Grid3D, new: Grid2D | Grid3D, eps: np.ndarray) -> dict:
    """The gas state {u, (v,) w, p, eps} of grid ``old`` moved onto grid ``new`` (same domain), where the void
    fraction is ``eps`` (from the particles, on ``new``).

    The superficial velocities eps_f u (continuous across void-fraction jumps) and the pressure are
    interpolated multilinearly (:func:`fluidbed.gas.grid.interpolate_on_grid`); the velocities are the
    superficial ones over the new face void fractions. The next gas step's projection makes the field
    divergence-consistent on the new grid. (A 3-D gas's pressure solver starts afresh on the new grid.)
    """
    faces = face_void_fraction_3d if isinstance(new, Grid3D) else face_void_fraction
    old_faces, new_faces = faces(np.asarray(gas["eps"])), faces(eps)
    out = {name: interpolate_on_grid(f_old * gas[name], _face_points(old, c), _face_points(new, c)) / f_new
           for c, (name, f_old, f_new) in enumerate(zip(new.velocity_names, old_faces, new_faces))}
    cells = [tuple(g.centres(b) for b in range(len(g.shape))) for g in (old, new)]
    return {**out, "p": interpolate_on_grid(np.asarray(gas["p"]), *cells), "eps": eps,
            "plenum_pressure": gas.get("plenum_pressure", np.nan)}
