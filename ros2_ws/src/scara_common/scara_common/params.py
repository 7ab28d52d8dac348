"""The robot parameter file: load, validate, convert to SI (the only place units change).

The YAML (``config/scara.yaml``) keeps the paper's units (kgf*cm, V/krpm, mH, "1:100",
pulses/rev, degrees, mm). :func:`load_robot` checks every key and value and returns a
frozen :class:`RobotParams` in SI units (rad, m, kg, s, A, V, N*m, ohm, H).

Axis order everywhere: A, B, Z, W (index 0..3). Z is prismatic; its "motor angle per
joint displacement" ratio is in rad/m.

Overlays: a robot file whose top level has ``overlay_of:`` (a base robot file, relative to the
overlay; ``null`` = the paper's SCARA) holds only the keys it changes, in the same tree. Mappings
merge key by key, any other value (a list of four, a scalar) replaces the base's whole. The base
is validated first (its errors name the base), then the overlay's keys must exist in the schema
and the merged file passes every check (errors name the overlay). Overlays may stack (an overlay
of an overlay), up to :data:`MAX_OVERLAY_DEPTH`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from scara_common import timebase as tb

AXES = ("A", "B", "Z", "W")
JOINT_NAMES = ("joint_a", "joint_b", "joint_z", "joint_w")
N_AXES = 4

KGF_CM_TO_NM = 9.80665e-2  # 1 kgf*cm = 9.80665 N * 0.01 m
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
V_PER_KRPM_TO_V_S_PER_RAD = 1.0 / (1000.0 * RPM_TO_RAD_S)
DEG = math.pi / 180.0
MM = 1e-3

DEFAULT_PATH = Path(__file__).resolve().parent / "config" / "scara.yaml"
# libyaml's safe loader when PyYAML has it (10x faster, same YAML 1.1 safe types), else the Python one
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
OVERLAY_KEY = "overlay_of"
MAX_OVERLAY_DEPTH = 8


class ParameterError(ValueError):
    """A parameter file is invalid. ``str()`` names the file, the key and the reason."""

    def __init__(self, path: str | Path, key: str, reason: str) -> None:
        self.path = str(path)
        self.key = key
        self.reason = reason
        super().__init__(f"{self.path}: {key}: {reason}")


@dataclass(frozen=True)
class JointParams:
    """One joint (Table 1). Revolute: rad, rad/s. Prismatic (Z): m, m/s."""

    name: str
    prismatic: bool
    lower: float
    upper: float
    max_speed: float
    max_accel: float = math.inf  # peak profile acceleration (assumed.max_accel): rad/s^2, Z m/s^2


@dataclass(frozen=True)
class LinkParams:
    """One link (Table 2). ``izz_com`` is the inertia about the vertical axis through the CoM."""

    mass_kg: float
    radius_of_gyration_m: float
    mass_center_m: float
    izz_com_kgm2: float


@dataclass(frozen=True)
class MotorParams:
    """One DC servo motor and its transmission (Table 3 plus assumptions), SI.

    ``gear_ratio`` n_i = theta_m / theta_joint (rad/rad, or rad/m for Z).
    ``gear_loss_Nms`` is the equivalent viscous transmission loss at the motor shaft.
    """

    rated_power_W: float
    rated_speed_rad_s: float
    rated_torque_Nm: float
    kt_Nm_per_A: float
    kb_V_s_per_rad: float
    resistance_ohm: float
    inductance_H: float
    gear_ratio: float
    mass_kg: float
    encoder_lines: int
    counts_per_rev: int
    inertia_kgm2: float
    viscous_friction_Nms: float
    efficiency: float
    gear_loss_Nms: float
    rated_current_A: float
    max_speed_rad_s: float


@dataclass(frozen=True)
class DriveParams:
    """Converters and power stage shared by the axis controller, servo driver and plant."""

    bus_voltage_V: float
    pwm_carrier_period_ns: int
    pwm_pulses_per_period: int
    pwm_timer_resolution_ns: int
    dead_time_ns: int
    storage_time_ns: int
    speed_command_vmax_V: float
    da_bits: int
    speed_ad_bits: int
    current_adc_bits: int
    current_adc_full_scale_A: tuple[float, ...]
    current_limit_A: tuple[float, ...]


@dataclass(frozen=True)
class GainsSI:
    """Control gains in SI, per axis (see docs/gains.md)."""

    position_kp: tuple[float, ...]
    position_ki: tuple[float, ...]
    speed_kp: tuple[float, ...]
    speed_ki: tuple[float, ...]
    current_kp: tuple[float, ...]
    current_ki: tuple[float, ...]


@dataclass(frozen=True)
class ProtectionParams:
    """Drive protections (``protection:`` of the robot file, docs/faults.md), SI, per axis.

    ``following_error_limit_counts``: |r - counts| that trips the axis controller (counts) when it
    is exceeded on ``following_error_samples`` consecutive position samples (1.6 ms each).
    ``overcurrent_A``: |sensed current| that trips the servo driver at once (A).
    ``thermal_time_constant_s``: winding time constant of the I^2t model (s); the servo trips
    when the modelled equivalent current exceeds the motor's rated current.
    ``soft_limit_margin``: overtravel beyond the Table 1 range that trips the main controller
    (rad; Z m). ``*_watchdog_ticks``: missing-input time that disables servo / plant (ticks).
    """

    following_error_limit_counts: tuple[int, ...]
    following_error_samples: int
    overcurrent_A: tuple[float, ...]
    thermal_time_constant_s: tuple[float, ...]
    soft_limit_margin: tuple[float, ...]
    servo_watchdog_ticks: int
    plant_watchdog_ticks: int


@dataclass(frozen=True)
class RobotParams:
    """The whole robot in SI. Build with :func:`load_robot`."""

    source: str
    joints: tuple[JointParams, ...]
    links: tuple[LinkParams, ...]
    motors: tuple[MotorParams, ...]
    drive: DriveParams
    gains: GainsSI
    a1_m: float
    a2_m: float
    d2_m: float
    base_height_m: float
    gravity_m_s2: float
    max_payload_kg: float
    max_compound_speed_m_s: float
    repeatability_m: float
    joint_friction: tuple[float, ...]
    drive_unit_gains: dict[str, tuple[int, ...]] = field(compare=False)
    max_cartesian_accel_m_s2: float = math.inf  # LIN/CIRC tool acceleration limit (assumed)
    protection: ProtectionParams | None = None  # drive protections (load_robot always sets them)

    def motor_array(self, attr: str):
        """Per-axis numpy array of a :class:`MotorParams` attribute."""
        return np.array([getattr(m, attr) for m in self.motors], dtype=float)


# --------------------------------------------------------------------------- checks

_SCHEMA: dict[str, Any] = {
    "table1_specification": {
        "joint_limits": {"A_deg": "pair", "B_deg": "pair", "Z_mm": "pair", "W_deg": "pair"},
        "max_speed": {"A_deg_s": "pos", "B_deg_s": "pos", "Z_mm_s": "pos", "W_deg_s": "pos"},
        "arm_length_mm": {"first": "pos", "second": "pos"},
        "max_compound_speed_m_s": "pos",
        "repeatability_mm": "pos",
        "max_payload_kg": "nonneg",
    },
    "table2_links": {
        "mass_kg": "pos4",
        "radius_of_gyration_m": "pos4",
        "mass_center_m": "nonneg4",
    },
    "table3_motors": {
        "rated_output_W": "pos4",
        "rated_speed_rpm": "pos4",
        "rated_torque_kgfcm": "pos4",
        "torque_constant_kgfcm_per_A": "pos4",
        "voltage_constant_V_per_krpm": "pos4",
        "armature_resistance_ohm": "pos4",
        "armature_inductance_mH": "pos4",
        "gear_ratio": "ratio4",
        "weight_kgf": "pos4",
        "encoder_resolution_ppr": "posint4",
    },
    "table4_control": {
        "sampling_time_ms": {"position": "pos", "speed": "pos", "current": "pos"},
        "main_period_ms": "pos",
        "drive_units": {
            "position_kp": "int4",
            "position_ki": "int4",
            "speed_kp": "int4",
            "speed_ki": "int4",
        },
    },
    "assumed": {
        "motor_inertia_kgm2": "pos4",
        "motor_viscous_friction_Nms_per_rad": "nonneg4",
        "transmission_efficiency": "eff4",
        "joint_viscous_friction": "nonneg4",
        "d2_mm": "finite",
        "base_height_mm": "nonneg",
        "gravity_m_s2": "nonneg",
        "encoder_quadrature": "quad",
        "speed_command_vmax_V": "pos",
        "da_bits": "bits",
        "speed_ad_bits": "bits",
        "max_motor_speed_rpm": "pos4",
        "bus_voltage_V": "pos",
        "pwm_carrier_hz": "pos",
        "pwm_timer_resolution_ns": "posint",
        "dead_time_us": "nonneg",
        "storage_time_us": "nonneg",
        "current_adc_bits": "bits",
        "current_adc_full_scale_A": "pos4",
        "current_limit_A": "pos4",
        "max_accel": {"A_deg_s2": "pos", "B_deg_s2": "pos", "Z_mm_s2": "pos", "W_deg_s2": "pos"},
        "max_cartesian_accel_m_s2": "pos",
    },
    "gains_si": {
        "position_kp_per_s": "nonneg4",
        "position_ki_per_s2": "nonneg4",
        "speed_kp_A_s_per_rad": "nonneg4",
        "speed_ki_A_per_rad": "nonneg4",
        "current_kp_V_per_A": "nonneg4",
        "current_ki_V_per_A_s": "nonneg4",
    },
    "protection": {
        "following_error_limit_counts": "posint4",
        "following_error_filter_ms": "pos",
        "overcurrent_A": "pos4",
        "thermal_time_constant_s": "pos4",
        "soft_limit_margin": {"A_deg": "nonneg", "B_deg": "nonneg", "Z_mm": "nonneg", "W_deg": "nonneg"},
        "watchdog_ms": {"servo_speed_command": "pos", "plant_pwm": "pos"},
    },
}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_scalar(path: Path, key: str, v: Any, kind: str) -> None:
    err = lambda reason: ParameterError(path, key, reason)  # noqa: E731
    if kind in ("posint", "bits", "quad"):
        if not isinstance(v, int) or isinstance(v, bool):
            raise err(f"must be an integer, got {v!r}")
        if kind == "posint" and v <= 0:
            raise err(f"must be positive, got {v}")
        if kind == "bits" and not 4 <= v <= 24:
            raise err(f"converter resolution must be 4..24 bits, got {v}")
        if kind == "quad" and v not in (1, 2, 4):
            raise err(f"encoder decoding multiplier must be 1, 2 or 4, got {v}")
        return
    if kind == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            raise err(f"must be an integer, got {v!r}")
        return
    if kind == "ratio":
        if not isinstance(v, str) or ":" not in v:
            raise err(f'must be a ratio string like "1:100", got {v!r}')
        left, _, right = v.partition(":")
        try:
            lv, rv = float(left), float(right)
        except ValueError:
            raise err(f'must be a ratio string like "1:100", got {v!r}') from None
        if not (math.isfinite(lv) and math.isfinite(rv)) or lv <= 0 or rv <= 0:
            raise err(f"ratio terms must be positive and finite, got {v!r}")
        return
    if not _is_number(v):
        raise err(f"must be a number, got {v!r}")
    if not math.isfinite(float(v)):
        raise err(f"must be finite, got {v!r}")
    if kind == "pos" and v <= 0:
        raise err(f"must be positive, got {v}")
    if kind == "nonneg" and v < 0:
        raise err(f"must not be negative, got {v}")
    if kind == "eff" and not 0 < v <= 1:
        raise err(f"efficiency must be in (0, 1], got {v}")


def _check(path: Path, prefix: str, data: Any, schema: Any) -> None:
    if isinstance(schema, dict):
        if not isinstance(data, dict):
            raise ParameterError(path, prefix or "<top>", f"must be a mapping, got {type(data).__name__}")
        for k in data:
            if k not in schema:
                name = str(k) if str(k).strip() else repr(k)
                key = f"{prefix}.{name}" if prefix else name
                raise ParameterError(path, key, f"unknown key (expected one of {sorted(schema)})")
        for k, sub in schema.items():
            key = f"{prefix}.{k}".lstrip(".")
            if k not in data:
                raise ParameterError(path, key, "missing")
            _check(path, key, data[k], sub)
        return
    if schema.endswith("4") or schema == "pair":
        n = 2 if schema == "pair" else N_AXES
        if not isinstance(data, list) or len(data) != n:
            what = "[lower, upper]" if schema == "pair" else "a list of 4 values (A, B, Z, W)"
            raise ParameterError(path, prefix, f"must be {what}, got {data!r}")
        base = "finite" if schema == "pair" else schema[:-1]
        for i, v in enumerate(data):
            _check_scalar(path, f"{prefix}[{i}]", v, base)
        if schema == "pair" and not data[0] < data[1]:
            raise ParameterError(path, prefix, f"lower limit must be below upper limit, got {data!r}")
        return
    _check_scalar(path, prefix, data, schema)


def _ratio(s: str) -> float:
    left, _, right = s.partition(":")
    return float(right) / float(left)


def _ns(path: Path, key: str, seconds: float, tick_ns: int | None = None, *, allow_zero: bool = False) -> int:
    ns = seconds * 1e9
    if not (0.0 if allow_zero else 1.0) <= ns <= 1e18:   # no zero period in the divisions below; finite ints
        raise ParameterError(path, key, f"must be between {0 if allow_zero else 1} ns and 1e9 s, got {ns} ns")
    n = round(ns)
    if abs(ns - n) > 1e-6:
        raise ParameterError(path, key, f"must be a whole number of nanoseconds, got {ns} ns")
    if tick_ns is not None and n % tick_ns:
        raise ParameterError(path, key, f"must be a whole multiple of the {tick_ns / 1e6} ms current period")
    return n


# --------------------------------------------------------------------------- loader


def _read_yaml(path: Path, reads: list[tuple[Path, str]] | None = None) -> Any:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(path, "<file>", f"cannot read: {exc.strerror or exc}") from None
    if reads is not None:
        reads.append((path, text))
    try:
        return yaml.load(text, Loader=_YAML_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "<file>"
        raise ParameterError(path, where, f"not valid YAML: {getattr(exc, 'problem', exc)}") from None


def _check_overlay_keys(path: Path, prefix: str, data: Any, schema: Any) -> None:
    """Every key of an overlay names an entry of the schema; a leaf is checked after the merge."""
    if not isinstance(schema, dict):
        return
    if not isinstance(data, dict):
        raise ParameterError(path, prefix or "<top>", f"must be a mapping, got {type(data).__name__}")
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if k not in schema:
            raise ParameterError(path, key, f"unknown key (expected one of {sorted(schema)})")
        _check_overlay_keys(path, key, v, schema[k])


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _base_of(path: Path, data: Any) -> Path | None:
    if not isinstance(data, dict) or OVERLAY_KEY not in data:
        return None
    base = data[OVERLAY_KEY]
    if base is None:
        return DEFAULT_PATH
    if not isinstance(base, str) or not base.strip():
        raise ParameterError(path, OVERLAY_KEY,
                             f"must be a path to a robot file (relative to this file) or null, got {base!r}")
    return (path.parent / base).resolve()


def overlay_base(path: str | Path) -> Path | None:
    """The base file of an overlay (resolved; the paper's SCARA for ``overlay_of: null``), None if
    ``path`` is a complete robot file. Raises :class:`ParameterError` for an unreadable file."""
    path = Path(path)
    hit = _LOADED.get((str(path), str(path.resolve())))
    if hit is not None and _unchanged(hit[0]):   # a file load_robot read as it is now: its base was read next
        return hit[0][1][0] if len(hit[0]) > 1 else None
    return _base_of(path, _read_yaml(path))


def load_robot_data(path: str | Path | None = None, _seen: tuple[Path, ...] = (),
                    _reads: list[tuple[Path, str]] | None = None) -> dict[str, Any]:
    """The robot file as one validated mapping in file units, overlays merged onto their bases.

    Raises :class:`ParameterError` naming the file, the key and the reason.
    """
    path = Path(path) if path is not None else DEFAULT_PATH
    data = _read_yaml(path, _reads)
    base = _base_of(path, data)
    if base is not None:
        here = path.resolve()
        if base in (*_seen, here):
            raise ParameterError(path, OVERLAY_KEY, f"overlays form a cycle through {base}")
        if len(_seen) >= MAX_OVERLAY_DEPTH:
            raise ParameterError(path, OVERLAY_KEY, f"more than {MAX_OVERLAY_DEPTH} stacked overlays")
        try:
            base_data = load_robot_data(base, (*_seen, here), _reads)
        except ParameterError as exc:
            raise ParameterError(path, OVERLAY_KEY, f"base robot file is invalid: {exc}") from None
        over = {k: v for k, v in data.items() if k != OVERLAY_KEY}
        _check_overlay_keys(path, "", over, _SCHEMA)
        data = _merge(base_data, over)
    _check(path, "", data, _SCHEMA)
    return data


def load_robot(path: str | Path | None = None) -> RobotParams:
    """Load, validate and convert the robot file or overlay (default: the paper's SCARA).

    Raises :class:`ParameterError` naming the file, the key and the reason.
    """
    path = Path(path) if path is not None else DEFAULT_PATH
    key = (str(path), str(path.resolve()))   # the source as given, the file (relative paths: the cwd)
    hit = _LOADED.get(key)
    if hit is not None and _unchanged(hit[0]):
        return hit[1]
    reads: list[tuple[Path, str]] = []
    params = _convert(path, load_robot_data(path, _reads=reads))
    if len(_LOADED) >= _LOADED_MAX:
        _LOADED.pop(next(iter(_LOADED)))
    _LOADED[key] = (tuple(reads), params)
    return params


#: load_robot's results by path: (the files read and their texts, the params; the file first, then
#: its base and the base's base, if an overlay); a hit is used only while every file read still has
#: that text (the params are immutable)
_LOADED: dict[tuple[str, str], tuple[tuple[tuple[Path, str], ...], RobotParams]] = {}
_LOADED_MAX = 64


def _unchanged(reads: tuple[tuple[Path, str], ...]) -> bool:
    try:
        return all(p.read_text() == text for p, text in reads)
    except OSError:
        return False


def standalone_robot_text(path: str | Path) -> str:
    """Text of a robot file that stands on its own: the file itself, or an overlay merged with its
    base (YAML, file units; comments of the base are not kept)."""
    path = Path(path)
    base = overlay_base(path)
    if base is None:
        return path.read_text()
    head = f"# {path.name} (overlay of {base}) merged with its base\n"
    return head + yaml.safe_dump(load_robot_data(path), sort_keys=False)


def _convert(path: Path, d: dict[str, Any]) -> RobotParams:
    """The validated file ``d`` in SI: one converter per paper table (and one per extra section), in
    the order their checks report errors."""
    t1, asm = d["table1_specification"], d["assumed"]
    joints = _table1_joints(t1, asm)
    links = _table2_links(path, d["table2_links"])
    motors = _table3_motors(d["table3_motors"], asm)
    tick_ns = _table4_tick_ns(path, d["table4_control"])
    drive = _drive(path, asm, tick_ns)
    protection = _protection(path, d["protection"], drive, tick_ns)
    return RobotParams(
        source=str(path),
        joints=joints,
        links=links,
        motors=motors,
        drive=drive,
        gains=_gains_si(d["gains_si"]),
        a1_m=t1["arm_length_mm"]["first"] * MM,
        a2_m=t1["arm_length_mm"]["second"] * MM,
        d2_m=asm["d2_mm"] * MM,
        base_height_m=asm["base_height_mm"] * MM,
        gravity_m_s2=float(asm["gravity_m_s2"]),
        max_payload_kg=float(t1["max_payload_kg"]),
        max_compound_speed_m_s=float(t1["max_compound_speed_m_s"]),
        repeatability_m=t1["repeatability_mm"] * MM,
        joint_friction=tuple(float(x) for x in asm["joint_viscous_friction"]),
        drive_unit_gains={k: tuple(int(x) for x in v) for k, v in d["table4_control"]["drive_units"].items()},
        max_cartesian_accel_m_s2=float(asm["max_cartesian_accel_m_s2"]),
        protection=protection,
    )


def _table1_joints(t1: dict[str, Any], asm: dict[str, Any]) -> tuple[JointParams, ...]:
    """Table 1 (joint ranges, maximum speeds) and the assumed maximum accelerations."""
    lim, spd, acc = t1["joint_limits"], t1["max_speed"], asm["max_accel"]
    return (
        JointParams("joint_a", False, lim["A_deg"][0] * DEG, lim["A_deg"][1] * DEG, spd["A_deg_s"] * DEG,
                    acc["A_deg_s2"] * DEG),
        JointParams("joint_b", False, lim["B_deg"][0] * DEG, lim["B_deg"][1] * DEG, spd["B_deg_s"] * DEG,
                    acc["B_deg_s2"] * DEG),
        JointParams("joint_z", True, lim["Z_mm"][0] * MM, lim["Z_mm"][1] * MM, spd["Z_mm_s"] * MM,
                    acc["Z_mm_s2"] * MM),
        JointParams("joint_w", False, lim["W_deg"][0] * DEG, lim["W_deg"][1] * DEG, spd["W_deg_s"] * DEG,
                    acc["W_deg_s2"] * DEG),
    )


def _table2_links(path: Path, t2: dict[str, Any]) -> tuple[LinkParams, ...]:
    """Table 2 (link masses, radii of gyration, mass centres) with each link's inertia about its CoM."""
    links = []
    for i in range(N_AXES):
        m, k, c = t2["mass_kg"][i], t2["radius_of_gyration_m"][i], t2["mass_center_m"][i]
        if i < 2:  # arms: CoM off the joint axis; parallel-axis theorem
            if k <= c:
                raise ParameterError(
                    path, f"table2_links.radius_of_gyration_m[{i}]",
                    f"must exceed the mass center distance {c} m (inertia about the CoM would be negative)",
                )
            izz = m * (k * k - c * c)
        else:  # Z, W: CoM on the vertical axis
            izz = m * k * k
        if not (math.isfinite(izz) and izz > 0):   # e.g. a denormal or huge mass/radius: under- or overflow
            raise ParameterError(
                path, f"table2_links.radius_of_gyration_m[{i}]",
                f"gives a link inertia of {izz} kg m^2 with mass {m} kg: must be positive and finite",
            )
        links.append(LinkParams(float(m), float(k), float(c), float(izz)))
    return tuple(links)


def _table3_motors(t3: dict[str, Any], asm: dict[str, Any]) -> tuple[MotorParams, ...]:
    """Table 3 (the DC motors) and the assumed motor, transmission and encoder values."""
    motors = []
    for i in range(N_AXES):
        rated_speed = t3["rated_speed_rpm"][i] * RPM_TO_RAD_S
        rated_torque = t3["rated_torque_kgfcm"][i] * KGF_CM_TO_NM
        kt = t3["torque_constant_kgfcm_per_A"][i] * KGF_CM_TO_NM
        eta = float(asm["transmission_efficiency"][i])
        lines = int(t3["encoder_resolution_ppr"][i])
        motors.append(
            MotorParams(
                rated_power_W=float(t3["rated_output_W"][i]),
                rated_speed_rad_s=rated_speed,
                rated_torque_Nm=rated_torque,
                kt_Nm_per_A=kt,
                kb_V_s_per_rad=t3["voltage_constant_V_per_krpm"][i] * V_PER_KRPM_TO_V_S_PER_RAD,
                resistance_ohm=float(t3["armature_resistance_ohm"][i]),
                inductance_H=t3["armature_inductance_mH"][i] * 1e-3,
                gear_ratio=_ratio(t3["gear_ratio"][i]),
                mass_kg=float(t3["weight_kgf"][i]),  # kgf of weight -> kg of mass (1 kgf = g0 * 1 kg)
                encoder_lines=lines,
                counts_per_rev=lines * int(asm["encoder_quadrature"]),
                inertia_kgm2=float(asm["motor_inertia_kgm2"][i]),
                viscous_friction_Nms=float(asm["motor_viscous_friction_Nms_per_rad"][i]),
                efficiency=eta,
                gear_loss_Nms=(1.0 - eta) * rated_torque / rated_speed,
                rated_current_A=rated_torque / kt,
                max_speed_rad_s=asm["max_motor_speed_rpm"][i] * RPM_TO_RAD_S,
            )
        )
    return tuple(motors)


def _table4_tick_ns(path: Path, t4: dict[str, Any]) -> int:
    """Table 4's sampling times, checked against the fixed schedule; the current period (ns).

    The multirate schedule is the paper's, fixed in scara_common.timebase (the blocks' declared
    schedules, scara_common.graph, and the topic contract are built on it): the robot file states
    Table 4's sampling times for the record, and they must be those.
    """
    sampling = t4["sampling_time_ms"]
    tick_ns = _ns(path, "table4_control.sampling_time_ms.current", sampling["current"] * 1e-3)
    got = (tick_ns,
           _ns(path, "table4_control.sampling_time_ms.speed", sampling["speed"] * 1e-3, tick_ns),
           _ns(path, "table4_control.sampling_time_ms.position", sampling["position"] * 1e-3, tick_ns),
           _ns(path, "table4_control.main_period_ms", t4["main_period_ms"] * 1e-3, tick_ns))
    fixed = tuple(n * tb.TICK_NS for n in (tb.CURRENT_TICKS, tb.SPEED_TICKS, tb.POSITION_TICKS, tb.MAIN_TICKS))
    if got != fixed:
        raise ParameterError(
            path, "table4_control",
            f"sampling times must be the paper's 0.2/1.0/1.6/16 ms (got {[g * 1e-6 for g in got]} ms); "
            "the schedule is fixed in scara_common/timebase.py",
        )
    return tick_ns


def _drive(path: Path, asm: dict[str, Any], tick_ns: int) -> DriveParams:
    """The assumed drive: bus, PWM carrier and timer, dead and storage time, converters, current limits."""
    res_ns = int(asm["pwm_timer_resolution_ns"])
    carrier_ns = _ns(path, "assumed.pwm_carrier_hz", 1.0 / asm["pwm_carrier_hz"])
    if tick_ns % carrier_ns:
        raise ParameterError(
            path, "assumed.pwm_carrier_hz", "the current period must hold a whole number of carrier cycles"
        )
    if carrier_ns % (2 * res_ns):
        raise ParameterError(
            path, "assumed.pwm_timer_resolution_ns", "half a carrier cycle must be a whole number of timer steps"
        )
    dead_ns = _ns(path, "assumed.dead_time_us", asm["dead_time_us"] * 1e-6, allow_zero=True)
    storage_ns = _ns(path, "assumed.storage_time_us", asm["storage_time_us"] * 1e-6, allow_zero=True)
    for key, v in (("assumed.dead_time_us", dead_ns), ("assumed.storage_time_us", storage_ns)):
        if v % res_ns:
            raise ParameterError(path, key, f"must be a whole number of {res_ns} ns timer steps")
        if 4 * v >= carrier_ns:
            raise ParameterError(path, key, "must be well below a quarter of the carrier period")
    drive = DriveParams(
        bus_voltage_V=float(asm["bus_voltage_V"]),
        pwm_carrier_period_ns=carrier_ns,
        pwm_pulses_per_period=tick_ns // carrier_ns,
        pwm_timer_resolution_ns=res_ns,
        dead_time_ns=dead_ns,
        storage_time_ns=storage_ns,
        speed_command_vmax_V=float(asm["speed_command_vmax_V"]),
        da_bits=int(asm["da_bits"]),
        speed_ad_bits=int(asm["speed_ad_bits"]),
        current_adc_bits=int(asm["current_adc_bits"]),
        current_adc_full_scale_A=tuple(float(x) for x in asm["current_adc_full_scale_A"]),
        current_limit_A=tuple(float(x) for x in asm["current_limit_A"]),
    )
    for i in range(N_AXES):
        if drive.current_limit_A[i] >= drive.current_adc_full_scale_A[i]:
            raise ParameterError(path, f"assumed.current_limit_A[{i}]", "must be below the current A/D full scale")
    return drive


def _gains_si(g: dict[str, Any]) -> GainsSI:
    """``gains_si``: the controller gains in SI (Table 4 gives drive units only)."""
    return GainsSI(
        position_kp=tuple(float(x) for x in g["position_kp_per_s"]),
        position_ki=tuple(float(x) for x in g["position_ki_per_s2"]),
        speed_kp=tuple(float(x) for x in g["speed_kp_A_s_per_rad"]),
        speed_ki=tuple(float(x) for x in g["speed_ki_A_per_rad"]),
        current_kp=tuple(float(x) for x in g["current_kp_V_per_A"]),
        current_ki=tuple(float(x) for x in g["current_ki_V_per_A_s"]),
    )


def _protection(path: Path, pr: dict[str, Any], drive: DriveParams, tick_ns: int) -> ProtectionParams:
    """``protection:`` in SI; the overcurrent trip lies between the current limit and the A/D full scale."""
    oc = tuple(float(x) for x in pr["overcurrent_A"])
    for i in range(N_AXES):
        if not drive.current_limit_A[i] < oc[i] < drive.current_adc_full_scale_A[i]:
            raise ParameterError(
                path, f"protection.overcurrent_A[{i}]",
                f"must lie above the current limit {drive.current_limit_A[i]} A and below the current A/D "
                f"full scale {drive.current_adc_full_scale_A[i]} A, got {oc[i]}",
            )
    pos_ns = tb.POSITION_TICKS * tick_ns
    fe_ns = _ns(path, "protection.following_error_filter_ms", pr["following_error_filter_ms"] * 1e-3)
    if fe_ns % pos_ns:
        raise ParameterError(path, "protection.following_error_filter_ms",
                             f"must be a whole multiple of the {pos_ns / 1e6} ms position period")
    m, wd = pr["soft_limit_margin"], pr["watchdog_ms"]
    ticks = {
        k: _ns(path, f"protection.watchdog_ms.{k}", wd[k] * 1e-3, tick_ns) // tick_ns
        for k in ("servo_speed_command", "plant_pwm")
    }
    return ProtectionParams(
        following_error_limit_counts=tuple(int(x) for x in pr["following_error_limit_counts"]),
        following_error_samples=fe_ns // pos_ns,
        overcurrent_A=oc,
        thermal_time_constant_s=tuple(float(x) for x in pr["thermal_time_constant_s"]),
        soft_limit_margin=(m["A_deg"] * DEG, m["B_deg"] * DEG, m["Z_mm"] * MM, m["W_deg"] * DEG),
        servo_watchdog_ticks=ticks["servo_speed_command"],
        plant_watchdog_ticks=ticks["plant_pwm"],
    )
