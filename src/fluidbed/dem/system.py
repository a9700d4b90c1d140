"""The DEM engine: particle state (structure of arrays), contact parameters and the time step loop."""

from __future__ import annotations

import time as wallclock
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy.optimize import brentq

from .contact import (CONTACT_LAWS, ContactLaw, contact_duration, contact_law, hertz_contact_duration,
                      steps_per_contact)
from .forces import body_forces, elastic_load, pair_forces, wall_forces
from .integrate import first_invalid, kick_drift
from .neighbors import (CellGrid, build_pair_list, carry_history, max_pair_overlap, permute_rows, sort_by_cell,
                        stripe_bounds, worst_pair_overlap)
from .steps import PARTS as STEP_PARTS
from .steps import dem_steps, dem_steps_serial

__all__ = ["ContactParameters", "DEMSystem", "TimeStepError"]

#: walls in the order used everywhere: x = 0, x = Lx, y = 0, y = Ly, z = 0, z = Lz
WALL_NAMES = ("left", "right", "front", "back", "bottom", "top")

#: the parts of a DEM step whose wall-clock time :attr:`DEMSystem.timing` sums [s]: the first half kick and
#: drift of a call of :meth:`DEMSystem.step` ("integrate"), list rebuilds, the external forcing (the gas
#: coupling's), the body forces with the pair contacts ("pairs") and the pass of the wall contacts, which
#: also makes the step's last half kick and the next step's half kick and drift ("walls",
#: :func:`fluidbed.dem.integrate.walls_kick_drift`). The last three run in one compiled call
#: (:func:`fluidbed.dem.steps.dem_steps`), whose wall time is shared among them by its counter ticks.
TIMED_PARTS = ("integrate", "rebuild", "external", "pairs", "walls")

#: the parts of a list rebuild whose wall-clock time :attr:`DEMSystem.rebuild_timing` sums [s]: the sort by cell,
#: the permutation of the particle arrays, the list build (row fill and packing), the history carried over, and
#: the rest (stripes, positions at the build). They are timed inside the "rebuild" of :data:`TIMED_PARTS`.
REBUILD_PARTS = ("sort", "permute", "build", "carry", "other")


SKIN = 0.4
"""Default Verlet skin of the neighbour list, in largest diameters. In a bubbling bed the fastest
particles trigger the rebuilds; a longer list costs little (its entries that do not touch are cheap),
so a wider skin than the usual 0.1-0.2 d pays: measured in the developed paper bed, wall time per
simulated second at skin 0.2 / 0.3 / 0.4 / 0.6 d: 80 / 81 / 63 / 62 s at K = 32 and
316 / 268 / 259 / 248 s at K = 16 (a 0.2 m slice), BENCHMARKS.md."""

SERIAL_BELOW = 1000
"""Beds of fewer than this many particles per numba thread, and every bed on one thread, run their steps
without parallel regions (:func:`fluidbed.dem.steps.dem_steps_serial`): a region's start costs a few µs, and
a step starts five."""

MAX_CELLS_PER_PARTICLE = 64
MIN_CELL_BOUND = 65536
"""The list build's cell grid has at most max(MAX_CELLS_PER_PARTICLE N, MIN_CELL_BOUND) cells
(:meth:`DEMSystem._cell_grid`). Beds have far fewer (the paper's bed: 0.38 cells per particle at K = 32,
0.48 at K = 16), so only sparse boxes see the bound: the sort of a lone 0.8 mm sphere in a
0.05 x 0.012 x 0.6 m column took 2.7 ms over its 235 000 cells of the contact distance, 0.05 ms over
the 57 000 of the bound (a test's falling sphere rebuilds its list every 30 steps or so)."""


_NO_FORCING = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
"""The arrays :func:`fluidbed.dem.steps.dem_steps` is passed for its forcing when a step has none."""


class TimeStepError(ValueError):
    """A time step too large for the contact law."""


