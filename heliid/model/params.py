"""Helicopter parameters: one frozen dataclass, one packaged file (``data/paper.toml``), one vector for numba.

Every field carries its unit and a physical-validity rule in its metadata; the packaged file carries the
value and the source of each. ``HelicopterParams.paper()`` is Table 1 of the paper plus ERRATA's defaults
for what the paper omits, plus the model's own assumed defaults (tail rotor, gyro, servo limits, skids).
``to_vector()`` lays the fields out in declaration order; the ``P_*`` constants below index it.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from heliid.errors import ParameterError

__all__ = ["HelicopterParams", "PARAM_NAMES", "N_PARAMS", "param_units", "param_sources"]


def _p(unit: str, check: str = "pos", doc: str = "") -> Any:
    """A parameter field. check: pos (> 0), nonneg (>= 0), any (finite), sense (+-1), order (1|2), bool."""
    return field(metadata={"unit": unit, "check": check, "doc": doc})


@dataclass(frozen=True)
class HelicopterParams:
    """All parameters of the nonlinear model (SI units, radians). See ``data/paper.toml`` for sources."""

    # rigid body (Table 1, eq. 5)
    mass: float = _p("kg", doc="take-off mass")
    Jx: float = _p("kg m^2", doc="roll inertia")
    Jy: float = _p("kg m^2", doc="pitch inertia")
    Jz: float = _p("kg m^2", doc="yaw inertia")
    Jxz: float = _p("kg m^2", "any", "roll-yaw product of inertia")
    g: float = _p("m/s^2", doc="gravity")
    # main rotor (Table 1, eqs. 8, 13-16)
    lock_number: float = _p("-", doc="blade Lock number gamma_mr")
    omega_mr: float = _p("rad/s", doc="main-rotor speed")
    R_mr: float = _p("m", doc="main-rotor radius")
    k_lat: float = _p("rad/rad", "any", "lateral cyclic linkage gain (eq. 15)")
    k_lon: float = _p("rad/rad", "any", "longitudinal cyclic linkage gain (eq. 15)")
    k_col: float = _p("rad/rad", "any", "collective linkage gain (eq. 8)")
    c_mr: float = _p("m", doc="main-rotor blade chord")
    b_mr: float = _p("-", doc="main-rotor blade count")
    I_beta: float = _p("kg m^2", doc="blade flapping inertia (eq. 16)")
    a_mr: float = _p("1/rad", doc="main-rotor lift-curve slope C_mr")
    cd0_mr: float = _p("-", "nonneg", "main-rotor profile drag coefficient")
    e_mr: float = _p("m", "nonneg", "effective hinge offset (eq. 14)")
    k_beta: float = _p("N m/rad", "nonneg", "hub spring stiffness (eqs. 9, 16)")
    l_hg: float = _p("m", "nonneg", "hub height above the CG")
    # tail rotor (eq. 12)
    R_tr: float = _p("m", doc="tail-rotor radius")
    c_tr: float = _p("m", doc="tail-rotor chord")
    n_tr: float = _p("-", doc="tail-rotor gear ratio to the main rotor")
    l_tr: float = _p("m", doc="tail hub distance behind the CG")
    h_tr: float = _p("m", "any", "tail hub height above the CG")
    # fuselage (eq. 11)
    S_fx: float = _p("m^2", "nonneg", "effective drag area C_D A, x")
    S_fy: float = _p("m^2", "nonneg", "effective drag area C_D A, y")
    S_fz: float = _p("m^2", "nonneg", "effective drag area C_D A, z")
    rho: float = _p("kg/m^3", doc="air density")
    # servos
    servo_wn: float = _p("rad/s", doc="servo natural frequency")
    servo_zeta: float = _p("-", doc="servo damping ratio")
    # model defaults the paper omits
    a_tr: float = _p("1/rad", doc="tail-rotor lift-curve slope")
    b_tr: float = _p("-", doc="tail-rotor blade count")
    k_ped: float = _p("rad/rad", "any", "tail-rotor pitch per tail-servo input")
    gyro_kp: float = _p("rad/(rad/s)", "nonneg", "yaw gyro proportional gain k_p (eq. 17)")
    gyro_ki: float = _p("1/s", "nonneg", "yaw gyro integral gain k_i (eq. 17)")
    gyro_Ka: float = _p("1/s", "nonneg", "yaw-rate command per pedal input K_a (eq. 17)")
    servo_order: int = _p("-", "order", "servo model order: 1 or 2")
    servo_lat_min: float = _p("rad", "any", "lateral servo lower position limit")
    servo_lat_max: float = _p("rad", "any", "lateral servo upper position limit")
    servo_lon_min: float = _p("rad", "any", "longitudinal servo lower position limit")
    servo_lon_max: float = _p("rad", "any", "longitudinal servo upper position limit")
    servo_ped_min: float = _p("rad", "any", "tail servo lower position limit")
    servo_ped_max: float = _p("rad", "any", "tail servo upper position limit")
    servo_col_min: float = _p("rad", "any", "collective servo lower position limit")
    servo_col_max: float = _p("rad", "any", "collective servo upper position limit")
    servo_lat_rate_max: float = _p("rad/s", doc="lateral servo rate limit")
    servo_lon_rate_max: float = _p("rad/s", doc="longitudinal servo rate limit")
    servo_ped_rate_max: float = _p("rad/s", doc="tail servo rate limit")
    servo_col_rate_max: float = _p("rad/s", doc="collective servo rate limit")
    speed_flapping: bool = _p("-", "bool", "switch for the speed-flapping terms (ERRATA row 13)")
    da_dmu: float = _p("rad", "any", "d a_s / d mu (blow-back)")
    db_dmu_v: float = _p("rad", "any", "d b_s / d mu_v (dihedral)")
    da_dmu_z: float = _p("rad", "any", "d a_s / d mu_z")
    ge_scale: float = _p("-", "nonneg", "ground-effect scale (0 = none, 1 = Hayden's fit)")
    skid_height: float = _p("m", doc="CG height above the skid contact plane")
    skid_x: float = _p("m", "nonneg", "contact points +-skid_x fore/aft of the CG")
    skid_y: float = _p("m", doc="skids +-skid_y left/right of the CG")
    skid_k: float = _p("N/m", doc="contact stiffness per point")
    skid_c: float = _p("N s/m", "nonneg", "contact damping per point")
    skid_mu: float = _p("-", "nonneg", "skid friction coefficient")
    skid_v_eps: float = _p("m/s", doc="slip speed of the regularised Coulomb friction")
    rotor_sense: int = _p("-", "sense", "+1 clockwise seen from above, -1 counter-clockwise")

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        _validate(self, None)

    @classmethod
    def paper(cls) -> "HelicopterParams":
        """Table 1 of the paper plus ERRATA's and the model's documented defaults."""
        text = resources.files("heliid.model").joinpath("data/paper.toml").read_text(encoding="utf-8")
        return cls._from_mapping(tomllib.loads(text), "heliid/model/data/paper.toml")

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> "HelicopterParams":
        """Read a complete parameter file (``.toml`` or ``.json``), same keys as ``data/paper.toml``.

        Each key is either a bare number or a table ``{value, unit, source}``; a given unit must match.
        """
        path = Path(path)
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raise ParameterError("no such parameter file", path) from None
        try:
            if path.suffix.lower() == ".json":
                data = json.loads(raw.decode("utf-8"))
            elif path.suffix.lower() == ".toml":
                data = tomllib.loads(raw.decode("utf-8"))
            else:
                raise ParameterError(f"unknown parameter file type {path.suffix!r} (use .toml or .json)", path)
        except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ParameterError(f"cannot parse: {exc}", path) from None
        if not isinstance(data, dict):
            raise ParameterError("top level must be a table of parameters", path)
        return cls._from_mapping(data, str(path))

    @classmethod
    def _from_mapping(cls, data: dict[str, Any], path: str | None) -> "HelicopterParams":
        specs = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(specs))
        if unknown:
            close = {k: _closest(k, specs) for k in unknown}
            hint = "; ".join(f"{k!r}" + (f" (did you mean {c!r}?)" if c else "") for k, c in close.items())
            raise ParameterError(f"unknown parameter(s) {hint}", path, f"key {unknown[0]}")
        missing = [k for k in specs if k not in data]
        if missing:
            raise ParameterError(f"missing parameter(s): {', '.join(missing)}", path, f"key {missing[0]}")
        values: dict[str, Any] = {}
        for name, entry in data.items():
            if isinstance(entry, dict):
                extra = sorted(set(entry) - {"value", "unit", "source"})
                if "value" not in entry or extra:
                    raise ParameterError("expected a number or a table {value, unit, source}", path, f"key {name}")
                unit = entry.get("unit")
                if unit is not None and unit != specs[name].metadata["unit"]:
                    raise ParameterError(f"unit is {unit!r}, expected {specs[name].metadata['unit']!r}",
                                         path, f"key {name}")
                entry = entry["value"]
            values[name] = _coerce(name, entry, specs[name].metadata["check"], path)
        obj = cls.__new__(cls)
        for name, v in values.items():
            object.__setattr__(obj, name, v)
        _validate(obj, path)
        return obj

    # ------------------------------------------------------------------ views
    def replace(self, **changes: Any) -> "HelicopterParams":
        """A copy with some parameters changed (validated like a file)."""
        specs = {f.name for f in fields(self)}
        bad = sorted(set(changes) - specs)
        if bad:
            raise ParameterError(f"unknown parameter(s): {', '.join(bad)}", None, f"key {bad[0]}")
        meta = {f.name: f.metadata["check"] for f in fields(self)}
        changes = {k: _coerce(k, v, meta[k], None) for k, v in changes.items()}
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain {name: value} (JSON-friendly)."""
        return asdict(self)

    def to_vector(self) -> np.ndarray:
        """float64 vector in field order, indexed by the ``P_*`` constants (booleans as 0/1)."""
        return np.array([float(getattr(self, f.name)) for f in fields(self)], dtype=np.float64)

    def to_toml(self) -> str:
        """TOML text in the packaged file's layout (value + unit), e.g. to start a user file."""
        lines = []
        for f in fields(self):
            v = getattr(self, f.name)
            text = ("true" if v else "false") if isinstance(v, bool) else repr(v)
            lines.append(f'{f.name} = {{ value = {text}, unit = "{f.metadata["unit"]}" }}')
        return "\n".join(lines) + "\n"


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(HelicopterParams))
N_PARAMS = len(PARAM_NAMES)


