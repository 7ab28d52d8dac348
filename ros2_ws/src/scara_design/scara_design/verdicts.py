"""Verdicts of a run: does each motor fit, is the TCP within specification, did anything trip.

:func:`verdicts` turns ``summary.json`` (and the robot) into a per-axis table (axes as columns),
one :class:`Row` per check, each cell a :class:`Cell` with the value, its limit, the margin
``(limit - value) / limit`` (%) and a status:

==================== =========================================== ===============================
row                  value (summary.json key)                    limit, status
==================== =========================================== ===============================
peak torque          ``peak_motor_torque_nm``                    peak capacity = current limit x
                                                                 K_t; ``over`` above it
RMS torque           ``rms_motor_torque_nm``                     ``rated_motor_torque_nm``;
                                                                 ``over`` above it
peak motor speed     ``peak_joint_speed`` x gear ratio (rpm)     rated speed; ``warn`` above it,
                                                                 ``over`` above the maximum motor
                                                                 speed (D/A full scale)
following error      ``max_following_error_pulses`` (counts)     ``protection.following_error_
                                                                 limit_counts``; ``over`` above it
final joint error    ``final_joint_error`` (deg; Z mm), shown    0.05 mm for its TCP share: A
                     with its share of the TCP error (mm)        |e| x R (R = distance of the TCP
                                                                 from the A axis), B |e| x a2, Z
                                                                 |e|; W moves no TCP point (-)
faults               entries of ``faults`` with that axis        0
==================== =========================================== ===============================

and, under the table, the final TCP error (``final_tcp_error_mm``) against
:data:`TCP_SPEC_MM` (the paper's 0.05 mm, Fig. 11) and the faults without an axis.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scara_common.params import AXES, RobotParams

__all__ = ["TCP_SPEC_MM", "Cell", "Row", "Verdicts", "verdicts", "verdicts_html", "verdicts_text"]

TCP_SPEC_MM = 0.05        # the paper's end-effector error at the final position (Fig. 11)
RPM = 60.0 / (2.0 * math.pi)
STATUS_ORDER = ("pass", "warn", "over")


@dataclass(frozen=True)
class Cell:
    """One check of one axis. ``margin_pct`` = (limit - value) / limit x 100 (negative when over)."""

    value: float | None
    limit: float | None
    status: str                 # "pass" | "warn" | "over" | "-" (not applicable / no data)
    text: str                   # what the cell shows
    margin_pct: float | None = None


@dataclass(frozen=True)
class Row:
    name: str
    unit: str
    cells: tuple[Cell, ...]     # A, B, Z, W
    note: str = ""


@dataclass
class Verdicts:
    rows: list[Row]
    tcp: Cell
    other_faults: list[dict[str, Any]] = field(default_factory=list)

    @property
    def status(self) -> str:
        """Worst status of every cell: "over" if anything is over, else "warn", else "pass"."""
        seen = [c.status for r in self.rows for c in r.cells] + [self.tcp.status]
        seen += ["over"] if self.other_faults else []
        for s in reversed(STATUS_ORDER):
            if s in seen:
                return s
        return "pass"

    def failures(self) -> list[str]:
        """``"<row> <axis>"`` of every cell that is over (and the TCP, unaxed faults)."""
        out = [f"{r.name} {AXES[i]}" for r in self.rows for i, c in enumerate(r.cells) if c.status == "over"]
        if self.tcp.status == "over":
            out.append("final TCP error")
        if self.other_faults:
            out.append(f"{len(self.other_faults)} fault(s) without an axis")
        return out

    def warnings(self) -> list[str]:
        """``"<row> <axis>"`` of every cell with a warning."""
        return [f"{r.name} {AXES[i]}" for r in self.rows for i, c in enumerate(r.cells) if c.status == "warn"]

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status, "failures": self.failures(), "warnings": self.warnings(),
                "rows": [{"name": r.name, "unit": r.unit, "note": r.note,
                          "axes": {AXES[i]: asdict(c) for i, c in enumerate(r.cells)}} for r in self.rows],
                "final_tcp_error": asdict(self.tcp), "other_faults": self.other_faults}


def _margin(value: float, limit: float) -> float:
    return (limit - value) / limit * 100.0


def _pct(m: float) -> str:
    return f"{m:+.1f} %" if abs(m) >= 1 or m == 0 else f"{m:+.2f} %"


def _limit_cell(value: Any, limit: float, fmt: str, hard_limit: float | None = None) -> Cell:
    """``value`` against ``limit``: pass up to it, else over; with ``hard_limit``: over only above
    ``hard_limit``, ``warn`` above ``limit`` (the margin is always against ``limit``)."""
    if value is None or not math.isfinite(float(value)):
        return Cell(None, limit, "-", "no data")
    v = float(value)
    if hard_limit is None:
        status = "pass" if v <= limit else "over"
    else:
        status = "over" if v > hard_limit else "warn" if v > limit else "pass"
    m = _margin(v, limit)
    return Cell(v, limit, status, f"{v:{fmt}} / {limit:{fmt}} ({_pct(m)})", m)


def _axis_values(summary: dict[str, Any], key: str) -> list[Any]:
    d = summary.get(key)
    return [d.get(a) if isinstance(d, dict) else None for a in AXES]


def verdicts(summary: dict[str, Any], params: RobotParams, q_final: Sequence[float] | None = None) -> Verdicts:
    """The verdict table of a run's ``summary`` for robot ``params``.

    ``q_final`` (rad, m): the last actual joint vector, for the A axis's lever arm R; without
    it R = a1 + a2 (the longest, an upper bound of the A share).
    """
    kt = params.motor_array("kt_Nm_per_A")
    capacity = np.asarray(params.drive.current_limit_A) * kt
    rows: list[Row] = []
    peak = _axis_values(summary, "peak_motor_torque_nm")
    rows.append(Row("peak torque", "N m", tuple(_limit_cell(peak[i], float(capacity[i]), ".3g") for i in range(4)),
                    "value / peak capacity (current limit x K_t)"))
    rms = _axis_values(summary, "rms_motor_torque_nm")
    rated = _axis_values(summary, "rated_motor_torque_nm")
    rows.append(Row("RMS torque", "N m", tuple(
        _limit_cell(rms[i], float(rated[i] if rated[i] is not None else params.motors[i].rated_torque_Nm), ".3g")
        for i in range(4)), "value / rated torque (over the whole run)"))
    speed = _axis_values(summary, "peak_joint_speed")   # deg/s; Z mm/s
    cells = []
    for i, m in enumerate(params.motors):
        v = speed[i]
        if v is not None and math.isfinite(float(v)):
            joint_si = float(v) * (1e-3 if params.joints[i].prismatic else math.pi / 180.0)
            v = joint_si * m.gear_ratio * RPM
        cells.append(_limit_cell(v, m.rated_speed_rad_s * RPM, ".0f", hard_limit=m.max_speed_rad_s * RPM))
    rows.append(Row("peak motor speed", "rpm", tuple(cells),
                    "value / rated speed; warn: above rated; over: above the maximum motor speed (D/A full scale)"))
    fe = _axis_values(summary, "max_following_error_pulses")
    limits = params.protection.following_error_limit_counts if params.protection else (math.inf,) * 4
    rows.append(Row("following error", "counts", tuple(_limit_cell(fe[i], float(limits[i]), ".0f") for i in range(4)),
                    "max |r_k - counts(k)| / protection limit"))
    rows.append(_joint_error_row(summary, params, q_final))
    faults = [f for f in summary.get("faults", []) or [] if isinstance(f, dict)]
    cells = []
    for a in AXES:
        mine = [f for f in faults if f.get("axis") == a]
        kinds = ", ".join(sorted({str(f.get("kind", "?")) for f in mine}))
        cells.append(Cell(float(len(mine)), 0.0, "over" if mine else "pass", f"{len(mine)} ({kinds})" if mine else "0"))
    rows.append(Row("faults", "", tuple(cells), "protection trips of that axis (docs/faults.md)"))
    other = [f for f in faults if f.get("axis") not in AXES]
    tcp = _limit_cell(summary.get("final_tcp_error_mm"), TCP_SPEC_MM, ".4f")
    return Verdicts(rows, tcp, other)


def _joint_error_row(summary: dict[str, Any], params: RobotParams, q_final: Sequence[float] | None) -> Row:
    err = _axis_values(summary, "final_joint_error")   # deg; Z mm
    if q_final is not None:
        t1, t12 = float(q_final[0]), float(q_final[0]) + float(q_final[1])
        reach = math.hypot(params.a1_m * math.cos(t1) + params.a2_m * math.cos(t12),
                           params.a1_m * math.sin(t1) + params.a2_m * math.sin(t12))
    else:
        reach = params.a1_m + params.a2_m
    lever_mm = (reach * 1e3, params.a2_m * 1e3, None, 0.0)    # mm per rad (Z: mm per mm)
    cells = []
    for i, e in enumerate(err):
        unit = "mm" if params.joints[i].prismatic else "deg"
        if e is None or not math.isfinite(float(e)):
            cells.append(Cell(None, TCP_SPEC_MM, "-", "no data"))
            continue
        e = float(e)
        if i == 3:
            cells.append(Cell(0.0, TCP_SPEC_MM, "-", f"{e:+.4f} {unit} (tool yaw only)"))
            continue
        share = abs(e) if lever_mm[i] is None else abs(math.radians(e)) * lever_mm[i]
        c = _limit_cell(share, TCP_SPEC_MM, ".4f")
        cells.append(Cell(share, TCP_SPEC_MM, c.status, f"{e:+.4f} {unit} -> {share:.4f} mm ({_pct(c.margin_pct)})",
                          c.margin_pct))
    return Row("final joint error", "TCP mm", tuple(cells),
               f"target - final; its TCP share against {TCP_SPEC_MM} mm (A at the final reach, B x a2, Z direct)")


# --------------------------------------------------------------------------- rendering

_STATUS_WORD = {"pass": "pass", "warn": "warn", "over": "OVER", "-": ""}
_STATUS_STYLE = {"pass": "background:#e3f4e3", "warn": "background:#fff1cc", "over": "background:#f9d6d5;"
                 "font-weight:bold", "-": "color:#777"}
_HEADLINE = {"pass": ("#1a7f37", "PASS: every check within its limit"),
             "warn": ("#9a6700", "PASS with warnings"),
             "over": ("#cf222e", "FAIL")}


def verdicts_html(v: Verdicts) -> str:
    """The verdict table as an HTML fragment (headline, table, TCP line, faults without an axis)."""
    esc = html.escape
    colour, word = _HEADLINE[v.status]
    fails = v.failures() or v.warnings()
    parts = [f"<p class='verdict' data-status='{v.status}' style='font-size:1.3em;color:{colour}'>"
             f"<b>{esc(word)}</b>{': ' + esc(', '.join(fails)) if fails else ''}</p>",
             "<table class='verdicts'><tr><th>check</th>" + "".join(f"<th>{a}</th>" for a in AXES)
             + "<th>limit</th></tr>"]
    for r in v.rows:
        cells = "".join(f"<td style='{_STATUS_STYLE[c.status]}' data-status='{c.status}'>"
                        f"{esc(_STATUS_WORD[c.status])} {esc(c.text)}</td>" for c in r.cells)
        parts.append(f"<tr><th>{esc(r.name)} ({esc(r.unit)})</th>{cells}<td>{esc(r.note)}</td></tr>" if r.unit else
                     f"<tr><th>{esc(r.name)}</th>{cells}<td>{esc(r.note)}</td></tr>")
    t = v.tcp
    parts.append(f"<tr><th>final TCP error (mm)</th><td colspan='4' style='{_STATUS_STYLE[t.status]}' "
                 f"data-status='{t.status}'>{esc(_STATUS_WORD[t.status])} {esc(t.text)}</td>"
                 f"<td>|P(q_final) - P(q_target)| (x, y, z) / {TCP_SPEC_MM} mm (paper, Fig. 11)</td></tr></table>")
    if v.other_faults:
        parts.append("<p style='color:#cf222e'><b>faults without an axis:</b> " + esc("; ".join(
            f"{f.get('kind', '?')} ({f.get('unit', '?')}) at {f.get('time_s', '?')} s" for f in v.other_faults))
            + "</p>")
    return "\n".join(parts)


def verdicts_text(v: Verdicts) -> str:
    """Plain-text table (for the terminal)."""
    w = 30
    listed = v.failures() or v.warnings()
    lines = [f"verdict: {_HEADLINE[v.status][1]}" + (f": {', '.join(listed)}" if listed else "")]
    lines.append(f"{'check':22s}" + "".join(f"{a:>{w}s}" for a in AXES))
    for r in v.rows:
        name = f"{r.name} ({r.unit})" if r.unit else r.name
        lines.append(f"{name:22s}" + "".join(f"{(_STATUS_WORD[c.status] + ' ' + c.text).strip():>{w}s}"
                                              for c in r.cells))
    lines.append(f"{'final TCP error (mm)':22s}  {_STATUS_WORD[v.tcp.status]} {v.tcp.text}")
    return "\n".join(lines)
