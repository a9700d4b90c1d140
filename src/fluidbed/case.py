"""Case files: the schema of a fluidized-bed case, loading, validation and the embedded cases.

A case describes the *real* bed (SI units throughout). The similarity law
(:mod:`fluidbed.similarity`) turns it into the virtual bed that is simulated.

Case files are TOML. Every table refuses unknown keys (the message names the
nearest valid key) and every number is range-checked, so a mistyped case fails
before anything runs with one line naming the key, the value and the allowed range.

The whole schema is one module (a little over 500 lines) because its tables check each other: the
(scaled) particles and the bed must fit the domain, a jet must lie in the width and cover a gas cell,
u0 and u0_over_umf exclude each other; each check stands beside the keys it concerns.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from .dem.contact import CONTACT_LAWS

__all__ = [
    "Case",
    "CaseError",
    "apply_setting",
    "case_differences",
    "load_case",
    "read_toml",
    "case_from_dict",
    "embedded_cases",
    "load_embedded",
    "DEFAULT_CASE",
    "ALTERNATIVE_KEYS",
    "editable",
    "set_key",
]

DEFAULT_CASE = "tsuji_small"

Length = Annotated[float, Field(gt=0.0, le=1000.0)]


class CaseError(ValueError):
    """A case file that cannot be used; the message names the key, the value and the allowed range."""


class _Table(BaseModel):
    # strict: a TOML string or boolean is never taken for a number; no NaN or infinity anywhere
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=True, strict=True,
                              allow_inf_nan=False)


class Domain(_Table):
    """The box that holds the particles and the gas [m]: x is the width, y the depth, z the height."""

    lx: Length = Field(description="width of the bed, x [m]")
    ly: Length = Field(description="depth of the bed, y [m] (the slab's thin direction)")
    lz: Length = Field(description="total height, z [m]")
    lid: bool = Field(True, description="a wall at z = lz that particles bounce off")


class Particles(_Table):
    """The real particles."""

    diameter: float = Field(gt=0.0, lt=1.0, description="mean particle diameter [m]")
    diameter_spread: float = Field(
        0.0, ge=0.0, lt=0.5, description="relative half-width of a uniform diameter distribution [-]"
    )
    density: float = Field(gt=0.0, le=1.0e5, description="particle density [kg/m^3]")
    count: int | None = Field(None, ge=1, le=10**15, description="number of real particles (nominal-count mode)")
    bed_height: float | None = Field(None, gt=0.0, description="static bed height to fill to [m]")
    seed: int = Field(12345, ge=0, lt=2**63, description="random seed for the initial filling")

    @model_validator(mode="after")
    def _count_or_height(self) -> "Particles":
        if (self.count is None) == (self.bed_height is None):
            got = "neither" if self.count is None else f"both (count = {self.count}, bed_height = {self.bed_height})"
            raise ValueError(f"particles: give exactly one of 'count' or 'bed_height', got {got}")
        return self


class Contact(_Table):
    """The contact law and its constants (fluidbed.dem.contact.CONTACT_LAWS; docs/physics.md section 1)."""

    model: str = Field("linear", description="contact law: " + "; ".join(
        f"{law.name} ({law.description})" for law in CONTACT_LAWS.values()))
    stiffness: float = Field(800.0, gt=0.0, le=1.0e12, description="normal spring constant k_n of the linear law [N/m]")
    tangential_stiffness_ratio: float = Field(2.0 / 7.0, gt=0.0, le=1.0, description="k_t / k_n of the linear law [-]")
    young_modulus: float | None = Field(None, gt=0.0, le=1.0e13,
                                        description="Young's modulus E of the particles and walls, hertz_mindlin [Pa]")
    poisson_ratio: float = Field(0.3, ge=0.0, lt=0.5, description="Poisson ratio nu, hertz_mindlin [-]")
    impact_velocity: float = Field(1.0, gt=0.0, le=100.0,
                                   description="impact speed whose Hertz contact duration sets the time step, "
                                               "hertz_mindlin (faster impacts are shorter, t_c ~ v^-1/5) [m/s]")
    restitution: float = Field(0.9, gt=0.0, le=1.0, description="particle-particle restitution e [-]")
    friction: float = Field(0.3, ge=0.0, le=2.0, description="particle-particle friction coefficient [-]")
    tangential_damping_ratio: float = Field(0.5, ge=0.0, le=1.0, description="eta_t / eta_n [-]")
    rolling_friction: float = Field(0.0, ge=0.0, le=1.0,
                                    description="rolling friction coefficient mu_r of every contact (constant "
                                                "torque mu_r R* |F_n|) [-]")

    @model_validator(mode="after")
    def _law_and_its_constants(self) -> "Contact":
        if self.model not in CONTACT_LAWS:
            raise ValueError(f"contact.model: {self.model!r} is not a contact law (allowed: {', '.join(CONTACT_LAWS)})")
        if self.model == "hertz_mindlin" and self.young_modulus is None:
            raise ValueError("contact.young_modulus: the hertz_mindlin law needs Young's modulus [Pa] "
                             "(allowed: > 0 and <= 1e13)")
        return self


class WallProperties(_Table):
    restitution: float | None = Field(None, gt=0.0, le=1.0, description="wall restitution [-]")
    friction: float | None = Field(None, ge=0.0, le=2.0, description="wall friction coefficient [-]")


class Walls(_Table):
    """Particle-wall contact; each wall may override the defaults."""

    restitution: float = Field(0.9, gt=0.0, le=1.0, description="default wall restitution [-]")
    friction: float = Field(0.3, ge=0.0, le=2.0, description="default wall friction coefficient [-]")
    left: WallProperties = WallProperties()
    right: WallProperties = WallProperties()
    front: WallProperties = WallProperties()
    back: WallProperties = WallProperties()
    bottom: WallProperties = WallProperties()
    top: WallProperties = WallProperties()

    def resolved(self) -> list[tuple[float, float]]:
        """(restitution, friction) for the walls x=0, x=lx, y=0, y=ly, z=0, z=lz, in that order."""
        out = []
        for wall in (self.left, self.right, self.front, self.back, self.bottom, self.top):
            e = self.restitution if wall.restitution is None else wall.restitution
            mu = self.friction if wall.friction is None else wall.friction
            out.append((e, mu))
        return out


class Jet(_Table):
    x_min: float = Field(ge=0.0, le=1000.0, description="left edge of the jet [m]")
    x_max: float = Field(gt=0.0, le=1000.0, description="right edge of the jet [m]")
    velocity: float = Field(ge=0.0, le=100.0, description="superficial gas velocity of the jet [m/s]")

    @model_validator(mode="after")
    def _ordered(self) -> "Jet":
        if self.x_max <= self.x_min:
            raise ValueError(f"gas.jets: x_max = {self.x_max} m must exceed x_min = {self.x_min} m "
                             f"(allowed: x_max > x_min)")
        return self


class Gas(_Table):
    """The real gas and its grid."""

    enabled: bool = Field(True, description="solve the gas; false gives a DEM-only run")
    density: float = Field(1.205, gt=0.0, le=1.0e4, description="gas density [kg/m^3]")
    viscosity: float = Field(1.8e-5, gt=0.0, le=1.0e3, description="gas dynamic viscosity [Pa s]")
    u0: float = Field(0.0, ge=0.0, le=100.0, description="superficial velocity at the distributor [m/s]")
    u0_over_umf: float | None = Field(None, gt=0.0, le=100.0,
                                      description="the superficial velocity as a multiple of U_mf, given instead "
                                                  "of u0: U_mf is Wen-Yu's of the real particles and gas (the "
                                                  "'U_mf (Wen-Yu)' row of fluidbed scale) [-]")
    jets: list[Jet] = Field(default_factory=list)
    distributor_pressure_drop: float | None = Field(
        None, gt=0.0, le=1.0e7,
        description="pressure drop of the distributor plate at u0 [Pa]: a plenum under a porous plate whose "
                    "flow through each bottom cell follows the pressure above it (linearly: the plate's "
                    "resistance is this / u0), u0 in total; jets keep their own velocity. None = the "
                    "inflow fixed on every cell, as a plate of infinite pressure drop gives")
    nx: int = Field(15, ge=1, le=2000, description="gas cells across the width")
    nz: int = Field(45, ge=2, le=4000, description="gas cells over the height")
    ny: int = Field(1, ge=1, le=2000, description="gas cells across the depth: 1 = the gas in (x, z) over the slab, "
                                                  "> 1 a 3-D gas (x, y, z)")
    drag: str = Field("gidaspow", description="gas-particle drag law, a name of fluidbed.gas.drag.DRAG_LAW_REGISTRY "
                                              "(fluidbed cases lists them)")
    side_walls: Literal["no-slip", "free-slip"] = "no-slip"
    wall_friction: bool = Field(False, description="Hele-Shaw friction of the front/back walls, 12 mu u / ly^2 "
                                                   "(the 2-D gas's stand-in for them)")
    front_back_walls: Literal["no-slip", "free-slip"] = Field(
        "no-slip", description="the gas at the front/back walls (y = 0, ly) of a 3-D gas (ny > 1)")
    eps_min: float = Field(0.3, gt=0.0, lt=1.0, description="lower bound on the void fraction [-]")
    smoothing_length: float = Field(0.0, ge=0.0, le=1.0e3,
                                    description="void-fraction smoothing length L [m]: the cloud-in-cell void "
                                                "fraction filtered by eps_s - L^2 lap(eps_s) = eps (a kernel "
                                                "of width ~ 2 L); 0 = no smoothing")
    coupling_interval: int = Field(0, ge=0, le=10**6, description="DEM steps per gas step; 0 = chosen from the CFL")

    @field_validator("drag")
    @classmethod
    def _known_drag_law(cls, name: str) -> str:
        from .gas.drag import DRAG_LAWS  # the registry (imports numba): loaded when a case is first validated

        if name not in DRAG_LAWS:
            near = _nearest(name, list(DRAG_LAWS))
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ValueError(f"gas.drag = {_value(name)}: not a drag law{hint} "
                             f"(allowed: one of {', '.join(map(repr, DRAG_LAWS))})")
        return name


class Time(_Table):
    t_end: float = Field(1.0, gt=0.0, le=1.0e6, description="simulated time [s]")
    dt: float | None = Field(None, gt=0.0, le=1.0,
                             description="DEM time step [s]; default t_c / steps_per_contact (at most t_c / 5)")
    steps_per_contact: float = Field(20.0, ge=5.0, le=1000.0,
                                     description="DEM steps per contact duration t_c when dt is not given [-] "
                                                 "(docs/physics.md §1: 10 ... 20)")
    frame_interval: float = Field(0.01, gt=0.0, le=1.0e6, description="interval between gas frames [s]")
    particle_frame_interval: float = Field(0.1, gt=0.0, le=1.0e6, description="interval between particle frames [s]")
    settle_time: float = Field(0.3, ge=0.0, le=1.0e4, description="DEM-only settling after the filling [s]")


class Similarity(_Table):
    """The similarity law of Liu et al. (IHI): a virtual particle K times larger."""

    K: float = Field(1.0, ge=1.0, le=1000.0, description="scale factor d_virtual / d_real [-]")
    method: Literal["fluid", "drag"] = "fluid"
    count_mode: Literal["height", "nominal"] = "height"


class Output(_Table):
    checkpoint_minutes: float = Field(5.0, gt=0.0, le=1.0e5, description="wall-clock minutes between checkpoints [min]")
    vtk: bool = Field(False, description="also write VTK files for ParaView into RUN/vtk/")


class Case(_Table):
    """A whole case: the real bed and how to run it."""

    name: str = Field("case", min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    device: Literal["cpu", "cuda"] = Field("cpu", description="where the particles are computed: cpu (numba "
                                           "threads) or cuda (an NVIDIA GPU, fluidbed.cuda)")
    domain: Domain
    particles: Particles
    contact: Contact = Contact()
    walls: Walls = Walls()
    gas: Gas = Gas()
    time: Time = Time()
    similarity: Similarity = Similarity()
    output: Output = Output()

    @model_validator(mode="after")
    def _u0_from_umf(self) -> "Case":
        """``gas.u0_over_umf`` sets ``gas.u0``; a case giving both (a resolved case) must agree."""
        ratio = self.gas.u0_over_umf
        if ratio is None:
            return self
        from .correlations import umf_wen_yu

        p, g = self.particles, self.gas
        u_mf = float(umf_wen_yu(p.diameter, p.density, g.density, g.viscosity))
        u0 = ratio * u_mf
        if "u0" in g.model_fields_set and not math.isclose(g.u0, u0, rel_tol=1e-9):
            raise ValueError(f"gas.u0 = {g.u0} m/s and gas.u0_over_umf = {ratio}: give one of them "
                             f"(U_mf (Wen-Yu) = {u_mf:.4g} m/s, so u0_over_umf = {ratio} is u0 = {u0:.4g} m/s)")
        if u0 > 100.0:
            raise ValueError(f"gas.u0_over_umf = {ratio}: gives u0 = {u0:.4g} m/s with U_mf (Wen-Yu) = "
                             f"{u_mf:.4g} m/s (allowed: u0 <= 100 m/s, u0_over_umf <= {100.0 / u_mf:.4g})")
        object.__setattr__(self, "gas", g.model_copy(update={"u0": u0}))  # frozen: set once, while validating
        return self

    @model_validator(mode="after")
    def _plate_has_a_flow(self) -> "Case":
        """A distributor pressure drop is a resistance Delta P_d / u0: it needs a flow."""
        if self.gas.distributor_pressure_drop is not None and self.gas.u0 == 0.0:
            raise ValueError(f"gas.distributor_pressure_drop = {self.gas.distributor_pressure_drop} Pa needs "
                             f"gas.u0 > 0 (it is the plate's drop at u0; allowed with u0 = 0: none)")
        return self

    @model_validator(mode="after")
    def _three_d_gas(self) -> "Case":
        """The 3-D gas (gas.ny > 1) resolves the front/back walls: no Hele-Shaw stand-in for them."""
        g = self.gas
        if g.ny > 1 and g.enabled and g.wall_friction:
            raise ValueError(f"gas.wall_friction = true with gas.ny = {g.ny}: allowed with a 3-D gas: false (the 3-D "
                             f"gas resolves the front/back walls)")
        return self

    @model_validator(mode="after")
    def _fits(self) -> "Case":
        d = self.particles.diameter * self.similarity.K
        for axis in ("lx", "ly", "lz"):
            size = getattr(self.domain, axis)
            if d * (1.0 + self.particles.diameter_spread) >= size:
                raise ValueError(
                    f"domain.{axis}: {size} m is not larger than the (scaled) particle diameter {d:.4g} m"
                )
        if self.particles.bed_height is not None and self.particles.bed_height >= self.domain.lz:
            raise ValueError(
                f"particles.bed_height: {self.particles.bed_height} m must be below domain.lz = {self.domain.lz} m"
            )
        dx = self.domain.lx / self.gas.nx
        for k, jet in enumerate(self.gas.jets):
            if jet.x_max > self.domain.lx:
                raise ValueError(f"gas.jets[{k}].x_max = {jet.x_max} m lies outside the bed width "
                                 f"(allowed: <= domain.lx = {self.domain.lx} m)")
            centres = [(i + 0.5) * dx for i in range(self.gas.nx)]
            if self.gas.enabled and not any(jet.x_min <= x <= jet.x_max for x in centres):
                raise ValueError(f"gas.jets[{k}]: [{jet.x_min}, {jet.x_max}] m holds no gas cell centre "
                                 f"(cells are {dx:.4g} m wide; allowed: a jet at least one cell wide)")
        return self


def _flatten(data: dict, prefix: str = ""):
    for key, value in data.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def case_differences(requested: Case, run: Case) -> list[tuple[str, object, object]]:
    """(dotted key, requested value, run value) for every key where two cases differ.

    Left out: ``time.t_end`` (how far a run goes is set by ``t_end``) and ``device`` (a run may be
    continued on another device: ``resume_run(device=...)``).
    """
    a, b = dict(_flatten(requested.model_dump())), dict(_flatten(run.model_dump()))
    return [(k, a.get(k), b.get(k)) for k in sorted(set(a) | set(b))
            if k not in ("time.t_end", "device") and a.get(k) != b.get(k)]


ALTERNATIVE_KEYS = {"gas.u0": "gas.u0_over_umf", "gas.u0_over_umf": "gas.u0",
                    "particles.count": "particles.bed_height", "particles.bed_height": "particles.count"}
"""Keys that say the same thing another way: setting one (:func:`set_key`) drops the other."""


def editable(data: dict[str, Any]) -> dict[str, Any]:
    """A case dictionary (a dump of a validated case, a resolved case file) ready to be changed and validated
    again: the ``gas.u0`` that ``gas.u0_over_umf`` set is dropped, so that it follows a changed U_mf."""
    gas = data.get("gas")
    if isinstance(gas, dict) and gas.get("u0_over_umf") is not None:
        gas.pop("u0", None)
    return data


def set_key(data: dict, dotted: str, value: Any) -> None:
    """Set the dotted key ``dotted`` of the case dictionary ``data`` to ``value`` and drop its
    alternative (:data:`ALTERNATIVE_KEYS`): ``--set gas.u0_over_umf=3`` on a case that gives ``gas.u0``.
    Raises CaseError("PART is not a table") when a part of the path holds a value."""
    path = dotted.split(".")
    table = data
    for part in path[:-1]:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise CaseError(f"{part} is not a table")
    table[path[-1]] = value
    other = ALTERNATIVE_KEYS.get(dotted)
    if other is not None:
        table.pop(other.rpartition(".")[2], None)


def apply_setting(data: dict, setting: str) -> None:
    """Apply one ``TABLE.KEY=VALUE`` (the command line's ``--set``) to the case dictionary ``data``: VALUE is
    read as TOML (a bare word as a string), and a key with an alternative replaces it (:func:`set_key`).
    Raises CaseError naming the setting when it is not of that form."""
    key, sep, text = setting.partition("=")
    path = [part.strip() for part in key.split(".")]
    if not sep or len(path) < 2 or not all(path):
        raise CaseError(f"--set {setting}: expected TABLE.KEY=VALUE, e.g. --set contact.stiffness=1600")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()  # a bare word, e.g. --set gas.drag=beetstra
    try:
        set_key(data, ".".join(path), value)  # gas.u0_over_umf replaces gas.u0, and so on
    except CaseError as exc:
        raise CaseError(f"--set {setting}: {exc}") from None


def _key(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "case"


def _sub_model(annotation: Any) -> type[BaseModel] | None:
    """The table model inside an annotation (Gas, list[Jet], WallProperties | None, ...)."""
    for c in (annotation, *getattr(annotation, "__args__", ())):
        if isinstance(c, type) and issubclass(c, BaseModel):
            return c
    return None


def _locate(loc: tuple[Any, ...]) -> tuple[type[BaseModel] | None, Any]:
    """(the table that holds the last key of ``loc``, that key's FieldInfo or None)."""
    model: type[BaseModel] | None = Case
    info = None
    for n, part in enumerate(loc):
        if isinstance(part, int):  # a list item: stay with the item's model
            continue
        if model is None:
            return None, None
        info = model.model_fields.get(part)
        if n == len(loc) - 1 or info is None:
            return model, info
        model = _sub_model(info.annotation)
    return model, info


def _nearest(word: str, valid: list[str]) -> list[str]:
    """The valid key nearest to a mistyped one (case and o/0, l/1 confusions forgiven), or []."""
    canon = {v.lower().replace("0", "o").replace("1", "l"): v for v in valid}
    near = difflib.get_close_matches(word.lower().replace("0", "o").replace("1", "l"), list(canon), n=1, cutoff=0.6)
    return [canon[near[0]]] if near else []


_BOUNDS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))