@dataclass(frozen=True)
class ContactParameters:
    """Contact parameters (SI): the law (:data:`fluidbed.dem.contact.CONTACT_LAWS`) and its constants.

    The linear law takes ``stiffness`` [N/m] and ``tangential_stiffness_ratio``; Hertz-Mindlin takes
    ``young_modulus`` [Pa] and ``poisson_ratio`` (walls of the particles' material) and its contact
    duration at ``impact_velocity`` [m/s]. ``wall_restitution``, ``wall_friction`` and ``wall_active``
    have one entry per wall, in the order of :data:`WALL_NAMES`; ``rolling_friction`` (mu_r) is that of
    every contact.
    """

    model: str = "linear"
    stiffness: float = 800.0
    tangential_stiffness_ratio: float = 2.0 / 7.0
    young_modulus: float | None = None
    poisson_ratio: float = 0.3
    impact_velocity: float = 1.0
    restitution: float = 0.9
    friction: float = 0.3
    tangential_damping_ratio: float = 0.5
    rolling_friction: float = 0.0
    wall_restitution: tuple[float, ...] = (0.9,) * 6
    wall_friction: tuple[float, ...] = (0.3,) * 6
    wall_active: tuple[bool, ...] = (True,) * 6

    def __post_init__(self):
        if self.model not in CONTACT_LAWS:
            raise ValueError(f"contact.model: unknown law {self.model!r} (allowed: {', '.join(CONTACT_LAWS)})")
        if self.model == "hertz_mindlin" and self.young_modulus is None:
            raise ValueError("contact.young_modulus: the hertz_mindlin law needs Young's modulus [Pa]")

    @property
    def law(self) -> ContactLaw:
        return CONTACT_LAWS[self.model]

    @property
    def tangential_stiffness(self) -> float:
        return self.stiffness * self.tangential_stiffness_ratio

    def contact_duration(self, mass: float, radius: float, restitution: float | None = None) -> float:
        """Duration of a head-on contact of two spheres of mass ``mass`` [kg] and radius ``radius`` [m]
        (m* = m/2, R* = r/2), restitution e by default [s]; Hertz-Mindlin: the elastic duration at
        ``impact_velocity``."""
        e = self.restitution if restitution is None else restitution
        if self.model == "hertz_mindlin":
            e_star = self.law.parameters(self, e)[0]
            return hertz_contact_duration(0.5 * mass, 0.5 * radius, e_star, self.impact_velocity)
        return contact_duration(self.stiffness, 0.5 * mass, e)

    def overlap_under(self, force: float, radius: float) -> float:
        """Overlap of two spheres of radius ``radius`` [m] pressed together by ``force`` [N] at rest [m]."""
        p0, p1, p2 = self.law.parameters(self, self.restitution)
        r_eff = 0.5 * radius

        def excess(delta):
            return contact_law(self.law.code, delta, r_eff, 1.0, p0, p1, p2)[0] - force

        upper = radius
        while excess(upper) < 0.0:
            upper *= 2.0
        return brentq(excess, 0.0, upper, xtol=1e-15 * radius, rtol=1e-12)

    def steps_per_contact(self, requested: float) -> float:
        """Steps per contact duration of the default step: ``requested``, or more where the smallest
        restitution of the particles and the walls needs it (:func:`fluidbed.dem.contact.steps_per_contact`)."""
        return steps_per_contact(min(self.restitution, *self.wall_restitution), requested)


