"""Motor catalog and robot-file edits for design sweeps (Section V: "changing various actuators").

The catalog (``data/motor_catalog.yaml``) lists DC servo motors in the robot file's own units
(Table 3 keys of ``scara.yaml`` plus the per-axis motor/drive keys of its ``assumed:`` section).
:func:`apply_motor` replaces one axis's entries of a raw robot-file mapping by a catalog motor;
:func:`set_dotted` sets any key by a dotted path (``gains_si.speed_kp_A_s_per_rad[0]``).
:func:`write_robot_file` writes the edited mapping and validates it with ``load_robot``, so a
swept robot is checked by the same loader, units and error messages as the default one.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from scara_common.params import AXES, DEFAULT_PATH, RobotParams, load_robot, load_robot_data

# libyaml's safe loader and emitter where PyYAML has them (same safe types, same text; ~10x faster)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

__all__ = [
    "CATALOG_PATH",
    "MotorEntry",
    "load_catalog",
    "axis_index",
    "load_raw",
    "get_dotted",
    "set_dotted",
    "apply_motor",
    "write_robot_file",
]

CATALOG_PATH = Path(__file__).resolve().parent / "data" / "motor_catalog.yaml"

TABLE3_KEYS = (
    "rated_output_W",
    "rated_speed_rpm",
    "rated_torque_kgfcm",
    "torque_constant_kgfcm_per_A",
    "voltage_constant_V_per_krpm",
    "armature_resistance_ohm",
    "armature_inductance_mH",
    "weight_kgf",
    "encoder_resolution_ppr",
)
ASSUMED_KEYS = (
    "motor_inertia_kgm2",
    "motor_viscous_friction_Nms_per_rad",
    "current_limit_A",
    "current_adc_full_scale_A",
)


@dataclass(frozen=True)
class MotorEntry:
    """One catalog motor: ``table3`` and ``assumed`` hold per-axis values in robot-file units."""

    name: str
    description: str
    source: str
    table3: dict[str, float]
    assumed: dict[str, float]


def load_catalog(path: str | Path | None = None) -> dict[str, MotorEntry]:
    """Catalog motors by name; raises ``ValueError`` naming the entry and key on a bad file."""
    path = Path(path) if path is not None else CATALOG_PATH
    data = yaml.load(path.read_text(), Loader=_LOADER)
    if not isinstance(data, dict) or not isinstance(data.get("motors"), dict):
        raise ValueError(f"{path}: must hold a mapping 'motors: {{name: entry}}'")
    out: dict[str, MotorEntry] = {}
    for name, e in data["motors"].items():
        if not isinstance(e, dict):
            raise ValueError(f"{path}: motors.{name}: must be a mapping")
        t3, asm = e.get("table3", {}), e.get("assumed", {})
        for section, keys, have in (("table3", TABLE3_KEYS, t3), ("assumed", ASSUMED_KEYS, asm)):
            if set(have) != set(keys):
                missing, extra = sorted(set(keys) - set(have)), sorted(set(have) - set(keys))
                raise ValueError(f"{path}: motors.{name}.{section}: missing {missing}, unknown {extra}")
            for k, v in have.items():
                if not isinstance(v, (int, float)) or isinstance(v, bool) or v <= 0:
                    raise ValueError(f"{path}: motors.{name}.{section}.{k}: must be a positive number, got {v!r}")
        out[str(name)] = MotorEntry(str(name), str(e.get("description", "")), str(e.get("source", "")), dict(t3),
                                    dict(asm))
    return out


def axis_index(axis: int | str) -> int:
    """Axis index 0..3 of ``"A" | "B" | "Z" | "W"`` (case-insensitive) or an int."""
    if isinstance(axis, str):
        key = axis.strip().upper()
        if key in AXES:
            return AXES.index(key)
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    if isinstance(axis, bool) or not 0 <= int(axis) < len(AXES):
        raise ValueError(f"axis index must be 0..{len(AXES) - 1}, got {axis!r}")
    return int(axis)


def load_raw(path: str | Path | None = None) -> dict[str, Any]:
    """The robot file as a plain validated mapping (paper units; an overlay merged with its base),
    default ``scara.yaml``."""
    return load_robot_data(path or DEFAULT_PATH)


_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _tokens(key: str) -> list[str | int]:
    toks: list[str | int] = []
    pos = 0
    for m in _TOKEN.finditer(key):
        if m.start() != pos and key[pos:m.start()] != ".":
            raise ValueError(f"bad dotted key {key!r} at {key[pos:]!r}")
        toks.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if pos != len(key) or not toks or not isinstance(toks[0], str):
        raise ValueError(f"bad dotted key {key!r} (expected e.g. 'gains_si.speed_kp_A_s_per_rad[0]')")
    return toks


def _walk(raw: Any, key: str, toks: list[str | int]) -> Any:
    node = raw
    for t in toks:
        if isinstance(t, int):
            if not isinstance(node, list) or not 0 <= t < len(node):
                raise KeyError(f"{key}: index [{t}] out of range")
            node = node[t]
        else:
            if not isinstance(node, dict) or t not in node:
                raise KeyError(f"{key}: no key {t!r}")
            node = node[t]
    return node


def get_dotted(raw: dict[str, Any], key: str) -> Any:
    """Value at dotted path ``key`` (``a.b[2]``); ``KeyError`` if it does not exist."""
    return _walk(raw, key, _tokens(key))


def set_dotted(raw: dict[str, Any], key: str, value: Any) -> None:
    """Set the existing entry at dotted path ``key`` in place (never creates keys: typos fail)."""
    toks = _tokens(key)
    parent = _walk(raw, key, toks[:-1])
    last = toks[-1]
    _walk(parent, key, [last])  # existence check with the same message
    if isinstance(value, tuple):
        value = list(value)
    parent[last] = value


def apply_motor(raw: dict[str, Any], axis: int | str, motor: MotorEntry) -> None:
    """Replace axis ``axis``'s Table 3 and motor/drive ``assumed`` entries by ``motor`` (in place).

    The axis's protection thresholds (``protection:``, docs/faults.md) follow the new drive
    values with the ratios of the file being edited, so the swapped robot still validates:

    - ``overcurrent_A[i]`` keeps its ratio to ``current_limit_A[i]`` (1.25 in scara.yaml),
      rounded to 0.5 A; if that reaches the new current A/D full scale, the midpoint of the
      new current limit and full scale is used instead;
    - ``following_error_limit_counts[i]`` scales with the encoder resolution (the normal
      following error n w / Kp is fixed in motor radians, so in counts it goes with CPR),
      rounded up to whole counts;
    - ``thermal_time_constant_s[i]`` stays (the catalog has no winding time constant); the
      I^2t trip level follows by itself (rated current = new rated torque / new K_t).
    """
    i = axis_index(axis)
    asm, t3 = raw["assumed"], raw["table3_motors"]
    old_limit = float(asm["current_limit_A"][i])
    old_ppr = float(t3["encoder_resolution_ppr"][i])
    for k, v in motor.table3.items():
        t3[k][i] = int(v) if k == "encoder_resolution_ppr" else float(v)
    for k, v in motor.assumed.items():
        asm[k][i] = float(v)
    prot = raw.get("protection")
    if not isinstance(prot, dict):
        return
    limit, fs = float(asm["current_limit_A"][i]), float(asm["current_adc_full_scale_A"][i])
    if "overcurrent_A" in prot:
        oc = round(float(prot["overcurrent_A"][i]) / old_limit * limit * 2.0) / 2.0
        prot["overcurrent_A"][i] = oc if limit < oc < fs else (limit + fs) / 2.0
    if "following_error_limit_counts" in prot:
        fe = float(prot["following_error_limit_counts"][i]) * float(t3["encoder_resolution_ppr"][i]) / old_ppr
        prot["following_error_limit_counts"][i] = int(math.ceil(fe - 1e-9))


def write_robot_file(
    path: str | Path,
    base: str | Path | dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
    motors: dict[str, str] | None = None,
    catalog: dict[str, MotorEntry] | None = None,
) -> RobotParams:
    """Write ``base`` (file or mapping) with ``motors`` ({axis: catalog name}) then ``overrides``
    ({dotted key: value}) applied to ``path``; return its validated :class:`RobotParams`.

    Motors go first so that an explicit override of one of their keys wins.
    """
    raw = copy.deepcopy(base) if isinstance(base, dict) else load_raw(base)
    if motors:
        catalog = catalog if catalog is not None else load_catalog()
        for axis, name in motors.items():
            if name not in catalog:
                raise ValueError(f"motor {name!r} is not in the catalog (have {sorted(catalog)})")
            apply_motor(raw, axis, catalog[name])
    for key, value in (overrides or {}).items():
        set_dotted(raw, key, value)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.dump(raw, Dumper=_DUMPER, sort_keys=False))   # the text of yaml.safe_dump
    return load_robot(path)
