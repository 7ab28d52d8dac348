"""Recorder node: raw subscriptions to the contract topics, written unchanged into a rosbag2.

Each message is appended with ``BagWriter.write_raw``; its log time is read from the CDR
bytes (header stamp; ``/clock``: the clock; ``/robot_description``: 0), so the bag equals the
in-process engine's message by message. Reliable keep-all subscriptions: nothing dropped.

Fast DDS pads every serialized payload with zeros to a multiple of 4 bytes; the engine's
``scara_record.cdr.fields_to_cdr`` does not. Only types that can end unaligned
(strings last: ``/diagnostics``, ``/robot_description``, 10 Hz and once) are re-encoded
canonically (rosbags deserialize -> ``fields_to_cdr``); every other topic is written as
received (its CDR always ends on a 4-byte boundary, so the bytes are already equal).

Checkpoints: with every progress write the pending MCAP chunk is closed and the file flushed,
so a recorder killed with SIGKILL loses at most the messages since the last checkpoint (about
``progress_period_s`` of wall time); :func:`scara_record.bag.recover_bag` rebuilds a readable bag from
the flushed chunks (the launcher does it when the recorder dies). The period is wall time, not
ticks: a checkpoint (chunk, flush, the progress file replaced) costs 0.5-3 ms here, which every
100 ticks was over a third of the recorder's time in a composed graph at RTF 2.5 (measured, py-spy).

Parameters: ``out`` (bag directory, must not exist), ``topics`` (the topics written into the bag;
default: every topic of docs/interfaces.md; the recorder subscribes to every contract topic
whatever the subset, so a node started with ``record`` finds it on each topic it publishes and
waits for it, docs/ros.md "Start-up"; messages of the other topics are dropped), ``progress_file``
(JSON written atomically with a /clock message once ``progress_period_s`` of wall time has passed
since the last write, after 0.1 s without messages and at close: ``{"clock_tick", "counts", "last",
"closed", "wall"}``, ``last`` = the highest tick recorded per topic; read by the launcher, which
tells from it which node a stalled lockstep waits for; ``wall`` = CLOCK_MONOTONIC s of the first
/clock and of the last message of the highest tick, the run's ticking wall time), ``batch_s`` (the
pause after a wake that took messages, docs/ros.md "Recorder").
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from scara_common.msgfields import DIAGNOSTIC_ARRAY, STRING, TOPIC_TYPES
from scara_common.records import TOPIC_CLOCK, TOPIC_ROBOT_DESCRIPTION
from scara_common.timebase import TICK_NS
from scara_record import cdr as messages
from scara_record.bag import BagWriter, log_time_from_cdr
from scara_ros.host import run_nodes
from scara_ros.params import NodeParameterError, Param, declare_params
from scara_ros.qos import CONTROL, LATCHED
from scara_ros.rclpy_msgs import msg_class


def _topics_check(v: list[str]) -> str | None:
    bad = [t for t in v if t not in TOPIC_TYPES]
    return f"unknown topics {bad} (known: {sorted(TOPIC_TYPES)})" if bad else None


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


class ProgressFile:
    """The progress JSON, written atomically (temporary file, ``os.replace``) by a thread of its own:
    with the bag streaming to the same file system a replace blocks for up to ~10 ms (ext4 journal;
    measured with py-spy: 13 % of the recorder's thread at 10 writes a second), time in which no
    message would be taken. :meth:`put` hands over the latest document (an older one not yet written
    is skipped); :meth:`close` writes the last one in the caller's thread."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._doc: str | None = None
        self._cv = threading.Condition()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="progress-file", daemon=True)
        self._thread.start()

    def _write(self, doc: str) -> None:
        tmp = f"{self.path}.tmp"
        with open(tmp, "w") as f:
            f.write(doc)
        os.replace(tmp, self.path)

    def _run(self) -> None:
        while True:
            with self._cv:
                while self._doc is None and not self._closing:
                    self._cv.wait()
                doc, self._doc = self._doc, None
            if doc is None:
                return
            self._write(doc)

    def put(self, doc: str) -> None:
        with self._cv:
            self._doc = doc
            self._cv.notify()

    def close(self, doc: str) -> None:
        with self._cv:
            self._closing, self._doc = True, None
            self._cv.notify()
        self._thread.join(5.0)
        self._write(doc)


def _drop(data: bytes) -> None:
    """A topic outside the recorded subset: taken (so the publisher's reliable queue drains) and dropped."""