def _allowed(info) -> str:
    """What a key accepts, in words: 'a number > 0 and <= 1, in m', 'true or false', 'one of ...'."""
    if info is None:
        return ""
    ann = info.annotation
    if get_origin(ann) is Literal:
        return "one of " + ", ".join(repr(v) for v in get_args(ann))
    args = [a for a in (get_args(ann) if get_origin(ann) is not list else ()) if a is not type(None)]
    base = args[0] if args else ann
    if base is bool:
        return "true or false"
    if base is str:
        return "a string"
    if get_origin(base) is list:
        return "a list of tables"
    if isinstance(base, type) and issubclass(base, BaseModel):
        return "a table"
    words = {float: "a number", int: "an integer"}.get(base, "a value")
    bounds = []
    for m in info.metadata:
        for name, sym in _BOUNDS:
            v = getattr(m, name, None)
            if v is not None:
                bounds.append(f"{sym} {v:g}" if isinstance(v, float) or abs(v) >= 10**6 else f"{sym} {v}")
    text = words + (" " + " and ".join(bounds) if bounds else "")
    unit = re.search(r"\[([^\]]+)\]", info.description or "")
    if unit and unit.group(1) not in ("-", "min") and words != "an integer":
        text += f", in {unit.group(1)}"
    elif unit and unit.group(1) == "min":
        text += ", in minutes"
    return text


