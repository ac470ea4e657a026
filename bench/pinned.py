"""The short runs a refactor must leave bit for bit: eight trainings (every method, the rsl-rl
backend, Iroko's shared actor and schedules, Reacher's LR4GPM), and a comparison of their
metrics.csv, column by column, wall-clock columns aside.

    .venv/bin/python -m bench.pinned run bench/runs/pinned/before     # at the old commit
    .venv/bin/python -m bench.pinned run bench/runs/pinned/after      # at the new one
    .venv/bin/python -m bench.pinned compare bench/runs/pinned/before bench/runs/pinned/after

Floating-point results repeat on one CPU model and library build: compare runs made on the
same machine. The runs go two at a time (two cores).
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from bench.provenance import ROOT

RUNS = {
    "tiny_ppo": ["specs/tiny.yaml", "--steps", "2048"],
    "tiny_reinforce": ["specs/tiny.yaml", "--steps", "2048", "--set", "train.method=reinforce"],
    "tiny_single": ["specs/tiny.yaml", "--steps", "4096", "--set", "train.method=single_reward"],
    "tiny_lr4gpm": ["specs/tiny.yaml", "--steps", "4096", "--set", "train.method=lr4gpm"],
    "tiny_engineered": ["specs/tiny.yaml", "--steps", "2048", "--set",
                        "train.engineered_reward=obs[0] - 0.1 * abs(action[0])"],
    "hopper_rsl_rl": ["specs/hopper_rsl_rl.yaml", "--steps", "6000"],
    "iroko": ["specs/iroko.yaml", "--steps", "3000", "--set", "train.eval_every=1500"],
    "reacher": ["specs/reacher.yaml", "--steps", "20000"],
}  # fmt: skip
WALL = ("wall", "fps", "time")  # columns that measure the machine, not the method


def run(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}

    def one(name: str) -> str:
        command = [sys.executable, "-m", "metricwrap.cli", "train", *RUNS[name], "--seed", "0",
                   "--out", str(out / name), "--no-progress"]  # fmt: skip
        proc = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
        return f"{name}: exit {proc.returncode}"

    with ThreadPoolExecutor(2) as pool:
        for line in pool.map(one, RUNS):
            print(line)


def compare(a: Path, b: Path) -> int:
    """Print each run's verdict; the number of runs that differ."""
    bad = 0
    for name in RUNS:
        rows = [list(csv.DictReader(open(d / name / "metrics.csv"))) for d in (a, b)]
        keep = [k for k in rows[0][0] if not any(w in k for w in WALL)]
        added = sorted(set(rows[0][0]) ^ set(rows[1][0]))
        diff = [
            (i, k, x.get(k), y.get(k))
            for i, (x, y) in enumerate(zip(*rows))
            for k in keep
            if x.get(k) != y.get(k)
        ]
        same = not diff and len(rows[0]) == len(rows[1])
        bad += not same
        extra = f"; columns only in one: {added}" if added else ""
        print(f"{name}: {'same' if same else 'DIFFERENT ' + str(diff[:3])}{extra}")
    return bad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("run").add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.command == "run":
        run(args.out)
    else:
        sys.exit(1 if compare(args.a, args.b) else 0)


if __name__ == "__main__":
    main()
