"""Collect a tuning sweep: results.csv plus each run's peak joint speed against Table 1 (docs/gains.md).

``.venv/bin/python sweeps/tuning_collect.py OUT_DIR [--plot PNG --x KEY --series KEY --facet KEY]``
prints one markdown row per run: the swept values, final TCP error (mm), max following error
(counts), settling to 0.05 mm (ms), overshoot (%), peak / RMS torque over rated, peak joint speed of
every axis as % of Table 1's maximum (summary.json ``peak_joint_speed``), faults.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from scara_common.params import load_robot
from scara_design.sweep import read_rows

AX = ("A", "B", "Z", "W")


def table1_speeds() -> list[float]:
    """Table 1 maximum joint speeds in summary.json display units (deg/s; Z mm/s)."""
    p = load_robot()
    return [j.max_speed * (1e3 if j.prismatic else 180.0 / math.pi) for j in p.joints]


def collect(out: str | Path) -> tuple[list[str], list[dict[str, float | str]]]:
    """(swept keys, rows): each row the CSV row plus ``speed_pct_<axis>`` (peak joint speed, % of Table 1)."""
    out = Path(out)
    rows = read_rows(out / "results.csv")
    first = list(rows[0])
    keys = first[1:first.index("final_tcp_error_mm")]
    vmax = table1_speeds()
    res: list[dict[str, float | str]] = []
    for r in rows:
        s = out / "runs" / r["run_id"] / "summary.json"
        row: dict[str, float | str] = dict(r)
        if r["status"] == "ok" and s.is_file():
            pk = json.loads(s.read_text())["peak_joint_speed"]
            for i, a in enumerate(AX):
                row[f"speed_pct_{a}"] = 100.0 * float(pk[a]) / vmax[i]
        res.append(row)
    return keys, res


def markdown(keys: Sequence[str], rows: Sequence[dict[str, float | str]], axes: str = "AB") -> str:
    short = [k.replace("gains_si.", "").replace("_A_s_per_rad", "").replace("_A_per_rad", "")
             .replace("_per_s", "") for k in keys]
    head = [*short, "tcp err mm", "max f.e. counts", "settle ms", "overshoot %", "peak/rated",
            "rms/rated", *[f"peak {a} speed % T1" for a in axes], "faults"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    def f(v: float | str, fmt: str) -> str:
        x = _num(v)
        if x is None:
            return str(v)
        return "NaN" if math.isnan(x) else format(x, fmt)
    for r in rows:
        cells = [str(r[k]) for k in keys]
        cells += [f(r["final_tcp_error_mm"], ".4f"), f(r["max_following_error_pulses"], ".0f"),
                  f(float(r["settling_time_s"]) * 1e3, ".1f"), f(r["overshoot_pct"], ".3f"),
                  f(r["peak_torque_ratio"], ".2f"), f(r["rms_torque_ratio"], ".2f")]
        cells += [f(r.get(f"speed_pct_{a}", math.nan), ".2f") for a in axes]
        cells.append(f(r["faults"], ".0f"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--axes", default="AB")
    ap.add_argument("--sort", default=None, help="swept keys to sort by, comma separated")
    a = ap.parse_args(argv)
    keys, rows = collect(a.out)
    if a.sort:
        sk = a.sort.split(",")
        rows = sorted(rows, key=lambda r: tuple(float(r[k]) if _isnum(r[k]) else str(r[k]) for k in sk))
    print(markdown(keys, rows, a.axes))
    return 0


def _num(v: object) -> float | None:
    """float of a CSV cell; also reads ``np.float64(x)`` (numpy 2 repr written by sweep._cell)."""
    if isinstance(v, str) and v.startswith("np.float64("):
        v = v[len("np.float64("):-1]
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def _isnum(v: object) -> bool:
    try:
        float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return True


if __name__ == "__main__":
    sys.exit(main())
