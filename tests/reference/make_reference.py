"""Record the reference bag digests (tests/reference/bags.json) with the code of the checkout.

Run once, before a change that must not alter any recorded data:

    .venv/bin/python tests/reference/make_reference.py

Each case runs ``scripts/simulate`` (the user's command) and stores the digest of its bag
(tests/reference/bagdigest.py) and its summary.json without the wall-clock keys. The reference
set was made before the architecture change of issue 10 (commit 8e1cb68 plus the determinism fix
that took the BLAS matrix-vector products out of the recorded path: tau_link, the planner's
circle geometry); test_reference_bags.py checks that today's code records the same bytes.
Run it through scripts/env.sh's environment (numpy's AVX2 code paths on every machine).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
from bagdigest import digest  # noqa: E402
from cases import CASES, WALL_KEYS, robot_file  # noqa: E402


def main() -> int:
    import numpy as np

    out = {}
    platform = {"numpy": np.__version__, "NPY_DISABLE_CPU_FEATURES": os.environ.get("NPY_DISABLE_CPU_FEATURES")}
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="scara_ref_") as tmp:
        for name, case in CASES.items():
            run = Path(tmp) / name
            cmd = [str(ROOT / "scripts/simulate"), str(ROOT / case["job"]), "--engine", "inprocess",
                   "--pwm", case["pwm"], "--out", str(run)]
            if case.get("fast", True):
                cmd.append("--fast")
            if case.get("robot"):
                cmd += ["--robot", str(robot_file(case["robot"], Path(tmp)))]
            print(" ".join(cmd), flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            summary = json.loads((run / "summary.json").read_text())
            out[name] = {"digest": digest(run / "bag"),
                         "summary": {k: v for k, v in summary.items() if k not in WALL_KEYS}}
    doc = {"commit": commit, "platform": platform, "cases": out}
    (HERE / "bags.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
