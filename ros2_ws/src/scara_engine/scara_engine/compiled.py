"""The compiled in-process engine: the step-by-step engine's bag, byte for byte, from one compiled loop.

``run_compiled`` writes the same messages (topic, log time, CDR bytes, publication order) as
:func:`scara_engine.inprocess.run_inprocess`, because it runs the same block kernels in the same
order (:mod:`scara_engine.compiled_loop`) on the same records (built by the same block classes,
scara_engine.graph.build_cores). Per block of ``BLOCK_TICKS`` ticks:

1. :func:`~scara_engine.compiled_loop.closed_loop` runs the blocks and fills output arrays, and
   copies a block's state record whenever its /diagnostics are due (its grid, or a fault);
2. /diagnostics: each copied state becomes the block's ``status()`` through the block class's
   own reading of a state record (``status_of``), serialised by the message layer;
3. :func:`scara_record.blockwriter.serialize_block` writes every message record in publication
   order and :meth:`scara_record.bag.BagWriter.write_records` appends them to the bag.

Faults trip inside the kernels, exactly as step by step. SIGINT/SIGTERM are not handled (a run
is short); use the step-by-step engine for interruptible runs.
"""

from __future__ import annotations

import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scara_common import msgfields as mf
from scara_common.params import RobotParams
from scara_common.timebase import JOINT_STATE_TICKS, TICK_NS
from scara_main import jobs_dir
from scara_record import cdr
from scara_record.bag import BagWriter
from scara_record.blockwriter import N_TEMPLATES, ROW_FLOATS, T, serialize_block, templates

from scara_engine import compiled_loop as loop
from scara_engine.graph import BLOCKS, Cores, build_cores
from scara_engine.inprocess import ENGINE, RunResult, _prepare_run
from scara_engine.progress import Progress

__all__ = ["CompiledRunResult", "run_compiled", "BLOCK_TICKS", "CompiledLoop", "warm_up"]

#: ticks per compiled block: a multiple of lcm(5, 8, 80, 500) = 2000 so every block starts on every grid
BLOCK_TICKS = 4000
BAG_DIR = "bag"
_ERRORS = {1: "plant state became non-finite", 2: "a servo loop error became non-finite",
           3: "an axis position error became non-finite"}


@dataclass
class CompiledRunResult(RunResult):
    """:class:`scara_engine.inprocess.RunResult` plus ``timings`` (s): ``kernel``, ``python`` (diagnostics),
    ``encode``, ``write``, ``setup``."""

    timings: dict[str, float] = field(default_factory=dict)


_LOCAL = threading.local()


def _scratch(name: str, shape: tuple[int, ...], dtype: Any = np.uint8) -> np.ndarray:
    """A per-thread reusable array (no zeroing): the first touch of fresh memory costs page faults
    (several ms per block), more than serialising into it; contents are overwritten before use."""
    pool = getattr(_LOCAL, "pool", None)
    if pool is None:
        pool = _LOCAL.pool = {}
    n = int(np.prod(shape, dtype=np.int64))
    have = pool.get((name, np.dtype(dtype).str))
    if have is None or have.size < n:
        have = pool[(name, np.dtype(dtype).str)] = np.empty(max(n, 1), dtype)
    return have[:n].reshape(shape)


