#!/usr/bin/env python3
"""The compiled engine now against the one that made the reference bags, measured interleaved.

    tools/compare_old_engine.py [--rounds 9] [--old /work/wt/old42] [--base DIR] [--clock wall|cpu]
                                [--job fig8] [--modes switched averaged]

Run it with this worktree's venv (``.venv/bin/python tools/compare_old_engine.py``). The old tree
needs no setup of its own (its numba cache goes to its ``.cache/numba``).

Two worker processes stay up for the whole measurement, each warm: the new engine
(``scara_engine.compiled.run_compiled`` of this worktree) and the old one
(``scara_sim.fast_engine.run_fast`` of a worktree at commit 42262eb, ``git worktree add
/work/wt/old42 42262eb``; its packages are put first on PYTHONPATH, this venv's python).
Each round asks old then new (order reversed every other round) for one run of the job per mode
(``--base DIR``: also a worktree of the new architecture at another commit, to A/B a change);
a result is ``wall_time_s`` of the engine call (no report, no summary), RTF = simulated time
over it. ``--clock cpu``: the engines' timings read the thread's CPU time instead of the wall
clock. Printed: per mode the medians and best of each, the median of the per-round ratios
new/old (the machine is shared: the ratio of neighbouring runs is what holds) and each engine's
own timings (median/min ms).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def _worker(kind: str, job: str, clock: str) -> None:
    """Read a mode per line, run the engine once, answer one JSON line."""
    # clock "cpu": the engines' own timings (time.perf_counter) read this thread's CPU time instead,
    # which a shared machine's time slicing does not inflate
    fake = types.SimpleNamespace(perf_counter=time.thread_time, time=time.time, sleep=time.sleep)
    if kind == "old":
        from scara_sim import fast_engine
        from scara_sim.fast_engine import run_fast as run_old

        if clock == "cpu":
            fast_engine.time = fake

        def run(mode: str, out: str):
            return run_old(job, out_dir=out, mode=mode, progress=False, report_summary=False)
    else:
        from scara_engine import compiled

        spent = {}
        if hasattr(compiled, "splice"):   # the engine before the records were written without a copy
            splice = compiled.splice

            def timed_splice(*a):   # how long the diagnostics splice takes (part of "write")
                t = compiled.time.perf_counter()
                try:
                    return splice(*a)
                finally:
                    spent["splice"] += compiled.time.perf_counter() - t
            compiled.splice = timed_splice
            spent["splice"] = 0.0
        if clock == "cpu":
            compiled.time = fake

        def run(mode: str, out: str):
            spent.update(dict.fromkeys(spent, 0.0))
            r = compiled.run_compiled(job, out_dir=out, mode=mode, progress=False)
            r.timings.update(spent)
            return r
    for line in sys.stdin:
        mode = line.strip()
        if not mode:
            break
        tmp = tempfile.mkdtemp(prefix=f"cmp_{kind}_")
        try:
            r = run(mode, tmp)
            sim = r.last_tick * 2e-4
            print(json.dumps({"wall": r.wall_time_s, "sim": sim, "timings": dict(getattr(r, "timings", {}))}),
                  flush=True)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _spawn(kind: str, tree: Path | None, job: str, clock: str) -> subprocess.Popen:
    """A worker of engine ``kind`` ("old": scara_sim, else scara_engine) from worktree ``tree``
    (its packages first on PYTHONPATH, its own numba cache; None: this worktree)."""
    env = dict(os.environ)
    env["NPY_DISABLE_CPU_FEATURES"] = env.get("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join(str(p) for p in sorted((tree / "ros2_ws" / "src").iterdir()) if p.is_dir())
        env["NUMBA_CACHE_DIR"] = str(tree / ".cache" / "numba")
    else:
        env.pop("PYTHONPATH", None)
        env["NUMBA_CACHE_DIR"] = str(HERE / ".cache" / "numba")
    return subprocess.Popen([sys.executable, __file__, "--worker", "old" if kind == "old" else "new", "--job", job,
                             "--clock", clock],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env,
                            cwd=tempfile.gettempdir())


def _ask(p: subprocess.Popen, mode: str) -> dict:
    p.stdin.write(mode + "\n")
    p.stdin.flush()
    line = p.stdout.readline()
    if not line:
        raise RuntimeError(f"worker {p.args} died (rc {p.wait()})")
    return json.loads(line)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--warm", type=int, default=2, help="runs per worker and mode discarded first")
    ap.add_argument("--old", type=Path, default=Path("/work/wt/old42"))
    ap.add_argument("--base", type=Path, help="also a worktree of this architecture at another commit (A/B)")
    ap.add_argument("--job", default="fig8")
    ap.add_argument("--modes", nargs="+", default=["switched", "averaged"])
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="cpu: the engines' timings on this thread's CPU time (less noise from other load)")
    ap.add_argument("--worker", choices=("old", "new"))
    a = ap.parse_args()
    job = a.job if a.job.endswith(".yaml") else str(HERE / "ros2_ws/src/scara_main/scara_main/jobs" / f"{a.job}.yaml")
    if a.worker:
        _worker(a.worker, job, a.clock)
        return 0
    trees = {"old": a.old, "new": None} | ({"base": a.base} if a.base else {})
    procs = {k: _spawn(k, t, job, a.clock) for k, t in trees.items()}
    try:
        for mode in a.modes:
            for _ in range(a.warm):
                for k in procs:
                    _ask(procs[k], mode)
        res = {m: {k: [] for k in procs} for m in a.modes}
        t0 = time.time()
        for r in range(a.rounds):
            order = list(procs) if r % 2 == 0 else list(procs)[::-1]
            for mode in a.modes:
                for k in order:
                    res[mode][k].append(_ask(procs[k], mode))
        for mode in a.modes:
            rtf = {k: [x["sim"] / x["wall"] for x in v] for k, v in res[mode].items()}
            line = " | ".join(f"{k} median {statistics.median(v):6.1f} best {max(v):6.1f}" for k, v in rtf.items())
            print(f"{mode:9s} RTF {line}")
            for k in procs:
                if k == "old":
                    continue
                ratio = [b / a for a, b in zip(rtf["old"], rtf[k], strict=True)]
                print(f"          {k}/old per round: median {statistics.median(ratio):.3f} "
                      f"(range {min(ratio):.3f}-{max(ratio):.3f}), of the bests {max(rtf[k]) / max(rtf['old']):.3f}")
            if "base" in procs:
                ratio = [b / a for a, b in zip(rtf["base"], rtf["new"], strict=True)]
                best = max(rtf["new"]) / max(rtf["base"])
                print(f"          new/base per round: median {statistics.median(ratio):.3f} "
                      f"(range {min(ratio):.3f}-{max(ratio):.3f}), of the bests {best:.3f}")
            for k, xs in res[mode].items():
                keys = sorted(set().union(*(x["timings"] for x in xs)) - {"setup"})
                parts = " ".join(f"{q} {statistics.median(x['timings'].get(q, 0) for x in xs) * 1e3:.1f}"
                                 f"/{min(x['timings'].get(q, 0) for x in xs) * 1e3:.1f}" for q in keys)
                print(f"          {k:4s} ms (median/min): wall {statistics.median(x['wall'] for x in xs) * 1e3:.1f}"
                      f"/{min(x['wall'] for x in xs) * 1e3:.1f} ({parts})")
        print(f"clock {a.clock}, {a.rounds} rounds in {time.time() - t0:.0f} s, load {os.getloadavg()[0]:.1f}")
    finally:
        for p in procs.values():
            try:
                p.stdin.write("\n")
                p.stdin.flush()
                p.wait(timeout=30)
            except Exception:  # noqa: BLE001
                p.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
