"""What ``metricwrap.wrap`` costs per env step, and what it costs Stable-Baselines3's PPO.

Run from the repository root:

    .venv/bin/python bench/wrapper_overhead.py [--part step|sb3|all] [--repeats 3]
        [--sb3-steps 20480] [--modes sync,background,process] [--envs Reacher-v5,Hopper-v5]
        [--out FILE]

Writes ``bench/results/wrapper_overhead.md`` (``--part all``), else
``bench/results/wrapper_overhead_<part>.md``, or ``--out``.

- ``step``: µs per env step of the raw env and of the same env wrapped with refits off (the
  per-step path alone), with the default refits (``refit_budget`` at its default), other
  budgets (``--budgets``) or rows per trajectory (``--rows``) and the trainer's full refits
  (``refit_budget=None``), on the same random actions, every arm interleaved in one process,
  ``--repeats`` rounds; reported as medians of µs and of the paired ratios to raw; then each
  arm's fit quality on fresh random episodes no fit saw (the held-out set error and the
  correlation of each learned return with its ν component) beside its fits and gradient
  steps. Cases: Reacher-v5 under specs/reacher.yaml (ν learned)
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
from metricwrap.reward.refit import ROWS_PER_TRAJECTORY  # noqa: E402
from metricwrap.wrappers.online import REFIT_BUDGET  # noqa: E402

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


def fresh_episodes(env_id: str, spec, steps: int):
    """A replay buffer of fresh random episodes (actions seeded apart from the timed ones), with
    their true ν: what the fit quality is measured on."""
    env = metricwrap.wrap(gym.make(env_id), spec, refit_every=10**9)
    rng = np.random.default_rng(1)
    space = env.action_space
    env.action_space.seed(1)
    obs, _ = env.reset(seed=1)
    for _ in range(steps):
        if isinstance(space, gym.spaces.Discrete):
            a = int(rng.integers(space.n))
        else:
            a = rng.uniform(space.low, space.high).astype(np.float32)
        *_, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return env.online.buffer


def heldout(env, fresh) -> float:
    """The fit term of the wrapper's r_ψ and ρ̂ on 256 random sets of the fresh episodes,
    1/S Σ_B ((ρ(mean_B ν) − ρ̂(mean_B R_ψ)) / σ)², σ the sets' spread of true scores (what a
    fit's ``reward/heldout`` reports, on episodes no fit saw)."""
    from metricwrap.reward.learner import metric_spread

    online = env.online
    rng = np.random.default_rng(7)
    sigma = metric_spread(fresh, online.metric, rng)[1]
    sets = fresh.sample_sets(rng, 256, online.metric.set_size)
    return online.learner.set_error(fresh, sets, sigma)


def correlation(env, fresh) -> float:
    """Pearson's r between each learned return R_ψ(η) and its ν component over the fresh
    episodes (the mean over learned components): whether r_ψ ranks trajectories as ν does,
    whatever ρ̂'s offset (which the chain-rule weights do not read)."""
    learner = env.online.learner
    every = np.arange(len(fresh))[None, :]
    returns = learner.learned_returns(fresh.gather(every, learner.gamma)).detach().numpy()
    exact = env.online.exact
    nus = fresh.nus[:, exact.learned] if exact is not None else fresh.nus
    rs = [np.corrcoef(returns[:, k], nus[:, k])[0, 1] for k in range(returns.shape[1])]
    return float(np.mean(rs))


def wrapped(env_id: str, spec, arm: str, options: dict):
    """The arm's wrapper: ``options[arm]`` passed to wrap, or ``"<r> rows"``: the rows a
    gradient step reads of each trajectory set on its refit component."""
    if arm.endswith(" rows"):
        env = metricwrap.wrap(gym.make(env_id), spec)
        env.online.component.rows = int(arm.split()[0])
        return env
    return metricwrap.wrap(gym.make(env_id), spec, **options[arm])


