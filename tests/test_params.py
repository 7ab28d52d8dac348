"""The robot file loader: unit conversions (hand-computed) and rejection of bad files."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml
from scara_common.params import DEFAULT_PATH, ParameterError, load_robot, overlay_base

G0 = 9.80665  # standard gravity: 1 kgf = 9.80665 N


@pytest.fixture(scope="module")
def params():
    return load_robot()


@pytest.fixture(scope="module")
def default_dict() -> dict:
    return yaml.safe_load(DEFAULT_PATH.read_text())


# --------------------------------------------------------------------------- conversions


def test_torque_units_kgf_cm_to_newton_metre(params):
    # 6.5 kgf cm = 6.5 * 9.80665 N * 0.01 m = 0.63743225 N m
    assert params.motors[0].rated_torque_Nm == pytest.approx(0.63743225, rel=1e-12)
    assert params.motors[3].rated_torque_Nm == pytest.approx(1.9 * 0.0980665, rel=1e-12)
    # Kt A: 1.21 kgf cm / A = 0.118660465 N m / A
    assert params.motors[0].kt_Nm_per_A == pytest.approx(0.118660465, rel=1e-12)
    # rated current = rated torque / Kt = 6.5 / 1.21 A
    assert params.motors[0].rated_current_A == pytest.approx(6.5 / 1.21, rel=1e-12)


def test_voltage_constant_v_per_krpm_to_v_s_per_rad(params):
    # 12.4 V per 1000 rpm; 1000 rpm = 1000 * 2 pi / 60 rad/s = 104.7197551 rad/s
    assert params.motors[0].kb_V_s_per_rad == pytest.approx(12.4 / 104.71975511965977, rel=1e-12)
    assert params.motors[0].kb_V_s_per_rad == pytest.approx(0.11841127, rel=1e-7)
    assert params.motors[2].kb_V_s_per_rad == pytest.approx(8.5 * 60 / (2000 * math.pi), rel=1e-12)
    # The catalogue's Kt and Kb differ by about 0.2 % in SI (docs/model.md).
    rel = params.motors[0].kt_Nm_per_A / params.motors[0].kb_V_s_per_rad - 1.0
    assert 0.001 < rel < 0.003


def test_electrical_units(params):
    assert params.motors[0].inductance_H == pytest.approx(0.6e-3, rel=1e-12)
    assert params.motors[3].inductance_H == pytest.approx(0.39e-3, rel=1e-12)
    assert params.motors[1].resistance_ohm == 0.58
    assert params.motors[0].rated_speed_rad_s == pytest.approx(100 * math.pi, rel=1e-12)  # 3000 rpm


def test_gear_ratios_and_ball_screw_lead(params):
    n = [m.gear_ratio for m in params.motors]
    assert n == [100.0, 80.0, 785.4, 13.3]
    # Z: 785.4 rad of motor per metre -> lead 2 pi / 785.4 m per motor revolution = 8.0 mm
    assert 2 * math.pi / params.motors[2].gear_ratio == pytest.approx(8.0e-3, abs=1e-7)


def test_encoder_counts_per_rev(params):
    assert [m.encoder_lines for m in params.motors] == [1000, 1000, 500, 500]
    assert [m.counts_per_rev for m in params.motors] == [4000, 4000, 2000, 2000]  # quadrature x4


def test_link_inertia_about_com(params):
    a, b, z, w = params.links
    # arms: parallel-axis theorem, I_com = m (k^2 - c^2)
    assert a.izz_com_kgm2 == pytest.approx(16.81 * (0.0841 - 0.041209), rel=1e-12)   # 0.72099771
    assert a.izz_com_kgm2 == pytest.approx(0.72099771, rel=1e-9)
    assert b.izz_com_kgm2 == pytest.approx(8.71 * (0.040401 - 0.026244), rel=1e-12)  # 0.12330747
    # Z, W: CoM on the axis, I_com = m k^2
    assert z.izz_com_kgm2 == pytest.approx(0.3 * 0.015876, rel=1e-12)
    assert w.izz_com_kgm2 == pytest.approx(0.97 * 8.1e-5, rel=1e-12)
    assert [lk.mass_kg for lk in params.links] == [16.81, 8.71, 0.3, 0.97]


def test_geometry_limits_and_speeds(params):
    assert params.a1_m == pytest.approx(0.35) and params.a2_m == pytest.approx(0.30)
    assert params.d2_m == pytest.approx(0.05)
    ja, jb, jz, jw = params.joints
    assert (ja.lower, ja.upper) == pytest.approx((-2 * math.pi / 3, 2 * math.pi / 3))
    assert jb.upper == pytest.approx(math.radians(140))
    assert jz.prismatic and not ja.prismatic
    assert (jz.lower, jz.upper, jz.max_speed) == pytest.approx((0.0, 0.15, 0.5))
    assert jw.max_speed == pytest.approx(math.radians(450))


def test_transmission_loss_and_timing(params):
    # b_gear = (1 - eta) tau_rated / w_rated; A: 0.2 * 0.63743225 / (100 pi)
    assert params.motors[0].gear_loss_Nms == pytest.approx(0.2 * 0.63743225 / (100 * math.pi), rel=1e-12)
    assert not hasattr(params, "timing")   # the schedule is fixed (scara_common.timebase), not a parameter
    d = params.drive
    assert d.pwm_carrier_period_ns == 100_000 and d.pwm_pulses_per_period == 2
    assert (d.dead_time_ns, d.storage_time_ns) == (4000, 2000)


# --------------------------------------------------------------------------- bad files


def _write(tmp_path: Path, data: dict, name: str = "robot.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def _expect_error(path: Path, key: str, *reason_words: str) -> ParameterError:
    with pytest.raises(ParameterError) as info:
        load_robot(path)
    err = info.value
    msg = str(err)
    assert str(path) in msg
    assert key in msg, msg
    assert err.key == key
    for word in reason_words:
        assert word in msg, msg
    return err


def test_default_file_round_trips_through_yaml(tmp_path, default_dict, params):
    p = _write(tmp_path, default_dict)
    other = load_robot(p)
    assert other.motors == params.motors and other.links == params.links and other.source == str(p)


def test_missing_key(tmp_path, default_dict):
    d = copy.deepcopy(default_dict)
    del d["table3_motors"]["armature_resistance_ohm"]
    _expect_error(_write(tmp_path, d), "table3_motors.armature_resistance_ohm", "missing")


def test_unknown_key(tmp_path, default_dict):
    d = copy.deepcopy(default_dict)
    d["table2_links"]["colour"] = "orange"
    _expect_error(_write(tmp_path, d), "table2_links.colour", "unknown key")


@pytest.mark.parametrize(
    ("section", "key", "index", "value", "words"),
    [
        ("table2_links", "mass_kg", 1, "heavy", ("must be a number",)),
        ("table2_links", "mass_kg", 0, 0.0, ("must be positive",)),
        ("table2_links", "mass_kg", 2, -0.3, ("must be positive",)),
        ("table3_motors", "armature_resistance_ohm", 3, 0.0, ("must be positive",)),
        ("table3_motors", "armature_inductance_mH", 0, -0.6, ("must be positive",)),
        ("table3_motors", "encoder_resolution_ppr", 2, 500.5, ("integer",)),
        ("table3_motors", "torque_constant_kgfcm_per_A", 1, True, ("must be a number",)),
        ("assumed", "transmission_efficiency", 0, 1.2, ("efficiency",)),
    ],
)
def test_bad_values(tmp_path, default_dict, section, key, index, value, words):
    d = copy.deepcopy(default_dict)
    d[section][key][index] = value
    _expect_error(_write(tmp_path, d), f"{section}.{key}[{index}]", *words)


def test_wrong_list_length_and_wrong_type(tmp_path, default_dict):
    d = copy.deepcopy(default_dict)
    d["table2_links"]["mass_kg"] = [16.81, 8.71, 0.3]
    _expect_error(_write(tmp_path, d, "a.yaml"), "table2_links.mass_kg", "4 values")
    d = copy.deepcopy(default_dict)
    d["table3_motors"] = [1, 2, 3]
    _expect_error(_write(tmp_path, d, "b.yaml"), "table3_motors", "mapping")


def test_nan_in_yaml(tmp_path):
    text = DEFAULT_PATH.read_text()
    old = "armature_inductance_mH: [0.6, 0.7, 0.9, 0.39]"
    assert old in text
    p = tmp_path / "nan.yaml"
    p.write_text(text.replace(old, "armature_inductance_mH: [0.6, .nan, 0.9, 0.39]"))
    _expect_error(p, "table3_motors.armature_inductance_mH[1]", "finite")


@pytest.mark.parametrize("ratio", ["1-100", "1:0", "a:b", "0:100", "1:.inf", 100])
def test_bad_ratio(tmp_path, default_dict, ratio):
    d = copy.deepcopy(default_dict)
    d["table3_motors"]["gear_ratio"][0] = ratio
    _expect_error(_write(tmp_path, d), "table3_motors.gear_ratio[0]", "ratio")


def test_invalid_yaml_syntax(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("table1_specification:\n  joint_limits: [1, 2\nfoo: bar\n")
    with pytest.raises(ParameterError) as info:
        load_robot(p)
    msg = str(info.value)
    assert str(p) in msg and "not valid YAML" in msg and "line" in msg


def test_unreadable_and_empty_file(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParameterError, match="cannot read"):
        load_robot(missing)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    _expect_error(empty, "<top>", "mapping")


def test_physically_inconsistent_values(tmp_path, default_dict):
    d = copy.deepcopy(default_dict)
    d["table2_links"]["radius_of_gyration_m"][1] = 0.15  # below the 0.162 m mass center
    _expect_error(_write(tmp_path, d, "a.yaml"), "table2_links.radius_of_gyration_m[1]", "negative")
    d = copy.deepcopy(default_dict)
    d["table1_specification"]["joint_limits"]["A_deg"] = [120.0, -120.0]
    _expect_error(_write(tmp_path, d, "b.yaml"), "table1_specification.joint_limits.A_deg", "lower limit")
    d = copy.deepcopy(default_dict)
    d["table4_control"]["sampling_time_ms"]["speed"] = 1.1  # not a multiple of 0.2 ms
    _expect_error(_write(tmp_path, d, "c.yaml"), "table4_control.sampling_time_ms.speed", "multiple")
    d = copy.deepcopy(default_dict)
    d["table4_control"]["sampling_time_ms"]["speed"] = 0.8  # on the tick grid, but not the paper's schedule
    _expect_error(_write(tmp_path, d, "d.yaml"), "table4_control", "fixed")


# --------------------------------------------------------------------------- overlays


def _put(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_overlay_changes_only_its_keys(tmp_path, params):
    over = _put(tmp_path / "over.yaml", {"overlay_of": None,
                                          "gains_si": {"speed_kp_A_s_per_rad": [1.1, 0.48, 0.17, 0.10]},
                                          "protection": {"soft_limit_margin": {"A_deg": 3.0}}})
    p = load_robot(over)
    assert p.gains.speed_kp == (1.1, 0.48, 0.17, 0.10)
    assert p.protection.soft_limit_margin[0] == pytest.approx(math.radians(3.0))
    # everything else, the rest of the merged mappings included, is the base's
    assert p.protection.soft_limit_margin[1:] == params.protection.soft_limit_margin[1:]
    assert p.gains.position_kp == params.gains.position_kp and p.motors == params.motors
    assert p.source == str(over)


def test_overlay_of_a_file_relative_and_stacked(tmp_path, default_dict):
    base = copy.deepcopy(default_dict)
    base["gains_si"]["position_kp_per_s"] = [40, 40, 40, 40]
    (tmp_path / "sub").mkdir()
    _put(tmp_path / "sub" / "base.yaml", base)
    mid = _put(tmp_path / "mid.yaml", {"overlay_of": "sub/base.yaml",
                                       "gains_si": {"speed_ki_A_per_rad": [30, 24, 8.5, 5.2]}})
    top = _put(tmp_path / "top.yaml", {"overlay_of": mid.name, "table1_specification": {"max_payload_kg": 3.0}})
    p = load_robot(top)
    assert p.gains.position_kp == (40.0,) * 4 and p.gains.speed_ki[0] == 30.0 and p.max_payload_kg == 3.0


def test_loads_are_reused_only_while_every_file_read_is_unchanged(tmp_path, default_dict):
    """load_robot keeps its result per path (runs of a sweep load the same files again and again): a
    change of the file, or of an overlay's base, is seen at the next load; overlay_base answers the
    same from the kept load as from the file."""
    base = _put(tmp_path / "base.yaml", default_dict)
    top = _put(tmp_path / "top.yaml", {"overlay_of": base.name, "table1_specification": {"max_payload_kg": 3.0}})
    first = load_robot(top)
    assert load_robot(top) is first and overlay_base(top) == base.resolve() and overlay_base(base) is None
    changed = copy.deepcopy(default_dict)
    changed["gains_si"]["position_kp_per_s"] = [41, 41, 41, 41]
    _put(base, changed)                                    # the base changes: the overlay loads anew
    again = load_robot(top)
    assert again is not first and again.gains.position_kp == (41.0,) * 4 and again.max_payload_kg == 3.0
    _put(top, {"overlay_of": base.name, "table1_specification": {"max_payload_kg": 2.0}})
    assert load_robot(top).max_payload_kg == 2.0
    _put(top, {**changed, "table1_specification": {**changed["table1_specification"], "max_payload_kg": 1.0}})
    assert load_robot(top).max_payload_kg == 1.0 and overlay_base(top) is None   # no longer an overlay
    top.write_text("not: [valid")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_robot(top)


@pytest.mark.parametrize("overlay, words", [
    ({"overlay_of": None, "gains_si": {"speed_kp": [1, 1, 1, 1]}}, ["over.yaml: gains_si.speed_kp: unknown key"]),
    ({"overlay_of": None, "gains_si": {"speed_kp_A_s_per_rad": [1, 1]}},
     ["over.yaml: gains_si.speed_kp_A_s_per_rad: must be a list of 4"]),
    ({"overlay_of": None, "gains_si": 3}, ["over.yaml: gains_si: must be a mapping"]),
    ({"overlay_of": "missing.yaml"}, ["over.yaml: overlay_of: base robot file is invalid", "cannot read"]),
    ({"overlay_of": 5}, ["over.yaml: overlay_of: must be a path"]),
    ({"overlay_of": "over.yaml"}, ["over.yaml: overlay_of: overlays form a cycle"]),
])
def test_overlay_errors_name_the_overlay_and_key(tmp_path, overlay, words):
    over = _put(tmp_path / "over.yaml", overlay)
    with pytest.raises(ParameterError) as exc:
        load_robot(over)
    for w in words:
        assert w in str(exc.value)


def test_overlay_of_an_invalid_base_names_the_base(tmp_path, default_dict):
    bad = copy.deepcopy(default_dict)
    bad["assumed"]["bus_voltage_V"] = -1
    _put(tmp_path / "bad.yaml", bad)
    over = _put(tmp_path / "over.yaml", {"overlay_of": "bad.yaml"})
    with pytest.raises(ParameterError, match=r"over.yaml: overlay_of: base robot file is invalid: .*bad.yaml: "
                                             r"assumed.bus_voltage_V: must be positive"):
        load_robot(over)


def test_standalone_text_of_an_overlay_loads_to_the_same_robot(tmp_path):
    from scara_common.params import standalone_robot_text

    over = _put(tmp_path / "over.yaml", {"overlay_of": None, "gains_si": {"position_kp_per_s": [70, 60, 60, 60]}})
    flat = tmp_path / "elsewhere" / "robot.yaml"
    flat.parent.mkdir()
    flat.write_text(standalone_robot_text(over))
    a, b = load_robot(over), load_robot(flat)
    assert a.gains == b.gains and a.motors == b.motors and a.protection == b.protection and a.gains.position_kp[0] == 70
    assert standalone_robot_text(DEFAULT_PATH) == DEFAULT_PATH.read_text()
