"""Trajectory planner of the main controller (play back mode, Section III.1). ROS-free.

:class:`Plan` turns a validated :class:`~scara_main.job.Job` into a joint trajectory that can
be sampled at any time: ``plan.sample(t_s) -> (q, qd, qdd)`` in SI (rad, m; rad/s, m/s;
rad/s^2, m/s^2). Each motion is one segment driven by a normalised third-order profile
s(t) in [0, 1] (:mod:`scara_main.profile`, Eq. 16), followed by its dwell; after the last
motion the final position is held (settle).

* **PTP**: ``q(t) = q0 + (q1 - q0) s(t)``: joint interpolation, all axes synchronised (same
  s(t)). ``s`` may reach at most ``min_i(speed% v_max,i / |dq_i|)`` and its peak acceleration is
  ``min_i(accel% a_max,i / |dq_i|)``, so every axis stays at or below speed% of its Table 1
  maximum speed and accel% of its assumed maximum acceleration; the slowest axis sets the time.
* **LIN**: tool position moves on the straight line p0 -> p1 and phi linearly, both with s(t).
* **CIRC**: the circle through start, via and target in the plane of the three points (a
  horizontal circle when their z agree; a tilted plane makes z vary along the circle), start ->
  via -> target; phi linear in s from start to target (the via's phi is not used).
  LIN/CIRC limits: tool speed <= speed% of Table 1's max compound speed, tool acceleration
  (tangential, and centripetal on a CIRC) <= accel% of ``max_cartesian_accel_m_s2``, tool rotation
  rate/acceleration <= speed%/accel% of the W axis maxima. Joints come from closed-form IK
  (Eqs. 2-5) with the elbow of the start configuration; qd, qdd from the Jacobian.
  Every 1.6 ms grid point (which includes the 16 ms setpoint instants) is checked at plan time:
  workspace, joint limits, joint speed (analytic, and finite differences at 1.6 ms and 16 ms)
  <= Table 1 maximum. A violation raises :class:`PlanError` naming the motion.

Motion, dwell and settle durations are rounded up to whole 0.2 ms ticks (a motion by stretching
its profile at the same peak acceleration), so every segment starts on the tick grid.
"""

from __future__ import annotations

import math

import numpy as np
from scara_common.kinematics import REACH_TOL, forward_kinematics
from scara_common.params import RobotParams
from scara_common.timebase import TICK_NS

from scara_main.job import ELBOW_TOL_RAD, MAX_TIME_S, Job, JobError, Motion, Point
from scara_main.profile import ThirdOrderProfile

__all__ = ["PlanError", "Plan", "TICK_S"]

TICK_S = TICK_NS * 1e-9
TWO_PI = 2.0 * math.pi
SPEED_TOL = 1e-9        # relative slack on speed limits (rounding)
LIMIT_TOL = 1e-9        # rad or m slack on joint ranges (as scara_common.kinematics)
END_TOL = 1e-7          # rad or m: LIN/CIRC end joints vs the taught joints
SINGULAR_SIN = 1e-9     # |sin theta2| below this: stretched/folded arm, Jacobian singular
# Joint moves, path lengths (m) and tool rotations (rad) at or below this are not timed (far below
# one encoder count): the profile over a vanishing distance is numerically degenerate.
MIN_MOVE = 1e-9


class PlanError(JobError):
    """A motion cannot be planned; the field names the motion (index, type, points)."""


class _TooLong(ValueError):
    """A motion's profile lasts longer than MAX_TIME_S (raised before it is sampled)."""


def _ticks(seconds: float) -> int:
    """Whole ticks covering ``seconds`` (rounded up, 1e-9 tick slack for rounding)."""
    return max(0, math.ceil(seconds / TICK_S - 1e-9))