def param_units() -> dict[str, str]:
    """{name: unit} for every parameter."""
    return {f.name: f.metadata["unit"] for f in fields(HelicopterParams)}


def param_sources() -> dict[str, str]:
    """{name: source} from the packaged ``data/paper.toml``."""
    text = resources.files("heliid.model").joinpath("data/paper.toml").read_text(encoding="utf-8")
    return {k: v.get("source", "") for k, v in tomllib.loads(text).items() if isinstance(v, dict)}


# ---------------------------------------------------------------------- validation helpers
def _coerce(name: str, value: Any, check: str, path: str | None) -> Any:
    where = f"key {name}"
    if check == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, (int, float)) and value in (0, 1):
            return bool(value)
        raise ParameterError(f"must be true or false, got {value!r}", path, where)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"must be a number, got {value!r}", path, where)
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"must be finite, got {value}", path, where)
    if check in ("sense", "order"):
        allowed = (-1.0, 1.0) if check == "sense" else (1.0, 2.0)
        if value not in allowed:
            raise ParameterError(f"must be one of {', '.join(str(int(a)) for a in allowed)}, got {value:g}",
                                 path, where)
        return int(value)
    if check == "pos" and not value > 0:
        raise ParameterError(f"must be positive, got {value:g}", path, where)
    if check == "nonneg" and value < 0:
        raise ParameterError(f"must not be negative, got {value:g}", path, where)
    return value


