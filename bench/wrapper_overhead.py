"""What ``metricwrap.wrap`` costs per env step, and what it costs Stable-Baselines3's PPO.

Run from the repository root:

    .venv/bin/python bench/wrapper_overhead.py [--part step|sb3|all] [--repeats 3]
        [--sb3-steps 20480] [--modes sync,background,process] [--envs Reacher-v5,Hopper-v5]
        [--out FILE]

Writes ``bench/results/wrapper_overhead.md`` (``--part all``), else
``bench/results/wrapper_overhead_<part>.md``, or ``--out``.

- ``step``: µs per env step of the raw env and of the same env wrapped (``MetricReward``, refits
  off: the per-step path alone), on the same random action sequence, raw and wrapped
  interleaved in one process, ``--repeats`` rounds; reported as the median of the paired
  ratios wrapped / raw and the overhead in µs. Envs: MountainCarContinuous-v0 (a 3 µs step),
  Reacher-v5, Hopper-v5.
- ``sb3``: wall time of SB3 PPO (default hyperparameters, 1 env) for the same env steps on the
  raw env and on the wrapped env with the specs' reward settings (specs/reacher.yaml,
  specs/hopper.yaml: their refit schedule, reward net and updates), with the refits
  synchronous (deterministic, the default), in a background thread and in a child process;
  paired ratios over ``--repeats`` interleaved repeats (raw, then each mode, per repeat), with
  the refits each mode did (a background fit that outlasts k episodes delays the next refit
  point), and the CPU time of the training process (and of the fit process): on a loaded
  machine the wall times mostly measure the other jobs, the training process's CPU time much
  less so. The machine's load average at the start is written in the header: on 2 cores a
  background fit needs the second core free.
"""

from __future__ import annotations

import argparse
import datetime
import os
import resource
import statistics
import sys
import time
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402 (after the sys.path insert)
import numpy as np  # noqa: E402
import torch  # noqa: E402

import metricwrap  # noqa: E402
from bench.provenance import git_commit, machine  # noqa: E402
from bench.timing import time_steps  # noqa: E402
from metricwrap.loader import load_spec, load_spec_text  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "wrapper_overhead.md"
STEP_ENVS = [("MountainCarContinuous-v0", 20_000), ("Reacher-v5", 5_000), ("Hopper-v5", 5_000)]
SB3_ENVS = {"Reacher-v5": "specs/reacher.yaml", "Hopper-v5": "specs/hopper.yaml"}
MODES = ("sync", "background", "process")
MEASURED = ("metricwrap/wrappers", "metricwrap/reward", "metricwrap/data")

SPEC = """\
env: {id: %s}
metric: {components: {ret: "discounted_sum(reward, 0.99)"}, aggregator: ret}
reward: {decompose: learned}  # r_ψ learns the return: the learned path is what is timed
"""


