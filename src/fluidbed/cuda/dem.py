"""The DEM on the GPU: :class:`CudaDEMSystem`, a :class:`~fluidbed.dem.system.DEMSystem` whose state
lives in GPU memory.

Same physics, same step (velocity Verlet: half kick and drift, list check, forces, half kick)
and the same shared per-contact functions as the CPU engine. What differs is the data layout
the GPU wants:

* a **full** neighbour list (every pair in both rows) in ELL form, ``neighbor[i * cap + k]``,
  so that each thread sums the forces on its own particle and nothing is scattered: no atomics
  in the force pass, and the sum order of every particle is fixed (reproducible). The pair seen
  from j has every input negated exactly, so its force and its tangential history are the exact
  negatives of those seen from i: Newton's third law holds bit for bit;
* particles are not re-sorted at a rebuild (a cell list is rebuilt instead: count by atomics,
  prefix sum, fill, then each cell's entries sorted so that the list is deterministic);
* the history of a pair is carried over a rebuild by looking the partner up in the particle's
  old row (particles keep their index).

The CPU and GPU add the contact forces of a particle in different orders, so trajectories agree
to round-off, then diverge as chaotic granular trajectories do; the tests compare both.

Host views: ``pos``, ``vel``, ``omega``, ``force``, ``torque``, ``external_force``,
``external_torque``, ``wall_history`` and ``pos_at_build`` read as read-only NumPy copies of the
device arrays (copied on first read after a step); assigning a whole array uploads it. Checkpoints
(:meth:`state_dict`) are written in the CPU engine's format (a half list in CSR), so a run can be
continued on either device.

One module (a little over 500 lines): the kernels are private to the engine that launches them, and
the physics in them is the shared per-contact code of :mod:`fluidbed.dem`, not repeated here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import cuda, njit

from ..dem.forces import body_force, pair_contact, sphere_state, wall_contacts
from ..dem.integrate import kick_drift_one, kick_one
from ..dem.neighbors import _cell_index
from ..dem.system import DEMSystem
from ..gas.particle_forces import gas_force

__all__ = ["CudaDEMSystem", "device_function", "launch", "THREADS_PER_BLOCK"]

THREADS_PER_BLOCK = 128
INITIAL_ROW_CAPACITY = 32
"""Starting length of a row of the full neighbour list; grown when a particle has more neighbours."""


def device_function(f):
    """The GPU version of a shared ``@njit`` function, compiled from its Python source (f.py_func).

    The shared functions take a particle index and arrays and call only scalar ``@njit``
    functions, which numba compiles for the GPU on the way.
    """
    return cuda.jit(device=True)(f.py_func)


def launch(kernel, n: int, *args) -> None:
    """Run ``kernel`` with one thread per item, n items."""
    if n > 0:
        kernel[(n + THREADS_PER_BLOCK - 1) // THREADS_PER_BLOCK, THREADS_PER_BLOCK](*args)


_body_force = device_function(body_force)
_pair_contact = device_function(pair_contact)
_sphere_state = device_function(sphere_state)
_wall_contacts = device_function(wall_contacts)
_kick_one = device_function(kick_one)
_kick_drift_one = device_function(kick_drift_one)
_gas_force = device_function(gas_force)
_cell_index_gpu = cuda.jit(device=True)(_cell_index.py_func)


# ---------------------------------------------------------------------------------------------- kernels
@cuda.jit(cache=True)
def _k_kick_drift(pos, vel, omega, force, torque, inv_mass, inv_inertia, half_dt, dt, pos_at_build, moved):
    i = cuda.grid(1)
    if i < pos.shape[0]:
        d_sq, v_sq = _kick_drift_one(i, pos, vel, omega, force, torque, inv_mass, inv_inertia, half_dt, dt,
                                     pos_at_build)
        cuda.atomic.max(moved, 0, d_sq)
        cuda.atomic.max(moved, 1, v_sq)


@cuda.jit(cache=True)
def _k_kick(vel, omega, force, torque, inv_mass, inv_inertia, half_dt):
    i = cuda.grid(1)
    if i < vel.shape[0]:
        _kick_one(i, vel, omega, force, torque, inv_mass, inv_inertia, half_dt)


@cuda.jit(cache=True)
def _k_gas_forces(coef, u_p, pressure_force, vel, dt, external_force, impulse):
    i = cuda.grid(1)
    if i < coef.shape[0]:
        _gas_force(i, coef, u_p, pressure_force, vel, dt, external_force, impulse)


@cuda.jit(cache=True)
def _k_body_forces(mass, gravity, external_force, external_torque, force, torque):
    i = cuda.grid(1)
    if i < mass.shape[0]:
        _body_force(i, mass, gravity, external_force, external_torque, force, torque)


@cuda.jit(cache=True)
def _k_pair_forces(pos, vel, omega, radius, inv_mass, neighbor, n_neighbors, cap, last_force, history,
                   law, p0, p1, p2, damping_ratio, friction, rolling_friction, reach, dt, force, torque):
    """Forces of all contacts of particle i from its row of the full list (gather only)."""
    i = cuda.grid(1)
    if i >= pos.shape[0]:
        return
    xi, yi, zi, vxi, vyi, vzi, wxi, wyi, wzi, ri, inv_i, axi, ayi, azi = _sphere_state(
        i, pos, vel, omega, radius, inv_mass, last_force)
    params = (p0, p1, p2, damping_ratio, friction, rolling_friction)
    fxi = 0.0
    fyi = 0.0
    fzi = 0.0
    txi = 0.0
    tyi = 0.0
    tzi = 0.0
    for k in range(min(n_neighbors[i], cap)):
        p = i * cap + k
        h0 = history[p, 0]
        h1 = history[p, 1]
        h2 = history[p, 2]
        touching, fx, fy, fz, tx, ty, tz, _, _, _, hx, hy, hz = _pair_contact(
            xi, yi, zi, vxi, vyi, vzi, wxi, wyi, wzi, ri, inv_i, axi, ayi, azi, neighbor[p], pos, vel, omega, radius,
            inv_mass, last_force, h0, h1, h2, law, params, reach, dt)
        if touching or h0 != 0.0 or h1 != 0.0 or h2 != 0.0:  # (a history that stays zero is not written)
            history[p, 0] = hx
            history[p, 1] = hy
            history[p, 2] = hz
        if touching:
            fxi += fx
            fyi += fy
            fzi += fz
            txi += tx
            tyi += ty
            tzi += tz
    force[i, 0] += fxi
    force[i, 1] += fyi
    force[i, 2] += fzi
    torque[i, 0] += txi
    torque[i, 1] += tyi
    torque[i, 2] += tzi


@cuda.jit(cache=True)
def _k_wall_forces(pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                   law, damping_ratio, rolling_friction, dt, wall_history, force, torque):
    i = cuda.grid(1)
    if i < pos.shape[0]:
        _wall_contacts(i, pos, vel, omega, radius, mass, last_force, box, wall_active, wall_params, wall_friction,
                       law, damping_ratio, rolling_friction, dt, wall_history, force, torque)


@cuda.jit(cache=True)
def _k_cell_keys(pos, order, counts, inv_size, keys, cell_count):
    i = cuda.grid(1)
    if i < pos.shape[0]:
        key = 0
        for a in range(3):
            key = key * counts[a] + _cell_index_gpu(pos[i, order[a]], inv_size[a], counts[a])
        keys[i] = key
        cuda.atomic.add(cell_count, key, 1)


@cuda.jit(cache=True)
def _k_fill_cells(keys, cell_start, cell_fill, cell_particles):
    i = cuda.grid(1)
    if i < keys.shape[0]:
        key = keys[i]
        slot = cuda.atomic.add(cell_fill, key, 1)
        cell_particles[cell_start[key] + slot] = i


@cuda.jit(cache=True)
def _k_sort_cells(cell_start, cell_particles):
    """Insertion sort of each cell's particle indices (the atomics filled them in any order)."""
    c = cuda.grid(1)
    if c < cell_start.shape[0] - 1:
        for s in range(cell_start[c] + 1, cell_start[c + 1]):
            v = cell_particles[s]
            t = s - 1
            while t >= cell_start[c] and cell_particles[t] > v:
                cell_particles[t + 1] = cell_particles[t]
                t -= 1
            cell_particles[t + 1] = v


