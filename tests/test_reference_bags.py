"""Recorded data stays byte-identical to the reference set made before the architecture change.

tests/reference/bags.json holds, per case (tests/reference/cases.py: jobs, both PWM modes,
protection trips), the digest of every topic's message stream and the summary.json of a run made
at the commit it names (tests/reference/make_reference.py). Each case runs here through
``scripts/simulate`` with both in-process engines (step by step and compiled); their bags must
hold the same messages, byte for byte, in the same order, as the reference. The short job's
reference bag itself is kept (short_switched.mcap.xz) so a difference can be located.
"""

from __future__ import annotations

import json
import lzma
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "reference"))
from bagdigest import digest, first_difference  # noqa: E402
from cases import CASES, ROOT, WALL_KEYS, robot_file  # noqa: E402

REFERENCE = json.loads((HERE / "reference/bags.json").read_text())["cases"]
#: summary keys whose content follows the contract's topic list (message_counts gained /scara/encoder;
#: compared on the reference's topics)
ADDED_KEYS = {"message_counts"}
ENGINES = {"stepwise": [], "compiled": ["--fast"]}


def _run(name: str, engine: str, tmp: Path) -> Path:
    case = CASES[name]
    out = tmp / f"{name}_{engine}"
    cmd = [str(ROOT / "scripts/simulate"), str(ROOT / case["job"]), "--engine", "inprocess", "--pwm", case["pwm"],
           "--out", str(out), "--no-report", "--no-progress", *ENGINES[engine]]
    if case.get("robot"):
        cmd += ["--robot", str(robot_file(case["robot"], tmp))]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


def test_reference_covers_every_case():
    assert set(REFERENCE) == set(CASES)
    tripped = {n for n, c in REFERENCE.items() if c["summary"]["tripped"]}
    assert tripped and tripped != set(CASES)        # both the normal and the fault paths are pinned
    assert {c["pwm"] for c in CASES.values()} == {"switched", "averaged"}


#: every case with both engines, but fig7 (8.2 s simulated) only compiled: step by step it takes minutes
RUNS = [(n, e) for n in sorted(CASES) for e in sorted(ENGINES) if (n, e) != ("fig7_averaged", "stepwise")]


@pytest.mark.parametrize(("name", "engine"), RUNS)
def test_bag_identical_to_reference(tmp_path, name, engine):
    out = _run(name, engine, tmp_path)
    ref = REFERENCE[name]
    got = digest(out / "bag", set(ref["digest"]["topics"]))   # the topics of the reference (the contract has grown)
    assert got["topics"] == ref["digest"]["topics"], f"{name} ({engine}): per-topic content differs"
    assert got["stream"] == ref["digest"]["stream"], f"{name} ({engine}): publication order differs"
    summary = json.loads((out / "summary.json").read_text())
    assert {k: v for k, v in summary.items() if k not in WALL_KEYS | ADDED_KEYS} == {
        k: v for k, v in ref["summary"].items() if k not in ADDED_KEYS}
    counts = ref["summary"]["message_counts"]
    assert {t: n for t, n in summary["message_counts"].items() if t in counts} == counts


def test_short_bag_equals_the_kept_reference_bag(tmp_path):
    ref_dir = tmp_path / "reference_bag"
    ref_dir.mkdir()
    (ref_dir / "bag.mcap").write_bytes(lzma.decompress((HERE / "reference/short_switched.mcap.xz").read_bytes()))
    (ref_dir / "metadata.yaml").write_text((HERE / "reference/short_switched.metadata.yaml").read_text())
    out = _run("short_switched", "stepwise", tmp_path)
    assert digest(ref_dir) == REFERENCE["short_switched"]["digest"]
    assert first_difference(ref_dir, out / "bag", set(REFERENCE["short_switched"]["digest"]["topics"])) is None
