"""Per-agent credit on `make run`: specs/iroko_per_host.yaml (``agent.params.per_agent``) against
specs/iroko.yaml (one scalar advantage per step), seed by seed, one training process at a time.

Each arm is a ``metricwrap sweep`` (resumable: a finished trial is kept, an interrupted one
resumes from its checkpoint). The arms take turns: round k runs each arm until k + 1 of its
seeds are done (the sweep is stopped with SIGINT once it starts the next seed), so that both
arms have as many seeds as the time allowed. ``--report`` prints each arm's final metrics and
their mean ± s.e. from the trials' ``outcome.json``.

    nohup .venv/bin/python bench/iroko_per_host.py --seeds 3 > bench/runs/iroko_per_host.log &
    .venv/bin/python bench/iroko_per_host.py --report
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "runs" / "iroko_per_host"
ARMS = {"on": "specs/iroko_per_host.yaml", "off": "specs/iroko.yaml"}


def outcomes(arm: str) -> dict[int, dict]:
    """The finished trials of one arm: seed → its outcome.json."""
    import json

    done = {}
    for path in sorted((OUT / arm / "base").glob("seed*/outcome.json")):
        outcome = json.loads(path.read_text())
        if outcome["status"] == "done":
            done[int(outcome["seed"])] = outcome
    return done


def run_until(arm: str, seeds: int, target: int) -> None:
    """Run `arm`'s sweep of `seeds` seeds until `target` of them are done (then SIGINT)."""
    if len(outcomes(arm)) >= target:
        return
    out = OUT / arm
    started = (out / "base").exists()
    cmd = [str(ROOT / ".venv/bin/metricwrap"), "sweep", ARMS[arm], "--seeds", str(seeds),
           "--max-concurrent", "1", "--num-cpus", "1", "--out", str(out)]  # fmt: skip
    if started:
        cmd.append("--resume")
    print(time.strftime("%H:%M:%S"), " ".join(cmd), flush=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(OUT / f"{arm}.log", "a") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
        while proc.poll() is None:
            time.sleep(15)
            if len(outcomes(arm)) >= target and target < seeds:
                proc.send_signal(signal.SIGINT)  # the next seed stops at its first checkpoint
                try:
                    proc.wait(timeout=300)
                except subprocess.TimeoutExpired:
                    proc.terminate()
                    proc.wait()
    print(time.strftime("%H:%M:%S"), arm, "done:", sorted(outcomes(arm)), flush=True)


def report() -> None:
    for arm, spec in ARMS.items():
        done = outcomes(arm)
        finals = [done[s]["final"] for s in sorted(done)]
        n = len(finals)
        mean = sum(finals) / n if n else float("nan")
        se = (
            math.sqrt(sum((f - mean) ** 2 for f in finals) / (n - 1) / n) if n > 1 else float("nan")
        )
        shown = ", ".join(f"seed {s}: {done[s]['final']:.4f}" for s in sorted(done))
        print(f"{arm} ({spec}): n = {n}, mean {mean:.4f} ± {se:.4f} s.e.  [{shown}]")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--arms", default="on,off", help="the order within a round")
    parser.add_argument("--report", action="store_true")
    args = parser.parse_args()
    if args.report:
        report()
        return
    OUT.mkdir(parents=True, exist_ok=True)
    for k in range(args.seeds):
        for arm in args.arms.split(","):
            run_until(arm, args.seeds, k + 1)
    report()


if __name__ == "__main__":
    sys.exit(main())