@cuda.jit(cache=True)
def _k_full_list(pos, radius, skin, order, counts, inv_size, cell_start, cell_particles, cap,
                 neighbor, n_neighbors, longest):
    """Row i of the full list: every j != i within r_i + r_j + skin, cells in a fixed order."""
    i = cuda.grid(1)
    if i >= pos.shape[0]:
        return
    c0 = _cell_index_gpu(pos[i, order[0]], inv_size[0], counts[0])
    c1 = _cell_index_gpu(pos[i, order[1]], inv_size[1], counts[1])
    c2 = _cell_index_gpu(pos[i, order[2]], inv_size[2], counts[2])
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2]
    ri = radius[i]
    found = 0
    for a0 in range(max(c0 - 1, 0), min(c0 + 2, counts[0])):
        for a1 in range(max(c1 - 1, 0), min(c1 + 2, counts[1])):
            for a2 in range(max(c2 - 1, 0), min(c2 + 2, counts[2])):
                key = (a0 * counts[1] + a1) * counts[2] + a2
                for s in range(cell_start[key], cell_start[key + 1]):
                    j = cell_particles[s]
                    if j == i:
                        continue
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    dz = pos[j, 2] - zi
                    reach = ri + radius[j] + skin
                    if dx * dx + dy * dy + dz * dz < reach * reach:
                        if found < cap:
                            neighbor[i * cap + found] = j
                        found += 1
    n_neighbors[i] = found
    cuda.atomic.max(longest, 0, found)