def _profile(v_s: float, a_s: float) -> ThirdOrderProfile:
    """Normalised profile over s in [0, 1]; a speed or acceleration that underflows to 0 is _TooLong."""
    if not (v_s > 0.0 and a_s > 0.0):
        raise _TooLong(f"speed {v_s:.3g} /s or acceleration {a_s:.3g} /s^2 of the path parameter vanishes; "
                       "raise speed/accel")
    # the unit path at a peak speed <= v_s takes at least 1 / v_s (inf for a denormal speed)
    if not 1.0 / v_s <= MAX_TIME_S:
        raise _TooLong(f"would take at least {1.0 / v_s:.3g} s, longer than {MAX_TIME_S:g} s; raise speed/accel")
    try:
        return ThirdOrderProfile.from_limits(1.0, v_s, a_s)
    except (ValueError, OverflowError, ZeroDivisionError) as exc:   # an acceleration that overflows the ramp
        raise _TooLong(f"no finite profile ({exc}); raise speed/accel") from None


def _tick_s(tick: int | np.ndarray) -> float | np.ndarray:
    return tick * TICK_NS * 1e-9


# --------------------------------------------------------------------------- segments


class _Segment:
    """One motion from ``start_tick``: ``move_ticks`` of motion, then ``dwell_ticks`` holding q1."""

    kind = "hold"

    def __init__(self, motion: Motion | None, start_tick: int, q0: np.ndarray, payload_kg: float) -> None:
        self.motion = motion
        self.index = motion.index if motion else -1
        self.start_tick = start_tick
        self.start_s = float(_tick_s(start_tick))
        self.q0 = np.array(q0, dtype=float)
        self.q1 = self.q0.copy()
        self.payload_kg = payload_kg
        self.profile = ThirdOrderProfile(0.0, 0.0, 0.0, 0.0)
        self.move_ticks = 0
        self.dwell_ticks = _ticks(motion.dwell_s) if motion else 0

    @property
    def move_s(self) -> float:
        return float(_tick_s(self.move_ticks))

    def _timed(self, profile: ThirdOrderProfile) -> None:
        if not profile.duration_s <= MAX_TIME_S:
            raise _TooLong(f"would take {profile.duration_s:.3g} s, longer than {MAX_TIME_S:g} s; raise speed/accel")
        self.move_ticks = _ticks(profile.duration_s)
        self.profile = profile.stretched(self.move_s) if profile.distance > 0.0 else profile

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd), each (N, 4), at local times ``tau`` (s); holds q0 before, q1 after."""
        n = tau.shape[0]
        q = np.empty((n, 4))
        qd = np.zeros((n, 4))
        qdd = np.zeros((n, 4))
        before = tau <= 0.0
        after = tau >= self.move_s
        inside = ~(before | after)
        q[before] = self.q0
        q[after] = self.q1
        if inside.any():
            q[inside], qd[inside], qdd[inside] = self._move(tau[inside])
        return q, qd, qdd

    def _move(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError


class _PtpSegment(_Segment):
    kind = "ptp"

    def __init__(self, params: RobotParams, motion: Motion, start_tick: int, q0: np.ndarray,
                 target: Point) -> None:
        super().__init__(motion, start_tick, q0, motion.payload_kg)
        self.q1 = np.array(target.q, dtype=float)
        self.dq = self.q1 - self.q0
        vmax = np.array([j.max_speed for j in params.joints]) * motion.speed_pct / 100.0
        amax = np.array([j.max_accel for j in params.joints]) * motion.accel_pct / 100.0
        moving = np.abs(self.dq) > MIN_MOVE
        if moving.any():
            adq = np.abs(self.dq[moving])
            v_s = float(np.min(vmax[moving] / adq))
            a_s = float(np.min(amax[moving] / adq))
            self._timed(_profile(v_s, a_s))

    def _move(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd, _ = self.profile.evaluate(tau)
        return (self.q0 + np.outer(s, self.dq), np.outer(sd, self.dq), np.outer(sdd, self.dq))


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a . b of two 3-vectors in a fixed order (a BLAS dot sums in a CPU-dependent order)."""
    return float(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])


