"""Steps per second of SmartsLoopEnv (SMARTS + SUMO) beside DrivingLoopEnv (highway-env), one run.

Both in their default configuration (3 traffic vehicles, 1 lap), unwrapped, timed the same way:

- ``driver``: a scripted lane-keeping driver (pure pursuit of the lane centre 5 m ahead, at
  8 m/s), so episodes last tens to hundreds of steps, as in training once a policy drives
  (it does not overtake: it ends on the traffic); resets when an episode ends count;
- ``random``: random actions from a seeded action space (episodes of a few steps: mostly resets);
- reset alone: the mean time of a ``reset()``.

Then SmartsLoopEnv through Gymnasium's vector envs with the driver: ``SyncVectorEnv`` of 1 env
against ``AsyncVectorEnv`` of 2 (one process each, for the 2 cores), env steps summed over envs.
Each timing is repeated ``--repeats`` times, interleaved, median reported. Writes
``bench/results/smarts_speed.md``.

Usage:
    PYTHONPATH=. .venv/bin/python bench/smarts_speed.py [--steps 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import datetime
import logging
import math
import os
import platform
import statistics
import sys
import time
import warnings
from importlib.metadata import version
from pathlib import Path

import gymnasium as gym
import numpy as np

from bench.provenance import cpu_model, git_commit
from metricwrap.envs.driving import DrivingLoopEnv
from metricwrap.envs.smarts import SmartsLoopEnv

RESULTS = Path(__file__).parent / "results" / "smarts_speed.md"


def smarts_driver(obs: np.ndarray, speed: float) -> np.ndarray:
    """Pure pursuit of SmartsLoopEnv's lane centre 5 m ahead (obs[4:6]), 8 m/s."""
    steer = 2.0 * math.atan2(float(obs[5]), float(obs[4]))
    return np.clip(np.array([0.5 * (8.0 - speed), steer], np.float32), -1, 1)


def driving_driver(obs: np.ndarray, speed: float) -> np.ndarray:
    """The same on DrivingLoopEnv (lane centre 5 m ahead at obs[4:6]), 8 m/s."""
    steer = 1.0 * math.atan2(float(obs[5]), float(obs[4]))
    return np.clip(np.array([0.5 * (8.0 - speed), steer], np.float32), -1, 1)


def measure(env: gym.Env, steps: int, seed: int, driver=None) -> tuple[float, float]:
    """(steps/s, mean episode length) over ``steps`` steps, resets included."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    episodes = 1
    start = time.perf_counter()
    for _ in range(steps):
        action = driver(obs, info["speed"]) if driver else env.action_space.sample()
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            obs, info = env.reset()
            episodes += 1
    return steps / (time.perf_counter() - start), steps / episodes


def reset_seconds(env: gym.Env, n: int, seed: int) -> float:
    start = time.perf_counter()
    for i in range(n):
        env.reset(seed=seed + i)
    return (time.perf_counter() - start) / n


def make_smarts() -> gym.Env:
    return SmartsLoopEnv()


def measure_vector(envs: gym.vector.VectorEnv, steps: int, seed: int) -> float:
    """Env steps/s summed over sub-envs, the driver acting in each (same-step autoreset)."""
    obs, infos = envs.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        actions = np.stack(
            [smarts_driver(obs[i], float(infos["speed"][i])) for i in range(envs.num_envs)]
        )
        obs, _, _, _, infos = envs.step(actions)
    return steps * envs.num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    logging.disable(logging.WARNING)

    envs = {"DrivingLoopEnv()": DrivingLoopEnv(), "SmartsLoopEnv()": SmartsLoopEnv()}
    drivers = {"DrivingLoopEnv()": driving_driver, "SmartsLoopEnv()": smarts_driver}
    load_before = os.getloadavg()[0]
    rows: dict[tuple[str, str], list[tuple[float, float]]] = {}
    resets: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(args.repeats):  # interleaved, so drifting machine load hits every row
        for name, env in envs.items():
            for mode, driver in (("driver", drivers[name]), ("random", None)):
                rows.setdefault((name, mode), []).append(
                    measure(env, args.steps, args.seed, driver)
                )
            resets[name].append(reset_seconds(env, 5, args.seed))
    for env in envs.values():
        env.close()

    vector: dict[str, list[float]] = {"SyncVectorEnv, 1 env": [], "AsyncVectorEnv, 2 envs": []}
    for _ in range(args.repeats):
        for label, cls, n in (
            ("SyncVectorEnv, 1 env", gym.vector.SyncVectorEnv, 1),
            ("AsyncVectorEnv, 2 envs", gym.vector.AsyncVectorEnv, 2),
        ):
            venv = cls([make_smarts] * n, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
            vector[label].append(measure_vector(venv, args.steps // n, args.seed))
            venv.close()
    load_after = os.getloadavg()[0]

    command = "PYTHONPATH=. .venv/bin/python bench/smarts_speed.py " + " ".join(sys.argv[1:])
    machine = (
        f"`nproc` {len(os.sched_getaffinity(0))} ({os.cpu_count()} CPUs), {cpu_model()}; "
        f"1-min load average {load_before:.1f} before, {load_after:.1f} after (the machine is "
        f"shared); Python {platform.python_version()}, SMARTS {version('smarts')}, "
        f"SUMO {version('eclipse-sumo')}, pybullet {version('pybullet')}, highway-env "
        f"{version('highway-env')}, gymnasium {gym.__version__}"
    )
    lines = [
        "# SMARTS loop speed, beside the highway-env driving loop",
        "",
        f"- Command: `{command.strip()}` (from the repository root)",
        "- Commit: "
        + git_commit("metricwrap/envs/smarts", "metricwrap/envs/driving", "bench/smarts_speed.py"),
        f"- Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}",
        f"- Machine: {machine}",
        f"- Method: {args.steps} steps per env, mode and repeat, resets included, "
        f"{args.repeats} repeats interleaved, median; unwrapped envs, default configurations "
        "(3 traffic vehicles, 1 lap, 5 decisions per second).",
        "",
        "| env | actions | steps/s (median) | all repeats | steps per episode begun |",
        "|---|---|---:|---|---:|",
    ]
    for (name, mode), runs in rows.items():
        rates = [r for r, _ in runs]
        lengths = statistics.mean(length for _, length in runs)
        lines.append(
            f"| {name} | {mode} | {statistics.median(rates):.0f} | "
            + ", ".join(f"{r:.0f}" for r in rates)
            + f" | {lengths:.0f} |"
        )
    lines += ["", "| env | reset() [ms] (median of means over 5) |", "|---|---:|"]
    for name, secs in resets.items():
        lines.append(f"| {name} | {1e3 * statistics.median(secs):.0f} |")
    lines += [
        "",
        "SmartsLoopEnv through Gymnasium's vector envs (scripted driver, env steps summed):",
        "",
        "| vector env | env steps/s (median) | all repeats |",
        "|---|---:|---|",
    ]
    for label, rates in vector.items():
        lines.append(
            f"| {label} | {statistics.median(rates):.0f} | "
            + ", ".join(f"{r:.0f}" for r in rates)
            + " |"
        )
    ours = statistics.median(r for r, _ in rows[("SmartsLoopEnv()", "driver")])
    theirs = statistics.median(r for r, _ in rows[("DrivingLoopEnv()", "driver")])
    sync, two = (statistics.median(v) for v in vector.values())
    lines += [
        "",
        f"SmartsLoopEnv runs at **{ours / theirs:.2f}x** DrivingLoopEnv's steps/s with the "
        f"driver; 2 async envs give **{two / sync:.2f}x** one sync env.",
        "",
    ]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
