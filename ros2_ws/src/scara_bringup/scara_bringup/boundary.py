"""What a hardware driver at either boundary needs to know of a run, as JSON (docs/interfaces.md).

``python -m scara_bringup.boundary JOB [--robot FILE] [--stop-tick N]`` prints, before anything
runs, the numbers a driver cannot read off the graph: the stop tick (the plan's end, the last tick
a driver publishes), the start position (joint units, motor angles and encoder counts) and the
robot file's constants a driver needs, in SI units. :func:`scara_bringup.launcher.run_ros` writes
the same object, plus the ROS domain it took, to ``RUN_DIR/boundary.json`` (an external driver
started after the launcher may read it from there; the nodes wait ``start_timeout_s`` for it).

Keys (all derived here from the job and the robot file, nothing restated):

- ``stop_tick``, ``tick_ns``, ``axes`` (joint names, the order of every array);
- ``periods_ticks``: ``sensors`` 1, ``encoder`` / ``speed_command`` 8, ``clock`` 5, ``setpoint`` 80
  (scara_common.graph);
- ``start``: ``joint`` (rad, rad, m, rad), ``motor_rad`` (n_i q_i), ``counts``
  (floor(theta_m CPR / 2 pi): what the encoder reads at tick 0);
- ``drive``: ``bus_voltage_V`` (DCV: the bridge voltage of a +-1 PWM state), ``speed_command_vmax_V``
  and ``max_motor_speed_rad_s`` (+-Vmax = +-max motor speed), ``counts_per_rev`` (quadrature x4),
  ``gear_ratio`` (motor rad per joint rad; Z: per m), ``kt_Nm_per_A``, ``current_adc_bits``,
  ``current_adc_full_scale_A``;
- from the launcher only: ``ros_domain_id``, ``discovery_range`` ("LOCALHOST").
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from scara_common.graph import AXIS, MAIN, PLANT
from scara_common.kinematics import counts_per_rev, gear_ratios, joint_to_counts, joint_to_motor
from scara_common.params import JOINT_NAMES, ParameterError, RobotParams, load_robot
from scara_common.records import TOPIC_CLOCK, TOPIC_ENCODER, TOPIC_SENSORS
from scara_common.timebase import TICK_NS
from scara_main.controller import from_job_file
from scara_main.job import JobError, load_job_params

__all__ = ["boundary_info", "main", "BOUNDARY_FILE"]

BOUNDARY_FILE = "boundary.json"


def boundary_info(job_path: str | Path, robot_path: str | Path | None = None, *, stop_tick: int | None = None,
                  params: RobotParams | None = None) -> dict[str, Any]:
    """The driver-side facts of a run of ``job_path`` (see the module docstring)."""
    if params is None:
        params = load_robot(robot_path) if robot_path is not None else load_job_params(Path(job_path))
    _, plan, main = from_job_file(Path(job_path), params)
    stop = main.end_tick if stop_tick is None else int(stop_tick)
    d = params.drive
    q0 = [float(x) for x in plan.q_start]
    return {
        "stop_tick": stop,
        "tick_ns": TICK_NS,
        "axes": list(JOINT_NAMES),
        "periods_ticks": {"sensors": PLANT.output(TOPIC_SENSORS).period, "encoder": PLANT.output(TOPIC_ENCODER).period,
                          "speed_command": AXIS.period, "clock": PLANT.output(TOPIC_CLOCK).period,
                          "setpoint": MAIN.period},
        "start": {"joint": q0, "motor_rad": [float(x) for x in joint_to_motor(params, q0)],
                  "counts": [int(x) for x in joint_to_counts(params, q0, rounding="floor")]},
        "drive": {
            "bus_voltage_V": float(d.bus_voltage_V),
            "speed_command_vmax_V": float(d.speed_command_vmax_V),
            "max_motor_speed_rad_s": [float(m.max_speed_rad_s) for m in params.motors],
            "counts_per_rev": [int(x) for x in counts_per_rev(params)],
            "gear_ratio": [float(x) for x in gear_ratios(params)],
            "kt_Nm_per_A": [float(m.kt_Nm_per_A) for m in params.motors],
            "current_adc_bits": int(d.current_adc_bits),
            "current_adc_full_scale_A": [float(x) for x in d.current_adc_full_scale_A],
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_bringup.boundary", description=__doc__.split("\n")[0])
    ap.add_argument("job", help="job file")
    ap.add_argument("--robot", help="robot parameter file (default: the job's robot, else the paper's SCARA)")
    ap.add_argument("--stop-tick", type=int, default=None, help="last tick (default: the plan's end)")
    a = ap.parse_args(argv)
    try:
        info = boundary_info(a.job, a.robot, stop_tick=a.stop_tick)
    except (ParameterError, JobError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"error: {a.job}: <job>: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(info, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
