"""Checks before a run, and which errors mean bad input (exit code 2) and which a failed run (exit code 1).

:func:`preflight` scales a validated case and checks what depends on the scale factor K
before anything runs (no bed is filled, nothing is compiled): the DEM time step against
the stable limit t_c/5 of the smallest virtual particles, whether the virtual particles
fit the domain in the loose lattice that the bed filling starts from, whether the run fits
the machine's memory (:data:`BYTES_PER_PARTICLE`), whether the spring can hold the settled bed,
and whether a fixed gas step (``gas.coupling_interval`` DEM steps) is within the gas solver's
stability limit. Each problem is one line naming the key, the value and the allowed range, raised
as :class:`~fluidbed.case.CaseError`.

Every input problem fluidbed detects raises a ValueError subclass (CaseError, FillError,
TimeStepError, the similarity range checks), a missing/existing-path error or a
:class:`~fluidbed.io.frames.FrameReadError` (a frame file that cannot be read).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from .bed import HEIGHT_MODE_EXTRA, fill_count
from .case import Case, CaseError
from .dem.fill import LATTICE_JITTER, LATTICE_SPACING, lattice_columns, lattice_height
from .device import make_device
from .gas.solver import GasSolverDivergence
from .io.checkpoint import CheckpointError
from .io.frames import FrameReadError, FrameWriteError
from .simulation import OVERLAP_LIMIT, SimulationUnstable, gas_solver

__all__ = ["preflight", "lattice_capacity", "machine_memory", "BYTES_PER_PARTICLE", "BASE_MEMORY",
           "BAD_INPUT_ERRORS", "RUN_ERRORS", "OVERLAP_ESTIMATE_LIMIT"]

BAD_INPUT_ERRORS = (ValueError, FileExistsError, FileNotFoundError, NotADirectoryError, FrameReadError)
RUN_ERRORS = (SimulationUnstable, GasSolverDivergence, CheckpointError, FrameWriteError, OSError)

OVERLAP_ESTIMATE_LIMIT = 0.5 * OVERLAP_LIMIT
"""A case whose estimated overlap at the bottom of the static bed (``overlap / d`` of ``fluidbed scale``)
exceeds this fraction of d is refused before the bed is filled: the settled bed's largest overlap is about
twice the estimate (the paper's bed at K = 32: 0.178 estimated, 0.34 measured), and a run stops at
OVERLAP_LIMIT."""

STEPS_PER_CONTACT_MIN = 10.0
"""The fewest DEM steps per contact a suggested fix proposes (t_c/10 ... t_c/20 resolve a contact)."""

BYTES_PER_PARTICLE = 1000
"""Memory a run takes per virtual particle [B], an upper estimate: the DEM engine's arrays (about 320 B:
position, velocity, spin, forces and torques, the wall-contact history, mass and inertia, id), its pair
list with the tangential-spring history (28 B a pair, up to about 8 pairs a particle in a packed bed),
the coupling's per-particle arrays (72 B), the packed bed and the copies in id order for the frames
(80 B), and the copies made while the rows are re-sorted or the lattice is filled (about 150 B). The
peak memory of runs of 2 x 10^4 and 10^5 particles differs by 650 B a particle."""

BASE_MEMORY = 5.0e8
"""Memory of a run besides its particles [B]: the interpreter, NumPy, SciPy, numba and its compiled kernels."""


def lattice_capacity(box, d_max: float) -> tuple[int, int]:
    """(sites per layer, layers) of the loose lattice that ``dem.fill.lattice_fill`` fills: (0, 0) when
    the box is too narrow for one site."""
    lx, ly, lz = (float(v) for v in box)
    nx, ny = lattice_columns(lx, ly, d_max)
    layers = int(lz // (LATTICE_SPACING * d_max))
    # the floor division and lattice_fill's product round differently: settle on the product's answer
    while layers > 0 and lattice_height(layers, d_max) > lz:
        layers -= 1
    while lattice_height(layers + 1, d_max) <= lz:
        layers += 1
    return nx * ny, layers


def _check_fit(scaled) -> None:
    case = scaled.case
    dom = case.domain
    d_max = scaled.diameter * (1.0 + case.particles.diameter_spread)  # the largest a particle can be
    per_layer, layers = lattice_capacity((dom.lx, dom.ly, dom.lz), d_max)
    if per_layer == 0:
        axis = "lx" if dom.lx <= dom.ly else "ly"
        need = d_max * (1.0 + 2.0 * LATTICE_JITTER)
        raise CaseError(f"domain.{axis} = {getattr(dom, axis)} m: too narrow to fill with virtual particles of up "
                        f"to {d_max:.4g} m (K = {scaled.K:g}) (allowed: > {need:.4g} m)")
    n = fill_count(scaled)
    capacity = per_layer * layers
    if n <= capacity:
        return
    need_layers = math.ceil(n / per_layer)
    top = lattice_height(need_layers, d_max)
    fill = (f"a loose fill of {need_layers} layers of {per_layer} needs {top:.4g} m, "
            f"more than domain.lz = {dom.lz} m")
    if scaled.count is not None:
        real = case.particles.count
        most = f"at most {capacity:,} virtual particles"
        if scaled.K != 1.0:
            most += f" = {math.floor(capacity * scaled.K**3):,} real particles at K = {scaled.K:g}"
        raise CaseError(f"particles.count = {real}: {n:,} virtual particles of {scaled.diameter:.4g} m do not fit "
                        f"the domain: {fill} (allowed: {most})")
    from .similarity import PACKING_FRACTION

    volume = math.pi / 6.0 * scaled.diameter**3
    h_max = (capacity - 1) * volume / (HEIGHT_MODE_EXTRA * PACKING_FRACTION * dom.lx * dom.ly)
    raise CaseError(f"particles.bed_height = {scaled.bed_height} m: filling it takes {n:,} particles of "
                    f"{scaled.diameter:.4g} m and {fill} (allowed: bed_height <= {h_max:.4g} m)")


def _round_up(x: float, digits: int = 2) -> float:
    """``x`` > 0 rounded up to ``digits`` significant digits (1782 -> 1800)."""
    unit = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return float(f"{math.ceil(x / unit - 1e-9) * unit:.{digits}g}")


def _check_overlap(scaled) -> None:
    from .similarity import OVERLAP_MAX_FRACTION, overlap_fraction

    estimate = overlap_fraction(scaled)
    if not estimate > OVERLAP_ESTIMATE_LIMIT:
        return
    case = scaled.case
    if case.contact.model == "hertz_mindlin":  # static overlap ~ E^-2/3
        e = case.contact.young_modulus
        raise CaseError(f"contact.young_modulus = {e:g} Pa: too soft for the virtual bed at K = {scaled.K:g}: the "
                        f"overlap at the bottom of the static bed is estimated at {estimate:.3g} d, and the settled "
                        f"bed's largest is about twice that, above the {OVERLAP_LIMIT:g} d at which a run stops "
                        f"(allowed: contact.young_modulus > {e * (estimate / OVERLAP_ESTIMATE_LIMIT) ** 1.5:.4g} Pa); "
                        f"e.g. --set contact.young_modulus={_round_up(e * (estimate / OVERLAP_MAX_FRACTION) ** 1.5):g}")
    k = case.contact.stiffness
    k_min = k * estimate / OVERLAP_ESTIMATE_LIMIT
    k_fix = _round_up(k * estimate / OVERLAP_MAX_FRACTION)  # to no more than the warning's overlap
    stiffer = math.sqrt(k / k_fix)  # t_c shrinks as k^-1/2
    t_c = scaled.contact_duration_min * stiffer
    if case.time.dt is None:  # as many steps per contact as keep the time step, but at least 10
        steps = max(STEPS_PER_CONTACT_MIN, round(case.time.steps_per_contact * stiffer))
        step = f" --set time.steps_per_contact={steps:g}"
    elif scaled.dt > t_c / 5.0:  # the set step is unstable with the stiffer spring
        step = f" --set time.dt={float(f'{t_c / STEPS_PER_CONTACT_MIN:.2g}'):g}"
    else:
        step = ""
    raise CaseError(f"contact.stiffness = {k:g} N/m: too soft for the virtual bed at K = {scaled.K:g}: the overlap at "
                    f"the bottom of the static bed is estimated at {estimate:.3g} d, and the settled bed's largest is "
                    f"about twice that, above the {OVERLAP_LIMIT:g} d at which a run stops (allowed: contact.stiffness "
                    f"> {k_min:.4g} N/m); e.g. --set contact.stiffness={k_fix:g}{step} "
                    f"(estimated overlap {estimate * k / k_fix:.2g} d)")


def machine_memory() -> int:
    """Memory this process can have [B]: the machine's physical memory, or a smaller cgroup limit."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    for limit in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(limit).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            total = min(total, int(text))
    return total


