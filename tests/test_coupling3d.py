"""The coupling on the 3-D gas (gas.ny > 1): against Ergun, the bed weight and the 2-D gas it must reproduce on a
grid one cell deep (the terminal velocity in 3-D: test_coupling.py)."""

import numpy as np
import pytest

from fluidbed.analysis.data import SLICE_NOTE, load_run
from fluidbed.analysis.fits import fit_packed_branch, umf_from_fit
from fluidbed.bed import PackedBed
from fluidbed.case import CaseError, case_from_dict
from fluidbed.correlations import ergun_pressure_gradient, umf_wen_yu
from fluidbed.coupling import GasCoupling
from fluidbed.gas.grid import Grid3D
from fluidbed.gas.solver3d import GasSolver3D
from fluidbed.gas.void_fraction import CellSmoother
from fluidbed.gas.void_fraction3d import interpolate_cells_to_particles_3d, void_fraction_3d
from fluidbed.io.frames import read_frames
from fluidbed.io.vtk import VTKWriter
from fluidbed.reporters import FrameReporter
from fluidbed.similarity import scale
from fluidbed.simulation import Simulation

D = 4.0e-3
RHO_P = 2600.0
RHO_F = 1.205
MU = 1.8e-5
U_MF = float(umf_wen_yu(D, RHO_P, RHO_F, MU))
BOX, LZ = 0.048, 0.3  # a square column 12 d wide, 3-d cells


def box_case(u0, ny=4, count=2000, width=BOX, **gas):
    """2000 spheres of 4 mm (a bed about 0.06 m high) in a 0.048 x 0.048 x 0.3 m column, 12 mm gas cells; ny = 1:
    the 2-D gas over the column's depth; ``width``: a square column as wide, with as many 12 mm cells as fit."""
    cells = round(width / 0.012)
    return case_from_dict({
        "name": "box3d",
        "domain": {"lx": width, "ly": width, "lz": LZ},
        "particles": {"diameter": D, "density": RHO_P, "count": count, "seed": 5},
        "contact": {"restitution": 0.9, "friction": 0.3},
        "walls": {"friction": 0.0},
        "gas": {"u0": u0, "nx": cells, "ny": 1 if ny == 1 else cells, "nz": 25, "density": RHO_F, "viscosity": MU,
                **gas},
        "time": {"settle_time": 0.4},
    })


@pytest.fixture(scope="module")
def packed_bed():
    sim = Simulation(scale(box_case(0.0, ny=1)), use_cache=False)
    return PackedBed(sim.dem.by_id(sim.dem.pos), sim.dem.by_id(sim.dem.radius))


def _balance_closes(coupling):
    balance = coupling.momentum_balance()
    assert balance["particles"].shape == (len(coupling.grid.axes),)
    total = balance["particles"] + balance["gas"] + balance["pending"] + balance["boundaries"]
    return np.all(np.abs(total) <= 1e-9 * np.abs(balance["particles"]).max())


@pytest.mark.parametrize("plate", [None, 30.0])
def test_fixed_lattice_pressure_drop_is_ergun(plate):
    """A frozen simple-cubic lattice of touching spheres, 3 cells high, 3 spheres a cell each way: eps = 1 - pi/6
    in the cells inside, where the pressure gradient is Ergun's; the flow leaves as it came. (Cloud in cell
    spreads the top layer over the cell above, so the drop of the whole bed is not compared: the 2-D gas
    gives the same drop, test_one_cell_deep_3d_gas_is_the_2d_gas.) Over a distributor plate of 30 Pa (40 % of
    the bed's drop) the same, with the plenum the plate's drop above the bed's pressure at the plate."""
    u0 = 0.5 * U_MF
    case = box_case(u0, count=12 * 12 * 9, **({} if plate is None else {"distributor_pressure_drop": plate}))
    scaled = scale(case.model_copy(update={"similarity": case.similarity.model_copy(update={"count_mode": "nominal"})}))
    axes = [D * (0.5 + np.arange(n)) for n in (12, 12, 9)]
    pos = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    sim = Simulation(scaled, bed=PackedBed(pos, np.full(len(pos), D / 2)))
    assert isinstance(sim.gas, GasSolver3D) and sim.grid.shape == (4, 4, 25)
    for _ in range(30):
        sim.coupling.advance(move_particles=False)
    gas = sim.gas
    eps = 1.0 - np.pi / 6.0
    assert gas.eps[:, :, :2] == pytest.approx(eps, abs=1e-12)
    gradient = (gas.p[:, :, 0] - gas.p[:, :, 1]) / sim.grid.spacing[2] - RHO_F * 9.81  # every column
    assert gradient == pytest.approx(ergun_pressure_gradient(u0, eps, D, RHO_F, MU), rel=0.01)
    assert gas.outflow() == pytest.approx(gas.inflow(), rel=1e-8)
    assert _balance_closes(sim.coupling)
    if plate is not None:
        assert gas.plenum_pressure - gas.pressure_drop() == pytest.approx(plate, rel=0.02)


