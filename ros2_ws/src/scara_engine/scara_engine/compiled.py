"""The compiled in-process engine: the step-by-step engine's bag, byte for byte, from one compiled loop.

``run_compiled`` writes the same messages (topic, log time, CDR bytes, publication order) as
:func:`scara_engine.inprocess.run_inprocess`, because it runs the same block kernels in the same
order (:func:`scara_engine.compiled_loop.run`, every block local) on the same records (built by
the same block classes, scara_engine.graph.build_cores). Per block of ``BLOCK_TICKS`` ticks the
loop writes every message record into a buffer; each /diagnostics placeholder becomes the block's
``status()`` of the copied state (the block class's own reading of a state record, ``status_of``),
serialised by the message layer, written after the block's records and put in the placeholder's
place in the record list; the records are appended to the bag
(:meth:`scara_record.bag.BagWriter.write_records`, which writes the runs between from the buffer).

Faults trip inside the kernels, exactly as step by step. SIGINT/SIGTERM are not handled (a run
is short); use the step-by-step engine for interruptible runs.
"""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scara_axis import kernel as axis_k
from scara_common import msgfields as mf
from scara_common.graph import BLOCKS
from scara_common.params import RobotParams
from scara_common.schedule import Schedule
from scara_common.timebase import TICK_NS
from scara_main import jobs_dir
from scara_main import kernel as main_k
from scara_plant import dynamics
from scara_plant import kernel as plant_k
from scara_record import cdr
from scara_record.bag import BagWriter
from scara_record.blockwriter import ROW_FLOATS, T, templates
from scara_record.mcap import MESSAGE_HEADER, OP
from scara_servo import kernel as servo_k

from scara_engine import compiled_loop as loop
from scara_engine.graph import build_cores
from scara_engine.inprocess import RunResult, _custom, _prepare_run
from scara_engine.progress import Progress

__all__ = ["CompiledRunResult", "run_compiled", "BLOCK_TICKS", "CompiledRunner", "recorded_topics", "warm_up"]

#: ticks per compiled block (records buffered in between)
BLOCK_TICKS = 4000
BAG_DIR = "bag"
_NODE = {loop.PLANT: BLOCKS["plant"].node, loop.MAIN: BLOCKS["main"].node, loop.AXIS: BLOCKS["axis"].node,
         loop.SERVO: BLOCKS["servo"].node}


@dataclass
class CompiledRunResult(RunResult):
    """:class:`scara_engine.inprocess.RunResult` plus ``timings`` (s): ``kernel`` (the loop: kernels and
    records), ``python`` (diagnostics), ``write``, ``setup``."""

    timings: dict[str, float] = field(default_factory=dict)


