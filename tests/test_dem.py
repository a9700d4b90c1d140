"""DEM engine against analytic answers (docs/physics.md §1)."""

import math

import numba
import numpy as np
import pytest

from fluidbed.dem.contact import contact_duration
from fluidbed.dem import system
from fluidbed.dem.fill import lattice_fill, settle
from fluidbed.dem.system import ContactParameters, DEMSystem, TimeStepError

D = 4.0e-3
R = D / 2
RHO = 2600.0
MASS = RHO * math.pi / 6 * D**3
NO_GRAVITY = np.zeros(3)


def _collide(e, wall, steps_per_contact=400, v=0.5):
    """Head-on impact; returns (rebound ratio, measured contact time / analytic t_c)."""
    box = np.array([0.1, 0.1, 0.1])
    contact = ContactParameters(restitution=e, friction=0.0, wall_restitution=(e,) * 6, wall_friction=(0.0,) * 6)
    if wall:
        pos = np.array([[R + 1e-5, 0.05, 0.05]])
        m_eff = MASS
    else:
        pos = np.array([[0.05 - R - 1e-5, 0.05, 0.05], [0.05 + R + 1e-5, 0.05, 0.05]])
        m_eff = MASS / 2
    t_c = contact_duration(800.0, m_eff, e)
    s = DEMSystem(box, pos, R, RHO, contact=contact, gravity=NO_GRAVITY, dt=t_c / steps_per_contact)
    vel = np.zeros((len(pos), 3))
    vel[0, 0] = -v if wall else v
    if not wall:
        vel[1, 0] = -v
    s.vel[:] = vel[s.ids]
    in_contact = 0
    for _ in range(3 * steps_per_contact):
        s.step()
        p = s.by_id(s.pos)
        gap = (p[0, 0] - R) if wall else (p[1, 0] - p[0, 0] - D)
        in_contact += gap < 0
    out = s.by_id(s.vel)
    ratio = out[0, 0] / v if wall else (out[1, 0] - out[0, 0]) / (2 * v)
    return ratio, in_contact * s.dt / t_c


@pytest.mark.parametrize("wall", [False, True], ids=["particle", "wall"])
@pytest.mark.parametrize("e", [0.3, 0.6, 0.9])
def test_head_on_collision_restitution_and_duration(e, wall):
    ratio, duration = _collide(e, wall)
    assert ratio == pytest.approx(e, rel=0.01)
    assert duration == pytest.approx(1.0, rel=0.02)


def test_default_time_step_keeps_restitution():
    """At the default step t_c/20 the rebound ratio is still within 1 %."""
    ratio, _ = _collide(0.9, wall=False, steps_per_contact=20)
    assert ratio == pytest.approx(0.9, rel=0.01)


def test_resting_sphere_overlap_is_weight_over_stiffness():
    box = np.array([0.02, 0.02, 0.02])
    contact = ContactParameters(restitution=0.3, wall_restitution=(0.3,) * 6)
    s = DEMSystem(box, np.array([[0.01, 0.01, R]]), R, RHO, contact=contact)
    settle(s, 0.2)
    overlap = R - s.pos[0, 2]
    assert overlap == pytest.approx(MASS * 9.81 / 800.0, rel=0.01)


def test_a_bed_at_rest_rests_its_whole_weight_on_the_floor():
    """With frictionless walls nothing but the floor can hold the bed up: at rest its elastic normal load
    is M g (0.2 %), the lid carries nothing; a lone sphere at rest loads the floor with m g."""
    box = np.array([0.02, 0.012, 0.06])
    contact = ContactParameters(restitution=0.3, friction=0.3, wall_restitution=(0.3,) * 6, wall_friction=(0.0,) * 6)
    rng = np.random.default_rng(5)
    s = DEMSystem(box, lattice_fill(box, 60, D, rng), R, RHO, contact=contact)
    settle(s, 0.6)
    assert np.abs(s.vel).max() < 1e-3  # at rest
    weight = float(np.sum(s.mass)) * 9.81
    assert s.wall_normal_load(4) == pytest.approx(weight, rel=2e-3)
    assert s.wall_normal_load(5) == 0.0
    lone = DEMSystem(box, np.array([[0.01, 0.006, R]]), R, RHO, contact=contact)
    settle(lone, 0.2)
    assert lone.wall_normal_load(4) == pytest.approx(MASS * 9.81, rel=1e-3)


