"""Steps per second of IrokoEnv, and the accuracy its default sub-steps buy.

Run from the repository root:

    .venv/bin/python bench/iroko_speed.py

Writes ``bench/results/iroko_speed.md``. Speed: random actions (pre-sampled), 200 warm-up
steps, then ``REPEATS`` timed runs of ``STEPS`` steps each (resetting at truncation, as
training does); the median is reported against the 5,000 steps/s target. Accuracy: the same
random-action episode at several ``substeps`` against 64 sub-steps.
"""

from __future__ import annotations

import cProfile
import datetime
import io
import pstats
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.provenance import git_commit, machine  # noqa: E402 (after the sys.path insert)
from metricwrap.envs.iroko import IrokoEnv  # noqa: E402 (after the sys.path insert)

TARGET = 5_000
STEPS, REPEATS, WARMUP = 3_000, 5, 200
CASES = [("dumbbell", "incast"), ("fat_tree", "stride1"), ("fat_tree", "all_to_all")]


def steps_per_second(env: IrokoEnv, steps: int, actions: np.ndarray) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for i in range(steps):
        truncated = env.step(actions[i % len(actions)])[3]
        if truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def speed(topology: str, traffic: str, **kwargs) -> dict:
    env = IrokoEnv(topology=topology, traffic=traffic, **kwargs)
    actions = np.random.default_rng(0).uniform(0, 1, (1000, env.num_hosts)).astype(np.float32)
    steps_per_second(env, WARMUP, actions)
    runs = [steps_per_second(env, STEPS, actions) for _ in range(REPEATS)]
    start = time.perf_counter()
    for seed in range(20):
        env.reset(seed=seed)
    reset_ms = (time.perf_counter() - start) / 20 * 1e3
    return {
        "median": statistics.median(runs),
        "min": min(runs),
        "max": max(runs),
        "reset_ms": reset_ms,
        "flows": len(env.flows),
        "entries": env.sim.num_entries,
    }


def episode_totals(topology: str, traffic: str, substeps: int, steps: int = 300) -> np.ndarray:
    env = IrokoEnv(topology=topology, traffic=traffic, substeps=substeps, episode_s=steps * 0.1)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    totals, per_step = np.zeros(3), []
    for _ in range(steps):
        info = env.step(rng.uniform(0.2, 1.0, env.num_hosts).astype(np.float32))[4]
        row = [info["bytes_delivered"], info["delay_bytes"], info["backlog_bytes"]]
        totals += row
        per_step.append(row)
    return totals, np.array(per_step)


def accuracy_rows() -> list[str]:
    rows = []
    for topology, traffic in [
        ("dumbbell", "incast"),
        ("fat_tree", "hotspot"),
        ("fat_tree", "random0"),
        ("fat_tree", "stag_prob_0_2_3"),
    ]:
        ref, ref_steps = episode_totals(topology, traffic, 64)
        ref_metric = np.log(ref[0]) - np.log(ref[1] / ref[0])
        for substeps in (1, 2, 4, 8):
            tot, steps = episode_totals(topology, traffic, substeps)
            metric = np.log(tot[0]) - np.log(tot[1] / tot[0])
            worst = np.abs(steps - ref_steps).max(axis=0) / np.abs(ref_steps).max(axis=0)
            rows.append(
                f"| {topology}/{traffic} | {substeps} | {metric - ref_metric:+.5f} | "
                f"{tot[0] / ref[0] - 1:+.1e} | {worst[1]:.3f} | {worst[2]:.3f} |"
            )
    return rows


def profile(topology: str, traffic: str) -> str:
    env = IrokoEnv(topology=topology, traffic=traffic)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(0, 1, (600, env.num_hosts)).astype(np.float32)
    profiler = cProfile.Profile()
    profiler.enable()
    for action in actions:
        env.step(action)
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(8)
    lines = [ln for ln in out.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.strip().startswith("ncalls"))
    return "\n".join(lines[start : start + 9])


def main() -> None:
    commit = git_commit("metricwrap/envs/iroko", "bench/iroko_speed.py")
    config = IrokoEnv().config
    lines = [
        "# IrokoEnv speed",
        "",
        "Command: `.venv/bin/python bench/iroko_speed.py`",
        f"Commit: `{commit}`",
        f"Date: {datetime.datetime.now().isoformat(timespec='seconds')}",
        f"Machine: {machine()} (shared with other jobs: numbers are noisy)",
        (
            f"Default config: interval_s={config.interval_s}, substeps={config.substeps}, "
            f"state_features={config.state_features}, flow_matrix={config.flow_matrix}"
        ),
        "",
        (
            f"Raw `IrokoEnv.step` (no wrappers), random actions, median of {REPEATS} runs of "
            f"{STEPS} steps after {WARMUP} warm-up steps; resets at truncation included."
        ),
        "",
        (
            "| case | flows | (flow, port) entries | steps/s median | min | max | reset ms | "
            f"vs {TARGET:,} |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    results = {}
    for topology, traffic in CASES:
        r = results[(topology, traffic)] = speed(topology, traffic)
        verdict = "meets" if r["median"] >= TARGET else "MISSES"
        lines.append(
            f"| {topology}/{traffic} | {r['flows']} | {r['entries']} | {r['median']:,.0f} | "
            f"{r['min']:,.0f} | {r['max']:,.0f} | {r['reset_ms']:.1f} | {verdict} |"
        )
        print(lines[-1], flush=True)
    for substeps in (1, 4):
        r = speed("fat_tree", "all_to_all", substeps=substeps)
        lines.append(
            f"| fat_tree/all_to_all, substeps={substeps} | {r['flows']} | "
            f"{r['entries']} | {r['median']:,.0f} | {r['min']:,.0f} | "
            f"{r['max']:,.0f} | {r['reset_ms']:.1f} | (not default) |"
        )
        print(lines[-1], flush=True)
    lines += [
        "",
        "## Where the time goes (cProfile, fat_tree/all_to_all, 600 steps)",
        "",
        "```",
        profile("fat_tree", "all_to_all"),
        "```",
        "",
        (
            "`FluidNetwork.step` is one Python function whose numpy calls do not show separately: "
            "per sub-step it runs about 30 small numpy calls for each of the fat-tree's 5 port "
            "levels (2 for the dumbbell), so its cost is call overhead, roughly proportional to "
            "levels × substeps and nearly flat in the number of flows. `IrokoEnv.step` adds the "
            "observation, reward and info (about a tenth of the step)."
        ),
        "",
        "## Accuracy of the sub-steps (against 64 sub-steps)",
        "",
        (
            "One 30 s episode of random actions in [0.2, 1]. Metric = log(throughput) − "
            "log(delay) of the episode; worst step = the largest per-step error ÷ the largest "
            "per-step value of the 64-sub-step run."
        ),
        "",
        (
            "| case | substeps | metric error | delivered error | worst step, delay | "
            "worst step, backlog |"
        ),
        "|---|---|---|---|---|---|",
        *accuracy_rows(),
    ]
    out = ROOT / "bench" / "results" / "iroko_speed.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