def step_part(repeats: int, budgets: list[float], rows: list[int]) -> list[str]:
    """Raw, refits off, default refits, other budgets and the trainer's full refits,
    interleaved per round; the fit quality of each on fresh episodes."""
    med = statistics.median
    arms = [
        "default",
        *[f"budget {b:g}" for b in budgets],
        *[f"{r} rows" for r in rows],
        "full",
    ]
    lines = [
        "## Per step: raw, refits off, default refits",
        "",
        f"Random actions, a seeded reset, every arm interleaved in each of {repeats} rounds (a "
        "fresh wrapper per round where it refits); µs per step (median) and the paired ratios "
        "to raw (median). *off*: `refit_every=10**9`; *default*: `metricwrap.wrap(env, spec)` "
        f"(`refit_budget` {REFIT_BUDGET:g}); *budget b*: `refit_budget=b`; *r rows*: the "
        "default budget, each gradient step reading r sampled steps of each trajectory "
        "instead of "
        f"{ROWS_PER_TRAJECTORY}; *full*: `refit_budget=None`, every refit the spec's "
        "`reward.updates` on whole trajectories, as `metricwrap train` fits. Targets: default "
        "≤ 1.5× (Reacher-v5, Acrobot-v1), off ≤ 1.15× (Reacher-v5).",
        "",
        "| env | spec | steps | raw µs | off / raw | "
        + " | ".join(f"{a} / raw" for a in arms)
        + " |",
        "|---|---|---:|---:|---:|" + "---:|" * len(arms),
    ]
    quality = [
        "",
        "## Fit quality beside the cost",
        "",
        "Each arm's r_ψ and ρ̂ at the end of its run (the last round), scored on fresh random "
        "episodes no fit saw: the fit term on 256 random sets of them, "
        "((ρ(mean ν) − ρ̂(mean R_ψ)) / σ)² averaged, σ the spread of the sets' true scores (what "
        "a fit's `reward/heldout` reports; lower is better; the untrained reward is *off*'s); "
        "*r*: Pearson's correlation of each learned return R_ψ(η) with its ν component over "
        "the same episodes (what the chain-rule reward needs, whatever ρ̂'s offset); then the "
        "fits and gradient steps the arm made.",
        "",
        "| env | spec | fresh episodes | off (untrained) | "
        + " | ".join(f"{a}: error, r, fits, steps" for a in arms)
        + " |",
        "|---|---|---:|---:|" + "---:|" * len(arms),
    ]
    for env_id, spec_path, steps in STEP_CASES:
        spec = load_spec(ROOT / spec_path)
        raw_env = gym.make(env_id)
        off = metricwrap.wrap(gym.make(env_id), spec, refit_every=10**9)
        actions = random_actions(raw_env.action_space, steps)
        time_steps(raw_env, actions[:500]), time_steps(off, actions[:500])  # warm up
        options = {"default": {}, "full": {"refit_budget": None}}
        options.update({f"budget {b:g}": {"refit_budget": b} for b in budgets})
        us: dict[str, list[float]] = {k: [] for k in ["raw", "off", *arms]}
        last: dict[str, object] = {}
        for _ in range(repeats):
            runs = {"raw": raw_env, "off": off}
            runs.update({a: wrapped(env_id, spec, a, options) for a in arms})
            for name, env in runs.items():
                us[name].append(time_steps(env, actions) / steps * 1e6)
            last = runs
        ratio = {k: med(w / r for w, r in zip(v, us["raw"])) for k, v in us.items()}
        lines.append(
            f"| {env_id} | `{spec_path}` | {steps:,} | {med(us['raw']):.1f} | "
            f"{ratio['off']:.2f} | " + " | ".join(f"{ratio[a]:.2f}" for a in arms) + " |"
        )
        print(lines[-1], flush=True)
        if last["off"].online.learner is None:
            continue  # nothing learned: no fit to score
        fresh = fresh_episodes(env_id, spec, 2 * steps)
        cells = []
        for a in arms:
            env = last[a]
            comp = env.online.component
            cells.append(
                f"{heldout(env, fresh):.3g}, {correlation(env, fresh):.2f}, "
                f"{env.online.refits}, {comp.gradient_steps}"
            )
        untrained = f"{heldout(last['off'], fresh):.3g}, {correlation(last['off'], fresh):.2f}"
        quality.append(
            f"| {env_id} | `{spec_path}` | {len(fresh)} | {untrained} | " + " | ".join(cells) + " |"
        )
        print(quality[-1], flush=True)
    return lines + quality


