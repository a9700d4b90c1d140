"""The similarity law: the virtual bed of particles K times larger that is simulated.

Two ways to make a bed of K-times larger particles behave like the real one
(docs/physics.md §3; subscript O = real bed, L = virtual bed, K = d_L / d_O):

``"fluid"`` -- the paper's law (Liu et al., IHI; their eqs. 2-8): d_L = K d_O,
    rho_p,L = rho_p,O, mu_L = K^2 mu_O, rho_f,L = K rho_f,O; contact stiffness k,
    restitution e, friction mu_f and the superficial velocity U0 unchanged. Then
    Re, beta (= mu/d^2 f(eps, Re)) and the particle relaxation time are unchanged,
    Ar is unchanged up to the rho_f << rho_p correction, and F_D,L = K^3 F_D,O.
``"drag"`` -- coarse graining (Sakai et al., Adv. Powder Technol. 23 (2012) 673-681;
    the coarse-grain option of MFiX-DEM and CFDEM): d_L = K d_O, the gas unchanged,
    and each coarse particle feels K^3 times the drag of one real particle at the
    same eps and slip, i.e. beta is evaluated with the real diameter d_O.

Both cases reduce to one recipe for the gas solver: the drag on a virtual particle is
F_D = beta(eps, slip; d = drag_diameter, rho_f = gas_density, mu = gas_viscosity) /
(1 - eps) (u - v) V_p,L - V_p,L grad p, with V_p,L = pi d_L^3 / 6.

SI units throughout (m, kg, s, Pa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from fluidbed.case import Case
from fluidbed.correlations import (
    archimedes,
    bed_weight_pressure_drop,
    particle_reynolds,
    relaxation_time_stokes,
    relaxation_time_terminal,
    reynolds_mf_wen_yu,
    sphere_mass,
    sphere_volume,
    umf_wen_yu,
)
from fluidbed.dem.system import ContactParameters
from fluidbed.gas.drag import terminal_velocity

__all__ = [
    "ScaledCase",
    "scale",
    "report",
    "format_report",
    "limit_warnings",
    "fluidization_warning",
    "static_bed",
    "overlap_fraction",
    "impact_overlap_fraction",
    "nominal_count",
    "DEM_THROUGHPUT",
    "PACKING_FRACTION",
    "CELL_MIN_DIAMETERS",
    "DEPTH_MIN_DIAMETERS",
    "OVERLAP_MAX_FRACTION",
    "DT_MAX_FRACTION",
]

DEM_THROUGHPUT = 5.0e6
"""DEM throughput used for cost estimates [particle-steps per wall-clock second].

BENCHMARKS.md (2 cores, 2026-12-12): 6.9e6-8.6e6 in the settled slab bed, about 4e6 in the fluidized
K = 16 paper bed and 7.4e6 in a small fluidized bed on one thread; 5e6 sits between them.
"""

PACKING_FRACTION = 0.6
"""Solids fraction of a settled bed, used to estimate counts and heights [-] (settled beds: 0.58-0.62)."""


CELL_MIN_DIAMETERS = 3.0
"""Warn when a gas cell is smaller than this many particle diameters."""

DEPTH_MIN_DIAMETERS = 10.0
"""Warn when the bed depth (ly) is smaller than this many particle diameters."""

OVERLAP_MAX_FRACTION = 0.10
"""Warn when the estimated overlap at the bottom of the static bed exceeds this fraction of d."""

GAS_INERTIA_MAX_FRACTION = 0.01
"""Warn when the gas's dynamic pressure rho_f U0^2 exceeds this fraction of the bed's weight per area.