def _buffers(block_ticks: int) -> tuple[loop.Records, loop.Snapshots]:
    """A runner's record buffer and state snapshots for ``block_ticks`` ticks per block."""
    return loop.Records(block_ticks), loop.Snapshots(4 * (block_ticks // 500 + 4))


_SCRATCH = threading.local()


def _scratch(block_ticks: int) -> tuple[loop.Records, loop.Snapshots]:
    """:func:`_buffers` kept per thread for :func:`run_compiled`, one run after the other (a sweep
    worker's runs): allocating the ~24 MB record buffer and faulting its pages in costs ~1 ms a run.
    Both are written before they are read (``Records.io`` counts what a run wrote)."""
    s = getattr(_SCRATCH, "buffers", None)
    if s is None or s[0] != block_ticks:
        s = _SCRATCH.buffers = (block_ticks, *_buffers(block_ticks))
    s[1].clear()
    return s[1], s[2]


class CompiledRunner:
    """The compiled runner over the local ``blocks`` (name -> core; the others' inputs through ``rings``).

    ``end_tick``: the run's last tick (default: the main controller's end, else unbounded).
    ``cids``: the channel id of each record per fixed-layout topic (scara_record.blockwriter.T
    order; default: the template index itself).
    """

    NAMES = ("plant", "main", "axis", "servo")   # the loop's block indices

    def __init__(self, params: RobotParams, blocks: dict[str, Any], *, end_tick: int | None = None,
                 block_ticks: int = BLOCK_TICKS, cids: np.ndarray | None = None,
                 schedules: dict[str, Schedule] | None = None,
                 scratch: tuple[loop.Records, loop.Snapshots] | None = None) -> None:
        self.params = params
        self.blocks = blocks
        #: the local blocks' schedules (their link delays; default: the declared ones)
        self.schedules = {b: (schedules or {}).get(b, BLOCKS[b]) for b in blocks}
        self.dly = loop.delays_of(self.schedules)
        #: real time (:meth:`set_realtime`): deadline inputs held when missing, their events logged
        self.rt = np.array([0, -1, -1, -1, -1, -1, 0], np.int64)
        self.events = loop.Events()
        self.loc = np.array([b in blocks for b in self.NAMES] + [0], np.int64)   # [4]: speed command dropped
        main = blocks.get("main")
        if end_tick is None:
            end_tick = main.end_tick if main is not None else 2 ** 62
        self.end = int(end_tick)
        self._kcache: dict[float, np.ndarray] = {}
        if main is not None:
            tab = main.table
            self.table = (tab.counts, tab.q_next, tab.q_des, tab.qd_des, tab.payload_kg)
            self.kdyn = np.array([self.constants(float(kg)) for kg in tab.payload_kg])
        else:   # the setpoints and payloads come from outside
            self.table = (np.zeros((1, 4), np.int64), np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 4)), np.zeros(1))
            self.kdyn = np.zeros((1, 6))
        kernels = {"plant": plant_k, "main": main_k, "axis": axis_k, "servo": servo_k}
        self.records = []
        for name in self.NAMES:
            b = blocks.get(name)
            if b is None:
                self.records += [np.zeros(1, kernels[name].PARAMS), np.zeros(1, kernels[name].STATE)]
            else:
                self.records += [b.kparams, b.kstate if name == "plant" else b.state]
        self.cur = np.zeros(2, np.int64)
        self.marks = np.zeros(4, np.int64)
        self.hold = np.zeros(16, np.int64)
        self.rings = loop.Rings()
        self.block_ticks = block_ticks
        self.rec, self.snaps = scratch if scratch is not None else _buffers(block_ticks)
        tm = templates()
        self.tm = (tm.data, tm.offset, tm.length, tm.slots)
        self.cids = np.arange(len(T), dtype=np.int64) if cids is None else np.asarray(cids, np.int64)

    def constants(self, kg: float) -> np.ndarray:
        """The plant's dynamic constants of a payload (scara_plant.dynamics.constants, cached)."""
        k = self._kcache.get(kg)
        if k is None:
            k = self._kcache[kg] = dynamics.constants(self.params, kg)
        return k

    @property
    def tick(self) -> int:
        return int(self.cur[0])

    @property
    def done(self) -> bool:
        return int(self.cur[1]) >= 5

    def set_realtime(self, on: bool = True) -> None:
        """Real time: the remote deadline inputs (PWM, speed command, setpoint, payload) are held when
        missing instead of waited for; their first uses go to ``events`` (scara_engine.compiled_loop.run)."""
        self.rt[loop.RT_ON] = 1 if on else 0
        self.rt[loop.RT_LOG] = 1 if on else self.rt[loop.RT_LOG]

    def log_events(self) -> None:
        """Log every use of a remote deadline input in ``events`` (in lockstep: all hits)."""
        self.rt[loop.RT_LOG] = 1

    def drop_speed_command(self) -> None:
        """The servo runs on without speed commands (its watchdog gave up on the stream)."""
        self.loc[4] = 1

    def warm_up(self) -> None:
        """Load the compiled loop for this runner's arguments (numba's cache, else a compile: 0.2-1 s in
        a fresh process) without running a tick: a host calls it when its nodes are configured, so the
        load is not paid inside the first tick (where the other processes would wait for it)."""
        self.run(until=self.tick)

    def run(self, until: int | None = None) -> int:
        """Run as far as the inputs allow (or to the start of ``until``, or a full buffer): a
        scara_engine.compiled_loop return code; raises FloatingPointError on a non-finite state."""
        mp, ms, ap, as_, sp, ss, pp, ps = (self.records[2], self.records[3], self.records[4], self.records[5],
                                           self.records[6], self.records[7], self.records[0], self.records[1])
        code = loop.run(
            self.cur, self.end, 2 ** 62 if until is None else until, self.block_ticks, self.loc, self.marks, self.hold,
            self.dly, self.rt, self.events.ev, TICK_NS, loop.PERIODS, loop.DIAG_TICKS, mp, ms, *self.table,
            self.kdyn, ap, as_, sp, ss, pp, ps,
            *self.rings.args(), self.tm, self.cids, ROW_FLOATS, *self.rec.args(), *self.snaps.args())
        if code < 0:
            raise FloatingPointError(f"{loop.ERRORS[code]} at tick {self.tick}")
        return int(code)

    def status(self, e: int) -> tuple[int, str, dict[str, str]]:
        """(tick, node, status) of diagnostics event ``e`` of the last run."""
        block = int(self.snaps.block[e])
        core = self.blocks[self.NAMES[block]]
        return int(self.snaps.tick[e]), _NODE[block], core.status_of(self.snaps.state(e))


