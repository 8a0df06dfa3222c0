"""Parameter sets in TOML, parsed as data (tomllib: no eval, no pickle).

Keys carry their unit as a suffix (``a_mm``, ``alpha_deg``, ``mass_kg``); the loader converts
degrees and millimetres to SI once, here at the edge, and refuses unknown keys with the file,
section and a suggestion. A set is found by name in this folder or given as a path.
``[meta] base = "other_set"`` derives a set from another: every section the file gives replaces the
base's section whole (a [friction] of another model leaves none of the base's friction keys behind);
the others are the base's.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from jointsim.components.block import ModelError, suggest

HERE = Path(__file__).parent

# suffix -> factor to SI (longest suffix wins); keys with other suffixes are SI as named
SUFFIX_TO_SI = {
    "_mm": 1e-3, "_deg": math.pi / 180, "_deg_per_s": math.pi / 180, "_kNm_per_rad": 1e3,
    "_mH": 1e-3, "_g_cm2": 1e-7, "_ms": 1e-3, "_us": 1e-6, "_mNm_per_A": 1e-3,
}

# section -> allowed keys (with unit suffix); values are numbers, lists or strings
SCHEMA: dict[str, set[str]] = {
    "meta": {"name", "description", "source", "base"},
    "arm": {"a_mm", "alpha_deg", "d_mm", "offset_deg", "mass_kg", "gravity_m_per_s2",
            "inertia_model", "link_radius_m", "link1_length_m", "com_m", "inertia_kgm2"},
    "joint": {"gear_ratio", "motor_side_inertia_kgm2", "stiffness_Nm_per_rad", "stiffness_kNm_per_rad",
              "spring_damping_Nms_per_rad", "v_s_rad_per_s", "torque_limit_Nm"},
    "motor": {"catalogue", "resistance_ohm", "inductance_mH", "torque_constant_mNm_per_A",
              "pole_pairs", "rotor_inertia_g_cm2", "voltage_V", "current_limit_A", "viscous_Nms_per_rad"},
    "current_loop": {"sample_period_us", "bandwidth_Hz"},
    "friction": {"model", "coulomb_Nm", "static_Nm", "viscous_Nms_per_rad", "stribeck_velocity_rad_per_s",
                 "ripple_Nm", "ripple_periods_per_rev", "load_factor", "sigma0_Nm_per_rad",
                 "sigma1_Nms_per_rad", "stribeck_pos", "stribeck_neg", "stribeck_torque_unit_Nm",
                 "trial_spread_Nm"},
    "sensors": {"torque_noise_Nm", "torque_filter_Hz", "motor_encoder_counts", "link_encoder_counts",
                "seed"},
}


TEXT_KEYS = {"name", "description", "source", "base", "inertia_model", "catalogue", "model"}
# keys whose every value must be > 0 or >= 0 (SI key names, after si_key)
POSITIVE = {"mass_kg", "gear_ratio", "motor_side_inertia_kgm2", "stiffness_Nm_per_rad", "link_radius_m",
            "link1_length_m", "torque_limit_Nm", "resistance_ohm", "inductance_H", "torque_constant_Nm_per_A",
            "pole_pairs", "rotor_inertia_kgm2", "voltage_V", "current_limit_A", "sample_period_s", "bandwidth_Hz",
            "torque_filter_Hz", "motor_encoder_counts", "link_encoder_counts", "v_s_rad_per_s",
            "stribeck_velocity_rad_per_s", "sigma0_Nm_per_rad", "ripple_periods_per_rev", "stribeck_torque_unit_Nm"}
NON_NEGATIVE = {"spring_damping_Nms_per_rad", "viscous_Nms_per_rad", "coulomb_Nm", "static_Nm", "ripple_Nm",
                "load_factor", "sigma1_Nms_per_rad", "torque_noise_Nm", "inertia_kgm2", "trial_spread_Nm"}
# [arm] lists with one entry per joint, and the one 3-vector
PER_JOINT = {"a_m", "alpha_rad", "d_m", "offset_rad", "mass_kg"}
VECTOR3 = {"gravity_m_per_s2"}


def _numbers(where: str, value: Any) -> list[float]:
    """Every number in a value (nested lists flattened): a bool or a text is refused, as are NaN and inf."""
    flat: list[Any] = []

    def walk(v: Any) -> None:
        if isinstance(v, list):
            for x in v:
                walk(x)
        else:
            flat.append(v)

    walk(value)
    for v in flat:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ModelError(f"{where} must be a number or a list of numbers, got {v!r}")
        if not math.isfinite(v):
            raise ModelError(f"{where} must be finite, got {v!r}")
    return [float(v) for v in flat]


def _check(path: Path, section: str, raw_key: str, key: str, value: Any) -> None:
    """Type, sign and finiteness of one value, naming the file, section and key."""
    where = f"parameter file {path}: [{section}] {raw_key}"
    if raw_key in TEXT_KEYS:
        if not isinstance(value, str):
            raise ModelError(f"{where} must be a text, got {value!r}")
        return
    numbers = _numbers(where, value)
    if key in POSITIVE and any(v <= 0 for v in numbers):
        raise ModelError(f"{where} must be > 0, got {value!r}")
    if key in NON_NEGATIVE and any(v < 0 for v in numbers):
        raise ModelError(f"{where} must be >= 0, got {value!r}")
    if key in VECTOR3 and len(numbers) != 3:
        raise ModelError(f"{where} must have 3 components (x, y, z), got {len(numbers)}")


def _check_lengths(path: Path, arm: dict[str, Any]) -> None:
    lengths = {k: len(v) for k, v in arm.items() if k in PER_JOINT and isinstance(v, list)}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"{k} {n}" for k, n in sorted(lengths.items()))
        raise ModelError(f"parameter file {path}: [arm] per-joint lists differ in length ({listed})")


def to_si(key: str, value: Any) -> Any:
    """Convert one value by its key's unit suffix."""
    for suffix in sorted(SUFFIX_TO_SI, key=len, reverse=True):
        if key.endswith(suffix):
            f = SUFFIX_TO_SI[suffix]
            return _scale(value, f)
    return value