QUALITY_CASES = [
    ("Reacher-v5", "specs/reacher.yaml", 20_000),
    ("Acrobot-v1", "bench/suite/acrobot_risk.yaml", 20_000),
]


def quality_part(seeds: int, budgets: list[float], rows: list[int]) -> list[str]:
    """The fit quality each refit schedule reaches after the same random steps, over seeds."""
    arms = [("default", {}, None)]
    arms += [(f"budget {b:g}", {"refit_budget": b}, None) for b in budgets]
    arms += [(f"{r} rows", {}, r) for r in rows]
    lines = [
        "",
        "## Fit quality over seeds",
        "",
        f"The wrapper's seed 0…{seeds - 1} (r_ψ's initial weights and the set sampling), the "
        "same random actions shifted by the seed, then the fit scored on fresh random "
        "episodes as above: the held-out set error (median over seeds) and the correlation r "
        "of the learned return with its ν component (mean ± s.e. over seeds, then per seed), "
        "with the gradient steps and fits made (the same for every seed: the budget counts "
        "env steps).",
        "",
        "| env | spec | steps | arm | error (median) | r (mean ± s.e.) | r per seed "
        "| steps, fits |",
        "|---|---|---:|---|---:|---:|---|---:|",
    ]
    for env_id, spec_path, steps in QUALITY_CASES:
        spec = load_spec(ROOT / spec_path)
        fresh = fresh_episodes(env_id, spec, steps)
        for name, options, row_count in arms:
            errors, rs, made = [], [], set()
            for seed in range(seeds):
                env = metricwrap.wrap(gym.make(env_id), spec, seed=seed, **options)
                if row_count is not None:
                    env.online.component.rows = row_count
                time_steps(env, random_actions(env.action_space, steps + seed)[seed:])
                made.add((env.online.component.gradient_steps, env.online.refits))
                errors.append(heldout(env, fresh) if env.online.refits else float("nan"))
                rs.append(correlation(env, fresh) if env.online.refits else float("nan"))
            r = np.asarray(rs)
            lines.append(
                f"| {env_id} | `{spec_path}` | {steps:,} | {name} | "
                f"{statistics.median(errors):.3g} | "
                f"{r.mean():.2f} ± {r.std(ddof=1) / np.sqrt(len(r)):.2f} | "
                f"{', '.join(f'{x:.2f}' for x in r)} | "
                f"{'; '.join(f'{g}, {f}' for g, f in sorted(made))} |"
            )
            print(lines[-1], flush=True)
    return lines