def test_fluidized_bed_carries_its_weight_and_balances_momentum(packed_bed):
    """Time-mean pressure drop + the distributor's load = M g / A (frictionless walls); every component of the
    drag momentum balances to round-off."""
    sim = Simulation(scale(box_case(2.0 * U_MF)), bed=packed_bed)
    sim.run(0.3)
    samples, loads, steps = [], [], []
    while sim.time < 1.3:
        t0 = sim.time
        sim.advance()
        samples.append(sim.pressure_drop() - RHO_F * 9.81 * LZ)
        loads.append(sim.distributor_load())
        steps.append(sim.time - t0)
    weight = float(np.sum(sim.dem.mass) * 9.81 / BOX**2)
    dp, load = np.average(samples, weights=steps), np.average(loads, weights=steps)
    assert dp > 0.8 * weight
    assert dp + load == pytest.approx(weight, rel=0.05)
    assert sim.bed_height() > 1.1 * float(np.quantile(packed_bed.pos[:, 2] + packed_bed.radius, 0.99))
    assert _balance_closes(sim.coupling)
    # the gas moves across the depth too: the bed is not a slab flow
    assert np.abs(sim.gas.v).max() > 0.05 * 2.0 * U_MF


def test_minimum_fluidization_velocity_from_pressure_sweep():
    """A column 16 d wide both ways: the packed-branch pressure drops (particles free to move) fitted by
    a U + b U^2 meet the bed weight at Wen and Yu's U_mf (15 %)."""
    width = 16 * D
    sim = Simulation(scale(box_case(0.0, width=width, count=6000)), use_cache=False)
    bed = PackedBed(sim.dem.by_id(sim.dem.pos), sim.dem.by_id(sim.dem.radius))
    weight = float(np.sum(sim.dem.mass) * 9.81 / width**2)
    speeds = np.array([0.2, 0.4, 0.6]) * U_MF
    drops = []
    for u0 in speeds:
        sim = Simulation(scale(box_case(u0, width=width, count=6000)), bed=bed)
        sim.run(0.05)
        drops.append(sim.pressure_drop() - RHO_F * 9.81 * LZ)
    assert umf_from_fit(*fit_packed_branch(speeds, drops), weight) == pytest.approx(U_MF, rel=0.15)


def _one_cell_deep_3d(sim):
    """``sim`` with its 2-D gas replaced by the 3-D gas on the same grid one cell deep, free-slip front/back."""
    g = sim.grid
    grid = Grid3D(g.nx, 1, g.nz, g.lx, g.depth, g.lz)
    old = sim.coupling
    solver = GasSolver3D(grid, old.solver.rho_f, old.solver.mu, float(old.solver.inflow_superficial[0]),
                         side_walls="no_slip", front_back_walls="free_slip")
    sim.grid = grid
    sim.coupling = GasCoupling(sim.dem, grid, solver, "gidaspow", old.drag_diameter_factor, old.eps_min,
                               old.coupling_interval)
    return sim


def test_one_cell_deep_3d_gas_is_the_2d_gas(packed_bed):
    """The same bed, fixed and then moving, under the 2-D gas and under the 3-D gas of one cell across the depth
    with free-slip front/back walls: the same equations, so the same fields to the pressure solver's tolerance."""
    case = box_case(1.5 * U_MF, ny=1, coupling_interval=10)
    flat = Simulation(scale(case), bed=packed_bed)
    deep = _one_cell_deep_3d(Simulation(scale(case), bed=packed_bed))
    for _ in range(20):
        flat.coupling.advance(move_particles=False)
        deep.coupling.advance(move_particles=False)
    scale_p = np.abs(flat.gas.p).max()
    assert np.abs(deep.gas.p[:, 0, :] - flat.gas.p).max() < 1e-6 * scale_p
    for _ in range(10):  # 100 DEM steps of a moving bed
        flat.advance()
        deep.advance()
    assert np.abs(deep.gas.p[:, 0, :] - flat.gas.p).max() < 1e-6 * scale_p
    assert np.abs(deep.gas.w[:, 0, :] - flat.gas.w).max() < 1e-6 * np.abs(flat.gas.w).max()
    assert np.abs(deep.dem.pos - flat.dem.pos).max() < 1e-9 * D
    assert np.abs(deep.gas.v).max() == 0.0