def _size(nbytes: float) -> str:
    """12 MB, 3.4 GB, 2.1 TB (decimal units)."""
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= size:
            return f"{nbytes / size:.2g} {unit}"
    return f"{nbytes / 1e3:.2g} kB"


def _check_memory(scaled) -> None:
    n = fill_count(scaled)
    need = BASE_MEMORY + BYTES_PER_PARTICLE * n
    have = machine_memory()
    if need <= have:
        return
    case = scaled.case
    key = (f"particles.count = {case.particles.count}" if scaled.count is not None
           else f"particles.bed_height = {scaled.bed_height} m")
    n_max = max(int((have - BASE_MEMORY) / BYTES_PER_PARTICLE), 1)
    k_fit = scaled.K * (n / n_max) ** (1.0 / 3.0)  # the count falls as K^-3
    digits = 10.0 ** (math.floor(math.log10(k_fit)) - 1)
    k_fit = math.ceil(k_fit / digits - 1e-9) * digits  # up to two significant digits
    fits = f"K >= {k_fit:g} would fit" if k_fit <= 1000.0 else f"no K up to 1000 fits: K >= {k_fit:g} would"
    raise CaseError(f"{key}: {n:,} virtual particles at K = {scaled.K:g} need about {_size(need)} of memory "
                    f"({BYTES_PER_PARTICLE} B a particle), more than the {_size(have)} of this machine "
                    f"(allowed: at most {n_max:,} particles here; {fits})")


