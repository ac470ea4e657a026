"""What ``metricwrap.wrap`` costs per env step, and what it costs Stable-Baselines3's PPO.

Run from the repository root:

    .venv/bin/python bench/wrapper_overhead.py [--part step|sb3|all] [--repeats 3]
        [--sb3-steps 20480] [--modes sync,background,process] [--envs Reacher-v5,Hopper-v5]
        [--out FILE]

Writes ``bench/results/wrapper_overhead.md`` (``--part all``), else
``bench/results/wrapper_overhead_<part>.md``, or ``--out``.

- ``step``: µs per env step of the raw env and of the same env wrapped with refits off (the
  per-step path alone), with the default refits (``refit_budget`` at its default) and with the
  trainer's full refits (``refit_budget=None``), on the same random actions, the four
  interleaved in one process, ``--repeats`` rounds; reported as medians of µs and of the paired
  ratios to raw, with the refits done. Cases: Reacher-v5 under specs/reacher.yaml (ν learned)
  and specs/reacher_fairness.yaml (ν exact, read from info), Acrobot-v1 under
  bench/suite/acrobot_risk.yaml (ν = (R, R²): R exact, R² learned). Then a per-part profile of
  the step on Reacher-v5 under the first two.
- ``sb3``: wall time of SB3 PPO (default hyperparameters, 1 env) for the same env steps on the
  raw env and on the wrapped env with the specs' reward settings (specs/reacher.yaml,
  specs/hopper.yaml: their refit schedule, reward net and updates) and the wrapper's default
  refit budget, with the refits synchronous (deterministic, the default), in a background
  thread and in a child process;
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
from metricwrap.loader import load_spec  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "wrapper_overhead.md"
#: (env, spec, random steps per round): a learned ν (r_ψ, the paper's reward fit), an all-exact
#: ν reading info fields, and ν = (R, R²) with R exact and R² learned
STEP_CASES = [
    ("Reacher-v5", "specs/reacher.yaml", 5_000),
    ("Reacher-v5", "specs/reacher_fairness.yaml", 5_000),
    ("Acrobot-v1", "bench/suite/acrobot_risk.yaml", 10_000),
]
SB3_ENVS = {"Reacher-v5": "specs/reacher.yaml", "Hopper-v5": "specs/hopper.yaml"}
MODES = ("sync", "background", "process")
MEASURED = ("metricwrap/wrappers", "metricwrap/reward", "metricwrap/data", "metricwrap/expr")


def random_actions(space: gym.Space, steps: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    if isinstance(space, gym.spaces.Discrete):
        return rng.integers(0, space.n, steps)
    return rng.uniform(space.low, space.high, (steps, *space.shape)).astype(np.float32)


def step_part(repeats: int) -> list[str]:
    """Raw, refits off, default refits and the trainer's full refits, interleaved per round."""
    med = statistics.median
    lines = [
        "## Per step: raw, refits off, default refits",
        "",
        f"Random actions, a seeded reset, the four interleaved in each of {repeats} rounds (a "
        "fresh wrapper per round where it refits); µs per step (median) and the paired ratios "
        "to raw (median). *off*: `refit_every=10**9`; *default*: `metricwrap.wrap(env, spec)`; "
        "*full*: `refit_budget=None`, every refit the spec's `reward.updates` on whole "
        "trajectories, as `metricwrap train` fits. Targets: default ≤ 1.5× (Reacher-v5, "
        "Acrobot-v1), off ≤ 1.15× (Reacher-v5).",
        "",
        "| env | spec | steps | raw µs | off µs | off / raw | default µs | default / raw "
        "| default fits | full µs | full / raw | full fits |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for env_id, spec_path, steps in STEP_CASES:
        spec = load_spec(ROOT / spec_path)
        raw_env = gym.make(env_id)
        off = metricwrap.wrap(gym.make(env_id), spec, refit_every=10**9)
        actions = random_actions(raw_env.action_space, steps)
        time_steps(raw_env, actions[:500]), time_steps(off, actions[:500])  # warm up
        us: dict[str, list[float]] = {"raw": [], "off": [], "default": [], "full": []}
        fits: dict[str, list[int]] = {"default": [], "full": []}
        for _ in range(repeats):
            runs = {
                "raw": raw_env,
                "off": off,
                "default": metricwrap.wrap(gym.make(env_id), spec),
                "full": metricwrap.wrap(gym.make(env_id), spec, refit_budget=None),
            }
            for name, env in runs.items():
                us[name].append(time_steps(env, actions) / steps * 1e6)
                if name in fits:
                    fits[name].append(env.online.refits)
        ratio = {k: med(w / r for w, r in zip(v, us["raw"])) for k, v in us.items()}
        lines.append(
            f"| {env_id} | `{spec_path}` | {steps:,} | {med(us['raw']):.1f} | "
            f"{med(us['off']):.1f} | {ratio['off']:.2f} | {med(us['default']):.1f} | "
            f"{ratio['default']:.2f} | {med(fits['default']):g} | {med(us['full']):.1f} | "
            f"{ratio['full']:.2f} | {med(fits['full']):g} |"
        )
        print(lines[-1], flush=True)
    return lines


def profile_part(spec_path: str) -> list[str]:
    """Where the wrapper's per-step time goes on Reacher-v5 (µs per call, the best of 5
    rounds of 20,000 calls), refits off."""
    import timeit

    from metricwrap.wrappers.step import one_step_fields

    env_id = "Reacher-v5"
    wrapped = metricwrap.wrap(gym.make(env_id), load_spec(ROOT / spec_path), refit_every=10**9)
    wrapped.reset(seed=0)
    online, rec = wrapped.online, wrapped.recorder
    act = wrapped.action_space.sample()
    obs = np.zeros(wrapped.observation_space.shape, np.float32)
    raw = gym.make(env_id)
    raw.reset(seed=0)
    _, reward, terminated, truncated, info = raw.step(act)
    step_of = (reward, terminated, truncated, info)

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
        if rec.add(act, obs, 0.0, False, False, info) is None and rec.steps >= 49:
            rec.start(obs)  # episodes of 50 steps, as the env's

    parts = [("the raw env step (gymnasium's wrappers included)", raw_step)]
    if online.learner is not None:
        parts.append(("the learned reward of one (s, a) (`NumpyReward.one`)",
                      lambda: online._current.one(obs, act)))  # fmt: skip
    if online.exact is not None:
        fields = one_step_fields(online.exact, obs, act, step_of)
        parts += [
            ("the step's fields for the exact terms (`one_step_fields`)",
             lambda: one_step_fields(online.exact, obs, act, step_of)),
            ("the compiled exact terms (`ExactTerms.rewards_one`)",
             lambda: online.exact.rewards_one(fields)),
        ]  # fmt: skip
    parts += [
        ("`online.reward_one`: every component's reward and w · r",
         lambda: online.reward_one(obs, act, step_of)),
        ("recording the step (`StepRecorder.add`, amortised over 50-step episodes)", recorded),
        ("the whole wrapped step, env included (episode ends and resets amortised)", step),
    ]  # fmt: skip
    lines = [
        "",
        f"## Where the per-step time goes (Reacher-v5, `{spec_path}`, refits off, µs per call)",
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
        parts += step_part(args.repeats)
        parts += profile_part("specs/reacher.yaml") + profile_part("specs/reacher_fairness.yaml")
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