def test_a_3d_run_writes_its_frames_and_resumes_bit_for_bit(tmp_path, packed_bed):
    """The frames (HDF5 and VTK) hold the 3-D fields, u, v, w on their faces, and read back as xarray with the y
    dimension; a run continued from its state, stopped inside a gas step, is the run that never stopped."""
    pytest.importorskip("xarray")
    pytest.importorskip("pyevtk")
    scaled = scale(box_case(2.0 * U_MF, coupling_interval=7))
    sim = Simulation(scaled, bed=packed_bed)
    sim.add_reporter(FrameReporter(tmp_path / "frames.h5", 0.01, 0.01, vtk=VTKWriter(tmp_path / "vtk")))
    sim.run(0.0233)  # t_end inside a gas step
    assert sim.in_gas_step
    state = sim.state_dict()
    for r in sim.reporters:
        r.finish(sim)
    gas = read_frames(tmp_path, xarray=True)["gas"]
    assert gas["eps"].dims == ("time", "x", "y", "z") and gas["eps"].shape[1:] == (4, 4, 25)
    assert gas["v"].dims == ("time", "x", "y_face", "z") and gas["v"].shape[1:] == (4, 5, 25)
    assert gas["w"].shape[1:] == (4, 4, 26) and gas.sizes["time"] == 3
    assert np.abs(gas["v"].values[-1]).max() > 0.0  # the gas crosses the depth
    assert len(list((tmp_path / "vtk").glob("gas_*.vts"))) == 3
    run = load_run(tmp_path)  # the 2-D analysis sees the vertical slice at mid-depth
    assert run.eps.shape == (3, 4, 25) and SLICE_NOTE in run.notes
    assert run.eps[-1] == pytest.approx(gas["eps"].values[-1][:, 2, :], abs=0.0)
    resumed = Simulation(scaled, bed=packed_bed)
    resumed.load_state_dict(state)
    sim.run(0.04)
    resumed.run(0.04)
    assert np.array_equal(resumed.dem.pos, sim.dem.pos)
    for a, b in zip(resumed.gas.velocities, sim.gas.velocities):
        assert np.array_equal(a, b)


def test_a_branch_onto_another_3d_grid_keeps_the_momentum_balance(packed_bed):
    """A state saved inside a gas step, loaded onto a coarser 3-D grid (as fluidbed run --from with gas.nx, gas.ny,
    gas.nz changed): the step ends on its own grid, the pending momentum moves to the new one, and the drag
    momentum still balances to round-off as the run goes on."""
    fine = Simulation(scale(box_case(2.0 * U_MF, coupling_interval=7)), bed=packed_bed)
    fine.run(0.0233)
    assert fine.in_gas_step
    data = box_case(2.0 * U_MF).model_dump()
    data["gas"].update(nx=3, ny=3, nz=20)
    coarse = Simulation(scale(case_from_dict(data)), bed=packed_bed)
    coarse.load_state_dict(fine.state_dict(), regrid=True)
    assert coarse.grid.shape == (3, 3, 20) and coarse.gas.w.shape == (3, 3, 21)
    # the pressure field interpolated: the same bed's drop, within the bottom rows' extrapolation
    assert coarse.pressure_drop() == pytest.approx(fine.pressure_drop(), rel=0.1)
    coarse.run(0.06)
    assert _balance_closes(coarse.coupling)


def test_case_refuses_the_hele_shaw_stand_in_for_walls_the_3d_gas_resolves():
    data = box_case(0.5).model_dump()
    data["gas"]["wall_friction"] = True
    with pytest.raises(CaseError, match=r"gas\.wall_friction = true with gas\.ny = 4: allowed with a 3-D gas: false"):
        case_from_dict(data)


def test_smoothed_void_fraction_in_3d_is_what_the_gas_and_the_drag_see(packed_bed):
    """gas.smoothing_length on the 3-D grid: the gas's eps is the trilinear cloud-in-cell field filtered over the
    length (the solids volume kept), the drag at the particles sees it, and the momentum exchanged balances."""
    sim = Simulation(scale(box_case(2.0 * U_MF, smoothing_length=2 * D)), bed=packed_bed)
    sim.run(0.05)
    while sim.coupling.in_gas_step:
        sim.advance()
    assert _balance_closes(sim.coupling)
    dem, grid = sim.dem, sim.grid
    raw = void_fraction_3d(dem.pos, dem.radius, grid, eps_min=0.0)
    smooth = CellSmoother(grid, 2 * D)(raw)
    assert sim.coupling.void_fraction() == pytest.approx(np.clip(smooth, 0.3, 1.0), abs=1e-12)
    assert np.sum(1 - smooth) == pytest.approx(np.sum(1 - raw), rel=1e-12)
    sim.coupling.advance(move_particles=False)
    eps_p = sim.coupling.particles.to_host(sim.coupling.eps_p)
    assert eps_p == pytest.approx(interpolate_cells_to_particles_3d(sim.gas.eps, dem.pos, grid), abs=1e-12)