def recorded_topics(topics: Iterable[str] | None) -> dict[str, str] | None:
    """topic -> type of a bag recording ``topics`` (None: every topic) plus /diagnostics and
    /robot_description; a topic outside the contract is refused."""
    if topics is None:
        return None
    wanted = set(topics) | {mf.TOPIC_DIAGNOSTICS, mf.TOPIC_ROBOT_DESCRIPTION}
    unknown = sorted(wanted - set(mf.TOPIC_TYPES))
    if unknown:
        raise ValueError(f"topics: {unknown} are not contract topics (docs/interfaces.md)")
    return {t: m for t, m in mf.TOPIC_TYPES.items() if t in wanted}


def _channels(writer: BagWriter) -> tuple[np.ndarray, int]:
    """The channel id per record template (-1: the topic is not in this bag) and that of /diagnostics."""
    topics = sorted(T, key=T.get)   # type: ignore[arg-type]
    return (np.array([writer.channel_id(t) if t in writer.topics else -1 for t in topics], np.int64),
            writer.channel_id(mf.TOPIC_DIAGNOSTICS))


def _write_block(cr: CompiledRunner, writer: BagWriter, cid_diag: int) -> None:
    """The records of the last run into the bag, each placeholder replaced by its diagnostics.

    The diagnostics records go into the record buffer after the loop's records and take their
    placeholders' places in the record list (offset, length, channel): the bag writer writes the
    runs in between straight from the buffer (no copy of the ~1 kB a tick around a few dozen
    diagnostics)."""
    rec = cr.rec
    nbytes, n, nd = (int(x) for x in rec.io)
    off = rec.off[:n].copy()
    cid = rec.cid[:n].copy()
    length = np.diff(off, append=nbytes)
    at = np.flatnonzero(cid >= loop.DIAG_CID)
    if len(at) != nd:
        raise RuntimeError(f"{len(at)} diagnostics placeholders for {nd} events")
    heads = []
    datas = []
    for e, r in enumerate(at.tolist()):
        data = cdr.wire_to_cdr(mf.encode_node_diagnostics(*cr.status(e)))
        t = int(rec.ts[r])
        heads.append(MESSAGE_HEADER.pack(OP["message"], 22 + len(data), cid_diag, 0, t, t))
        datas.append(data)
    blob = b"".join(h + d for h, d in zip(heads, datas, strict=True))
    buf = rec.buf
    if nbytes + len(blob) > len(buf):     # no room after the records (never with the default sizes)
        buf = np.concatenate([buf[:nbytes], np.zeros(len(blob), np.uint8)])
    buf[nbytes:nbytes + len(blob)] = np.frombuffer(blob, np.uint8)
    blen = np.array([len(h) + len(d) for h, d in zip(heads, datas, strict=True)], np.int64)
    off[at] = nbytes + np.concatenate([[0], np.cumsum(blen)[:-1]]).astype(np.int64) if nd else blen
    length[at] = blen
    cid[at] = cid_diag
    writer.write_records(buf, off, cid, rec.ts[:n].copy(), rec_len=length)


