"""Fast in-process engine: the reference engine's bag, byte for byte, from one compiled loop.

``run_compiled`` writes the same messages (topic, log time, CDR bytes, publication order) as
:func:`scara_engine.inprocess.run_inprocess` and lets :func:`scara_design.summary.summarize` build
summary.json from the bag, as the reference does. How:

1. Python steps what has no feedback: :class:`~scara_main.controller.MainController` for every
   80-tick period (setpoints, payload, desired state, its diagnostics) and the plant's dynamic
   constants per payload (``scara_plant.dynamics.constants``).
2. :func:`scara_engine.compiled_loop.closed_loop` runs blocks of ``BLOCK_TICKS`` ticks of the
   closed loop (sense, axis, servo, PWM, RK4 with the numba functions of ``scara_plant.fast``),
   the same operations in the same order as the Python cores; every constant is read from the
   cores built by ``scara_engine.inprocess.build_cores`` (so a retuned robot file is followed).
3. Per block: ``tau_link`` of /scara/joint_states element-wise (the formula of ``link_torque``),
   /diagnostics through the cores' own ``status()`` with the captured state injected,
   :func:`~scara_engine.compiled_loop.serialize_block` (CDR templates from ``scara_record.cdr``
   filled in place, MCAP records), :meth:`scara_record.bag.BagWriter.write_records`.

Faults: the kernel evaluates every protection (following error with its filter, overcurrent,
I^2t, measured soft limits on every tick, non-finite state) and the main controller's commanded
soft limit is known from step 1. On the first trip the fast run is abandoned and the whole job is
rerun by the reference engine (``CompiledRunResult.fallback`` says why): faulted runs get the
reference's fault handling exactly, at the reference's speed. SIGINT/SIGTERM are not handled
(a run is short); use the reference engine for interruptible runs.
"""

from __future__ import annotations

import shutil
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from scara_common import msgfields as wire
from scara_common.faults import soft_limits
from scara_common.kinematics import TWO_PI
from scara_common.params import RobotParams
from scara_common.records import PwmSchedule, Sensors, Setpoint, SpeedCommand
from scara_common.timebase import DIAGNOSTICS_TICKS, JOINT_STATE_TICKS, MAIN_TICKS, POSITION_TICKS, TICK_NS
from scara_plant import dynamics
from scara_plant.robot import Robot
from scara_record import cdr as messages
from scara_record.bag import BagWriter

from scara_engine import compiled_loop as fk
from scara_engine.inprocess import ENGINE, RunResult, _prepare_run, build_cores, plant_status, run_inprocess
from scara_engine.progress import Progress

__all__ = ["CompiledRunResult", "run_compiled", "BLOCK_TICKS", "Templates", "templates", "FastLoop", "scratch",
           "warm_up"]

#: ticks per compiled block: a multiple of lcm(5, 8, 80, 500) = 2000 so every block starts on
#: every grid; about 0.6 MB of per-tick arrays and 5 MB of records per block
BLOCK_TICKS = 4000
BAG_DIR = "bag"