@cuda.jit(cache=True)
def _k_carry_history(old_neighbor, old_n, old_cap, old_history, neighbor, n_neighbors, cap, history):
    """History of each pair of the new list from the same pair in the particle's old row (else zero)."""
    i = cuda.grid(1)
    if i >= n_neighbors.shape[0]:
        return
    n_old = min(old_n[i], old_cap)
    for k in range(min(n_neighbors[i], cap)):
        p = i * cap + k
        j = neighbor[p]
        history[p, 0] = 0.0
        history[p, 1] = 0.0
        history[p, 2] = 0.0
        for q in range(n_old):
            if old_neighbor[i * old_cap + q] == j:
                src = i * old_cap + q
                history[p, 0] = old_history[src, 0]
                history[p, 1] = old_history[src, 1]
                history[p, 2] = old_history[src, 2]
                break


@cuda.jit(cache=True)
def _k_worst_overlap(pos, radius, neighbor, n_neighbors, cap, worst, partner):
    """Largest overlap / (2 r_min) of each particle's row, and the partner it is with."""
    i = cuda.grid(1)
    if i >= pos.shape[0]:
        return
    best = -1.0e300
    best_j = i
    for k in range(min(n_neighbors[i], cap)):
        j = neighbor[i * cap + k]
        d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 + (pos[i, 2] - pos[j, 2]) ** 2)
        overlap = (radius[i] + radius[j] - d) / (2.0 * min(radius[i], radius[j]))
        if overlap > best:
            best = overlap
            best_j = j
    worst[i] = best
    partner[i] = best_j


@cuda.jit(cache=True)
def _k_invalid(pos, vel, box, first):
    """first[0] = lowest row with a non-finite position or velocity, first[1] = lowest row outside the box."""
    i = cuda.grid(1)
    if i >= pos.shape[0]:
        return
    for a in range(3):
        x = pos[i, a]
        if not (math.isfinite(x) and math.isfinite(vel[i, a])):
            cuda.atomic.min(first, 0, i)
        elif x < 0.0 or x > box[a]:
            cuda.atomic.min(first, 1, i)


# ------------------------------------------------------------------------------- list format changes
@njit(cache=True)
def half_list_from_full(neighbor, n_neighbors, cap, history):
    """The CPU engine's half list (CSR, pairs (i, j > i)) and its history from a full ELL list."""
    n = n_neighbors.shape[0]
    row_start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        count = 0
        for k in range(min(n_neighbors[i], cap)):
            if neighbor[i * cap + k] > i:
                count += 1
        row_start[i + 1] = row_start[i] + count
    out_neighbor = np.empty(row_start[n], dtype=np.int32)
    out_history = np.empty((row_start[n], 3))
    for i in range(n):
        q = row_start[i]
        for k in range(min(n_neighbors[i], cap)):
            j = neighbor[i * cap + k]
            if j > i:
                out_neighbor[q] = j
                out_history[q] = history[i * cap + k]
                q += 1
    return row_start, out_neighbor, out_history