def test_oblique_sliding_impact_spin():
    """A sphere that slides throughout leaves with w r = 5/2 mu (1 + e) v_n (Coulomb impulse). The spring is
    stiff enough that the lever arm r - delta is r within 0.5 % (at 800 N/m delta would reach 8 % of r)."""
    e, mu, vn, vt, k = 0.9, 0.3, 0.5, 5.0, 8.0e4
    box = np.array([0.1, 0.1, 0.1])
    contact = ContactParameters(stiffness=k, wall_restitution=(e,) * 6, wall_friction=(mu,) * 6)
    t_c = contact_duration(k, MASS, e)
    s = DEMSystem(box, np.array([[0.05, 0.05, R + 1e-6]]), R, RHO, contact=contact, gravity=NO_GRAVITY,
                  dt=t_c / 400)
    s.vel[0] = [vt, 0.0, -vn]
    s.step(1200)
    assert s.pos[0, 2] > R  # it has left the wall
    spin = abs(s.omega[0, 1]) * R
    assert spin == pytest.approx(2.5 * mu * (1 + e) * vn, rel=0.02)
    # the rebound keeps e and friction took mu (1 + e) v_n off the sliding velocity
    assert s.vel[0, 2] == pytest.approx(e * vn, rel=0.01)
    assert s.vel[0, 0] == pytest.approx(vt - mu * (1 + e) * vn, rel=0.01)


def _potential_energy(s):
    """Sum of 1/2 k delta^2 over particle and wall contacts [J]."""
    k = s.contact.stiffness
    energy = 0.0
    for i in range(s.n):
        js = s.neighbor[s.row_start[i]:s.row_start[i + 1]]
        dist = np.linalg.norm(s.pos[js] - s.pos[i], axis=1)
        overlap = np.maximum(0.0, s.radius[i] + s.radius[js] - dist)
        energy += 0.5 * k * np.sum(overlap**2)
    lo = np.maximum(0.0, s.radius[:, None] - s.pos)
    hi = np.maximum(0.0, s.pos + s.radius[:, None] - s.box)
    return energy + 0.5 * k * float(np.sum(lo**2) + np.sum(hi**2))


def test_elastic_frictionless_gas_conserves_energy():
    rng = np.random.default_rng(7)
    box = np.array([0.04, 0.04, 0.04])
    n = 300
    pos = lattice_fill(box, n, D, rng)
    contact = ContactParameters(restitution=1.0, friction=0.0, wall_restitution=(1.0,) * 6,
                                wall_friction=(0.0,) * 6)
    s = DEMSystem(box, pos, R, RHO, contact=contact, gravity=NO_GRAVITY)
    s.vel[:] = rng.normal(0.0, 0.5, size=(n, 3))
    e0 = s.kinetic_energy() + _potential_energy(s)
    collisions = 0
    touching = set()
    while collisions < 10_000:
        s.step(20)
        now = set()
        for i in range(s.n):
            for p in range(s.row_start[i], s.row_start[i + 1]):
                j = s.neighbor[p]
                if np.linalg.norm(s.pos[i] - s.pos[j]) < 2 * R:
                    now.add((min(s.ids[i], s.ids[j]), max(s.ids[i], s.ids[j])))
        collisions += len(now - touching)
        touching = now
    e1 = s.kinetic_energy() + _potential_energy(s)
    assert e1 == pytest.approx(e0, rel=0.005)
    assert np.all((s.pos > 0) & (s.pos < box))


def test_rebuild_parts_are_timed_inside_the_rebuilds():
    """The list rebuilds of a granular gas (the constructor's and those its steps trigger) are timed part by part
    (sort, permutation, build, history, the rest): each part is booked, and the parts, timed inside the rebuilds,
    sum to no more than the rebuilds' time (how much less depends on the machine's load: not asserted)."""
    rng = np.random.default_rng(5)
    box = np.array([0.04, 0.04, 0.04])
    s = DEMSystem(box, lattice_fill(box, 300, D, rng), R, RHO, gravity=NO_GRAVITY)
    s.vel[:] = rng.normal(0.0, 0.5, size=(s.n, 3))
    s.step(400)
    parts = s.rebuild_timing
    assert s.n_rebuilds > 10 and tuple(parts) == system.REBUILD_PARTS
    assert all(parts[k] > 0.0 for k in ("sort", "permute", "build", "carry"))
    assert sum(parts.values()) <= s.timing["rebuild"] * (1.0 + 1e-12)


@pytest.fixture(scope="module")
def settled_bed():
    rng = np.random.default_rng(3)
    box = np.array([0.06, 0.03, 0.2])
    pos = lattice_fill(box, 1500, D, rng)
    s = DEMSystem(box, pos, R, RHO)
    settle(s, 0.5)
    return s


def test_monodisperse_bed_packs_randomly(settled_bed):
    s = settled_bed
    assert np.all((s.pos >= 0) & (s.pos <= s.box))
    top = np.max(s.pos[:, 2] + s.radius)
    # solids fraction in a core region away from the walls (2 d) and the free surface (3 d)
    lo = np.array([2 * D, 2 * D, 2 * D])
    hi = np.array([s.box[0] - 2 * D, s.box[1] - 2 * D, top - 3 * D])
    inside = np.all((s.pos > lo) & (s.pos < hi), axis=1)
    fraction = inside.sum() * math.pi / 6 * D**3 / np.prod(hi - lo)
    assert 0.55 <= fraction <= 0.64
    assert s.kinetic_energy() < 1e-3 * s.n * MASS * 9.81 * D  # at rest