class RecorderNode(Node):
    wake_period_s = 0.1   # progress is refreshed after 0.1 s without messages

    def __init__(self) -> None:
        super().__init__("scara_recorder", start_parameter_services=False)
        self.p = declare_params(self, [
            Param("out", "", "bag directory to create", required=True),
            Param("topics", list(TOPIC_TYPES), "topics to record", _topics_check),
            Param("progress_file", "", "JSON progress file (empty: none)"),
            Param("progress_period_s", 0.1, "write progress (and checkpoint the bag) at most this often "
                  "(wall s) while /clock advances", lambda v: None if 0 < v <= 10 else "must be in (0, 10] s"),
            Param("batch_s", 0.002, "after a wake that took messages, wait this long (s) so the next wake takes "
                  "those that came meanwhile in one go (scara_ros.node_base.WaitSetLoop.spin; 0: none)",
                  lambda v: None if 0 <= v <= 0.01 else "must be in [0, 0.01] s"),
        ])
        if Path(self.p["out"]).exists():
            raise NodeParameterError(self.get_name(), "out", f"{self.p['out']} already exists")
        topics = {t: TOPIC_TYPES[t] for t in self.p["topics"]}
        self.bag = BagWriter(self.p["out"], topics)
        self.clock_tick = -1
        # wall (CLOCK_MONOTONIC, shared by the processes) of the first /clock and of the last message of
        # the highest tick so far: the launcher's ticking wall time
        self.t_first_clock = math.nan
        self.max_tick, self.t_max_tick = -1, math.nan
        self.last: dict[str, int] = {}
        self._next_progress = 0.0   # monotonic s
        self._progress_file = ProgressFile(self.p["progress_file"]) if self.p["progress_file"] else None
        for topic, msgtype in TOPIC_TYPES.items():   # all: the publishers' `record` gate waits for us on each
            qos = LATCHED if topic == TOPIC_ROBOT_DESCRIPTION else CONTROL
            on_raw = self._writer(topic, msgtype) if topic in topics else _drop
            self.create_subscription(msg_class(msgtype), topic, on_raw, qos, raw=True)
        self._progress(closed=False)
        self.get_logger().info(f"recording {len(topics)} topics into {self.p['out']}")

    @property
    def batch_s(self) -> float:
        """The pause after a wake that took messages (WaitSetLoop.spin reads it)."""
        return float(self.p["batch_s"])

    def _writer(self, topic: str, msgtype: str) -> Any:
        write = self.bag.write_raw
        last = self.last

        canonical = msgtype in (STRING, DIAGNOSTIC_ARRAY)

        def on_raw(data: bytes) -> None:
            if canonical:
                data = messages.fields_to_cdr(msgtype, messages.from_rosbags(messages.deserialize(data, msgtype)))
            stamp = log_time_from_cdr(msgtype, data)
            write(topic, stamp, data)
            tick = stamp // TICK_NS
            if tick > last.get(topic, -1):
                last[topic] = tick
            if tick >= self.max_tick:
                self.max_tick, self.t_max_tick = tick, time.monotonic()
            if topic == TOPIC_CLOCK:
                if self.clock_tick < 0:
                    self.t_first_clock = time.monotonic()
                self.clock_tick = stamp // TICK_NS
                if time.monotonic() >= self._next_progress:
                    self._progress(closed=False)

        return on_raw

    def on_idle(self) -> None:
        if sum(self.bag.counts.values()) != self._written:
            self._progress(closed=False)

    def _checkpoint(self) -> None:
        """Close the pending MCAP chunk and flush it to disk (recoverable after a SIGKILL)."""
        if self.bag.pending_bytes:
            self.bag.flush()

    def _progress(self, *, closed: bool) -> None:
        if not closed:
            self._checkpoint()
        self._written = sum(self.bag.counts.values())
        self._next_progress = time.monotonic() + self.p["progress_period_s"]
        out = self._progress_file
        if out is None:
            return
        doc = json.dumps({"clock_tick": self.clock_tick, "counts": self.bag.counts, "last": self.last,
                          "closed": closed, "wall": {"first_clock": _finite(self.t_first_clock),
                                                     "last_tick": _finite(self.t_max_tick)}})
        if closed:
            out.close(doc)
        else:
            out.put(doc)

    def close(self) -> None:
        """Finish the bag (MCAP summary, metadata.yaml) and the progress file."""
        self.bag.close()
        self._progress(closed=True)
        print(f"[scara_recorder] bag closed: {sum(self.bag.counts.values())} messages", file=sys.stderr)


def main(args: list[str] | None = None) -> int:
    return run_nodes([RecorderNode], args)


if __name__ == "__main__":
    sys.exit(main())
