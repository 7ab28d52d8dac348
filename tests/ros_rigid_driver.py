"""A stand-in "hardware driver" written from docs/interfaces.md alone (no scara_plant, no scara_ros).

Each axis is a DC motor driving a rigid single inertia: L di/dt = V - R i - K_b w,
J dw/dt = K_t i - b w - tau_g (Z: the weight of the Z/W links through the screw), with J =
J_m + J_link / n^2, the applied voltage averaged over each /scara/pwm period (bridge state x
DCV x on-time / 0.2 ms), explicit Euler with 20 sub-steps. Senses encoder counts
(floor(theta_m CPR / 2 pi)) and current A/D codes at each tick, publishes /scara/sensors every
tick, /scara/encoder every 8 ticks and /clock every 5 ticks, waits for /scara/pwm of tick k before
integrating it.

``python tests/ros_rigid_driver.py STOP_TICK Q0_A Q0_B Q0_Z Q0_W`` (joint units rad, rad, m, rad).
"""

from __future__ import annotations

import math
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from scara_common.params import load_robot
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

TICK_NS = 200_000
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
NAMES = ["joint_a", "joint_b", "joint_z", "joint_w"]


def round_half_away(x: float) -> int:
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


class RigidDriver:
    def __init__(self, stop_tick: int, q0: list[float]) -> None:
        p = load_robot()
        self.stop = stop_tick
        m = p.motors
        self.n = [mo.gear_ratio for mo in m]
        self.R = [mo.resistance_ohm for mo in m]
        self.L = [mo.inductance_H for mo in m]
        self.kt = [mo.kt_Nm_per_A for mo in m]
        self.kb = [mo.kb_V_s_per_rad for mo in m]
        self.b = [mo.viscous_friction_Nms + mo.gear_loss_Nms for mo in m]
        self.cpr = [mo.counts_per_rev for mo in m]
        lk = p.links
        j_link = [lk[0].mass_kg * lk[0].radius_of_gyration_m ** 2 + (lk[1].mass_kg + lk[2].mass_kg + lk[3].mass_kg)
                  * p.a1_m ** 2, lk[1].mass_kg * lk[1].radius_of_gyration_m ** 2, lk[2].mass_kg + lk[3].mass_kg,
                  lk[3].mass_kg * lk[3].radius_of_gyration_m ** 2]
        self.J = [mo.inertia_kgm2 + j / mo.gear_ratio ** 2 for mo, j in zip(m, j_link, strict=True)]
        self.tau_g = [0.0, 0.0, -(lk[2].mass_kg + lk[3].mass_kg) * p.gravity_m_s2 / m[2].gear_ratio, 0.0]
        self.dcv = p.drive.bus_voltage_V
        self.adc_half = 1 << (p.drive.current_adc_bits - 1)
        self.adc_fs = p.drive.current_adc_full_scale_A
        self.i = [0.0] * 4
        self.w = [0.0] * 4
        self.th = [self.n[k] * q0[k] for k in range(4)]
        self.k = 0
        self.pwm: dict[int, JointTrajectory] = {}
        self.node = rclpy.create_node("rigid_driver")
        self.pub_s = self.node.create_publisher(JointState, "/scara/sensors", QOS)
        self.pub_e = self.node.create_publisher(JointState, "/scara/encoder", QOS)
        self.pub_c = self.node.create_publisher(Clock, "/clock", QOS)
        self.node.create_subscription(JointTrajectory, "/scara/pwm", lambda m: self.pwm.__setitem__(
            (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // TICK_NS, m), QOS)
        self.node.create_subscription(JointState, "/scara/payload", lambda m: None, QOS)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """The servo and the recorder read /scara/sensors, the axis and main controllers and the
        recorder /scara/encoder; the recorder reads /clock."""
        deadline = time.monotonic() + timeout_s
        while (self.pub_s.get_subscription_count() < 2 or self.pub_e.get_subscription_count() < 3
               or self.pub_c.get_subscription_count() < 1):
            if time.monotonic() > deadline:
                raise TimeoutError("controllers did not subscribe")
            time.sleep(0.02)

    def publish_samples(self) -> None:
        k = self.k
        s = JointState()
        s.header.stamp.sec, s.header.stamp.nanosec = divmod(k * TICK_NS, 10**9)
        s.name = NAMES
        s.position = [float(math.floor(self.th[a] * self.cpr[a] / (2 * math.pi))) for a in range(4)]
        s.effort = [float(max(-self.adc_half, min(self.adc_half - 1,
                                                  round_half_away(self.i[a] / self.adc_fs[a] * self.adc_half))))
                    for a in range(4)]
        self.pub_s.publish(s)
        if k % 8 == 0:
            e = JointState()
            e.header.stamp = s.header.stamp
            e.name = NAMES
            e.position = list(s.position)
            self.pub_e.publish(e)
        if k % 5 == 0:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(k * TICK_NS, 10**9)
            self.pub_c.publish(c)

    def integrate(self, msg: JointTrajectory) -> None:
        pts = msg.points
        starts = [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in pts] + [TICK_NS]
        v = [0.0] * 4
        for j, p in enumerate(pts):
            dt = (starts[j + 1] - starts[j]) / TICK_NS
            for a in range(4):
                v[a] += p.positions[a] * self.dcv * dt
        h = TICK_NS * 1e-9 / 20
        for _ in range(20):
            for a in range(4):
                di = (v[a] - self.R[a] * self.i[a] - self.kb[a] * self.w[a]) / self.L[a]
                dw = (self.kt[a] * self.i[a] - self.b[a] * self.w[a] + self.tau_g[a]) / self.J[a]
                self.th[a] += h * self.w[a]
                self.i[a] += h * di
                self.w[a] += h * dw

    def run(self) -> None:
        ex = SingleThreadedExecutor()
        ex.add_node(self.node)
        self.wait_ready()
        self.publish_samples()
        while self.k < self.stop:
            while self.k not in self.pwm:
                ex.spin_once(timeout_sec=1.0)
            self.integrate(self.pwm.pop(self.k))
            self.k += 1
            self.publish_samples()
        while True:          # stay up until SIGINT so every reliable message is delivered
            ex.spin_once(timeout_sec=1.0)


def main() -> int:
    rclpy.init()
    try:
        RigidDriver(int(sys.argv[1]), [float(x) for x in sys.argv[2:6]]).run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