def test_one_and_two_threads_agree(settled_bed, monkeypatch):
    """One thread (the serial steps), and two threads with the parallel steps (``SERIAL_BELOW`` 0: the 1 500
    spheres would otherwise run serial on two threads too) give the same bits: the stripe order is fixed."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two threads")
    start = settled_bed.state_dict()
    results = []
    for threads, serial_below in ((1, system.SERIAL_BELOW), (2, 0)):
        numba.set_num_threads(threads)
        monkeypatch.setattr(system, "SERIAL_BELOW", serial_below)
        s = DEMSystem(settled_bed.box, settled_bed.pos, settled_bed.radius, settled_bed.density)
        s.load_state_dict(start)
        s.vel += 0.05  # stir it so that contacts change and lists are rebuilt
        s.step(400)
        assert s.n_rebuilds > start["n_rebuilds"]
        results.append([s.by_id(getattr(s, k)) for k in ("pos", "vel", "omega", "force", "torque")])
    for a, b in zip(*results):
        np.testing.assert_array_equal(a, b)


def test_stripes_are_shared_by_cost():
    """Each colour's stripes go to the threads in contiguous runs that cover them all, of about equal cost (the
    last step's counter ticks); with no costs yet, in runs of equal numbers of stripes."""
    from fluidbed.dem.forces import stripe_owners

    owner = np.full(16, -1, dtype=np.int64)
    cost = np.zeros(16, dtype=np.int64)
    cost[0::2] = [1, 1, 1, 1, 1, 1, 4, 6]  # colour 0: the last two stripes cost as much as the six before
    cost[1::2] = 0  # colour 1: nothing measured
    for colour, expected in ((0, [0, 0, 0, 0, 0, 0, 1, 1]), (1, [0, 0, 0, 0, 1, 1, 1, 1])):
        stripe_owners(cost, colour, 2, owner)
        np.testing.assert_array_equal(owner[colour::2], expected)
    stripe_owners(cost, 0, 3, owner)  # shares of 16 / 3: runs of cost 5, 1 + 4 and 6
    np.testing.assert_array_equal(owner[0::2], [0, 0, 0, 0, 0, 1, 1, 2])
    stripe_owners(cost, 0, 1, owner)
    np.testing.assert_array_equal(owner[0::2], 0)


def test_time_step_above_limit_is_refused():
    with pytest.raises(TimeStepError, match="t_c/5"):
        DEMSystem(np.ones(3) * 0.1, np.array([[0.05, 0.05, 0.05]]), R, RHO, dt=1e-3)


def test_contact_history_survives_rebuild(settled_bed):
    """Rebuilding the pair list every step must not change the physics (the springs are carried over)."""
    start = settled_bed.state_dict()
    runs = []
    for every_step in (False, True):
        s = DEMSystem(settled_bed.box, settled_bed.pos, settled_bed.radius, settled_bed.density)
        s.load_state_dict(start)
        s.vel[:, 0] += 0.02  # shear the pile so that the tangential springs carry load
        for _ in range(300):
            if every_step:
                s.rebuild()
            s.step()
        runs.append(s.by_id(s.pos))
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-9 * D
    # and losing the history would show: the same run with the springs wiped at each step differs
    s = DEMSystem(settled_bed.box, settled_bed.pos, settled_bed.radius, settled_bed.density)
    s.load_state_dict(start)
    s.vel[:, 0] += 0.02
    for _ in range(300):
        s.history[:] = 0.0
        s.step()
    assert np.max(np.abs(s.by_id(s.pos) - runs[0])) > 1e-6 * D


@pytest.mark.parametrize("capacity", [2, 16])
def test_pair_list_holds_every_pair_within_reach_once(capacity):
    """The half list of a random polydisperse gas is exactly the set of pairs closer than r_i + r_j + skin
    (checked against a k-d tree), each once with j > i in increasing order, whether or not the rows
    overflow the first pass's capacity."""
    from scipy.spatial import cKDTree

    from fluidbed.dem.neighbors import CellGrid, build_pair_list, sort_by_cell

    rng = np.random.default_rng(11)
    box = np.array([0.05, 0.012, 0.1])
    n = 3000
    radius = rng.uniform(0.8e-3, 1.2e-3, n)
    pos = rng.uniform(0.0, 1.0, (n, 3)) * box
    skin = 0.4 * 2.0 * radius.max()
    grid = CellGrid(box, 2.0 * radius.max() + skin)
    perm, cell_start = sort_by_cell(pos, grid)
    pos, radius = pos[perm], radius[perm]
    row_start, neighbor = build_pair_list(pos, radius, skin, grid, cell_start, capacity)
    rows = [neighbor[row_start[i]:row_start[i + 1]] for i in range(n)]
    assert all(np.all(np.diff(row) > 0) and np.all(row > i) for i, row in enumerate(rows))
    got = {(i, int(j)) for i, row in enumerate(rows) for j in row}
    want = {(i, j) for i, j in cKDTree(pos).query_pairs(2.0 * radius.max() + skin)
            if np.linalg.norm(pos[i] - pos[j]) < radius[i] + radius[j] + skin}
    assert got == {(min(p), max(p)) for p in want} and len(got) > 2 * n