#: (label, module path suffix, function name) of the calls the refit profile reports
REFIT_CALLS = [
    ("the whole wrapped step (`MetricReward.step`)", "wrappers/env.py", "step"),
    ("the raw env step inside it", "gymnasium/wrappers/common.py", "step"),
    ("the learned reward of the step (`OnlineReward.reward_one`)", "wrappers/online.py",
     "reward_one"),
    ("recording the step (`StepRecorder.add`)", "data/trajectory.py", "add"),
    ("finished episodes in (`OnlineReward.add_episodes`)", "wrappers/online.py", "add_episodes"),
    ("  ν and 𝔅 (`RewardRefit.add`)", "reward/refit.py", "add"),
    ("  the refits (`RewardRefit.fit`)", "reward/refit.py", "fit"),
    ("    σ over 256 random sets (`metric_spread`)", "reward/learner.py", "metric_spread"),
    ("    the held-out error (`heldout_error`)", "reward/learner.py", "heldout_error"),
    ("    drawing the optimistic sets (`optimistic_sets`)", "reward/learner.py",
     "optimistic_sets"),
    ("    gathering the sampled rows (`SampledRows.gather`)", "data/replay.py", "gather"),
    ("    r_ψ forward on the rows (`_discounted`)", "reward/learner.py", "_discounted"),
    ("    backward (`Tensor.backward`)", "torch/_tensor.py", "backward"),
    ("    Adam (`Optimizer.step`)", "torch/optim/optimizer.py", "wrapper"),
    ("    Ĵ and w = ∇ρ̂(Ĵ) (`RewardRefit.weights`)", "reward/refit.py", "weights"),
    ("  the numpy copy of the new reward (`_publish`)", "wrappers/online.py", "_publish"),
]  # fmt: skip


def refit_profile_part(env_id: str, spec_path: str, steps: int) -> list[str]:
    """cProfile of the default wrapped env on random steps: where a default refit's time goes
    (cumulative seconds of the named calls; cProfile's own overhead inflates every Python call,
    so read the shares, not the seconds)."""
    import cProfile
    import pstats

    env = metricwrap.wrap(gym.make(env_id), load_spec(ROOT / spec_path))
    actions = random_actions(env.action_space, steps)
    profiler = cProfile.Profile()
    profiler.enable()
    time_steps(env, actions)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    comp = env.online.component
    lines = [
        "",
        f"## Where a default refit's time goes ({env_id}, `{spec_path}`, {steps:,} random "
        "steps, cProfile)",
        "",
        f"{env.online.refits} fits, {comp.gradient_steps} gradient steps. Cumulative seconds "
        "of each call over the run and its share of the wrapped steps' time (cProfile "
        "inflates every Python call: read the shares).",
        "",
        "| part | calls | s | share |",
        "|---|---:|---:|---:|",
    ]
    total = None
    for label, path, name in REFIT_CALLS:
        found = [
            (v[3], v[1])
            for (file, _, fn), v in stats.items()
            if fn == name and file.replace("\\", "/").endswith(path)
        ]  # the outermost of nested calls of one name (gymnasium's wrappers) has the most time
        seconds, calls = max(found, default=(0.0, 0))
        total = total or seconds
        lines.append(f"| {label} | {calls:,} | {seconds:.3f} | {seconds / total:.0%} |")
    print("\n".join(lines), flush=True)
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
    p.add_argument("--part", choices=["step", "refit-profile", "sb3", "all"], default="all")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--sb3-steps", type=int, default=20_480)
    p.add_argument("--modes", default=",".join(MODES), help="refit modes, comma-separated")
    p.add_argument("--envs", default=",".join(SB3_ENVS), help="SB3 envs, comma-separated")
    p.add_argument("--budgets", default="4,6", help="refit budgets timed beside the default")
    p.add_argument("--seeds", type=int, default=5, help="seeds of the fit quality part")
    p.add_argument("--rows", default="64", help="rows per trajectory timed beside the default")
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
        budgets = [float(b) for b in args.budgets.split(",") if b]
        rows = [int(r) for r in args.rows.split(",") if r]
        parts += step_part(args.repeats, budgets, rows)
        parts += quality_part(args.seeds, budgets, rows)
        parts += refit_profile_part("Reacher-v5", "specs/reacher.yaml", 5_000)
        parts += refit_profile_part("Acrobot-v1", "bench/suite/acrobot_risk.yaml", 10_000)
        parts += profile_part("specs/reacher.yaml") + profile_part("specs/reacher_fairness.yaml")
    if args.part == "refit-profile":
        parts += refit_profile_part("Reacher-v5", "specs/reacher.yaml", 5_000)
        parts += refit_profile_part("Acrobot-v1", "bench/suite/acrobot_risk.yaml", 10_000)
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