@njit(cache=True)
def full_history_from_half(row_start, half_neighbor, half_history, neighbor, n_neighbors, cap, history):
    """Fill the full list's history from a half list's: +h in row i, -h in row j (the displacement of
    the row particle relative to its partner changes sign with the point of view)."""
    for i in range(n_neighbors.shape[0]):
        for k in range(min(n_neighbors[i], cap)):
            j = neighbor[i * cap + k]
            p = i * cap + k
            history[p] = 0.0
            a, b, sign = (i, j, 1.0) if j > i else (j, i, -1.0)
            for q in range(row_start[a], row_start[a + 1]):
                if half_neighbor[q] == b:
                    history[p] = sign * half_history[q]
                    break


# ---------------------------------------------------------------------------------------------- system
class _DeviceArray:
    """A per-particle array that lives on the GPU; reading gives a read-only host copy, assigning uploads."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        host = obj._host[self.name]
        if obj._device is not None and self.name in obj._stale:
            host = obj._host[self.name] = obj._device[self.name].copy_to_host()
            host.flags.writeable = False
            obj._stale.discard(self.name)
        return host

    def __set__(self, obj, value):
        host = np.array(value, dtype=np.float64, order="C", copy=True)
        obj.__dict__.setdefault("_host", {})[self.name] = host
        if obj.__dict__.get("_device") is not None:
            host.flags.writeable = False
            obj._device[self.name] = cuda.to_device(host)
            obj._stale.discard(self.name)


class CudaDEMSystem(DEMSystem):
    """:class:`DEMSystem` with the particles on the GPU (same constructor and interface).


    The constructor prepares the particles on the CPU (one list build and one force pass, as
    the CPU engine does), then uploads them; every step after that runs on the GPU.
    """

    device = "cuda"
    pos = _DeviceArray()
    vel = _DeviceArray()
    omega = _DeviceArray()
    force = _DeviceArray()
    torque = _DeviceArray()
    external_force = _DeviceArray()
    external_torque = _DeviceArray()
    wall_history = _DeviceArray()
    pos_at_build = _DeviceArray()

    _MIRRORED = ("pos", "vel", "omega", "force", "torque", "external_force", "external_torque", "wall_history",
                 "pos_at_build")
    _CONSTANT = ("radius", "mass", "inv_mass", "inv_inertia")

    def __post_init__(self):
        self._device = None
        self._stale: set[str] = set()
        self._cap = INITIAL_ROW_CAPACITY
        super().__post_init__()  # the CPU set-up sorts the particles by cell; they keep this order on the GPU
        self._upload()

    def _upload(self) -> None:
        """Copy the host state to the GPU, build the full list and take the history over from the half list."""
        self._device = {name: cuda.to_device(self._host[name]) for name in self._MIRRORED}
        for name in self._MIRRORED:
            self._host[name].flags.writeable = False
        for name in self._CONSTANT:
            self._device[name] = cuda.to_device(getattr(self, name))
        self._device["gravity"] = cuda.to_device(self.gravity)
        self._device["box"] = cuda.to_device(self.box)
        self._device["wall_active"] = cuda.to_device(self._wall_active)
        self._device["wall_params"] = cuda.to_device(self._wall_params)
        self._device["wall_friction"] = cuda.to_device(self._wall_friction)
        grid = self._grid
        self._device["order"] = cuda.to_device(grid.order)
        self._device["counts"] = cuda.to_device(grid.counts)
        self._device["inv_size"] = cuda.to_device(grid.inv_size)
        self._device["moved"] = cuda.to_device(np.zeros(2))
        self._device["last_force"] = cuda.to_device(np.zeros_like(self._host["force"]))
        self._stale.clear()
        self._build_list(carry=False)
        history = np.zeros((max(self.n * self._cap, 1), 3))
        full_history_from_half(self.row_start, self.neighbor, self.history, self._device["neighbor"].copy_to_host(),
                               self._device["n_neighbors"].copy_to_host(), self._cap, history)
        self._device["history"] = cuda.to_device(history)
        self._list_skin = self.skin  # the full list is built with this engine's skin
        # the CPU engine's list is not kept up to date on the GPU: state_dict() rebuilds it
        self.row_start = self.neighbor = self.history = self.stripes = None

    # -------------------------------------------------------------------- device access
    def device_array(self, name: str):
        """The device array of a per-particle quantity (e.g. "pos", "vel", "radius", "external_force").

        Kernels that write it must call :meth:`touched` afterwards so that host reads copy it back.
        """
        return self._device[name]

    def touched(self, *names: str) -> None:
        """Mark device arrays as changed by a kernel outside this class."""
        self._stale.update(names)

    def attach(self, name: str, array):
        """Register a per-particle device (or host) array; particles are never re-ordered on the GPU."""
        if array.shape[0] != self.n:
            raise ValueError(f"attached array {name!r} must have {self.n} rows, got {array.shape[0]}")
        self.attached[name] = array
        return array

    # -------------------------------------------------------------------- neighbour list
    def _build_list(self, carry: bool) -> None:
        d, grid, n, old_cap = self._device, self._grid, self.n, self._cap
        keys = cuda.device_array(n, dtype=np.int64)
        cell_count = cuda.to_device(np.zeros(grid.n_cells, dtype=np.int64))
        launch(_k_cell_keys, n, d["pos"], d["order"], d["counts"], d["inv_size"], keys, cell_count)
        cell_start = np.zeros(grid.n_cells + 1, dtype=np.int64)
        np.cumsum(cell_count.copy_to_host(), out=cell_start[1:])
        d_cell_start = cuda.to_device(cell_start)
        cell_particles = cuda.device_array(n, dtype=np.int32)
        launch(_k_fill_cells, n, keys, d_cell_start, cuda.to_device(np.zeros(grid.n_cells, dtype=np.int64)),
               cell_particles)
        launch(_k_sort_cells, grid.n_cells, d_cell_start, cell_particles)
        while True:
            neighbor = cuda.device_array(max(n * self._cap, 1), dtype=np.int32)
            n_neighbors = cuda.device_array(n, dtype=np.int64)
            longest = cuda.to_device(np.zeros(1, dtype=np.int64))
            launch(_k_full_list, n, d["pos"], d["radius"], self.skin, d["order"], d["counts"], d["inv_size"],
                   d_cell_start, cell_particles, self._cap, neighbor, n_neighbors, longest)
            most = int(longest.copy_to_host()[0])
            if most <= self._cap:
                break
            self._cap = max(2 * self._cap, most)
        if carry:
            history = cuda.device_array((max(n * self._cap, 1), 3))
            launch(_k_carry_history, n, d["neighbor"], d["n_neighbors"], old_cap, d["history"],
                   neighbor, n_neighbors, self._cap, history)
            d["history"] = history
        d["neighbor"], d["n_neighbors"] = neighbor, n_neighbors

    def rebuild(self) -> None:
        """Rebuild the full neighbour list at the current positions, carrying the contact history."""
        if self._device is None:  # the CPU set-up in the constructor
            super().rebuild()
            return
        self._build_list(carry=True)
        self._device["pos_at_build"].copy_to_device(self._device["pos"])
        self._stale.add("pos_at_build")
        self.n_rebuilds += 1

    # -------------------------------------------------------------------- time stepping
    def _compute_forces(self) -> None:
        if self._device is None:
            super()._compute_forces()
            return
        c, d, n = self.contact, self._device, self.n
        d["force"], d["last_force"] = d["last_force"], d["force"]  # the contact law reads the last step's
        launch(_k_body_forces, n, d["mass"], d["gravity"], d["external_force"], d["external_torque"],
               d["force"], d["torque"])
        p0, p1, p2 = self._params
        launch(_k_pair_forces, n, d["pos"], d["vel"], d["omega"], d["radius"], d["inv_mass"], d["neighbor"],
               d["n_neighbors"], self._cap, d["last_force"], d["history"], self._law, p0, p1, p2, c.tangential_damping_ratio,
               c.friction, c.rolling_friction, self._reach, self.dt, d["force"], d["torque"])
        launch(_k_wall_forces, n, d["pos"], d["vel"], d["omega"], d["radius"], d["mass"], d["last_force"], d["box"],
               d["wall_active"], d["wall_params"], d["wall_friction"], self._law, c.tangential_damping_ratio,
               c.rolling_friction, self.dt, d["wall_history"], d["force"], d["torque"])

    def step(self, n_steps: int = 1, external=None) -> None:
        """Advance ``n_steps`` steps on the GPU; ``external`` = (c, u, F, impulse), device arrays, as in
        :meth:`fluidbed.dem.system.DEMSystem.step`: the forcing of every step."""
        d, n = self._device, self.n
        half = 0.5 * self.dt
        limit_sq = (0.5 * self._list_skin) ** 2
        zero = np.zeros(2)
        moved = d["moved"]
        for _ in range(n_steps):
            moved.copy_to_device(zero)
            launch(_k_kick_drift, n, d["pos"], d["vel"], d["omega"], d["force"], d["torque"], d["inv_mass"],
                   d["inv_inertia"], half, self.dt, d["pos_at_build"], moved)
            self._stale.update(("pos", "vel", "omega"))
            moved_sq, speed_sq = moved.copy_to_host()
            self._reach = math.sqrt(speed_sq) * self.dt
            if moved_sq > limit_sq:
                self.rebuild()
            if external is not None:
                launch(_k_gas_forces, n, *external[:3], d["vel"], self.dt, d["external_force"], external[3])
            self._compute_forces()
            launch(_k_kick, n, d["vel"], d["omega"], d["force"], d["torque"], d["inv_mass"], d["inv_inertia"], half)
            self.n_steps += 1
            self.time += self.dt
        self._stale.update(self._MIRRORED)

    def invalid_particle(self) -> tuple[int, str] | None:
        """As :meth:`DEMSystem.invalid_particle`, checked on the GPU (two numbers cross the bus)."""
        n = self.n
        first = cuda.to_device(np.array([n, n], dtype=np.int64))
        launch(_k_invalid, n, self._device["pos"], self._device["vel"], self._device["box"], first)
        non_finite, outside = (int(v) for v in first.copy_to_host())
        if non_finite < n:
            return non_finite, "non-finite"
        return (outside, "outside") if outside < n else None

    def synchronize(self) -> None:
        """Wait for the GPU to finish the queued kernels (for timing)."""
        cuda.synchronize()

    def max_overlap(self) -> float:
        """Largest overlap / (2 r_min) over the pairs of the list [-]."""
        return self.worst_overlap()[2]

    def worst_overlap(self) -> tuple[int, int, float]:
        """(i, j, overlap / (2 r_min)) of the most overlapping pair of the list."""
        d, n = self._device, self.n
        worst = cuda.device_array(n)
        partner = cuda.device_array(n, dtype=np.int64)
        launch(_k_worst_overlap, n, d["pos"], d["radius"], d["neighbor"], d["n_neighbors"], self._cap, worst, partner)
        worst, partner = worst.copy_to_host(), partner.copy_to_host()
        i = int(np.argmax(worst))
        return i, int(partner[i]), float(worst[i])

    # -------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """The state in the CPU engine's format: per-particle arrays, and the half list with its history."""
        out = {k: np.array(getattr(self, k)) for k in self._PER_PARTICLE}
        d = self._device
        row_start, neighbor, history = half_list_from_full(
            d["neighbor"].copy_to_host(), d["n_neighbors"].copy_to_host(), self._cap, d["history"].copy_to_host())
        out.update(row_start=row_start, neighbor=neighbor, history=history,
                   stripes=np.array([0, self.n], dtype=np.int64))
        out.update(time=self.time, n_steps=self.n_steps, n_rebuilds=self.n_rebuilds, dt=self.dt, skin=self.skin)
        return out

    def load_state_dict(self, state: dict) -> None:
        """Restore a state of either engine; the full list is rebuilt at the restored positions."""
        self._device = None
        super().load_state_dict(state)
        self.pos_at_build = self.pos  # the list is built at these positions
        self._upload()

    def bytes_per_particle(self) -> float:
        """GPU memory held by the engine's arrays per particle [B]."""
        return sum(a.nbytes for a in self._device.values()) / max(self.n, 1)
