"""The machine's real-time floor (scara_design.machine_floor): the bare 0.2 ms loop and the steal share."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from scara_design import machine_floor
from scara_design.machine_floor import Steal, measure


def test_the_bare_loop_counts_each_period_and_a_wake_after_the_slack_as_late() -> None:
    m = measure(0.2)
    assert m["periods"] == 1000 and m["period_us"] == pytest.approx(200.0)
    assert 0.0 <= m["late_ratio"] <= 1.0
    assert 0.0 <= m["late_p50_us"] <= m["late_p99_us"] <= m["late_p999_us"] <= m["worst_late_ms"] * 1e3
    # every wake-up comes after its due time: with no slack every period is late, with 10 s none is
    assert measure(0.02, slack_s=0.0)["late_ratio"] == 1.0
    assert measure(0.02, slack_s=10.0)["late_ratio"] == 0.0


def test_refused_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="seconds"):
        measure(0.0)


def test_steal_is_a_share_of_the_cpu_time_since_start(monkeypatch: pytest.MonkeyPatch) -> None:
    samples = iter([(100, 1000), (130, 1300)])
    monkeypatch.setattr(machine_floor, "_cpu_jiffies", lambda: next(samples))
    assert Steal().start().ratio() == pytest.approx(0.1)
    monkeypatch.undo()
    r = Steal().start()
    measure(0.05)
    ratio = r.ratio()
    assert ratio is None or 0.0 <= ratio <= 1.0


def test_the_command_prints_the_figures_as_json() -> None:
    out = subprocess.run([sys.executable, "-m", "scara_design.machine_floor", "--seconds", "0.05", "--slack-ms", "0"],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    m = json.loads(out)
    assert m["periods"] == 250 and m["late_ratio"] == 1.0 and m["scheduler"] == "normal"