def step_part(repeats: int) -> list[str]:
    lines = [
        "## Per step, refits off",
        "",
        "| env | raw µs/step | wrapped µs/step | overhead µs | wrapped / raw (median of "
        f"{repeats} paired) | target |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for env_id, steps in STEP_ENVS:
        raw_env = gym.make(env_id)
        spec = load_spec_text(SPEC % env_id)
        wrapped = metricwrap.wrap(gym.make(env_id), spec, refit_every=10**9)
        rng = np.random.default_rng(0)
        space = raw_env.action_space
        actions = rng.uniform(space.low, space.high, (steps, *space.shape)).astype(np.float32)
        time_steps(raw_env, actions[:500]), time_steps(wrapped, actions[:500])  # warm up
        raw, wrap, ratios = [], [], []
        for _ in range(repeats):
            r = time_steps(raw_env, actions) / steps
            w = time_steps(wrapped, actions) / steps
            raw.append(r), wrap.append(w), ratios.append(w / r)
        r_us, w_us = statistics.median(raw) * 1e6, statistics.median(wrap) * 1e6
        target = "≤ 10 µs overhead" if r_us < 20 else "≤ 1.15×"
        lines.append(
            f"| {env_id} | {r_us:.1f} | {w_us:.1f} | {w_us - r_us:.1f} | "
            f"{statistics.median(ratios):.3f} | {target} |"
        )
        print(lines[-1], flush=True)
    return lines


def profile_part() -> list[str]:
    """Where the wrapper's per-step time goes, on MountainCarContinuous-v0 (µs per call,
    the best of 5 rounds of 20,000 calls)."""
    import timeit

    env_id = "MountainCarContinuous-v0"
    wrapped = metricwrap.wrap(gym.make(env_id), load_spec_text(SPEC % env_id), refit_every=10**9)
    wrapped.reset(seed=0)
    online, rec = wrapped.online, wrapped.recorder
    obs, act = np.zeros(2, np.float32), np.zeros(1, np.float32)
    x = np.zeros((1, 4), np.float32)
    raw = gym.make(env_id)
    raw.reset(seed=0)
    info = {"TimeLimit.truncated": False}

    def best(fn) -> float:
        return min(timeit.repeat(fn, number=20_000, repeat=5)) / 20_000 * 1e6

    def step():
        _, _, term, trunc, _ = wrapped.step(act)
        if term or trunc:
            wrapped.reset()

    def raw_step():
        _, _, term, trunc, _ = raw.step(act)
        if term or trunc:
            raw.reset()

    def recorded():
        if rec.add(act, obs, 0.0, False, False, info) is None and rec.steps >= 999:
            rec.start(obs)  # episodes of 1,000 steps, as the env's

    parts = [
        ("one numpy ufunc call on a (1, 4) array (the unit of cost)", lambda: np.add(x, x)),
        ("the raw env step (gymnasium's wrappers included)", raw_step),
        ("the learned reward of one (s, a), action clip folded in (`NumpyReward.one`)",
         lambda: online._current.one(obs, act)),
        ("`online.reward_one`: the reward and w · r", lambda: online.reward_one(obs, act)),
        ("recording the step (`StepRecorder.add`, amortised over 1,000-step episodes)",
         recorded),
        ("copying s_{t+1} to float32 (`np.array(obs, np.float32)`)",
         lambda: np.array(obs, dtype=np.float32).reshape(-1)),
        ("the info dict handed on (`dict(info)` + 2 keys)",
         lambda: dict(info, vector_reward=obs, env_reward=0.0)),
        ("the whole wrapped step, env included", step),
    ]  # fmt: skip
    lines = [
        "",
        "## Where the per-step time goes (MountainCarContinuous-v0, µs per call)",
        "",
        "| part | µs |",
        "|---|---:|",
    ]
    for name, fn in parts:
        lines.append(f"| {name} | {best(fn):.1f} |")
        print(lines[-1], flush=True)
    return lines


class Run(NamedTuple):
    wall: float  # s of model.learn
    cpu: float  # CPU s of this process meanwhile (SB3, the wrapper, a background thread's fit)
    child_cpu: float  # CPU s of the reward-fit process (refit="process"), else 0
    refits: int


def sb3_run(env_id: str, spec_path: str | None, steps: int, refit: str) -> Run:
    """One SB3 PPO run; the wrapped env is closed after it (under ``refit="process"`` that stops
    and reaps the child, whose CPU time is then in ``RUSAGE_CHILDREN``)."""
    from stable_baselines3 import PPO

    env = gym.make(env_id)
    if spec_path is not None:
        env = metricwrap.wrap(env, load_spec(ROOT / spec_path), refit=refit)
    model = PPO("MlpPolicy", env, seed=0, device="cpu")
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    refits = env.online.refits if spec_path is not None else 0
    env.close()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    child = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
    return Run(wall, cpu, child, refits)


def sb3_part(repeats: int, steps: int, modes: list[str], envs: list[str]) -> list[str]:
    """Wall time, and CPU time of the training process, per refit mode against raw."""
    med = statistics.median
    wall_head = "".join(f" {m} s | ratio | refits |" for m in modes)
    cpu_head = "".join(f" {m} CPU s | ratio | fit process CPU s |" for m in modes)
    wall = [
        "## SB3 PPO, wall time for the same env steps",
        "",
        f"{steps:,} env steps per run, SB3 PPO defaults (n_steps 2048, 1 env), specs' reward "
        "settings; per refit mode the wall time (median), the ratio wrapped / raw (median of "
        f"{repeats} paired, interleaved repeats) and the refits done (median). Target ≤ 1.3×.",
        "",
        f"| env | raw s |{wall_head}",
        "|---|---:|" + "---:|---:|---:|" * len(modes),
    ]
    cpu = [
        "",
        "## CPU time of the training process",
        "",
        "CPU seconds of the process running SB3 during `learn` (a background thread's fit "
        "included; a child process's not: its CPU seconds, start-up imports included, are "
        "the last column), ratio to raw "
        "(median of paired repeats). On 2 otherwise idle cores the training process's CPU "
        "time is its wall time when the fit has the other core.",
        "",
        f"| env | raw CPU s |{cpu_head}",
        "|---|---:|" + "---:|---:|---:|" * len(modes),
    ]
    for env_id in envs:
        raw: list[Run] = []
        runs: dict[str, list[Run]] = {m: [] for m in modes}
        for _ in range(repeats):
            raw.append(sb3_run(env_id, None, steps, "sync"))
            for m in modes:
                runs[m].append(sb3_run(env_id, SB3_ENVS[env_id], steps, m))
        w_row = f"| {env_id} | {med(r.wall for r in raw):.1f} |"
        c_row = f"| {env_id} | {med(r.cpu for r in raw):.1f} |"
        for m in modes:
            rs = runs[m]
            w_ratio = med(x.wall / r.wall for x, r in zip(rs, raw))
            c_ratio = med(x.cpu / r.cpu for x, r in zip(rs, raw))
            w_row += (
                f" {med(x.wall for x in rs):.1f} | {w_ratio:.2f} | {med(x.refits for x in rs):g} |"
            )
            child = med(x.child_cpu for x in rs)
            c_row += f" {med(x.cpu for x in rs):.1f} | {c_ratio:.2f} | {child:.1f} |"
        wall.append(w_row)
        cpu.append(c_row)
        print(w_row, c_row, sep="\n", flush=True)
        for name, rs in [("raw", raw), *runs.items()]:
            print(f"  {name}", [tuple(round(v, 2) for v in x) for x in rs], flush=True)
    return wall + cpu


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--part", choices=["step", "sb3", "all"], default="all")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sb3-steps", type=int, default=20_480)
    p.add_argument("--modes", default=",".join(MODES), help="refit modes, comma-separated")
    p.add_argument("--envs", default=",".join(SB3_ENVS), help="SB3 envs, comma-separated")
    p.add_argument("--out", type=Path, default=None, help="the results file (default: above)")
    args = p.parse_args()
    modes, envs = args.modes.split(","), args.envs.split(",")
    if bad := [m for m in modes if m not in MODES] + [e for e in envs if e not in SB3_ENVS]:
        p.error(f"unknown mode or env {bad}; modes: {MODES}, envs: {list(SB3_ENVS)}")
    torch.set_num_threads(1)
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    parts = []
    if args.part in ("step", "all"):
        parts += step_part(args.repeats) + profile_part()
    if args.part in ("sb3", "all"):
        parts += [""] + sb3_part(args.repeats, args.sb3_steps, modes, envs)
    command = " ".join(["bench/wrapper_overhead.py", *sys.argv[1:]])
    header = [
        "# metricwrap.wrap: the cost per env step",
        "",
        f"- command: `.venv/bin/python {command}`",
        f"- commit: {git_commit(*MEASURED)}",
        f"- date: {started}",
        f"- machine: {machine()}",
        f"- load average at the start (1 / 5 / 15 min): {load}",
        "- torch threads: 1 (a background refit runs its torch work on the other core)",
        "",
    ]
    out = args.out or (
        RESULTS if args.part == "all" else RESULTS.with_name(f"wrapper_overhead_{args.part}.md")
    )
    out.write_text("\n".join(header + parts) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
