"""A drive-boundary driver written from docs/interfaces.md alone: no scara_* import.

The part between the ``template`` markers is the "Driver template" of docs/interfaces.md
verbatim (tests/test_drive_boundary.py checks that it is); below it, the one part a vendor
writes: :class:`RigidSpeedDrive`, an ideal speed amplifier in front of a rigid load (the motor
shaft turns at exactly the commanded speed, speed = volts / Vmax * max motor speed, 0 when the
drive enable is off), its encoders count floor(theta_m CPR / 2 pi).

``python tests/drive_driver_from_docs.py BOUNDARY.json`` (the JSON of
``python -m scara_bringup.boundary JOB``), in the graph's ROS domain (``ROS_DOMAIN_ID``).
"""

# --- template: begin
from __future__ import annotations

import json
import math
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

TICK_NS = 200_000                 # one tick: 0.2 ms of simulated time
ENCODER_TICKS = 8                 # /scara/encoder and /scara/speed_command: every 8 ticks (1.6 ms)
CLOCK_TICKS = 5                   # /clock and the optional joint/motor states: every 5 ticks (1 ms)
NAMES = ["joint_a", "joint_b", "joint_z", "joint_w"]
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
WAIT_S = 60.0                     # bound on every wait for the graph (start-up, each command)
#: readers to wait for before the first message: (topic, node names that must be subscribed)
READERS = {"/scara/encoder": ("scara_axis", "scara_main", "scara_recorder"), "/clock": ("scara_recorder",)}


class Hardware:
    """The vendor's part: fill in every method that raises NotImplementedError."""

    def __init__(self, info: dict) -> None:
        """``info``: the run's boundary.json (stop tick, start position, drive constants)."""
        self.info = info

    def command(self, volts: list[float], enabled: list[bool]) -> None:
        """Set the analog speed command (V, +-Vmax = +-max motor speed) and the drive enables."""
        raise NotImplementedError

    def advance(self, ticks: int) -> None:
        """Let ``ticks`` x 0.2 ms pass under the last command (lockstep: an emulation integrates,
        a stepped rig runs for that long and halts)."""
        raise NotImplementedError

    def counts(self) -> list[int]:
        """The four encoder counters now (quadrature x4, 0 at joint zero)."""
        raise NotImplementedError

    def joint_states(self) -> tuple[list[float], list[float]] | None:
        """Optional: joint (position rad / m, velocity rad/s / m/s) if the hardware knows them."""
        return None

    def motor_states(self) -> tuple[list[float], list[float], list[float]] | None:
        """Optional: motor shaft (angle rad, speed rad/s, K_t I_a N m) where currents are measured."""
        return None


def stamp(msg, tick: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(tick * TICK_NS, 1_000_000_000)


def tick_of(msg) -> int:
    ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if ns % TICK_NS:
        raise ValueError(f"stamp {ns} ns is off the 0.2 ms tick grid")
    return ns // TICK_NS


class DriveDriver:
    """The graph side: lockstep on /scara/speed_command, /scara/encoder and /clock out."""

    def __init__(self, hw: Hardware, stop_tick: int) -> None:
        self.hw, self.stop = hw, stop_tick
        self.node = rclpy.create_node("drive_driver")
        self.pubs = {"/scara/encoder": self.node.create_publisher(JointState, "/scara/encoder", CONTROL),
                     "/clock": self.node.create_publisher(Clock, "/clock", CONTROL),
                     "/scara/joint_states": self.node.create_publisher(JointState, "/scara/joint_states", CONTROL),
                     "/scara/motor_states": self.node.create_publisher(JointState, "/scara/motor_states", CONTROL)}
        self.commands: dict[int, JointState] = {}
        self.node.create_subscription(JointState, "/scara/speed_command",
                                      lambda m: self.commands.__setitem__(tick_of(m), m), CONTROL)
        self.node.create_subscription(JointState, "/scara/payload", lambda m: None, CONTROL)   # information
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)

    def wait_readers(self) -> None:
        deadline = time.monotonic() + WAIT_S
        for topic, names in READERS.items():
            while not (set(names) <= {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
                       and self.pubs[topic].get_subscription_count() >= len(names)):
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{topic}: readers {names} not matched after {WAIT_S} s")
                self.ex.spin_once(timeout_sec=0.02)

    def publish(self, k: int) -> None:
        """The samples of tick k, from the hardware's state at t_k."""
        if k % ENCODER_TICKS == 0:
            m = JointState(name=NAMES, position=[float(c) for c in self.hw.counts()])
            stamp(m, k)
            self.pubs["/scara/encoder"].publish(m)
        if k % CLOCK_TICKS == 0:
            js, ms = self.hw.joint_states(), self.hw.motor_states()
            for topic, value in (("/scara/joint_states", js), ("/scara/motor_states", ms)):
                if value is not None:
                    m = JointState(name=NAMES, position=list(value[0]), velocity=list(value[1]),
                                   effort=list(value[2]) if len(value) > 2 else [])
                    stamp(m, k)
                    self.pubs[topic].publish(m)
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(k * TICK_NS, 1_000_000_000)
            self.pubs["/clock"].publish(c)

    def command_of(self, k: int) -> JointState:
        deadline = time.monotonic() + WAIT_S
        while k not in self.commands:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no /scara/speed_command for tick {k} after {WAIT_S} s")
            self.ex.spin_once(timeout_sec=0.1)
        return self.commands.pop(k)

    def run(self) -> None:
        self.wait_readers()
        k = 0
        self.publish(k)
        while k < self.stop:
            if k % ENCODER_TICKS == 0:      # lockstep: the command computed from encoder k, for [t_k, t_k+8)
                m = self.command_of(k)
                enabled = [e == 1.0 for e in m.effort] if len(m.effort) else [True] * 4
                self.hw.command(list(m.velocity), enabled)
            self.hw.advance(1)
            k += 1
            self.publish(k)
        while True:                         # the samples of stop_tick are out: stay up until SIGINT/SIGTERM
            self.ex.spin_once(timeout_sec=1.0)


def main(hardware_class: type[Hardware]) -> int:
    info = json.loads(open(sys.argv[1]).read())
    rclpy.init()
    try:
        DriveDriver(hardware_class(info), int(info["stop_tick"])).run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0
# --- template: end


class RigidSpeedDrive(Hardware):
    """Ideal speed amplifier, rigid load: the shaft turns at exactly the commanded speed."""

    def __init__(self, info: dict) -> None:
        super().__init__(info)
        d = info["drive"]
        self.vmax = d["speed_command_vmax_V"]
        self.w_max = d["max_motor_speed_rad_s"]
        self.cpr = d["counts_per_rev"]
        self.n = d["gear_ratio"]
        self.theta = list(info["start"]["motor_rad"])
        self.w = [0.0] * 4

    def command(self, volts: list[float], enabled: list[bool]) -> None:
        self.w = [v / self.vmax * wm if on else 0.0 for v, wm, on in zip(volts, self.w_max, enabled, strict=True)]

    def advance(self, ticks: int) -> None:
        dt = ticks * TICK_NS * 1e-9
        self.theta = [th + w * dt for th, w in zip(self.theta, self.w, strict=True)]

    def counts(self) -> list[int]:
        return [math.floor(th * c / (2 * math.pi)) for th, c in zip(self.theta, self.cpr, strict=True)]

    def joint_states(self) -> tuple[list[float], list[float]]:
        return ([th / n for th, n in zip(self.theta, self.n, strict=True)],
                [w / n for w, n in zip(self.w, self.n, strict=True)])


if __name__ == "__main__":
    sys.exit(main(RigidSpeedDrive))
