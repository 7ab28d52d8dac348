"""The managed bring-up of the graph, from outside the nodes (docs/ros.md, "Managed bring-up").

The launcher has no ROS node of its own: it runs ``python -m scara_bringup.lifecycle bringup NODE...``
as a child process (:class:`Bringup`) once the node processes are started. That client waits for
each node's lifecycle services, configures every node (all requests at once, then every answer),
then activates every node, writes what happened to a JSON file and exits (0: every node active,
1: a transition failed or timed out, named in the file). The same module is the command line of an
operator or a driver's test (``ros2 lifecycle`` and ``ros2 service call`` do the same)::

    python -m scara_bringup.lifecycle get scara_servo
    python -m scara_bringup.lifecycle set scara_servo deactivate
    python -m scara_bringup.lifecycle reset scara_plant        # ~/reset_fault (std_srvs/Trigger)

It takes the graph's domain from ``ROS_DOMAIN_ID`` (docs/interfaces.md). Each command prints one
JSON line; exit 0 on success, 1 when the node refused or did not answer in time.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node
from std_srvs.srv import Trigger

__all__ = ["TRANSITIONS", "Client", "Bringup", "main"]

#: transition label -> lifecycle_msgs/Transition id (the standard state machine)
TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP,
               "shutdown": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}
SERVICE_WAIT_S = 60.0      # a node process starts (imports, the kernels' cache) before its services are up
CALL_TIMEOUT_S = 120.0     # an activation waits for the node's subscribers (start_timeout_s, 60 s by default)


class Client:
    """Lifecycle and reset clients of the graph's nodes on one rclpy node."""

    def __init__(self, name: str = "scara_lifecycle") -> None:
        self.node = Node(name, start_parameter_services=False)
        self._clients: dict[tuple[str, str], Any] = {}

    def _client(self, node: str, srv: str, srv_type: Any) -> Any:
        key = (node, srv)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, f"/{node}/{srv}")
        return self._clients[key]

    def wait(self, nodes: Sequence[str], timeout_s: float = SERVICE_WAIT_S) -> list[str]:
        """Wait for every node's lifecycle services; the nodes still missing at the timeout."""
        deadline = time.monotonic() + timeout_s
        missing = list(nodes)
        while missing and time.monotonic() < deadline:
            missing = [n for n in missing if not (self._client(n, "change_state", ChangeState).service_is_ready()
                                                  and self._client(n, "get_state", GetState).service_is_ready())]
            if missing:
                rclpy.spin_once(self.node, timeout_sec=0.05)
        return missing

    def _call_all(self, calls: Sequence[tuple[str, str, Any, Any]], timeout_s: float) -> dict[str, Any]:
        """Send every request at once; node -> response (None: no answer in time)."""
        futures = {node: self._client(node, srv, t).call_async(req) for node, srv, t, req in calls}
        deadline = time.monotonic() + timeout_s
        while not all(f.done() for f in futures.values()) and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return {n: (f.result() if f.done() else None) for n, f in futures.items()}

    def change(self, nodes: Sequence[str], transition: str,
               timeout_s: float = CALL_TIMEOUT_S) -> dict[str, bool | None]:
        """``transition`` on every node at once: node -> success (None: no answer in time)."""
        calls = []
        for n in nodes:
            req = ChangeState.Request()
            req.transition.id = TRANSITIONS[transition]
            if transition == "shutdown":     # the shutdown of the node's current state
                req.transition.id, req.transition.label = 0, "shutdown"
            calls.append((n, "change_state", ChangeState, req))
        return {n: (None if r is None else bool(r.success)) for n, r in self._call_all(calls, timeout_s).items()}

    def state(self, node: str, timeout_s: float = 10.0) -> str | None:
        """The node's lifecycle state label (None: no answer)."""
        r = self._call_all([(node, "get_state", GetState, GetState.Request())], timeout_s)[node]
        return None if r is None else r.current_state.label

    def reset(self, node: str, timeout_s: float = 10.0) -> tuple[bool | None, str]:
        """``~/reset_fault`` of ``node``: (success, message); (None, "") without an answer."""
        r = self._call_all([(node, "reset_fault", Trigger, Trigger.Request())], timeout_s)[node]
        return (None, "") if r is None else (bool(r.success), r.message)

    def destroy(self) -> None:
        self.node.destroy_node()