def _value(v: Any) -> str:
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, list):
        return "a list"
    text = repr(v) if not isinstance(v, bool) else str(v).lower()
    return text if len(text) <= 40 else text[:37] + "..."


_TYPE_WORDS = {
    "float_type": "not a number", "int_type": "not an integer", "bool_type": "not true or false",
    "string_type": "not a string", "model_type": "not a table", "dict_type": "not a table",
    "list_type": "not a list", "finite_number": "not a finite number", "int_from_float": "not an integer",
    "float_parsing": "not a number", "int_parsing": "not an integer",
}


def _describe(err: dict[str, Any]) -> str:
    """One line for one pydantic error: the key, the value and what is allowed."""
    loc = tuple(p for p in err["loc"] if p not in ("function-after",))
    key = _key(loc)
    kind = err["type"]
    value = err.get("input")
    table, info = _locate(loc)
    if kind == "extra_forbidden":
        valid = list(table.model_fields) if table is not None else []
        near = _nearest(str(loc[-1]), valid)
        prefix = _key(loc[:-1])
        where = f"in [{prefix}]" if loc[:-1] else "at the top level"
        hint = f"; did you mean '{prefix + '.' if loc[:-1] else ''}{near[0]}'?" if near else ""
        return f"{key}: unknown key{hint} (valid keys {where}: {', '.join(valid)})"
    allowed = _allowed(info)
    tail = f" (allowed: {allowed})" if allowed else ""
    if kind == "missing":
        what = f", {info.description}" if info is not None and info.description else ""
        return f"{key}: required key is missing{what}{tail}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return f"{key} = {_value(value)}: out of range{tail}"
    if kind == "literal_error":
        return f"{key} = {_value(value)}: not allowed{tail}"
    if kind in _TYPE_WORDS:
        words = _TYPE_WORDS[kind]
        return f"{key} = {_value(value)}: {words}" + ("" if words == f"not {allowed}" else tail)
    if kind in ("string_pattern_mismatch", "string_too_long", "string_too_short"):
        return f"{key} = {_value(value)}: not a valid name (allowed: 1 to 100 letters, digits, '_', '.' or '-')"
    msg = err["msg"].removeprefix("Value error, ")
    if kind == "value_error":
        return msg
    return f"{key} = {_value(value)}: {msg}{tail}"