def run_compiled(job: Any, *, params: RobotParams | None = None, out_dir: str | Path, mode: str = "switched",
                 progress: bool = True, robot_file: str | Path | None = None, end_tick: int | None = None,
                 topics: Iterable[str] | None = None, delays: Mapping[str, int] | None = None) -> CompiledRunResult:
    """Run a job (job YAML path or :class:`Plan`) like :func:`scara_engine.inprocess.run_inprocess`, compiled.

    Same arguments and outputs (``out_dir/bag``, robot.yaml, job.yaml); the bag's custom data adds
    ``implementation: compiled``. ``topics``: record only these (default: every topic;
    ``/diagnostics`` and ``/robot_description`` always), the rest is computed and not written: the
    recorded messages are those of the full bag on these topics (a sweep's observation topics).
    """
    t_setup = time.perf_counter()
    prm, plan, job_path, out, bag_path = _prepare_run(job, params, out_dir, robot_file)
    cores = build_cores(prm, plan, mode=mode, delays=delays)
    t0 = time.perf_counter()
    timings = dict.fromkeys(("kernel", "python", "write"), 0.0)
    timings["setup"] = t0 - t_setup
    end = cores.main.end_tick if end_tick is None else int(end_tick)
    bar = Progress(end * TICK_NS * 1e-9, label="compiled", enabled=progress)
    try:
        writer = BagWriter(bag_path, recorded_topics(topics), custom_data=_custom(mode, cores.delays,
                                                                                 implementation="compiled"))
        try:
            writer.write(mf.encode(mf.TOPIC_ROBOT_DESCRIPTION, 0, cores.plant.robot_description()))
            cids, cid_diag = _channels(writer)
            cr = CompiledRunner(prm, {"plant": cores.plant, "main": cores.main, "axis": cores.axis,
                                      "servo": cores.servo}, end_tick=end, cids=cids, schedules=cores.schedules,
                                scratch=_scratch(BLOCK_TICKS))
            while not cr.done:
                cr.rec.clear()
                ta = time.perf_counter()
                cr.run(until=cr.tick + BLOCK_TICKS)
                tb = time.perf_counter()
                timings["kernel"] += tb - ta
                _write_block(cr, writer, cid_diag)
                timings["write"] += time.perf_counter() - tb
                bar.update(cr.tick * TICK_NS * 1e-9)
            te = time.perf_counter()
            writer.close()
        finally:
            writer.close()
        timings["write"] += time.perf_counter() - te
    finally:
        wall = time.perf_counter() - t0
    last = cr.tick
    bar.close(last * TICK_NS * 1e-9)
    return CompiledRunResult(out, bag_path, end, last, wall, last < end, prm, job_path, robot_file or prm.source, mode,
                             timings=timings)


def warm_up() -> None:
    """Load every compiled kernel of the engine (numba cache, ~1-2 s) with a 10-tick run.

    :func:`scara_design.sweep.run_sweep` calls it before forking its workers, so they inherit the
    loaded code instead of each loading it again at the same time.
    """
    with tempfile.TemporaryDirectory(prefix="scara_warm_") as tmp:
        run_compiled(jobs_dir() / "fig8.yaml", out_dir=tmp, progress=False, end_tick=10)