def _validate(p: HelicopterParams, path: str | None) -> None:
    for f in fields(p):
        object.__setattr__(p, f.name, _coerce(f.name, getattr(p, f.name), f.metadata["check"], path))
    if p.Jx * p.Jz - p.Jxz**2 <= 0:
        raise ParameterError(f"inertia matrix not positive definite (Jx Jz - Jxz^2 = {p.Jx * p.Jz - p.Jxz**2:g})",
                             path, "key Jxz")
    if not p.e_mr < 3.0 * p.R_mr / 8.0:
        raise ParameterError(f"hinge offset {p.e_mr:g} m must be below 3R/8 = {3 * p.R_mr / 8:g} m (eq. 14)",
                             path, "key e_mr")
    for ch in ("lat", "lon", "ped", "col"):
        lo, hi = getattr(p, f"servo_{ch}_min"), getattr(p, f"servo_{ch}_max")
        if not lo < hi:
            raise ParameterError(f"servo_{ch}_min ({lo:g}) must be below servo_{ch}_max ({hi:g})",
                                 path, f"key servo_{ch}_min")


def _closest(name: str, specs: dict[str, Any]) -> str | None:
    import difflib

    found = difflib.get_close_matches(name, list(specs), n=1)
    return found[0] if found else None


# ---------------------------------------------------------------------- vector index constants (field order)
P_MASS, P_JX, P_JY, P_JZ, P_JXZ, P_G = 0, 1, 2, 3, 4, 5
P_LOCK, P_OMEGA, P_R, P_KLAT, P_KLON, P_KCOL, P_C, P_B, P_IBETA = 6, 7, 8, 9, 10, 11, 12, 13, 14
P_A, P_CD0, P_E, P_KBETA, P_LHG = 15, 16, 17, 18, 19
P_RTR, P_CTR, P_NTR, P_LTR, P_HTR = 20, 21, 22, 23, 24
P_SFX, P_SFY, P_SFZ, P_RHO = 25, 26, 27, 28
P_SERVO_WN, P_SERVO_ZETA = 29, 30
P_ATR, P_BTR, P_KPED, P_GYRO_KP, P_GYRO_KI, P_GYRO_KA, P_SERVO_ORDER = 31, 32, 33, 34, 35, 36, 37
P_LAT_MIN, P_LAT_MAX, P_LON_MIN, P_LON_MAX = 38, 39, 40, 41
P_PED_MIN, P_PED_MAX, P_COL_MIN, P_COL_MAX = 42, 43, 44, 45
P_LAT_RATE, P_LON_RATE, P_PED_RATE, P_COL_RATE = 46, 47, 48, 49
P_SPEED_FLAP, P_DA_DMU, P_DB_DMU_V, P_DA_DMU_Z, P_GE_SCALE = 50, 51, 52, 53, 54
P_SKID_H, P_SKID_X, P_SKID_Y, P_SKID_K, P_SKID_C, P_SKID_MU, P_SKID_VEPS = 55, 56, 57, 58, 59, 60, 61
P_SENSE = 62