def _check_coupling(scaled) -> None:
    gas = scaled.case.gas
    n = gas.coupling_interval
    if not gas.enabled or n == 0:
        return
    grid, solver = gas_solver(scaled)
    limit = solver.max_stable_dt(cfl=1.0)  # the gas alone: the particles only lower it
    if n * scaled.dt <= limit:
        return
    n_max = int(limit / scaled.dt)
    allowed = "0, the gas step chosen from the CFL number" + (f", or 1 to {n_max}" if n_max >= 1 else "")
    raise CaseError(f"gas.coupling_interval = {n}: a gas step of {n} DEM steps of {scaled.dt:.4g} s, "
                    f"{n * scaled.dt:.4g} s, is above the gas stability limit {limit:.4g} s (CFL number 1 and the "
                    f"viscous limit on the {' x '.join(map(str, grid.shape))} grid at K = {scaled.K:g}, without particles, "
                    f"which lower it) (allowed: {allowed})")


def _check_dt(scaled) -> None:
    t_c = scaled.contact_duration_min
    if not (math.isfinite(t_c) and t_c > 0.0 and t_c * 1.0e12 > scaled.case.time.t_end):
        p = scaled.case.particles
        raise CaseError(f"particles.diameter = {p.diameter}: the contact duration of the virtual particles, "
                        f"t_c = {t_c:.4g} s, cannot be resolved by any time step (allowed: particles.diameter, "
                        f"particles.density and contact.stiffness that give t_c > t_end / 1e12)")
    limit = t_c / 5.0
    if scaled.case.time.dt is not None and scaled.dt > limit:
        raise CaseError(f"time.dt = {scaled.dt:g} s: above the stable limit t_c/5 = {limit:.4g} s "
                        f"(t_c = {t_c:.4g} s, the contact duration of the smallest virtual particles at "
                        f"K = {scaled.K:g}) (allowed: > 0 and <= {limit:.4g} s)")


def preflight(case: Case, K: float | None = None):
    """Scale ``case`` (at ``K``, default its similarity.K) and check it can run; returns the ScaledCase.

    Raises :class:`CaseError` (one line per problem) for a time step above t_c/5, particles
    that do not fit the domain or the machine's memory, a spring too soft for the settled bed
    (naming the keys and values that fix it) or a fixed gas step above the gas stability limit,
    and :class:`fluidbed.cuda.CudaUnavailable` for ``device = "cuda"`` where no GPU can run it;
    never anything else for a validated case.
    """
    from .similarity import scale

    make_device(case.device)  # CudaUnavailable where the case asks for a GPU that cannot run

    try:
        scaled = scale(case, K=K)
        problems = []
        for check in (_check_dt, _check_fit, _check_memory, _check_overlap, _check_coupling):
            try:
                check(scaled)
            except CaseError as exc:
                problems.append(str(exc))
                if check is _check_fit:  # the spring's load is that of a bed that can be filled
                    break
    except CaseError:
        raise
    except (ValueError, ArithmeticError) as exc:
        raise CaseError(str(exc) if isinstance(exc, ValueError) else f"case: the numbers cannot be scaled ({exc})") \
            from None
    if problems:
        raise CaseError("\n".join(problems))
    return scaled