def _errors(exc: ValidationError) -> list[str]:
    errors = exc.errors()
    # a mistyped key shows up twice, as unknown and as missing: keep the unknown key's line only
    typos = set()
    for e in errors:
        if e["type"] == "extra_forbidden":
            table, _ = _locate(tuple(e["loc"]))
            near = _nearest(str(e["loc"][-1]), list(table.model_fields) if table else [])
            if near:
                typos.add((*e["loc"][:-1], near[0]))
    lines = [_describe(e) for e in errors if not (e["type"] == "missing" and tuple(e["loc"]) in typos)]
    return list(dict.fromkeys(lines))


def case_from_dict(data: dict[str, Any]) -> Case:
    """Validate a parsed case; raises :class:`CaseError` with one line per problem (never anything else)."""
    if not isinstance(data, dict):
        raise CaseError("case: the document must be a TOML table")
    try:
        return Case.model_validate(data)
    except ValidationError as exc:
        raise CaseError("\n".join(_errors(exc))) from None
    except (ValueError, TypeError, ArithmeticError, RecursionError) as exc:  # pragma: no cover - defensive
        raise CaseError(f"case: cannot be read ({exc})") from None


def read_toml(path: str | Path, what: str = "case file", error: type[Exception] = CaseError) -> dict:
    """Parse a TOML file; unreadable, non-UTF-8 or invalid files raise ``error`` with one clear line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: the {what} is not UTF-8 text") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None


def load_case(path: str | Path) -> Case:
    """Load and validate a TOML case file."""
    return case_from_dict(read_toml(path))


def embedded_cases() -> dict[str, str]:
    """Names and one-line descriptions of the cases shipped with fluidbed."""
    out = {}
    for entry in sorted(resources.files("fluidbed.cases").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[:-5]] = data.get("description", "")
    return out


def load_embedded(name: str) -> Case:
    """Load one of the embedded cases by name."""
    names = embedded_cases()
    if name not in names:
        near = difflib.get_close_matches(name, list(names), n=1)
        hint = f"; did you mean '{near[0]}'?" if near else ""
        raise CaseError(f"no embedded case named '{name}'{hint} (embedded: {', '.join(names)})")
    text = resources.files("fluidbed.cases").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return case_from_dict(tomllib.loads(text))


def resolve_case(spec: str | Path | None) -> Case:
    """A case from a case file, an embedded name, or None for the embedded default.

    A path wins only when it is a file: a folder named like an embedded case (a run folder
    ``tsuji_small/``) does not hide the embedded case.
    """
    if spec is None:
        return load_embedded(DEFAULT_CASE)
    path = Path(spec)
    if path.is_file():
        return load_case(path)
    if str(spec) in embedded_cases():
        return load_embedded(str(spec))
    if path.is_dir():
        resolved = path / "case.resolved.toml"
        hint = f"; a run folder's case is {resolved}" if resolved.is_file() else ""
        raise CaseError(f"{path}: a folder, not a case file (give a .toml case file or an embedded case name{hint})")
    if path.suffix == ".toml" or path.parent != Path("."):
        return load_case(path)
    return load_embedded(str(spec))