class _Line:
    """p(s) = p0 + s (p1 - p0), s in [0, 1] (m)."""

    def __init__(self, p0: np.ndarray, p1: np.ndarray) -> None:
        self.p0, self.d = p0, p1 - p0
        self.length = math.sqrt(_dot(self.d, self.d))
        self.radius = math.inf

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, dp/ds, d2p/ds2), each (N, 3)."""
        n = s.shape[0]
        return self.p0 + np.outer(s, self.d), np.tile(self.d, (n, 1)), np.zeros((n, 3))


class _Arc:
    """Circle through p0, pv, p1 (in that order): p(s) = c + R (cos(T s) u + sin(T s) w)."""

    def __init__(self, p0: np.ndarray, pv: np.ndarray, p1: np.ndarray) -> None:
        a, b = pv - p0, p1 - p0
        n = np.cross(a, b)
        nn = _dot(n, n)
        aa, bb = _dot(a, a), _dot(b, b)
        scale = max(aa, bb, 1e-30)
        if nn <= (1e-9 * scale) or min(aa, bb, _dot(p1 - pv, p1 - pv)) < 1e-18:
            raise ValueError("start, via and target are (nearly) collinear or coincide: no unique circle")
        self.center = p0 + np.cross(aa * b - bb * a, n) / (2.0 * nn)
        r0 = p0 - self.center
        self.radius = math.sqrt(_dot(r0, r0))
        self.u = r0 / self.radius
        self.w = np.cross(n / math.sqrt(nn), self.u)
        rel = p1 - self.center
        self.angle = math.atan2(_dot(rel, self.w), _dot(rel, self.u)) % TWO_PI
        relv = pv - self.center
        self.via_angle = math.atan2(_dot(relv, self.w), _dot(relv, self.u)) % TWO_PI
        self.length = self.radius * self.angle
        self.p0 = p0

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th = self.angle * s
        c, sn = np.cos(th), np.sin(th)
        r, t = self.radius, self.angle
        p = self.center + r * (np.outer(c, self.u) + np.outer(sn, self.w))
        dp = r * t * (np.outer(-sn, self.u) + np.outer(c, self.w))
        ddp = -r * t * t * (np.outer(c, self.u) + np.outer(sn, self.w))
        return p, dp, ddp


class _PathSegment(_Segment):
    """LIN or CIRC: Cartesian path, closed-form IK with a fixed elbow."""

    def __init__(self, params: RobotParams, job: Job, motion: Motion, start_tick: int, q0: np.ndarray,
                 target: Point, via: Point | None) -> None:
        super().__init__(motion, start_tick, q0, motion.payload_kg)
        self.kind = motion.type
        self.params = params
        self.a1, self.a2, self.d2 = params.a1_m, params.a2_m, params.d2_m
        err = lambda reason: PlanError(job.path, motion.line, motion.label, reason)  # noqa: E731
        x0, y0, z0, phi0 = forward_kinematics(params, self.q0)
        p0 = np.array([x0, y0, z0])
        p1 = np.array(target.pose[:3])
        self.phi0, self.dphi = phi0, target.pose[3] - phi0
        if via is None:
            self.path: _Line | _Arc = _Line(p0, p1)
        else:
            try:
                self.path = _Arc(p0, np.array(via.pose[:3]), p1)
            except ValueError as exc:
                raise err(str(exc)) from None

        # elbow: that of the start configuration (or of the points when the start is stretched)
        t2 = float(self.q0[1])
        elbow = 0 if abs(t2) < ELBOW_TOL_RAD else (1 if t2 > 0 else -1)
        others = [p for p in (target, via) if p is not None and p.elbow != 0]
        if elbow == 0:
            elbow = others[0].elbow if others else 1
        for p in others:
            if p.elbow != elbow:
                side = {1: "right", -1: "left"}
                raise err(
                    f"a {motion.type} keeps the elbow of its start ({side[elbow]}), but point {p.name} is "
                    f"elbow {side[p.elbow]}; change the elbow with a ptp motion first"
                )
        self.elbow = elbow

        # timing: normalised profile over s in [0, 1]
        v_lim, a_lim = [], []
        sp, ac = motion.speed_pct / 100.0, motion.accel_pct / 100.0
        length = self.path.length
        w = params.joints[3]
        if length > MIN_MOVE:
            v_lim.append(sp * params.max_compound_speed_m_s / length)
            a_lim.append(ac * params.max_cartesian_accel_m_s2 / length)
            if math.isfinite(self.path.radius):  # centripetal v^2 / R <= a_max
                v_lim.append(math.sqrt(ac * params.max_cartesian_accel_m_s2 * self.path.radius) / length)
        if abs(self.dphi) > MIN_MOVE:
            v_lim.append(sp * w.max_speed / abs(self.dphi))
            a_lim.append(ac * w.max_accel / abs(self.dphi))
        self._tau_ref = np.array([0.0])
        self._t1_ref = np.array([self.q0[0]])
        if v_lim:
            self._timed(_profile(min(v_lim), min(a_lim)))
        self._check(job, motion, target, err)

    # -------------------------------------------------------------- kinematics along the path

    def _pose(self, tau: np.ndarray):
        s, sd, sdd, _ = self.profile.evaluate(tau)
        p, dp, ddp = self.path.at(s)
        pd = dp * sd[:, None]
        pdd = ddp * (sd * sd)[:, None] + dp * sdd[:, None]
        phi = self.phi0 + self.dphi * s
        return p, pd, pdd, phi, self.dphi * sd, self.dphi * sdd

    def _ik(self, p: np.ndarray, phi: np.ndarray, tau: np.ndarray, t1_ref: np.ndarray | None = None):
        """Joint vectors (N, 4) and b = cos(theta2) before clipping (Eqs. 2-5)."""
        a1, a2 = self.a1, self.a2
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        b_raw = (x * x + y * y - a1 * a1 - a2 * a2) / (2.0 * a1 * a2)
        b = np.clip(b_raw, -1.0, 1.0)
        s2 = self.elbow * np.sqrt(np.maximum(0.0, 1.0 - b * b))
        t2 = np.arctan2(s2, b)
        t1 = np.arctan2(y, x) - np.arctan2(a2 * s2, a1 + a2 * b)
        if t1_ref is None:
            t1_ref = np.interp(tau, self._tau_ref, self._t1_ref)
        t1 = t1 + TWO_PI * np.round((t1_ref - t1) / TWO_PI)  # the 2 pi branch that keeps theta1 continuous
        q = np.stack([t1, t2, -self.d2 - z, phi - t1 - t2], axis=1)
        return q, b_raw

    def _q_only(self, tau: np.ndarray) -> np.ndarray:
        p, _, _, phi, _, _ = self._pose(tau)
        return self._ik(p, phi, tau)[0]

    def _move(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, pd, pdd, phi, phid, phidd = self._pose(tau)
        q, _ = self._ik(p, phi, tau)
        qd, qdd = self._rates(q, pd, pdd, phid, phidd)
        sing = np.abs(np.sin(q[:, 1])) < SINGULAR_SIN
        if sing.any():  # Jacobian singular: differentiate the positions numerically
            h = 1e-5
            ts = tau[sing]
            lo, hi = np.maximum(ts - h, 0.0), np.minimum(ts + h, self.move_s)
            qm, qc, qp = self._q_only(lo), self._q_only(ts), self._q_only(hi)
            d_lo, d_hi = (ts - lo)[:, None], (hi - ts)[:, None]
            qd[sing] = (qp - qm) / (d_lo + d_hi)
            both = (d_lo > 0.0) & (d_hi > 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                second = ((qp - qc) / d_hi - (qc - qm) / d_lo) / (0.5 * (d_lo + d_hi))
            qdd[sing] = np.where(both, second, 0.0)
        return q, qd, qdd

    def _rates(self, q, pd, pdd, phid, phidd):
        """Joint velocity and acceleration from the tool's (inverse Jacobian of Eq. 1)."""
        a1, a2 = self.a1, self.a2
        t1, t2 = q[:, 0], q[:, 1]
        c1, s1 = np.cos(t1), np.sin(t1)
        c12, s12 = np.cos(t1 + t2), np.sin(t1 + t2)
        with np.errstate(divide="ignore", invalid="ignore"):
            det = a1 * a2 * np.sin(t2)
            vx, vy = pd[:, 0], pd[:, 1]
            w1 = a2 * (c12 * vx + s12 * vy) / det
            w2 = -((a1 * c1 + a2 * c12) * vx + (a1 * s1 + a2 * s12) * vy) / det
            w12 = w1 + w2
            rx = pdd[:, 0] + a1 * c1 * w1 * w1 + a2 * c12 * w12 * w12
            ry = pdd[:, 1] + a1 * s1 * w1 * w1 + a2 * s12 * w12 * w12
            e1 = a2 * (c12 * rx + s12 * ry) / det
            e2 = -((a1 * c1 + a2 * c12) * rx + (a1 * s1 + a2 * s12) * ry) / det
        qd = np.stack([w1, w2, -pd[:, 2], phid - w1 - w2], axis=1)
        qdd = np.stack([e1, e2, -pdd[:, 2], phidd - e1 - e2], axis=1)
        return qd, qdd

    # -------------------------------------------------------------- plan-time checks

    def _check(self, job: Job, motion: Motion, target: Point, err) -> None:
        params = self.params
        end = self.start_tick + self.move_ticks
        grid = np.arange(-(-self.start_tick // 8) * 8, end + 1, 8)  # absolute 1.6 ms grid ticks
        ticks = np.unique(np.concatenate([[self.start_tick], grid, [end]]))
        ticks = ticks[(ticks >= self.start_tick) & (ticks <= end)]
        tau = np.asarray(_tick_s(ticks - self.start_tick), dtype=float)
        p, _, _, phi, _, _ = self._pose(tau)
        q_raw, b = self._ik(p, phi, tau, t1_ref=np.zeros_like(tau))
        t1 = np.unwrap(q_raw[:, 0])  # continuous theta1 along the fine grid: the branch reference
        t1 += TWO_PI * round((self.q0[0] - t1[0]) / TWO_PI)
        self._tau_ref, self._t1_ref = tau, t1

        bad = np.abs(b) > 1.0 + REACH_TOL
        if bad.any():
            k = int(np.argmax(bad))
            r = math.hypot(p[k, 0], p[k, 1])
            raise err(
                f"leaves the workspace at t = {tau[k]:.4f} s into the motion: tool radius {r * 1e3:.6g} mm "
                f"is outside [{abs(self.a1 - self.a2) * 1e3:.6g}, {(self.a1 + self.a2) * 1e3:.6g}] mm"
            )
        q, qd, _ = self._move(tau)
        for i, jp in enumerate(params.joints):
            out = (q[:, i] < jp.lower - LIMIT_TOL) | (q[:, i] > jp.upper + LIMIT_TOL)
            if out.any():
                k = int(np.argmax(out))
                raise err(
                    f"{jp.name} = {_disp(jp, q[k, i])} at t = {tau[k]:.4f} s into the motion is outside its "
                    f"limit [{_disp(jp, jp.lower)}, {_disp(jp, jp.upper)}]"
                )
        vmax = np.array([j.max_speed for j in params.joints])
        ratios = [np.abs(qd) / vmax]
        for step in (8, 80):  # finite differences at 1.6 ms and at the 16 ms setpoints
            sel = ticks[ticks % step == 0] if step == 80 else ticks
            if sel.size >= 2:
                qs = q[np.searchsorted(ticks, sel)]
                ratios.append(np.abs(np.diff(qs, axis=0)) / (np.diff(sel)[:, None] * TICK_S) / vmax)
        per_joint = np.max(np.concatenate([r for r in ratios if r.size]), axis=0)
        worst = float(np.max(per_joint))
        if worst > 1.0 + SPEED_TOL:
            jp = params.joints[int(np.argmax(per_joint))]
            hint = "move away from the arm's singular (stretched/folded) configurations"
            if self.path.length > 0.0:  # joint speeds scale with the tool's peak speed
                v_ok = self.profile.v * self.path.length / worst
                hint = f"reduce speed to about {100.0 * v_ok / params.max_compound_speed_m_s:.3g} %, or " + hint
            raise err(
                f"{jp.name} would need {worst:.3g} x its maximum speed {_disp(jp, jp.max_speed)}/s along the path; "
                + hint
            )
        self.q1 = q[-1].copy()
        if np.max(np.abs(self.q1 - np.array(target.q))) > END_TOL:
            raise err(
                f"ends at joints {np.round(self.q1, 9).tolist()} instead of the taught {list(target.q)} of point "
                f"{target.name} (another 2 pi branch of the A axis); use a ptp motion"
            )


def _disp(jp, v: float) -> str:
    return f"{v * 1e3:.6g} mm" if jp.prismatic else f"{math.degrees(v):.6g} deg"


# --------------------------------------------------------------------------- plan


class Plan:
    """Sampled joint trajectory of a job (play back mode).

    =================== ======================================================================
    ``q_start``         start joint vector (4,) (rad, m)
    ``duration_s``      end of the last motion and its dwell (s), a whole number of ticks
    ``duration_ticks``  the same in 0.2 ms ticks
    ``settle_s``        hold after the motions (s), rounded up to ticks (``settle_ticks``)
    ``sample(t)``       (q, qd, qdd) at t (s): (4,) each, or (N, 4) for an array of N times
    ``payload_at(t)``   payload held (kg) at t: that of the motion running (or dwelling)
    ``motion_index_at`` index of the motion running or dwelling at t, -1 before/after
    =================== ======================================================================
    """

    def __init__(self, params: RobotParams, job: Job) -> None:
        if job.params is not params and job.params != params:
            raise ValueError("the job was validated against a different robot; load it with these params")
        self.params = params
        self.job = job
        self.q_start = np.array(job.points[job.start].q, dtype=float)
        self.segments: list[_Segment] = []
        q = self.q_start
        tick = 0
        for m in job.motions:
            target = job.points[m.to]
            try:
                if m.type == "ptp":
                    seg: _Segment = _PtpSegment(params, m, tick, q, target)
                else:
                    via = job.points[m.via] if m.via else None
                    seg = _PathSegment(params, job, m, tick, q, target, via)
            except _TooLong as exc:
                raise PlanError(job.path, m.line, m.label, str(exc)) from None
            self.segments.append(seg)
            tick += seg.move_ticks + seg.dwell_ticks
            q = seg.q1
        self.q_end = np.array(q, dtype=float)
        self.duration_ticks = tick
        self.settle_ticks = _ticks(job.settle_s)
        self._starts = np.array([s.start_s for s in self.segments])

    @property
    def duration_s(self) -> float:
        return float(_tick_s(self.duration_ticks))

    @property
    def settle_s(self) -> float:
        return float(_tick_s(self.settle_ticks))

    def _index(self, t: np.ndarray) -> np.ndarray:
        return np.searchsorted(self._starts, t, side="right") - 1

    def sample(self, t_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time(s) ``t_s`` (s from the start of the job)."""
        t = np.asarray(t_s, dtype=float)
        flat = t.reshape(-1)
        n = flat.shape[0]
        q = np.tile(self.q_start, (n, 1))
        qd = np.zeros((n, 4))
        qdd = np.zeros((n, 4))
        if self.segments:
            idx = self._index(flat)
            for i in np.unique(idx[idx >= 0]):
                sel = idx == i
                seg = self.segments[int(i)]
                q[sel], qd[sel], qdd[sel] = seg.evaluate(flat[sel] - seg.start_s)
        if t.ndim == 0:
            return q[0], qd[0], qdd[0]
        return q.reshape(t.shape + (4,)), qd.reshape(t.shape + (4,)), qdd.reshape(t.shape + (4,))

    def motion_index_at(self, t_s: float) -> int:
        """Index of the motion running or dwelling at ``t_s``; -1 before the start and once all are done."""
        if not self.segments or t_s < 0.0 or t_s >= self.duration_s:
            return -1
        return int(self.segments[int(self._index(np.asarray(t_s)))].index)

    def phase_at(self, t_s: float) -> str:
        """"move", "dwell", "settle" (after the last motion, until ``duration + settle``) or "done"."""
        if t_s >= self.duration_s:
            return "settle" if t_s < self.duration_s + self.settle_s else "done"
        if t_s < 0.0 or not self.segments:
            return "move" if t_s >= 0.0 else "done"
        seg = self.segments[int(self._index(np.asarray(t_s)))]
        return "move" if t_s - seg.start_s < seg.move_s else "dwell"

    def payload_at(self, t_s: float) -> float:
        """Payload (kg) held at ``t_s``: the running/dwelling motion's; the last one's afterwards."""
        if not self.segments:
            return 0.0
        i = int(self._index(np.asarray(t_s)))
        return float(self.segments[max(i, 0)].payload_kg)

    def segment_bounds(self) -> list[tuple[int, int, int]]:
        """(start tick, end of motion tick, end of dwell tick) per motion."""
        return [(s.start_tick, s.start_tick + s.move_ticks, s.start_tick + s.move_ticks + s.dwell_ticks)
                for s in self.segments]
