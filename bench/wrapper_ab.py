"""The wrapper's per-step cost of one checkout of metricwrap, for before/after comparisons.

    git worktree add /tmp/before <commit>
    .venv/bin/python bench/wrapper_ab.py /tmp/before   # the code at <commit>
    .venv/bin/python bench/wrapper_ab.py .             # this checkout

Imports metricwrap from the given checkout, then times the same random actions on the raw env
and on the wrapped env (refits off), interleaved, 5 rounds; prints the medians of µs per step,
of the overhead and of the paired ratio wrapped / raw. Run the two checkouts one after the
other on a quiet machine and compare the ratios (the results:
``bench/results/wrapper_overhead_step.md``).
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if len(sys.argv) != 2 or not (Path(sys.argv[1]) / "metricwrap").is_dir():
    sys.exit(
        "usage: bench/wrapper_ab.py CHECKOUT (a folder holding metricwrap/, e.g. . or a worktree)"
    )
sys.path.insert(0, str(Path(sys.argv[1]).resolve()))  # metricwrap from the checkout measured
sys.path.append(str(ROOT))  # bench.timing from this one

import gymnasium as gym  # noqa: E402 (after the sys.path insert)
import numpy as np  # noqa: E402
import torch  # noqa: E402

import metricwrap  # noqa: E402
from bench.timing import time_steps  # noqa: E402
from metricwrap.loader import load_spec_text  # noqa: E402

SPEC = """env: {id: %s}
metric: {components: {ret: "discounted_sum(reward, 0.99)"}, aggregator: ret}
reward: {decompose: learned}  # r_ψ learns the return: the learned path is what is timed
"""
ENVS = [("MountainCarContinuous-v0", 20_000), ("Reacher-v5", 5_000), ("Hopper-v5", 5_000)]


def main() -> None:
    torch.set_num_threads(1)
    med = statistics.median
    for env_id, n in ENVS:
        raw = gym.make(env_id)
        wrapped = metricwrap.wrap(
            gym.make(env_id), load_spec_text(SPEC % env_id), refit_every=10**9
        )
        space = raw.action_space
        rng = np.random.default_rng(0)
        actions = rng.uniform(space.low, space.high, (n, *space.shape)).astype(np.float32)
        time_steps(raw, actions[:500]), time_steps(wrapped, actions[:500])  # warm up
        r, w = [], []
        for _ in range(5):
            r.append(time_steps(raw, actions) / n * 1e6)
            w.append(time_steps(wrapped, actions) / n * 1e6)
        print(
            f"{sys.argv[1]} {env_id}: raw {med(r):.1f} µs, wrapped {med(w):.1f} µs, "
            f"overhead {med(b - a for a, b in zip(r, w)):.1f} µs, "
            f"wrapped / raw {med(b / a for a, b in zip(r, w)):.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
