"""The reference cases: job, PWM mode and robot-file edit of each (shared by the generator and the test)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
JOBS = "ros2_ws/src/scara_main/scara_main/jobs"
ROBOT = ROOT / "ros2_ws/src/scara_common/scara_common/config/scara.yaml"

#: summary.json keys that depend on the machine or the path, not on the recorded data
WALL_KEYS = {"wall_time_s", "real_time_factor", "bag", "job", "robot_file", "engine_implementation"}

#: robot-file edits (old text -> new text) that provoke a protection
ROBOT_EDITS = {
    "tight_following_error": ("following_error_limit_counts: [5600, 5600, 3200, 900]",
                              "following_error_limit_counts: [40, 40, 40, 40]"),
    "fast_i2t": ("thermal_time_constant_s: [40.0, 30.0, 30.0, 20.0]",
                 "thermal_time_constant_s: [0.02, 0.02, 0.02, 0.02]"),
}

CASES = {
    "fig8_switched": {"job": f"{JOBS}/fig8.yaml", "pwm": "switched"},
    "fig8_averaged": {"job": f"{JOBS}/fig8.yaml", "pwm": "averaged"},
    "lin_circ_switched": {"job": f"{JOBS}/lin_circ.yaml", "pwm": "switched"},
    "fig7_averaged": {"job": f"{JOBS}/fig7.yaml", "pwm": "averaged"},
    "short_switched": {"job": "tests/data/ros_short.yaml", "pwm": "switched"},
    "short_averaged": {"job": "tests/data/ros_short.yaml", "pwm": "averaged"},
    "short_following_error_trip": {"job": "tests/data/ros_short.yaml", "pwm": "switched",
                                   "robot": "tight_following_error"},
    "fig8_i2t_trip": {"job": f"{JOBS}/fig8.yaml", "pwm": "switched", "robot": "fast_i2t"},
}


def robot_file(edit: str, where: Path) -> Path:
    """The default robot file with one edit of ROBOT_EDITS applied, written into ``where``."""
    old, new = ROBOT_EDITS[edit]
    text = ROBOT.read_text()
    if text.count(old) != 1:
        raise RuntimeError(f"robot edit {edit}: {old!r} not found exactly once")
    path = where / f"{edit}.yaml"
    path.write_text(text.replace(old, new))
    return path