@dataclass
class DEMSystem:
    """Soft spheres in the box [0, Lx] x [0, Ly] x [0, Lz] with walls, advanced by velocity Verlet.

    Per-particle arrays are kept sorted by neighbour cell (they are permuted at each list
    rebuild); ``ids`` maps each row to the particle's permanent id. Use :meth:`by_id` to read
    arrays in id order.
    """

    box: np.ndarray
    pos: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    contact: ContactParameters = field(default_factory=ContactParameters)
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    dt: float | None = None
    skin: float | None = None
    n_stripes: int = 32

    device = "cpu"
    """Where the particle state lives: "cpu" here, "cuda" for :class:`fluidbed.cuda.dem.CudaDEMSystem`."""

    def __post_init__(self):
        self.box = np.asarray(self.box, dtype=np.float64)
        self.pos = np.ascontiguousarray(self.pos, dtype=np.float64).copy()
        n = self.pos.shape[0]
        self.radius = np.ascontiguousarray(np.broadcast_to(self.radius, (n,)), dtype=np.float64).copy()
        self.density = np.ascontiguousarray(np.broadcast_to(self.density, (n,)), dtype=np.float64).copy()
        self.gravity = np.asarray(self.gravity, dtype=np.float64)
        self.mass = self.density * (4.0 / 3.0) * np.pi * self.radius**3
        self.inv_mass = 1.0 / self.mass
        self.inv_inertia = 1.0 / (0.4 * self.mass * self.radius**2)
        self.vel = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self._last_force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.external_force = np.zeros((n, 3))
        self.external_torque = np.zeros((n, 3))
        self.wall_history = np.zeros((n, 3, 3))
        self.ids = np.arange(n, dtype=np.int64)
        self.attached: dict[str, np.ndarray] = {}
        self.time = 0.0
        self.n_steps = 0
        self.n_rebuilds = 0
        self.timing = dict.fromkeys(TIMED_PARTS, 0.0)
        self.rebuild_timing = dict.fromkeys(REBUILD_PARTS, 0.0)
        c = self.contact
        self._law = c.law.code
        self._params = c.law.parameters(c, c.restitution)
        self._wall_params = np.array([c.law.parameters(c, e) for e in c.wall_restitution], dtype=np.float64)
        self._wall_friction = np.array(c.wall_friction, dtype=np.float64)
        self._wall_active = np.array(c.wall_active, dtype=np.bool_)
        t_c = self.contact_time()
        if self.dt is None:
            self.dt = t_c / c.steps_per_contact(20.0)
        elif self.dt > t_c / 5.0:
            raise TimeStepError(
                f"time.dt: {self.dt:.4g} s is above the stable limit t_c/5 = {t_c / 5:.4g} s "
                f"(contact duration t_c = {t_c:.4g} s of the smallest particle pair)"
            )
        if self.skin is None:
            self.skin = SKIN * 2.0 * float(self.radius.max()) if n else 1e-3
        self._grid = self._cell_grid()
        self.history = np.zeros((0, 3))
        self.row_start = np.zeros(n + 1, dtype=np.int64)
        self.neighbor = np.zeros(0, dtype=np.int32)
        self.stripe_cost = np.zeros(0, dtype=np.int64)
        self.pos_at_build = self.pos.copy()
        self._scratch = np.empty((n, 3))  # three columns of the arrays being permuted at a rebuild
        self._row_capacity = 16  # room per row of the list build (grows to the longest row seen)
        self._reach = self._pair_reach()
        self.rebuild()
        self._compute_forces()

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        return self.pos.shape[0]

    def _cell_grid(self) -> CellGrid:
        """The cell grid of the list build: cells at least the largest contact distance plus the skin, and
        no more of them than ``MAX_CELLS_PER_PARTICLE`` per particle (or ``MIN_CELL_BOUND`` in all). A bed
        has particles enough for the contact distance alone to set the size; in a sparse box (a lone sphere
        falling down a tall column) the bound keeps the sort at each rebuild, which passes
        over every cell, from costing more than the step, and the cells small enough that a few particles
        in one corner of the box still find few candidates."""
        cells = max(MAX_CELLS_PER_PARTICLE * self.n, MIN_CELL_BOUND)
        sparse = (float(np.prod(self.box)) / cells) ** (1.0 / 3.0)
        return CellGrid(self.box, max(2.0 * float(self.radius.max(initial=0.0)) + self.skin, sparse))

    def contact_time(self) -> float:
        """Contact duration t_c of the lightest particle with one like it [s]."""
        if not self.n:
            return self.contact.contact_duration(1.0, 1.0)
        lightest = int(np.argmin(self.mass))
        return self.contact.contact_duration(float(self.mass[lightest]), float(self.radius[lightest]))

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy [J]."""
        inertia = 0.4 * self.mass * self.radius**2
        return float(0.5 * np.sum(self.mass * np.sum(self.vel**2, axis=1))
                     + 0.5 * np.sum(inertia * np.sum(self.omega**2, axis=1)))

    def by_id(self, array: np.ndarray) -> np.ndarray:
        """A per-particle array reordered by permanent particle id."""
        out = np.empty_like(array)
        out[self.ids] = array
        return out

    # ------------------------------------------------------------------ neighbour list
    _PER_PARTICLE = ("pos", "vel", "omega", "radius", "density", "mass", "inv_mass", "inv_inertia",
                     "external_force", "external_torque", "wall_history", "ids", "pos_at_build", "force",
                     "torque")
    _RECOMPUTED = ("pos_at_build", "torque")
    """Per-particle arrays a rebuild inside :meth:`step` need not permute: the positions at the build are
    the positions, and the torques are computed again before they are used (the forces are not: the
    contact law reads the last step's, :meth:`_compute_forces`)."""

    def rebuild(self) -> None:
        """Sort particles by cell, rebuild the half pair list and carry the contact history over."""
        clock = wallclock.perf_counter()
        self._rebuild(permute_all=True)
        self._tick("rebuild", clock)

    def _rebuild(self, permute_all: bool) -> None:
        clock = wallclock.perf_counter()
        perm, cell_start = sort_by_cell(self.pos, self._grid)
        clock = self._tick_rebuild("sort", clock)
        n = self.n
        names = [k for k in self._PER_PARTICLE if permute_all or k not in self._RECOMPUTED]
        for name in names:
            a = getattr(self, name)
            if not (a.flags.c_contiguous and a.flags.writeable):
                a = np.array(a, order="C")
                setattr(self, name, a)
            self._permute(a, perm)
        for array in self.attached.values():
            self._permute(array, perm)
        clock = self._tick_rebuild("permute", clock)
        row_start, neighbor = build_pair_list(self.pos, self.radius, self.skin, self._grid, cell_start,
                                              self._row_capacity)
        if n:
            self._row_capacity = max(self._row_capacity, int(np.diff(row_start).max()))
        clock = self._tick_rebuild("build", clock)
        history = np.empty((neighbor.shape[0], 3))
        carry_history(perm, row_start, neighbor, self.row_start, self.neighbor, self.history, history)
        clock = self._tick_rebuild("carry", clock)
        self.row_start, self.neighbor, self.history = row_start, neighbor, history
        self.stripes = stripe_bounds(cell_start, self._grid, self.n_stripes)
        self._keep_stripe_cost()
        self.pos_at_build = self.pos.copy()
        self._list_skin = self.skin
        self.n_rebuilds += 1
        self._tick_rebuild("other", clock)

    def _tick_rebuild(self, part: str, since: float) -> float:
        """Add the wall-clock time since ``since`` to ``rebuild_timing[part]``; returns now [s]."""
        now = wallclock.perf_counter()
        self.rebuild_timing[part] += now - since
        return now

    def _keep_stripe_cost(self) -> None:
        """Keep each stripe's cost of its last pair loop (counter ticks) where the number of stripes is unchanged: a
        stripe holds the same share of the particles after a rebuild, so about the same part of the bed, and the pair
        loop balances its threads by these costs (:func:`fluidbed.dem.forces.pair_forces`)."""
        if self.stripe_cost.shape[0] != self.stripes.shape[0] - 1:
            self.stripe_cost = np.zeros(self.stripes.shape[0] - 1, dtype=np.int64)

    def _permute(self, array: np.ndarray, perm: np.ndarray) -> None:
        """array[i] = array[perm[i]] in place (rows of any shape)."""
        rows = array.reshape(self.n, -1)
        if array.dtype == np.float64:
            permute_rows(rows, perm, self._scratch)
        else:
            rows[:] = rows[perm]

    def _pair_reach(self) -> float:
        """v_max dt: a bound on |v_n| dt / 2 of every pair, farther than which a pair is not in contact [m]."""
        return float(np.sqrt(np.max(np.sum(self.vel**2, axis=1), initial=0.0))) * self.dt

    def invalid_particle(self) -> tuple[int, str] | None:
        """(row, what) of the first particle with a non-finite position or velocity ("non-finite") or
        outside the box ("outside"); None when all are valid."""
        non_finite, outside = first_invalid(self.pos, self.vel, self.box)
        if non_finite < self.n:
            return int(non_finite), "non-finite"
        if outside < self.n:
            return int(outside), "outside"
        return None

    def synchronize(self) -> None:
        """Wait until the work queued on the device is done (nothing to wait for on the CPU)."""

    def max_overlap(self) -> float:
        """Largest overlap / (2 r_min) over the pairs of the list [-]."""
        return float(max_pair_overlap(self.pos, self.radius, self.row_start, self.neighbor))

    def worst_overlap(self) -> tuple[int, int, float]:
        """(i, j, overlap / (2 r_min)) of the most overlapping pair of the list."""
        i, j, frac = worst_pair_overlap(self.pos, self.radius, self.row_start, self.neighbor)
        return int(i), int(j), float(frac)

    def wall_normal_load(self, wall: int) -> float:
        """Elastic normal force of wall ``wall`` (index in :data:`WALL_NAMES`) on the particles [N]: the
        law's F_el(delta_i) summed over the spheres touching it, delta_i = r_i - x_i (or x_i + r_i - L).

        The dashpot part is left out: its time integral over a contact is the integral of eta_n over the
        change of the overlap, zero over a whole contact, so over a long time the time mean of this is
        that of the whole normal force (docs/physics.md section 1). At rest it is the whole force.
        """
        axis = wall // 2
        x = self.pos[:, axis]
        overlap = self.radius - x if wall % 2 == 0 else x + self.radius - self.box[axis]
        p0, p1, p2 = self._wall_params[wall]
        return float(elastic_load(self._law, p0, p1, p2, overlap, self.radius))

    def attach(self, name: str, array: np.ndarray) -> np.ndarray:
        """Register a per-particle array (first axis N) that is permuted with the particles at each rebuild."""
        if array.shape[0] != self.n:
            raise ValueError(f"attached array {name!r} must have {self.n} rows, got {array.shape[0]}")
        self.attached[name] = array
        return array

    # ------------------------------------------------------------------ time stepping
    def _compute_forces(self) -> None:
        """The forces and torques at the current positions; the last step's forces, which the contact law
        needs (:mod:`fluidbed.dem.contact`), are kept in a second buffer that the two swap with."""
        self._body_and_pair_forces()
        c = self.contact
        clock = wallclock.perf_counter()
        wall_forces(self.pos, self.vel, self.omega, self.radius, self.mass, self._last_force, self.box,
                    self._wall_active, self._wall_params, self._wall_friction, self._law, c.tangential_damping_ratio,
                    c.rolling_friction, self.dt, self.wall_history, self.force, self.torque)
        self._tick("walls", clock)

    def _body_and_pair_forces(self) -> None:
        """The forces and torques of :meth:`_compute_forces` but for the walls'."""
        c = self.contact
        clock = wallclock.perf_counter()
        last = self.force
        self.force, self._last_force = self._last_force, last
        body_forces(self.mass, self.gravity, self.external_force, self.external_torque, self.force, self.torque)
        p0, p1, p2 = self._params
        pair_forces(self.pos, self.vel, self.omega, self.radius, self.inv_mass, self.row_start, self.neighbor,
                    last, self.history, self.stripes, self.stripe_cost, numba.get_num_threads(), self._law, p0, p1, p2,
                    c.tangential_damping_ratio, c.friction, c.rolling_friction, self._reach, self.dt, self.force,
                    self.torque)
        self._tick("pairs", clock)

    def _tick(self, part: str, since: float) -> float:
        """Add the wall-clock time since ``since`` to ``timing[part]``; returns now [s]."""
        now = wallclock.perf_counter()
        self.timing[part] += now - since
        return now

    def step(self, n_steps: int = 1, external: tuple[np.ndarray, ...] | None = None) -> None:
        """Advance ``n_steps`` steps of ``dt``; ``external`` = (c, u, F, impulse), when given, is the forcing of
        every step: external_force = c (u - v) + F on each particle, and its drag part times dt added to impulse
        (:func:`fluidbed.gas.particle_forces.gas_force`: c (N,) [kg/s], u and F (N, 3), or (N, 2) of (x, z))."""
        if n_steps < 1:
            return
        c = self.contact
        clock = wallclock.perf_counter()
        moved_sq, speed_sq = kick_drift(self.pos, self.vel, self.omega, self.force, self.torque, self.inv_mass,
                                        self.inv_inertia, 0.5 * self.dt, self.dt, self.pos_at_build)
        clock = self._tick("integrate", clock)
        forcing = (external is not None,) + tuple(external if external is not None else _NO_FORCING)
        threads = numba.get_num_threads()
        if threads < 2 or self.n < SERIAL_BELOW * threads:
            steps, threads = dem_steps_serial, 1
        else:
            steps = dem_steps
        p0, p1, p2 = self._params
        counts = np.zeros(len(STEP_PARTS), dtype=np.int64)
        done = 0
        while done < n_steps:
            if moved_sq > (0.5 * self._list_skin) ** 2:  # a pair may have come within reach unlisted
                self._rebuild(permute_all=False)
                moved_sq = 0.0
                clock = self._tick("rebuild", clock)
            counts[:] = 0
            particles = (self.pos, self.vel, self.omega, self.radius, self.mass, self.inv_mass, self.inv_inertia,
                         self.gravity, self.force, self._last_force, self.torque, self.external_force,
                         self.external_torque, self.pos_at_build)
            pairs = (self.row_start, self.neighbor, self.history, self.stripes, self.stripe_cost, threads, self._law, p0,
                     p1, p2, c.tangential_damping_ratio, c.friction, c.rolling_friction)
            walls = (self.box, self._wall_active, self._wall_params, self._wall_friction, self.wall_history)
            reached, moved_sq, speed_sq, self._reach, self.time, swapped = steps(
                done, n_steps, (0.5 * self._list_skin) ** 2, moved_sq, speed_sq, self.time, self.dt, particles, pairs,
                walls, forcing, counts)
            if swapped:
                self.force, self._last_force = self._last_force, self.force
            self.n_steps += reached - done
            done = reached
            now = wallclock.perf_counter()
            self._book(now - clock, counts)
            clock = now

    def _book(self, wall: float, counts: np.ndarray) -> None:
        """Share ``wall`` seconds of a call of :func:`dem_steps` among its parts in proportion to their counter
        ticks (all of it to "pairs" where the processor gives no counter)."""
        total = int(counts.sum())
        if total <= 0:
            self.timing["pairs"] += wall
            return
        for part, count in zip(STEP_PARTS, counts):
            self.timing[part] += wall * int(count) / total

    # ------------------------------------------------------------------ checkpoints
    _STATE = _PER_PARTICLE + ("row_start", "neighbor", "history", "stripes")

    def state_dict(self) -> dict[str, np.ndarray | float | int]:
        """Every array and counter needed to continue exactly (copies)."""
        out: dict[str, np.ndarray | float | int] = {k: getattr(self, k).copy() for k in self._STATE}
        out.update(time=self.time, n_steps=self.n_steps, n_rebuilds=self.n_rebuilds, dt=self.dt, skin=self._list_skin)
        return out

    def load_state_dict(self, state: dict) -> None:
        """Restore a state written by :meth:`state_dict` (same particle count and parameters)."""
        for k in self._STATE:
            setattr(self, k, np.array(state[k], order="C", copy=True))
        self.time = float(state["time"])
        self.n_steps = int(state["n_steps"])
        self.n_rebuilds = int(state["n_rebuilds"])
        self.dt = float(state["dt"])
        self._list_skin = float(state["skin"])  # (the next rebuild takes this engine's skin)
        self._keep_stripe_cost()

    def bytes_per_particle(self) -> float:
        """Memory held by the engine's arrays per particle [B]."""
        total = sum(getattr(self, k).nbytes for k in self._STATE) + self._scratch.nbytes + self._last_force.nbytes
        return total / max(self.n, 1)