class CompiledLoop:
    """The compiled closed loop of one run (the blocks' records and the loop's carry-over state)."""

    def __init__(self, cores: Cores, block_ticks: int = BLOCK_TICKS) -> None:
        self.cores = cores
        main, plant = cores.main, cores.plant
        tab = main.table
        self.kdyn = np.array([plant.constants_for(float(kg)) for kg in tab.payload_kg])
        self.periods = np.array([BLOCKS["main"].period, BLOCKS["axis"].period, cores.servo.speed_ticks,
                                 BLOCKS["plant"].period], np.int64)
        self.diag_ticks = np.array([BLOCKS[b].diagnostics_period for b in ("main", "axis", "servo", "plant")],
                                   np.int64)
        self.slots = np.array([loop.SLOT[b] for b in ("main", "axis", "servo", "plant")], np.int64)
        self.marks = np.zeros(4, np.int64)
        self.scratch = np.zeros(16, np.int64)
        self.out = loop.Outputs(block_ticks, JOINT_STATE_TICKS, 4 * (block_ticks // 500 + 4))

    def run(self, k0: int, k1: int, end: int) -> tuple[int, int]:
        """Ticks k0..k1-1 (k1 - k0 <= block_ticks): (last tick run, number of diagnostics events)."""
        c, o, tab = self.cores, self.out, self.cores.main.table
        last, nd, err = loop.closed_loop(
            k0, k1, end, self.periods, JOINT_STATE_TICKS, self.diag_ticks, self.slots, self.marks, self.scratch,
            c.main.kparams, c.main.state, tab.counts, tab.q_next, tab.q_des, tab.qd_des, tab.payload_kg, self.kdyn,
            c.axis.kparams, c.axis.state, c.servo.kparams, c.servo.state, c.plant.kparams, c.plant.kstate,
            *o.args())
        if err:
            raise FloatingPointError(f"{_ERRORS[err]} at tick {last}")
        return int(last), int(nd)

    def diagnostics(self, nd: int, cid: int) -> list[tuple[int, int, int, bytes]]:
        """(tick, slot, channel, CDR) of the block's /diagnostics events, from the copied states."""
        o, c = self.out, self.cores
        snaps = {0: (c.main, o.main_snap), 1: (c.axis, o.axis_snap), 2: (c.servo, o.servo_snap),
                 3: (c.plant, o.plant_snap)}
        out = []
        for e in range(nd):
            tick, slot = int(o.diag_tick[e]), int(o.diag_slot[e])
            core, snap = snaps[slot]
            status = core.status_of(snap[e:e + 1])
            node = BLOCKS[core.SCHEDULE.block].node
            out.append((tick, slot, cid, cdr.wire_to_cdr(mf.encode_node_diagnostics(tick, node, status))))
        return out


def _channels(writer: BagWriter) -> tuple[np.ndarray, int]:
    topics = sorted(T, key=T.get)   # type: ignore[arg-type]
    return np.array([writer.channel_id(t) for t in topics], np.int64), writer.channel_id(mf.TOPIC_DIAGNOSTICS)


def _template_periods() -> np.ndarray:
    periods = np.zeros(N_TEMPLATES, np.int64)
    for s in BLOCKS.values():
        for o in s.outputs:
            if o.topic in T:
                periods[T[o.topic]] = o.period
    return periods


def run_compiled(job: Any, *, params: RobotParams | None = None, out_dir: str | Path, mode: str = "switched",
                 progress: bool = True, robot_file: str | Path | None = None, end_tick: int | None = None,
                 ) -> CompiledRunResult:
    """Run a job (job YAML path or :class:`Plan`) like :func:`scara_engine.inprocess.run_inprocess`, compiled.

    Same arguments and outputs (``out_dir/bag``, robot.yaml, job.yaml); the bag's custom data adds
    ``implementation: compiled``.
    """
    t_setup = time.perf_counter()
    prm, plan, job_path, out, bag_path = _prepare_run(job, params, out_dir, robot_file)
    cores = build_cores(prm, plan, mode=mode)
    end = cores.main.end_tick if end_tick is None else int(end_tick)
    cl = CompiledLoop(cores)
    tm = templates()
    tmt = (tm.data, tm.offset, tm.length, tm.slots)
    periods = _template_periods()
    t0 = time.perf_counter()
    timings = dict.fromkeys(("kernel", "python", "encode", "write"), 0.0)
    timings["setup"] = t0 - t_setup
    bar = Progress(end * TICK_NS * 1e-9, label="compiled", enabled=progress)
    last = -1
    try:
        writer = BagWriter(bag_path, custom_data={"engine": ENGINE, "pwm_mode": mode, "implementation": "compiled"})
        try:
            last = _run_blocks(cl, writer, end, (periods, tmt), timings, bar)
            te = time.perf_counter()
            writer.close_fast()
        finally:
            writer.close()
        timings["write"] += time.perf_counter() - te
    finally:
        wall = time.perf_counter() - t0
    bar.close(max(last, 0) * TICK_NS * 1e-9)
    return CompiledRunResult(out, bag_path, end, last, wall, last < end, prm, job_path, robot_file or prm.source, mode,
                             timings=timings)


def _run_blocks(cl: CompiledLoop, writer: BagWriter, end: int, layout: tuple[np.ndarray, tuple[Any, ...]],
                timings: dict[str, float], bar: Progress) -> int:
    """Ticks 0..end in blocks of BLOCK_TICKS: run, diagnostics, serialise, write; the last tick run.

    ``layout``: the message templates' periods and arrays (:func:`_template_periods`,
    scara_record.blockwriter.templates). Adds each phase's wall time to ``timings``; stops after a
    block that ended early (a trip that stopped the run).
    """
    periods, tmt = layout
    writer.write(mf.encode(mf.TOPIC_ROBOT_DESCRIPTION, 0, cl.cores.plant.robot_description()))
    cids, cid_diag = _channels(writer)
    last = -1
    for k0 in range(0, end + 1, BLOCK_TICKS):
        k1 = min(k0 + BLOCK_TICKS, end + 1)
        ta = time.perf_counter()
        last, nd = cl.run(k0, k1, end)
        tb = time.perf_counter()
        timings["kernel"] += tb - ta
        blobs = cl.diagnostics(nd, cid_diag)
        tc = time.perf_counter()
        timings["python"] += tc - tb
        records = _serialize(cl.out, k0, k1, periods, cids, tmt, blobs)
        td = time.perf_counter()
        timings["encode"] += td - tc
        writer.write_records(*records)
        timings["write"] += time.perf_counter() - td
        bar.update(last * TICK_NS * 1e-9)
        if last < k1 - 1:
            break
    return last


def _serialize(o: loop.Outputs, k0: int, k1: int, periods: np.ndarray, cids: np.ndarray, tmt: tuple[Any, ...],
               blobs: list[tuple[int, int, int, bytes]]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Every message of ticks k0..k1-1 in publication order (the block's output arrays and its
    /diagnostics ``blobs``): the arguments of :meth:`BagWriter.write_records`."""
    blob = np.frombuffer(b"".join(b for *_, b in blobs) or b"\0", np.uint8)
    blen = np.array([len(b) for *_, b in blobs], np.int64)
    boff = np.concatenate([[0], np.cumsum(blen)[:-1]]).astype(np.int64) if len(blobs) else blen
    n = k1 - k0
    cap = n * 1400 + (n // 5 + 1) * 900 + (n // 8 + 1) * 600 + (n // 80 + 1) * 800 + int(blen.sum()) \
        + 31 * len(blobs) + 4096
    nmax = 2 * n + 4 * (n // 5 + 1) + 2 * (n // 8 + 1) + 3 * (n // 80 + 1) + len(blobs)
    buf = _scratch("records", (cap,))
    rec_off, rec_cid, rec_ts = (_scratch(x, (nmax,), np.int64) for x in ("off", "cid", "ts"))
    nbytes, nm = serialize_block(
        k0, k1, periods, cids, tmt, o.sens, o.enc, o.js, o.ms, o.setp, o.pay, o.des, o.spd, o.cc, o.nfti,
        o.starts, o.codes, o.duty, ROW_FLOATS, blob, boff, blen,
        np.array([b[0] for b in blobs], np.int64), np.array([b[1] for b in blobs], np.int64),
        np.array([b[2] for b in blobs], np.int64), buf, rec_off, rec_cid, rec_ts)
    return buf, rec_off[:nm], rec_cid[:nm], rec_ts[:nm], nbytes


def warm_up() -> None:
    """Load every compiled kernel of the engine (numba cache, ~1-2 s) with a 10-tick run.

    :func:`scara_design.sweep.run_sweep` calls it before forking its workers, so they inherit the
    loaded code instead of each loading it again at the same time.
    """
    with tempfile.TemporaryDirectory(prefix="scara_warm_") as tmp:
        run_compiled(jobs_dir() / "fig8.yaml", out_dir=tmp, progress=False, end_tick=10)