def _scale(v: Any, f: float) -> Any:
    if isinstance(v, list):
        return [_scale(x, f) for x in v]
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return v * f
    return v


def si_key(key: str) -> str:
    """The key with its non-SI suffix replaced by the SI one (a_mm -> a_m)."""
    repl = {"_mm": "_m", "_deg_per_s": "_rad_per_s", "_deg": "_rad", "_kNm_per_rad": "_Nm_per_rad",
            "_mH": "_H", "_g_cm2": "_kgm2", "_ms": "_s", "_us": "_s", "_mNm_per_A": "_Nm_per_A"}
    for suffix in sorted(repl, key=len, reverse=True):
        if key.endswith(suffix):
            return key[: -len(suffix)] + repl[suffix]
    return key


def resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        path = p
    else:
        path = HERE / f"{name_or_path}.toml"
    if not path.is_file():
        known = [f.stem for f in HERE.glob("*.toml")]
        raise ModelError(f"parameter set '{name_or_path}' not found{suggest(str(name_or_path), known)}")
    return path


def load(name_or_path: str | Path, _derived: tuple[Path, ...] = ()) -> dict[str, dict[str, Any]]:
    """Read a parameter set: {section: {si_key: value}}; errors name the file and the key."""
    path = resolve(name_or_path)
    if path.resolve() in _derived:
        chain = " -> ".join(str(p) for p in (*_derived, path.resolve()))
        raise ModelError(f"parameter file {path}: [meta] base forms a cycle ({chain})")
    try:
        raw = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"parameter file {path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ModelError(f"parameter file {path}: cannot be read: {exc}") from None
    out: dict[str, dict[str, Any]] = {}
    for section, body in raw.items():
        if section not in SCHEMA:
            raise ModelError(f"parameter file {path}: unknown section [{section}]{suggest(section, list(SCHEMA))}")
        if not isinstance(body, dict):
            raise ModelError(f"parameter file {path}: [{section}] must be a table")
        seen: dict[str, str] = {}
        for key in body:
            if key not in SCHEMA[section]:
                raise ModelError(f"parameter file {path}: unknown key '{key}' in [{section}]"
                                 f"{suggest(key, sorted(SCHEMA[section]))}")
            if si_key(key) in seen:  # e.g. stiffness_Nm_per_rad and stiffness_kNm_per_rad: one would win silently
                raise ModelError(f"parameter file {path}: [{section}] gives {si_key(key)} twice, as "
                                 f"{seen[si_key(key)]} and {key}; keep one")
            seen[si_key(key)] = key
            _check(path, section, key, si_key(key), body[key])
        out[section] = {si_key(k): to_si(k, v) for k, v in body.items()}
    base = out.get("meta", {}).get("base")
    if base:  # a derived set: its sections replace the base's whole
        folder_set = path.parent / f"{base}.toml"
        inherited = load(folder_set if folder_set.is_file() else base, (*_derived, path.resolve()))
        out = inherited | out
    _check_lengths(path, out.get("arm", {}))
    out.setdefault("meta", {}).setdefault("file", str(path))
    return out