def bringup(nodes: Sequence[str], out: Path | None, *, service_wait_s: float = SERVICE_WAIT_S,
            call_timeout_s: float = CALL_TIMEOUT_S) -> int:
    """Configure every node, then activate every node; the record to ``out`` (JSON)."""
    client = Client()
    doc: dict[str, Any] = {"nodes": list(nodes), "transitions": [], "failed": None}

    def write() -> None:
        if out is not None:
            tmp = out.with_suffix(".tmp")
            tmp.write_text(json.dumps(doc, indent=1) + "\n")
            os.replace(tmp, out)

    try:
        missing = client.wait(nodes, service_wait_s)
        if missing:
            doc["failed"] = {"node": missing[0], "transition": "configure",
                             "reason": f"its lifecycle services did not appear within {service_wait_s:g} s"}
            return 1
        for transition in ("configure", "activate"):
            t0 = time.monotonic()
            got = client.change(nodes, transition, call_timeout_s)
            for n in nodes:
                doc["transitions"].append({"node": n, "transition": transition, "success": got[n],
                                           "wall_s": round(time.monotonic() - t0, 3)})
            bad = [n for n in nodes if not got[n]]
            if bad:
                doc["failed"] = {"node": bad[0], "transition": transition, "reason": "refused" if got[bad[0]]
                                 is False else f"no answer within {call_timeout_s:g} s"}
                return 1
        return 0
    finally:
        write()
        client.destroy()


class Bringup:
    """The launcher's bring-up child (module docstring): started with the node processes, checked by
    the launcher's poll."""

    def __init__(self, nodes: Sequence[str], env: dict[str, str], out: Path, log: IO[bytes],
                 preexec: Callable[[], None] | None = None) -> None:
        self.out = out
        self.proc = subprocess.Popen([sys.executable, "-m", "scara_bringup.lifecycle", "bringup", "--out", str(out),
                                      *nodes], env=env, stdout=log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=preexec)

    def failure(self) -> dict[str, str] | None:
        """None while it runs or once every node is active; else the failed transition
        ``{node, transition, reason}``."""
        code = self.proc.poll()
        if code is None or code == 0:
            return None
        try:
            failed = json.loads(self.out.read_text()).get("failed")
        except (OSError, ValueError):
            failed = None
        return failed or {"node": "", "transition": "bring-up", "reason": f"the bring-up client exited with {code}"}

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def last_error(log: Path) -> str:
    """The last ``[ERROR]`` line of a node's log (the reason a transition failed), "" if none."""
    try:
        lines = log.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    err = [ln for ln in lines if "[ERROR]" in ln]
    return err[-1].split("]: ", 1)[-1] if err else ""


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    usage = ("usage: python -m scara_bringup.lifecycle bringup [--out FILE] NODE... | get NODE | "
             "set NODE {" + ",".join(TRANSITIONS) + "} | reset NODE")
    if not args or args[0] not in ("bringup", "get", "set", "reset"):
        print(usage, file=sys.stderr)
        return 2
    cmd, rest = args[0], args[1:]
    out = None
    if cmd == "bringup" and rest[:1] == ["--out"]:
        out, rest = Path(rest[1]), rest[2:]
    if (cmd == "bringup" and not rest) or (cmd in ("get", "reset") and len(rest) != 1) or \
            (cmd == "set" and (len(rest) != 2 or rest[1] not in TRANSITIONS)):
        print(usage, file=sys.stderr)
        return 2
    rclpy.init(args=[sys.argv[0]])
    try:
        if cmd == "bringup":
            return bringup(rest, out)
        client = Client()
        try:
            if not client.wait(rest[:1], 10.0) == []:
                print(json.dumps({"node": rest[0], "error": "no lifecycle services"}))
                return 1
            if cmd == "get":
                label = client.state(rest[0])
                print(json.dumps({"node": rest[0], "state": label}))
                return 0 if label else 1
            if cmd == "set":
                ok = client.change(rest[:1], rest[1])[rest[0]]
                print(json.dumps({"node": rest[0], "transition": rest[1], "success": ok,
                                  "state": client.state(rest[0])}))
                return 0 if ok else 1
            ok, message = client.reset(rest[0])
            print(json.dumps({"node": rest[0], "reset": ok, "message": message}))
            return 0 if ok else 1
        finally:
            client.destroy()
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