The fluid law keeps the particle Reynolds number but multiplies rho_f U0^2 by K against the same
weight: the pressure the gas regains slowing from U0/eps to U0 as it leaves the bed, ~ rho_f U0^2
(1/eps - 1), is the one part of a bed's pressure drop the law does not keep
(tests/test_coupling.py, the frozen lattice at K = 1, 2, 4).
"""

DT_MAX_FRACTION = 0.1
"""Warn when a time step set in the case exceeds this fraction of the contact duration."""

_METHODS = ("fluid", "drag")
_COUNT_MODES = ("height", "nominal")


@dataclass(frozen=True)
class ScaledCase:
    """The real case and the resolved numbers of the virtual bed that is simulated (SI units).

    Exactly one of ``count`` and ``bed_height`` is set: the particles are either a
    fixed number (nominal count mode, or a case that gives only a count) or filled
    to the static bed height. Contact stiffness, restitution and friction, the walls
    and the inflow (``u0``, jets) are those of ``case``, unchanged.
    """

    case: Case
    K: float
    """scale factor d_L / d_O [-]"""
    method: str
    """"fluid" (the paper's law) or "drag" (coarse graining)"""
    count_mode: str
    """"height" or "nominal" (as requested)"""
    diameter: float
    """virtual particle diameter d_L = K d_O [m] (the relative spread is kept)"""
    particle_density: float
    """particle density, unchanged [kg/m^3]"""
    gas_density: float
    """gas density the gas solver uses [kg/m^3]: K rho_f ("fluid") or rho_f ("drag")"""
    gas_viscosity: float
    """gas viscosity the gas solver uses [Pa s]: K^2 mu ("fluid") or mu ("drag")"""
    drag_diameter: float
    """diameter that goes into the drag law (beta, Re) [m]: d_L ("fluid") or d_O ("drag")"""
    u0: float
    """superficial velocity at the distributor, unchanged [m/s]"""
    count: int | None
    """number of virtual particles, round(N_O / K^3), or None when filling to bed_height"""
    bed_height: float | None
    """static bed height to fill to [m], or None when the count is fixed"""
    particle_mass: float
    """mass of a virtual particle of diameter d_L [kg]"""
    contact_duration: float
    """particle-particle contact duration at d_L, m_eff = m/2, damped [s]"""
    contact_duration_undamped: float
    """the same with e = 1: pi sqrt(m_eff / k) [s]"""
    contact_duration_min: float
    """contact duration of the smallest pair, d_L (1 - spread), damped [s]"""
    dt_default: float
    """default DEM step: contact_duration_min / case.time.steps_per_contact [s]"""
    dt: float
    """DEM step used: case.time.dt if set (taken as the virtual bed's step), else dt_default [s]"""


def contact_parameters(case: Case) -> ContactParameters:
    """The DEM contact parameters of a case (walls in the order left, right, front, back, bottom, top). The
    similarity law keeps them all: the linear law's spring, Hertz-Mindlin's E and nu, friction, restitution,
    rolling friction (docs/physics.md section 3)."""
    c = case.contact
    walls = case.walls.resolved()
    return ContactParameters(
        model=c.model,
        stiffness=c.stiffness,
        tangential_stiffness_ratio=c.tangential_stiffness_ratio,
        young_modulus=c.young_modulus,
        poisson_ratio=c.poisson_ratio,
        impact_velocity=c.impact_velocity,
        restitution=c.restitution,
        friction=c.friction,
        tangential_damping_ratio=c.tangential_damping_ratio,
        rolling_friction=c.rolling_friction,
        wall_restitution=tuple(e for e, _ in walls),
        wall_friction=tuple(mu for _, mu in walls),
        wall_active=(True, True, True, True, True, case.domain.lid),
    )


def nominal_count(count: int, K: float) -> int:
    """N_L = N_O / K^3 in exact rational arithmetic, rounded to the nearest integer (halves up).

    K is taken at its exact binary value, so K = 4 gives 1 228 800 000 -> 19 200 000 exactly.
    """
    exact = Fraction(count) / Fraction(K) ** 3
    return math.floor(exact + Fraction(1, 2))


def scale(case: Case, K: float | None = None, method: str | None = None, count_mode: str | None = None) -> ScaledCase:
    """The virtual bed of ``case`` at scale factor K (None: take K, method, count_mode from case.similarity).

    count_mode "height" keeps the static bed height when the case gives one (the count
    then comes from filling) and otherwise keeps the solids mass, N_L = N_O / K^3;
    "nominal" gives N_L = N_O / K^3 from particles.count (paper Table 2). Raises
    ValueError for an unknown method or mode, K outside [1, 1000], nominal mode
    without particles.count, a count that rounds to zero, or a virtual particle that
    does not fit the domain.
    """
    sim = case.similarity
    K = float(sim.K if K is None else K)
    method = sim.method if method is None else method
    count_mode = sim.count_mode if count_mode is None else count_mode
    if not 1.0 <= K <= 1000.0:
        raise ValueError(f"similarity: K = {K} is out of range (allowed: >= 1 and <= 1000)")
    if method not in _METHODS:
        raise ValueError(f"similarity: method {method!r} is not allowed (allowed: {', '.join(_METHODS)})")
    if count_mode not in _COUNT_MODES:
        raise ValueError(f"similarity: count_mode {count_mode!r} is not allowed (allowed: {', '.join(_COUNT_MODES)})")

    particles, gas = case.particles, case.gas
    d_o = particles.diameter
    d_l = K * d_o
    largest = d_l * (1.0 + particles.diameter_spread)
    for axis in ("lx", "ly", "lz"):
        size = getattr(case.domain, axis)
        if largest >= size:
            raise ValueError(f"domain.{axis}: {size} m is not larger than the virtual particle diameter {largest:.4g} m (K = {K:g})")

    if count_mode == "height" and particles.bed_height is not None:
        count, bed_height = None, particles.bed_height
    elif particles.count is not None:
        count, bed_height = nominal_count(particles.count, K), None
        if count < 1:
            raise ValueError(f"particles.count: {particles.count} real particles make no virtual particle at K = {K:g}")
    else:
        raise ValueError("similarity: count_mode 'nominal' needs particles.count (the case gives bed_height)")

    if method == "fluid":
        rho_f, mu, d_drag = K * gas.density, K * K * gas.viscosity, d_l
    else:
        rho_f, mu, d_drag = gas.density, gas.viscosity, d_o

    mass = float(sphere_mass(d_l, particles.density))
    law = contact_parameters(case)
    t_c = law.contact_duration(mass, 0.5 * d_l)
    t_c0 = law.contact_duration(mass, 0.5 * d_l, 1.0)
    d_min = d_l * (1.0 - particles.diameter_spread)
    t_c_min = law.contact_duration(float(sphere_mass(d_min, particles.density)), 0.5 * d_min)
    dt_default = t_c_min / law.steps_per_contact(case.time.steps_per_contact)
    return ScaledCase(
        case=case,
        K=K,
        method=method,
        count_mode=count_mode,
        diameter=d_l,
        particle_density=particles.density,
        gas_density=rho_f,
        gas_viscosity=mu,
        drag_diameter=d_drag,
        u0=gas.u0,
        count=count,
        bed_height=bed_height,
        particle_mass=mass,
        contact_duration=float(t_c),
        contact_duration_undamped=float(t_c0),
        contact_duration_min=float(t_c_min),
        dt_default=float(dt_default),
        dt=float(dt_default if case.time.dt is None else case.time.dt),
    )


def limit_warnings(cell_over_d: float, depth_over_d: float, overlap_over_d: float, dt_over_tc: float | None = None,
                   gas_inertia: float | None = None) -> list[str]:
    """Warnings for the limits of a (virtual) bed; each names its number. Thresholds are strict:

    cell < 3 d, depth < 10 d, overlap > 10 % of d, dt > t_c / 10 (dt_over_tc None: not checked),
    rho_f U0^2 > 1 % of the bed weight per area (gas_inertia None: not checked).
    """
    out = []
    if cell_over_d < CELL_MIN_DIAMETERS:
        out.append(f"cell size / d = {cell_over_d:.3g} < {CELL_MIN_DIAMETERS:g}: the void fraction of a cell is poorly defined")
    if depth_over_d < DEPTH_MIN_DIAMETERS:
        out.append(f"bed depth / d = {depth_over_d:.3g} < {DEPTH_MIN_DIAMETERS:g}: the front and back walls order the packing")
    if overlap_over_d > OVERLAP_MAX_FRACTION:
        out.append(f"overlap / d = {overlap_over_d:.3g} > {OVERLAP_MAX_FRACTION:g} at the bottom of the static bed: the contact is too soft")
    if dt_over_tc is not None and dt_over_tc > DT_MAX_FRACTION:
        out.append(f"time step / contact duration = {dt_over_tc:.3g} > {DT_MAX_FRACTION:g}: contacts are under-resolved")
    if gas_inertia is not None and gas_inertia > GAS_INERTIA_MAX_FRACTION:
        out.append(f"gas dynamic pressure / bed weight per area = {gas_inertia:.3g} > {GAS_INERTIA_MAX_FRACTION:g}: "
                   "the gas's own inertia shifts the pressure drop by about this fraction")
    return out


def fluidization_warning(scaled: ScaledCase) -> str | None:
    """A warning when the gas cannot fluidize the virtual bed, U0 < U_mf (Wen-Yu, as :func:`report`'s
    virtual column gives it), and no jet reaches U_mf; None otherwise or without gas."""
    case = scaled.case
    if not case.gas.enabled:
        return None
    u_mf = float(umf_wen_yu(scaled.drag_diameter, scaled.particle_density, scaled.gas_density, scaled.gas_viscosity))
    if scaled.u0 >= u_mf or any(jet.velocity >= u_mf for jet in case.gas.jets):
        return None
    return (f"U0 / U_mf = {scaled.u0 / u_mf:.3g} < 1 (gas.u0 = {scaled.u0:.4g} m/s, U_mf (Wen-Yu) = {u_mf:.4g} m/s): "
            "the bed stays packed and its pressure drop below its weight (gas.u0_over_umf sets U0 relative to U_mf)")


def static_bed(scaled: ScaledCase) -> tuple[float, int, float]:
    """(static bed height [m], particle count, solids weight per area at the bottom [Pa]) of a scaled bed.

    The one of height and count that the scaled bed does not fix is estimated with
    the solids fraction PACKING_FRACTION: N = 0.6 lx ly H / V_p.
    """
    domain = scaled.case.domain
    area = domain.lx * domain.ly
    v_p = float(sphere_volume(scaled.diameter))
    if scaled.count is None:
        height = scaled.bed_height
        count = round(PACKING_FRACTION * area * height / v_p)
    else:
        count = scaled.count
        height = count * v_p / (PACKING_FRACTION * area)
    stress = float(bed_weight_pressure_drop(count * v_p * scaled.particle_density, area))
    return height, count, stress


def _column(scaled: ScaledCase, dt: float, dem_throughput: float) -> dict[str, float | int]:
    """The numbers of one bed (real: a scale at K = 1) for :func:`report`."""
    case = scaled.case
    d, rho_p, rho_f, mu, d_drag = (
        scaled.diameter, scaled.particle_density, scaled.gas_density, scaled.gas_viscosity, scaled.drag_diameter,
    )
    height, count, stress = static_bed(scaled)
    ar = archimedes(d_drag, rho_p, rho_f, mu)
    u_t = terminal_velocity(case.gas.drag, d_drag, rho_p, rho_f, mu)
    steps = 1.0 / dt
    cost = count * steps / dem_throughput
    return {
        "diameter": d,
        "drag_diameter": d_drag,
        "count": int(count),
        "bed_height": height,
        "gas_density": rho_f,
        "gas_viscosity": mu,
        "archimedes": ar,
        "re_u0": particle_reynolds(1.0, case.gas.u0, d_drag, rho_f, mu),
        "re_mf": reynolds_mf_wen_yu(ar),
        "umf": umf_wen_yu(d_drag, rho_p, rho_f, mu),
        "terminal_velocity": u_t,
        "relaxation_time_stokes": relaxation_time_stokes(d_drag, rho_p, mu),
        "relaxation_time_terminal": relaxation_time_terminal(u_t, rho_p, rho_f),
        "contact_duration": scaled.contact_duration,
        "contact_duration_undamped": scaled.contact_duration_undamped,
        "dt": dt,
        "steps_per_second": steps,
        "cost_per_second": cost,
        "cell_x_over_d": case.domain.lx / case.gas.nx / d,
        "cell_z_over_d": case.domain.lz / case.gas.nz / d,
        "depth_over_d": case.domain.ly / d,
        "overlap_over_d": overlap_fraction(scaled),
        "impact_overlap_over_d": impact_overlap_fraction(scaled),
        "gas_inertia": scaled.gas_density * case.gas.u0**2 / stress,
    }


def impact_overlap_fraction(scaled: ScaledCase) -> float:
    """Largest overlap of an elastic head-on impact of two virtual particles at contact.impact_velocity, over d
    [-]: v sqrt(m* / k) for the linear law, (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) for Hertz (Johnson 1985)."""
    c, d = scaled.case.contact, scaled.diameter
    m_eff, v = 0.5 * scaled.particle_mass, c.impact_velocity
    if c.model == "linear":
        return v * math.sqrt(m_eff / c.stiffness) / d
    law = contact_parameters(scaled.case)
    e_star = law.law.parameters(law, 1.0)[0]
    return (15.0 * m_eff * v * v / (16.0 * e_star * math.sqrt(0.25 * d))) ** 0.4 / d


def _step_note(scaled: ScaledCase) -> str:
    """How the DEM step was chosen (the ``dt`` note of :func:`report`)."""
    case = scaled.case
    if case.time.dt is not None:
        return "virtual: case.time.dt"
    steps = contact_parameters(case).steps_per_contact(case.time.steps_per_contact)
    if steps > case.time.steps_per_contact:
        return (f"t_c/{steps:.3g}: more than time.steps_per_contact = {case.time.steps_per_contact:g} because "
                f"e < 0.3 needs 30 alpha(e) steps per contact to keep e within 1 %")
    return f"t_c/{steps:g} (time.steps_per_contact)"


def overlap_fraction(scaled: ScaledCase) -> float:
    """Estimated overlap at the bottom of the static virtual bed as a fraction of d [-]: each sphere carries
    the load sigma d^2 of one d x d patch (sigma the solids weight per area, :func:`static_bed`), taken by the
    contact law of two such spheres (the linear law: delta = sigma d^2 / k; ``overlap / d`` of :func:`report`).
    An order-of-magnitude estimate, good to a factor of order one (the contact network is not resolved)."""
    stress = static_bed(scaled)[2]
    d = scaled.diameter
    return contact_parameters(scaled.case).overlap_under(stress * d * d, 0.5 * d) / d


_ROWS = (
    ("diameter", "particle diameter", "m"),
    ("drag_diameter", "diameter in the drag law", "m"),
    ("count", "particle count", "-"),
    ("bed_height", "static bed height", "m"),
    ("gas_density", "gas density", "kg/m^3"),
    ("gas_viscosity", "gas viscosity", "Pa s"),
    ("archimedes", "Ar", "-"),
    ("re_u0", "Re at U0", "-"),
    ("re_mf", "Re at U_mf (Wen-Yu)", "-"),
    ("umf", "U_mf (Wen-Yu)", "m/s"),
    ("terminal_velocity", "terminal velocity", "m/s"),
    ("relaxation_time_stokes", "relaxation time (Stokes)", "s"),
    ("relaxation_time_terminal", "relaxation time (drag law)", "s"),
    ("contact_duration", "contact duration t_c", "s"),
    ("contact_duration_undamped", "t_c undamped", "s"),
    ("dt", "DEM time step", "s"),
    ("steps_per_second", "steps per simulated second", "1/s"),
    ("load_ratio_ideal", "ideal load ratio K^-4.5", "-"),
    ("cost_per_second", "cost of one simulated second", "s"),
    ("cost_ratio", "estimated load ratio", "-"),
    ("cell_x_over_d", "cell width / d", "-"),
    ("cell_z_over_d", "cell height / d", "-"),
    ("depth_over_d", "bed depth / d", "-"),
    ("overlap_over_d", "overlap / d at the bed bottom", "-"),
    ("impact_overlap_over_d", "overlap / d of an impact", "-"),
    ("gas_inertia", "rho_f U0^2 / bed weight per area", "-"),
)


def report(scaled: ScaledCase, dem_throughput: float = DEM_THROUGHPUT) -> dict:
    """Real versus virtual bed: the numbers of the similarity law, the cost and the limits (JSON-ready, SI).

    ``dem_throughput`` [particle-steps per second] defaults to :data:`DEM_THROUGHPUT`,
    this machine's measured DEM figure. The real column is the case at K = 1 with the
    default step t_c / time.steps_per_contact; the virtual column uses the step the run would use.
    Hydrodynamic numbers (Ar, Re, U_mf, terminal velocity, relaxation times) are those the
    drag law sees: diameter ``drag_diameter`` with the gas solver's density and
    viscosity (for "drag", the real particle's). Re at U0 is rho_f U0 d / mu, the
    paper's eq. 4 in a bed at rest (eps |u - v| = U0). The overlap estimate is
    delta = sigma d^2 / k with sigma the weight of the solids per unit area, which is
    0.6 rho_p g H for a bed filled to height H. Returns {"case", "K", "method",
    "count_mode", "drag_law", "dem_throughput", "quantities": {key: {"label", "unit",
    "real", "virtual", "note"}}, "warnings": [str]}.
    """
    if not dem_throughput > 0.0:
        raise ValueError(f"dem_throughput = {dem_throughput} must be positive")
    case = scaled.case
    real = scale(case, 1.0, scaled.method, scaled.count_mode)
    cols = {
        "real": _column(real, real.dt_default, dem_throughput),
        "virtual": _column(scaled, scaled.dt, dem_throughput),
    }
    cols["real"]["load_ratio_ideal"] = 1.0
    cols["virtual"]["load_ratio_ideal"] = scaled.K**-4.5
    cols["real"]["cost_ratio"] = 1.0
    cols["virtual"]["cost_ratio"] = cols["virtual"]["cost_per_second"] / cols["real"]["cost_per_second"]
    estimate = f"estimate, solids fraction {PACKING_FRACTION}: N = {PACKING_FRACTION} lx ly H / V_p"
    notes = {
        "count": estimate if scaled.count is None else "round(N_O / K^3) to the nearest integer",
        "bed_height": estimate if scaled.count is not None else "",
        "drag_diameter": "beta evaluated at the real diameter" if scaled.method == "drag" else "",
        "terminal_velocity": f"lone particle, drag law {case.gas.drag}",
        "contact_duration": ("m_eff = m/2, k and e unchanged: t_c ~ K^1.5" if case.contact.model == "linear" else
                             f"elastic, head-on at {case.contact.impact_velocity:g} m/s; E, nu and e unchanged: t_c ~ K"),
        "dt": _step_note(scaled),
        "impact_overlap_over_d": f"head-on at contact.impact_velocity = {case.contact.impact_velocity:g} m/s",
        "cost_per_second": f"N x steps / {dem_throughput:.3g} particle-steps/s",
        "overlap_over_d": "estimate: the contact law under sigma d^2, sigma = solids weight per area",
        "gas_inertia": "the gas's dynamic pressure against sigma; x K under the fluid law",
    }
    quantities = {}
    for key, label, unit in _ROWS:
        quantities[key] = {
            "label": label,
            "unit": unit,
            "real": _plain(cols["real"][key]),
            "virtual": _plain(cols["virtual"][key]),
            "note": notes.get(key, ""),
        }
    v = cols["virtual"]
    warnings = limit_warnings(
        min(v["cell_x_over_d"], v["cell_z_over_d"]) if case.gas.enabled else math.inf,
        v["depth_over_d"],
        v["overlap_over_d"],
        None if case.time.dt is None else scaled.dt / scaled.contact_duration,
        v["gas_inertia"] if case.gas.enabled else None,
    )
    if v["impact_overlap_over_d"] > OVERLAP_MAX_FRACTION:
        stiffer = ("contact.stiffness (overlap ~ k^-1/2)" if case.contact.model == "linear" else
                   "contact.young_modulus (overlap ~ E^-2/5)")
        warnings.append(f"overlap / d of a head-on impact at {case.contact.impact_velocity:g} m/s = "
                        f"{v['impact_overlap_over_d']:.3g} > {OVERLAP_MAX_FRACTION:g}: the contact is too soft; "
                        f"raise {stiffer}")
    if (packed := fluidization_warning(scaled)) is not None:
        warnings.append(packed)
    return {
        "case": case.name,
        "K": scaled.K,
        "method": scaled.method,
        "count_mode": scaled.count_mode,
        "drag_law": case.gas.drag,
        "dem_throughput": float(dem_throughput),
        "quantities": quantities,
        "warnings": warnings,
    }


def _plain(value: float | int) -> float | int:
    """A plain Python int or float (numpy scalars become floats)."""
    return value if isinstance(value, int) else float(value)


def _fmt(value: float | int) -> str:
    return f"{value:,}" if isinstance(value, int) else f"{value:.4g}"


def format_report(rep: dict) -> str:
    """A readable real | virtual table of a :func:`report`, with its warnings, for the terminal."""
    head = (
        f"case {rep['case']}: K = {rep['K']:g}, method {rep['method']}, "
        f"count mode {rep['count_mode']}, drag law {rep['drag_law']}"
    )
    rows = [("quantity", "unit", "real", "virtual", "note")]
    for q in rep["quantities"].values():
        rows.append((q["label"], q["unit"], _fmt(q["real"]), _fmt(q["virtual"]), q["note"]))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [head, ""]
    for i, r in enumerate(rows):
        cells = [r[0].ljust(widths[0]), r[1].ljust(widths[1]), r[2].rjust(widths[2]), r[3].rjust(widths[3])]
        lines.append(("  ".join(cells) + ("  " + r[4] if r[4] else "")).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    if rep["warnings"]:
        lines.append("")
        lines.extend(f"warning: {w}" for w in rep["warnings"])
    return "\n".join(lines)