@dataclass
class CompiledRunResult(RunResult):
    """:class:`scara_engine.inprocess.RunResult` plus ``fallback`` (None, or why the reference engine ran)
    and ``timings`` (s): ``kernel``, ``python`` (tau, diagnostics), ``encode``, ``write``, ``setup``."""

    fallback: str | None = None
    timings: dict[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------- scratch memory

_SCRATCH = threading.local()


def scratch(name: str, shape: tuple[int, ...], dtype: Any = np.float64, *, zero: bool = True) -> np.ndarray:
    """A per-thread reusable array of ``shape`` (zero-filled unless ``zero=False``).

    The first touch of fresh memory costs page faults (measured here: ~7-14 ms for the 5.6 MB record
    buffer of one block, more than serialising into it); blocks and runs of one process reuse
    the same pages instead. Contents never carry over: arrays are zeroed, and the record buffer
    (``zero=False``) is overwritten up to the bytes written.
    """
    pool = getattr(_SCRATCH, "pool", None)
    if pool is None:
        pool = _SCRATCH.pool = {}
    dt = np.dtype(dtype)
    n = int(np.prod(shape, dtype=np.int64))
    have = pool.get((name, dt.str))
    if have is None or have.size < n:
        have = pool[(name, dt.str)] = np.empty(max(n, 1), dt)
    out = have[:n].reshape(shape)
    if zero:
        out.fill(0)
    return out


# --------------------------------------------------------------------------- CDR templates


@dataclass(frozen=True)
class Templates:
    """CDR templates of the fixed-layout topics (fast_kernels.T_*) and the /scara/pwm prefix."""

    data: np.ndarray     # uint8, all templates back to back
    offset: np.ndarray   # int64 (10,)
    length: np.ndarray   # int64 (10,)
    slots: np.ndarray    # int64 (10, 12): byte offset of each float64 value in the CDR, -1 = none


def _slots(cdr: bytes, values: list[float]) -> list[int]:
    out = []
    for v in values:
        pat = struct.pack("<d", v)
        i = cdr.find(pat)
        if i < 0 or cdr.find(pat, i + 1) >= 0:
            raise RuntimeError(f"template: sentinel {v!r} not found exactly once")
        out.append(i)
    return out


def templates() -> Templates:
    """Templates built by the wire encoders and ``scara_record.cdr`` themselves (sentinel values
    located in the bytes), so they follow any change of the layouts."""
    cdr = messages.wire_to_cdr
    s = [float(1_000_003 + 7 * i) for i in range(12)]
    si = [int(v) for v in s]
    msgs: list[tuple[bytes, list[float]]] = [None] * 10  # type: ignore[list-item]
    msgs[fk.T_SENS] = (cdr(wire.encode_sensors(Sensors(1, tuple(si[:4]), tuple(si[4:8])))), s[:8])  # type: ignore[arg-type]
    msgs[fk.T_JS] = (cdr(wire.encode_joint_states(1, s[:4], s[4:8], s[8:12])), s)
    msgs[fk.T_MS] = (cdr(wire.encode_motor_states(1, s[:4], s[4:8], s[8:12])), s)
    msgs[fk.T_CLOCK] = (cdr(wire.encode_clock(1)), [])
    sp = Setpoint(1, tuple(si[:4]), s[4], tuple(s[4:8]), tuple(s[8:12]))  # type: ignore[arg-type]
    msgs[fk.T_SETP] = (cdr(wire.encode_setpoint(sp)), s[:4])
    msgs[fk.T_PAY] = (cdr(wire.encode_payload(sp)), s[4:5])
    msgs[fk.T_DES] = (cdr(wire.encode_desired(sp)), s[4:12])
    msgs[fk.T_SPD] = (cdr(wire.encode_speed_command(SpeedCommand(1, tuple(si[:4]), tuple(s[4:8])))), s[:8])  # type: ignore[arg-type]
    msgs[fk.T_CC] = (cdr(wire.encode_current_command(1, s[:4], s[4:8])), s[:8])
    pwm = wire.encode_pwm(PwmSchedule(1, (0,), (wire.canonical_row((0, 0, 0, 0)),), (0.0,) * 4))  # type: ignore[arg-type]
    empty = dict(pwm.fields, points=[])
    prefix = messages.fields_to_cdr(wire.JOINT_TRAJECTORY, empty)[:-4]   # up to the points count
    msgs[fk.T_PWM] = (prefix, [])
    data, offs, lens = [], [], []
    slots = np.full((10, 12), -1, np.int64)
    pos = 0
    for t, (b, vals) in enumerate(msgs):
        if b[4:12] != struct.pack("<iI", 0, TICK_NS) and t != fk.T_PWM:
            raise RuntimeError(f"template {t}: stamp not at bytes 4..12")
        for j, off in enumerate(_slots(b, vals)):
            slots[t, j] = off
        data.append(b)
        offs.append(pos)
        lens.append(len(b))
        pos += len(b)
    return Templates(np.frombuffer(b"".join(data), np.uint8).copy(), np.array(offs, np.int64),
                     np.array(lens, np.int64), slots)


# --------------------------------------------------------------------------- constants


def _constants(cores: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(cf, cs, ci, fe_lim) of fast_kernels from the built cores (the same Python values they use)."""
    prm: RobotParams = cores.params
    axis, servo, plant = cores.axis, cores.servo, cores.plant
    for pi in (axis.pi, servo.speed_pi, servo.current_pi):
        if not pi.anti_windup:
            raise ValueError("the fast engine implements the anti-windup PI only")
    cf = np.zeros((fk.CF["n_rows"], 4))
    cf[0] = plant._cpr
    cf[1] = servo.current_adc._fs
    if tuple(plant._adc_fs) != tuple(servo.current_adc._fs) or plant._adc_half != servo.current_adc.half:
        raise ValueError("the fast engine assumes the plant and the servo share the current A/D")
    cf[2] = axis._rad_per_count
    cf[3], cf[4], cf[5] = axis.pi.kp, axis.pi._kit, axis.pi.u_max
    cf[6] = axis.da.bank._fs
    cf[7], cf[8], cf[9] = servo.speed_pi.kp, servo.speed_pi._kit, servo.speed_pi.u_max
    cf[10], cf[11], cf[12] = servo.current_pi.kp, servo.current_pi._kit, servo.current_pi.u_max
    cf[13] = servo.ad.w_max
    cf[14] = servo._speed_per_count
    prot = servo.overcurrent_A is not None and servo._i2t_k is not None
    if prot:
        cf[15], cf[16] = servo.overcurrent_A, servo._i2t_k
    cf[17] = servo._i2t_trip
    soft = prm.protection is not None
    if soft:
        lim = soft_limits(prm)
        cf[18] = [lo for lo, _ in lim]
        cf[19] = [hi for _, hi in lim]
        cf[21] = 2.0 * TWO_PI / (np.asarray(plant._cpr) * np.abs(plant.actuator.n))   # two counts, joint units
    cf[20] = plant.actuator.kt
    cs = np.zeros(fk.CS["n"])
    cs[0] = servo.bus_voltage_V
    cs[1] = axis.da.vmax_V
    cs[2] = servo.ad.q.full_scale
    cs[3] = servo.pwm.duty_max
    cs[4] = servo.pwm._h_scale
    cs[5] = TWO_PI
    pwm = servo.pwm
    if len(pwm._centres) != 2:
        raise ValueError("the fast engine assumes two carrier cycles per period")
    fe = axis.following_error_limit_counts
    ci = np.array([
        plant._adc_half, axis.da.half, servo.ad.half, axis.points, axis.main_ticks, axis.period_ticks,
        servo.speed_ticks, axis.following_error_samples, fe is not None, prot, pwm._h_max, pwm.res_ns, pwm.dead_ns,
        pwm.storage_ns, pwm.tick_ns, pwm._centres[0], pwm._centres[1], plant.mode == "averaged", JOINT_STATE_TICKS,
        soft, DIAGNOSTICS_TICKS,
    ], dtype=np.int64)
    if axis.main_ticks != MAIN_TICKS or axis.period_ticks != POSITION_TICKS or pwm.tick_ns != TICK_NS:
        raise ValueError("the fast engine follows the engine's fixed tick grid (timebase)")
    fe_lim = np.array(fe if fe is not None else (0, 0, 0, 0), dtype=np.int64)
    return cf, cs, ci, fe_lim


class FastLoop:
    """The compiled closed loop of one run (state between blocks); also used by the tests."""

    def __init__(self, cores: Any, setpoints: np.ndarray, kdyn: np.ndarray) -> None:
        self.cores = cores
        self.cf, self.cs, self.ci, self.fe_lim = _constants(cores)
        self.p = np.ascontiguousarray(cores.plant.actuator.packed)
        self.y = cores.plant.state.copy()
        self.sf = np.zeros((fk.SF_ROWS, 4))
        self.si = np.zeros((fk.SI_ROWS, 4), np.int64)
        self.si[fk._PREV_SP] = cores.axis._start_counts if cores.axis._start_counts is not None else 0
        if cores.axis._start_counts is None or cores.servo._start_counts is not None:
            raise ValueError("the fast engine expects axis start counts and a servo without start counts")
        self.setpoints = np.ascontiguousarray(setpoints, np.int64)
        self.kdyn = np.ascontiguousarray(kdyn, float)

    def run(self, k0: int, k1: int, end: int) -> tuple[int, int, int, dict[str, np.ndarray]]:
        """Ticks k0..k1-1: (last tick, trip code, trip tick, outputs)."""
        n = k1 - k0
        out = dict(
            sens=scratch("sens", (n, 8)), nfti=scratch("nfti", (n,), np.int64),
            starts=scratch("starts", (n, 17), np.int64), rows=scratch("rows", (n, 17, 4), np.int64),
            duty=scratch("duty", (n, 4)), spd=scratch("spd", (-(-n // 8), 8)), cc=scratch("cc", (-(-n // 5), 8)),
            js=scratch("js", (-(-n // 5), 28)), diag_s=scratch("diag_s", (-(-n // 500), 40)),
            diag_a=scratch("diag_a", (-(-n // 500), 24)), diag_y=scratch("diag_y", (-(-n // 500), 13)),
        )
        last, trip, trip_tick = fk.closed_loop(
            k0, k1, end, self.y, self.sf, self.si, self.setpoints, self.kdyn, self.p, self.cf, self.cs, self.ci,
            self.fe_lim, out["sens"], out["nfti"], out["starts"], out["rows"], out["duty"], out["spd"], out["cc"],
            out["js"], out["diag_s"], out["diag_a"], out["diag_y"])
        return int(last), int(trip), int(trip_tick), out


# --------------------------------------------------------------------------- per-block Python parts


def _kidx(tick: int) -> int:
    """Row of kdyn the plant holds at ``tick`` before the main step (row 0: the initial payload)."""
    return 0 if tick == 0 else (tick - 1) // MAIN_TICKS + 1


def _link_torque(js: np.ndarray, ticks: np.ndarray, kdyn: np.ndarray, b_joint: np.ndarray) -> np.ndarray:
    """tau_link of each sample as scara_plant.actuator.link_torque (the same formula,
    ``dynamics.inverse_dynamics_terms``, element-wise over the samples) + b_joint qd."""
    kk = kdyn[np.array([_kidx(int(t)) for t in ticks], np.int64)].T
    tau = dynamics.inverse_dynamics_terms(js[:, 1], js[:, 4], js[:, 5], js[:, 8], js[:, 9], js[:, 10], js[:, 11], kk)
    return np.column_stack(tau) + b_joint * js[:, 4:8]


def _diag_blobs(cores: Any, k0: int, k1: int, out: dict[str, np.ndarray], main_diag: dict[int, bytes],
                payloads: list[float], kdyn: np.ndarray, cid: int) -> list[tuple[int, int, int, bytes]]:
    """(tick, slot, channel, CDR) of every /diagnostics message of the block, formatted by the cores."""
    servo, axis, plant = cores.servo, cores.axis, cores.plant
    cdr, enc = messages.wire_to_cdr, wire.encode_node_diagnostics
    blobs = []
    for k in range((k0 + DIAGNOSTICS_TICKS - 1) // DIAGNOSTICS_TICKS * DIAGNOSTICS_TICKS, k1, DIAGNOSTICS_TICKS):
        r = (k - k0) // DIAGNOSTICS_TICKS
        if k in main_diag:
            blobs.append((k, fk.SLOT_MAIN, cid, main_diag[k]))
        ds, da, dy = out["diag_s"][r], out["diag_a"][r], out["diag_y"][r]
        if k % POSITION_TICKS == 0:
            codes = tuple(int(c) for c in da[20:24])
            axis._last_tick = k
            axis._sp_tick = k - k % MAIN_TICKS
            axis._sp = tuple(int(c) for c in da[4:8])
            axis._ref = tuple(int(c) for c in da[8:12])
            axis._err = tuple(int(c) for c in da[12:16])
            axis._w_d = da[16:20].tolist()
            axis._cmd = SpeedCommand(k, codes, axis.da.volts(codes))  # type: ignore[arg-type]
            blobs.append((k, fk.SLOT_AXIS, cid, cdr(enc(k, wire.NODE_AXIS, axis.status()))))
        servo._last_tick = k
        servo._have_command = bool(da[1])
        servo._ad_codes = tuple(int(c) for c in ds[0:4])
        servo._w_cmd, servo._w_meas, servo._i_d = ds[4:8].tolist(), ds[8:12].tolist(), ds[12:16].tolist()
        servo._i_meas, servo._v_d, servo._duty = ds[16:20].tolist(), ds[20:24].tolist(), ds[24:28].tolist()
        servo.speed_pi._sat = [bool(x) for x in ds[28:32]]
        servo.current_pi._sat = [bool(x) for x in ds[32:36]]
        servo._schedule = SimpleNamespace(starts_ns=(0,) * int(da[0]))
        servo._i2t = ds[36:40].tolist()
        blobs.append((k, fk.SLOT_SERVO, cid, cdr(enc(k, wire.NODE_SERVO, servo.status()))))
        plant._y = dy[:12].copy()
        plant.tick = k
        plant._payload = payloads[k // MAIN_TICKS]
        plant._k = kdyn[int(dy[12])].copy()
        blobs.append((k, fk.SLOT_SERVO, cid, cdr(enc(k, wire.NODE_PLANT, plant_status(plant)))))
    return blobs


# --------------------------------------------------------------------------- run


def run_compiled(job: Any, *, params: RobotParams | None = None, out_dir: str | Path, mode: str = "switched",
             progress: bool = True, robot_file: str | Path | None = None, end_tick: int | None = None,
             ) -> CompiledRunResult:
    """Run a job (job YAML path or :class:`Plan`) like :func:`scara_engine.inprocess.run_inprocess`, compiled.

    Same arguments and outputs (``out_dir/bag``, robot.yaml, job.yaml, summary.json with engine
    "inprocess"); the bag's custom data adds ``implementation: fast`` (or ``fast-fallback``).
    On any protection trip the job is rerun by ``run_inprocess`` (see the module docstring).
    """
    t_setup = time.perf_counter()
    prm, plan, job_path, out, bag_path = _prepare_run(job, params, out_dir, robot_file)
    cores = build_cores(prm, plan, mode=mode)
    main = cores.main
    end = main.end_tick if end_tick is None else int(end_tick)

    def fallback(why: str) -> CompiledRunResult:
        if bag_path.exists():
            shutil.rmtree(bag_path)
        r = run_inprocess(job, params=params, out_dir=out, mode=mode, progress=progress, end_tick=end_tick,
                          robot_file=robot_file)
        return CompiledRunResult(r.run_dir, r.bag, r.end_tick, r.last_tick, r.wall_time_s, r.interrupted, r.params,
                             r.job_path, r.robot_file, r.pwm_mode, stop_signal=r.stop_signal, fallback=why)

    t0 = time.perf_counter()
    timings = dict.fromkeys(("kernel", "python", "encode", "write"), 0.0)
    timings["setup"] = t0 - t_setup
    # 1. the main controller (no feedback) and the plant constants per payload
    n_per = end // MAIN_TICKS + 1
    sp_counts = np.zeros((n_per, 4), np.int64)
    v_pay = np.zeros((n_per, 1))
    v_des = np.zeros((n_per, 8))
    payloads: list[float] = []
    main_diag: dict[int, bytes] = {}
    cid_diag = None
    kdyn = [cores.plant._k.copy()]
    table = main.setpoints(n_per)   # every step(k) at once; None: step period by period
    kcache: dict[float, np.ndarray] = {}
    for n in range(n_per):
        k = n * MAIN_TICKS
        if table is None:
            sp = main.step(k)
            sp_counts[n] = sp.counts
            pay = float(sp.payload_kg)
            v_des[n, :4] = wire._si4(sp.q_des, "q_des")
            v_des[n, 4:] = wire._si4(sp.qd_des, "qd_des")
            if k % DIAGNOSTICS_TICKS == 0:
                main_diag[k] = main.status()   # type: ignore[assignment]
        else:
            pay = float(table.payload_kg[n])
            if k % DIAGNOSTICS_TICKS == 0:
                main_diag[k] = main.status_at(k)   # type: ignore[assignment]
        payloads.append(pay)
        v_pay[n, 0] = pay
        if pay not in kcache:   # dynamics.constants is a pure function of the payload
            kcache[pay] = dynamics.constants(prm, pay)
        kdyn.append(kcache[pay])
    if table is not None:
        sp_counts[:] = table.counts
        v_des[:, :4] = table.q_des
        v_des[:, 4:] = table.qd_des
    if main.safe_state:
        return fallback(f"main controller tripped: {main.faults[0].message if main.faults else 'disabled'}")
    v_setp = sp_counts.astype(float)
    kd = np.array(kdyn)
    loop = FastLoop(cores, sp_counts, kd)
    tm = templates()
    bar = Progress(end * TICK_NS * 1e-9, label="fast", enabled=progress)
    b_joint = np.asarray(cores.plant.actuator.b_joint, float)
    last = -1
    try:
        writer = BagWriter(bag_path, custom_data={"engine": ENGINE, "pwm_mode": mode, "implementation": "fast"})
        try:
            writer.write(wire.encode_robot_description(Robot(prm).urdf(plan.payload_at(0.0))))
            topics = (wire.TOPIC_SENSORS, wire.TOPIC_JOINT_STATES, wire.TOPIC_MOTOR_STATES, wire.TOPIC_CLOCK,
                      wire.TOPIC_SETPOINT, wire.TOPIC_PAYLOAD, wire.TOPIC_DESIRED, wire.TOPIC_SPEED_COMMAND,
                      wire.TOPIC_CURRENT_COMMAND, wire.TOPIC_PWM)
            cids = np.array([writer.channel_id(t) for t in topics], np.int64)
            cid_diag = writer.channel_id(wire.TOPIC_DIAGNOSTICS)
            main_blob = {k: messages.wire_to_cdr(wire.encode_node_diagnostics(k, wire.NODE_MAIN, st))
                         for k, st in main_diag.items()}
            periods = np.array([1, JOINT_STATE_TICKS, JOINT_STATE_TICKS, JOINT_STATE_TICKS, MAIN_TICKS, MAIN_TICKS,
                                MAIN_TICKS, POSITION_TICKS, cores.servo.speed_ticks, 1], np.int64)
            for k0 in range(0, end + 1, BLOCK_TICKS):
                k1 = min(k0 + BLOCK_TICKS, end + 1)
                ta = time.perf_counter()
                last, trip, trip_tick, o = loop.run(k0, k1, end)
                tb = time.perf_counter()
                timings["kernel"] += tb - ta
                if trip:
                    writer.close()
                    bar.close(trip_tick * TICK_NS * 1e-9)
                    return fallback(f"{fk.TRIP_NAMES[trip]} at tick {trip_tick}")
                js_ticks = np.arange(k0, k1, JOINT_STATE_TICKS)
                js = o["js"][:len(js_ticks)]
                v_js = np.ascontiguousarray(np.hstack([js[:, 0:8], _link_torque(js, js_ticks, kd, b_joint)]))
                v_ms = np.ascontiguousarray(js[:, 12:24])
                blobs = _diag_blobs(cores, k0, k1, o, main_blob, payloads, kd, cid_diag)
                tc = time.perf_counter()
                timings["python"] += tc - tb
                p0, p1 = k0 // MAIN_TICKS, (k1 - 1) // MAIN_TICKS + 1
                blob = np.frombuffer(b"".join(b for *_, b in blobs) or b"\0", np.uint8)
                blen = np.array([len(b) for *_, b in blobs], np.int64)
                boff = np.concatenate([[0], np.cumsum(blen)[:-1]]).astype(np.int64) if len(blobs) else blen
                n = k1 - k0
                cap = n * 1400 + (n // 5 + 1) * 900 + (n // 8 + 1) * 260 + (n // 80 + 1) * 800 + int(blen.sum()) \
                    + 31 * len(blobs) + 4096
                nmax = 2 * n + 4 * (n // 5 + 1) + (n // 8 + 1) + 3 * (n // 80 + 1) + len(blobs)
                buf = scratch("records", (cap,), np.uint8, zero=False)
                rec_off = scratch("rec_off", (nmax,), np.int64)
                rec_cid = scratch("rec_cid", (nmax,), np.int64)
                rec_ts = scratch("rec_ts", (nmax,), np.int64)
                nbytes, nm = fk.serialize_block(
                    k0, k1, TICK_NS, periods, cids, tm.data, tm.offset, tm.length, tm.slots, o["sens"], v_js, v_ms,
                    v_setp[p0:p1], v_pay[p0:p1], v_des[p0:p1], o["spd"], o["cc"], o["nfti"], o["starts"], o["rows"],
                    o["duty"], blob, boff, blen, np.array([b[0] for b in blobs], np.int64),
                    np.array([b[1] for b in blobs], np.int64), np.array([b[2] for b in blobs], np.int64), buf,
                    rec_off, rec_cid, rec_ts)
                td = time.perf_counter()
                timings["encode"] += td - tc
                writer.write_records(buf, rec_off[:nm], rec_cid[:nm], rec_ts[:nm], nbytes)
                timings["write"] += time.perf_counter() - td
                bar.update(last * TICK_NS * 1e-9)
            te = time.perf_counter()
            writer.close_fast()
        finally:
            writer.close()
        timings["write"] += time.perf_counter() - te
    finally:
        wall = time.perf_counter() - t0
    bar.close(max(last, 0) * TICK_NS * 1e-9)
    return CompiledRunResult(out, bag_path, end, last, wall, last < end, prm, job_path, robot_file or prm.source, mode,
                         fallback=None, timings=timings)


def warm_up() -> None:
    """Load every compiled kernel of the fast engine (numba cache, ~1-2 s) with a 10-tick run.

    :func:`scara_design.sweep.run_sweep` calls it before forking its workers, so they inherit the
    loaded code instead of each loading it again at the same time.
    """
    import tempfile

    import scara_main

    job = Path(scara_main.__file__).resolve().parent / "jobs" / "fig8.yaml"
    with tempfile.TemporaryDirectory(prefix="scara_warm_") as tmp:
        run_compiled(job, out_dir=tmp, progress=False, end_tick=10)
