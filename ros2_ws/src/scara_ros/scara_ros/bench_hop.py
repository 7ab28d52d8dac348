"""Round-trip latency between two processes, per executor strategy (numbers: docs/ros.md).

``python -m scara_ros.bench_hop [--mode waitset|executor|events] [--n N] [--extra-subs K]``
starts a pong process and pings it N times with a 4-axis ``sensor_msgs/JointState`` on a
reliable keep-all topic (the shape of ``/scara/sensors``); prints median and p90 round
trip in us. ``--extra-subs`` adds K idle reliable subscribers to the ping topic (the
recorder, axis and main listening to ``/scara/sensors``).
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState

from scara_ros.node_base import WaitSetLoop
from scara_ros.qos import CONTROL, use_transport_profile


def _spinner(node, mode: str):
    if mode == "waitset":
        loop = WaitSetLoop(node)
        return lambda: loop.spin_once()
    if mode == "events":
        ex = EventsExecutor()
    else:
        ex = SingleThreadedExecutor()
    ex.add_node(node)
    return lambda: ex.spin_once(timeout_sec=1.0)


def _pong(mode: str, n: int) -> None:
    use_transport_profile()
    rclpy.init()
    node = rclpy.create_node("bench_pong", start_parameter_services=False)
    pub = node.create_publisher(JointState, "/bench/pong", CONTROL)
    count = [0]

    def cb(msg: JointState) -> None:
        pub.publish(msg)
        count[0] += 1

    node.create_subscription(JointState, "/bench/ping", cb, CONTROL)
    spin = _spinner(node, mode)
    while count[0] < n:
        spin()
    time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()


def _ping(mode: str, n: int, extra: int) -> list[float]:
    use_transport_profile()
    rclpy.init()
    node = rclpy.create_node("bench_ping", start_parameter_services=False)
    pub = node.create_publisher(JointState, "/bench/ping", CONTROL)
    got = [0]
    node.create_subscription(JointState, "/bench/pong", lambda m: got.__setitem__(0, got[0] + 1), CONTROL)
    idle = [rclpy.create_node(f"bench_idle{i}", start_parameter_services=False) for i in range(extra)]
    for i, nd in enumerate(idle):
        nd.create_subscription(JointState, "/bench/ping", lambda m: None, CONTROL)
        del i
    spin = _spinner(node, mode)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 + extra or node.count_publishers("/bench/pong") < 1:
        if time.monotonic() > deadline:
            raise RuntimeError("pong did not appear within 10 s")
        time.sleep(0.05)
    time.sleep(0.5)
    msg = JointState()
    msg.name = ["joint_a", "joint_b", "joint_z", "joint_w"]
    msg.position = [1.0, 2.0, 3.0, 4.0]
    msg.effort = [5.0, 6.0, 7.0, 8.0]
    rtt = []
    for k in range(n):
        msg.header.stamp.nanosec = k
        t0 = time.perf_counter()
        pub.publish(msg)
        while got[0] <= k:
            spin()
        rtt.append((time.perf_counter() - t0) * 1e6)
    node.destroy_node()
    rclpy.try_shutdown()
    return rtt[n // 10:]


def round_trips(mode: str, n: int, extra: int) -> list[float]:
    """Round trips (us) of ``n`` pings to a pong process (the first tenth dropped as warm-up).

    The domain is the environment's ROS_DOMAIN_ID (default: a random one in 100..200); discovery
    is localhost only.
    """
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(random.randint(100, 200)))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.update(env)
    pong = subprocess.Popen(
        [sys.executable, "-m", "scara_ros.bench_hop", "--role", "pong", "--mode", mode, "--n", str(n)], env=env
    )
    try:
        return _ping(mode, n, extra)
    finally:
        try:
            pong.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pong.kill()
            pong.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=["waitset", "executor", "events"], default="waitset")
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--extra-subs", type=int, default=0)
    ap.add_argument("--role", choices=["ping", "pong"], default="ping", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.role == "pong":
        _pong(a.mode, a.n)
        return 0
    rtt = round_trips(a.mode, a.n, a.extra_subs)
    q = statistics.quantiles(rtt, n=10)
    print(f"mode={a.mode} extra_subs={a.extra_subs} n={len(rtt)} round trip median={statistics.median(rtt):.0f} us "
          f"p10={q[0]:.0f} p90={q[-1]:.0f} us (one hop ~ half)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
