"""Steps per second of highway-env's racetrack-v0 against DrivingLoopEnv, in one run.

Both envs in their default configuration, unwrapped, random actions from a seeded action
space, the same number of steps, resetting when an episode ends (reset time counts). Each is
timed ``--repeats`` times and the median is reported; then DrivingLoopEnv's step is profiled
with cProfile and its time split into parts. Writes ``bench/results/driving_speed.md``.

Usage:
    PYTHONPATH=. .venv/bin/python bench/driving_speed.py [--steps 1000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import cProfile
import datetime
import os
import platform
import pstats
import statistics
import sys
import time
import warnings
from importlib.metadata import version
from pathlib import Path

import gymnasium as gym
import highway_env  # noqa: F401  (registers racetrack-v0)

from bench.provenance import cpu_model, git_commit
from metricwrap.envs.driving import DrivingLoopEnv

TARGET = 400.0  # steps/s, single process, default configuration
RESULTS = Path(__file__).parent / "results" / "driving_speed.md"
NOTE = (
    "The rest is action sampling, the env's own bookkeeping and the info dict. Random actions "
    "end episodes after about 11 steps, so resets weigh more here than in training. "
    "highway-env's occupancy grid (most of a racetrack-v0 step) is not computed; its "
    "closest-lane lookup, which evaluates all 18 lanes for every vehicle at every simulation "
    "step, is replaced by an exact bounded search (`metricwrap/envs/driving/lane_index.py`, "
    "tested equal to highway-env's). racetrack-v0's default scene has 1 other vehicle, "
    "DrivingLoopEnv's 3; both simulate at 15 Hz with 5 Hz decisions."
)

# Profile parts: (label, file fragment, function name), cumulative time of each; nested parts
# are indented under their parent in the table.
PARTS = [
    ("vehicle simulation (highway-env `_simulate`)", "abstract.py", "_simulate"),
    ("  IDM traffic decisions (`road.act`)", "road.py", "act"),
    ("  dynamics + collisions (`road.step`)", "road.py", "step"),
    ("    closest-lane lookups (ours, exact)", "lane_index.py", "__call__"),
    ("highway-env reward (`_reward`)", "racetrack_env.py", "_reward"),
    ("our observation (`Observer.observe`)", "observation.py", "observe"),
    ("progress tracking", "route.py", "update"),
    ("resets (highway-env scene + ours)", "env.py", "reset"),
]


def measure(env: gym.Env, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def profile_parts(steps: int, seed: int) -> tuple[float, list[tuple[str, float]]]:
    env = DrivingLoopEnv()
    profiler = cProfile.Profile()
    profiler.enable()
    measure(env, steps, seed)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    total = next(ct for (f, _, n), (_, _, _, ct, _) in stats.items() if n == "measure")
    parts = []
    for label, fragment, name in PARTS:
        cum = sum(
            ct for (f, _, n), (_, _, _, ct, _) in stats.items() if n == name and fragment in f
        )
        parts.append((label, cum / total))
    return total, parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    warnings.filterwarnings("ignore", message=".*out of date.*")
    envs = {
        "highway-env `racetrack-v0` (default config)": gym.make("racetrack-v0").unwrapped,
        "metricwrap `DrivingLoopEnv()` (default config)": DrivingLoopEnv(),
    }
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(args.repeats):  # interleaved, so drifting machine load hits both
        for name, env in envs.items():
            rates[name].append(measure(env, args.steps, args.seed))
    medians = {name: statistics.median(r) for name, r in rates.items()}
    theirs, ours = medians.values()
    total, parts = profile_parts(args.steps, args.seed)

    command = "PYTHONPATH=. .venv/bin/python bench/driving_speed.py " + " ".join(sys.argv[1:])
    machine = (
        f"`nproc` {len(os.sched_getaffinity(0))} ({os.cpu_count()} CPUs), {cpu_model()}; "
        f"Python {platform.python_version()}, highway-env {version('highway-env')}, "
        f"gymnasium {gym.__version__}"
    )
    method = (
        f"{args.steps} steps of random actions per env and repeat, resets included, "
        f"{args.repeats} repeats interleaved, median; single process, unwrapped envs."
    )
    lines = [
        "# Driving loop speed",
        "",
        f"- Command: `{command.strip()}` (from the repository root)",
        f"- Commit: {git_commit('metricwrap/envs/driving', 'bench/driving_speed.py')}",
        f"- Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
        f"- Machine: {machine}",
        f"- Method: {method}",
        "",
        "| env | steps/s (median) | all repeats |",
        "|---|---:|---|",
    ]
    for name in envs:
        runs = ", ".join(f"{r:.0f}" for r in rates[name])
        lines.append(f"| {name} | {medians[name]:.0f} | {runs} |")
    verdict = "meets" if ours >= TARGET else "MISSES"
    ratio = f"Ratio: **{ours / theirs:.1f}x** racetrack-v0. Target >= {TARGET:.0f} steps/s: "
    heading = (
        f"## Where a DrivingLoopEnv step goes (cProfile, {args.steps} steps, "
        f"{1e3 * total / args.steps:.2f} ms/step under the profiler)"
    )
    lines += ["", ratio + f"{verdict} it ({ours:.0f}).", "", heading, ""]
    lines += ["| part (nested parts are included in their parent) | share of time |", "|---|---:|"]
    for label, share in parts:
        indent = len(label) - len(label.lstrip())
        lines.append(f"| {'&nbsp;' * indent}{label.strip()} | {100 * share:.0f} % |")
    lines += ["", NOTE, ""]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
