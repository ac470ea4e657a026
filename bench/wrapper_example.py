"""The wrapper example of the README and docs/wrappers.md, measured: Stable-Baselines3 SAC on
``metricwrap.wrap`` against the same SAC on the env's own reward and ``metricwrap train``, and
SB3 PPO on the wrapped env against ``metricwrap train`` (the target: ≥ 0.9×).

    .venv/bin/python -m bench.wrapper_example --seeds 0,1,2            # every arm, then the page
    .venv/bin/python -m bench.wrapper_example --arms sb3_wrapped --seeds 1
    .venv/bin/python -m bench.wrapper_example --report                 # the page from the runs

Arms (every env step counted, the wrapper's warm-up among them), at ``--short-steps``:

- ``sb3_wrapped``: the example's code (between the ``example`` markers below, which
  tests/test_docs.py finds verbatim in the README and docs/wrappers.md): SB3 SAC, its
  defaults, on the wrapped env with the default refits;
- ``sb3_raw``: the same SAC on the raw env's own reward (Pendulum's
  −(θ² + 0.1 θ̇² + 0.001 u²)), no wrapper;
- ``metricwrap_short``: ``metricwrap train`` on the same spec (``metricwrap.train``);

and at ``--steps``: ``ppo_wrapped`` (SB3 PPO, part of rl-zoo's Pendulum settings, on the
wrapped env, every refit the trainer's full fit), ``ppo_raw`` (the same PPO on the env's reward),
``zoo_wrapped`` (SB3 PPO at RL-Zoo's published Pendulum-v1 hyperparameters, gSDE included, on
the wrapped env at the wrapper's defaults, no warm-up: what a user takes), ``zoo_raw`` (the same
PPO on the env's reward) and ``metricwrap``.

Every final policy is scored alike: ρ(mean ν) over ``--episodes`` fresh episodes
(``metricwrap.score_policy``, seeds 1000…), the policy's mode (deterministic). Each run writes
``bench/runs/wrapper_example/<arm>/seed<k>/``: ``metrics.csv`` (the metric every ``--eval-every``
steps, same scorer, 10 episodes; for ``metricwrap``, the run's own evaluations) and
``result.json``; a run with a ``result.json`` is skipped, so the command resumes seed by seed.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import metricwrap
from bench.curves import FIELDS, aggregate
from bench.provenance import git_commit, machine

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "bench/runs/wrapper_example"
PAGE = ROOT / "bench/results/wrapper_example.md"
SPEC = "specs/pendulum_hybrid.yaml"
ARMS = (
    "sb3_wrapped",
    "sb3_raw",
    "metricwrap_short",
    "ppo_wrapped",
    "ppo_raw",
    "zoo_wrapped",
    "zoo_raw",
    "metricwrap",
)
SHORT = ("sb3_wrapped", "sb3_raw", "metricwrap_short")  # the example's budget, --short-steps
WARM_UP = 10 * 200  # the example's random steps before SAC learns (in its budget)
PPO_WARM_UP = 40 * 200
MEASURED = ("bench/wrapper_example.py", SPEC, "metricwrap", "agents")


def sb3_wrapped(seed: int, steps: int, callback) -> tuple:
    """The README's example, with the bench's seed, budget and evaluation callback."""
    total_steps = steps
    # example:start
    import gymnasium as gym
    from stable_baselines3 import SAC

    import metricwrap
    from metricwrap.sb3 import MetricCallback

    env = metricwrap.wrap(gym.make("Pendulum-v1"), "specs/pendulum_hybrid.yaml", seed=seed)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    for _ in range(WARM_UP):  # 10 random episodes: r_ψ's first fits see varied actions
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    model = SAC("MlpPolicy", env, learning_starts=0, seed=seed)
    model.learn(total_steps - WARM_UP, callback=[MetricCallback(), callback])
    # example:end
    return model, env


def sb3_raw(seed: int, steps: int, callback) -> tuple:
    """The same SAC on the env's own reward."""
    from stable_baselines3 import SAC

    env = gym.make("Pendulum-v1")
    model = SAC("MlpPolicy", env, learning_starts=0, seed=seed)
    model.learn(steps, callback=callback)
    return model, env


def ppo_wrapped(seed: int, steps: int, callback) -> tuple:
    """SB3 PPO (rl-zoo's Pendulum settings) on the wrapped env, each refit the trainer's full
    fit, after 40 random episodes: the issue's target arm (≥ 0.9× ``metricwrap train``)."""
    from stable_baselines3 import PPO

    env = metricwrap.wrap(
        gym.make("Pendulum-v1"), "specs/pendulum_hybrid.yaml", seed=seed, refit_budget=None
    )
    env.action_space.seed(seed)
    env.reset(seed=seed)
    for _ in range(PPO_WARM_UP):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    model = PPO(
        "MlpPolicy", env, n_steps=1024, gamma=0.9, learning_rate=1e-3, ent_coef=0.0, seed=seed
    )
    model.learn(steps - PPO_WARM_UP, callback=callback)
    return model, env


def ppo_raw(seed: int, steps: int, callback) -> tuple:
    """The same PPO on the env's own reward."""
    from stable_baselines3 import PPO

    env = gym.make("Pendulum-v1")
    model = PPO(
        "MlpPolicy", env, n_steps=1024, gamma=0.9, learning_rate=1e-3, ent_coef=0.0, seed=seed
    )
    model.learn(steps, callback=callback)
    return model, env


#: RL-Zoo's published PPO hyperparameters for Pendulum-v1 (rl-baselines3-zoo, hyperparams/
#: ppo.yml), its 4 envs × 1,024 steps per update taken as one env's 4,096 (one wrapper, one
#: learned reward); batch size and everything else at SB3's defaults, as there
ZOO_PPO = dict(
    n_steps=4 * 1024,
    gae_lambda=0.95,
    gamma=0.9,
    n_epochs=10,
    ent_coef=0.0,
    learning_rate=1e-3,
    clip_range=0.2,
    use_sde=True,
    sde_sample_freq=4,
)


def zoo_wrapped(seed: int, steps: int, callback) -> tuple:
    """SB3 PPO at RL-Zoo's Pendulum settings on the wrapped env, the wrapper at its defaults
    (what a user takes: no warm-up, the default refits)."""
    from stable_baselines3 import PPO

    env = metricwrap.wrap(gym.make("Pendulum-v1"), "specs/pendulum_hybrid.yaml", seed=seed)
    model = PPO("MlpPolicy", env, seed=seed, **ZOO_PPO)
    model.learn(steps, callback=callback)
    return model, env


def zoo_raw(seed: int, steps: int, callback) -> tuple:
    """The same PPO on the env's own reward."""
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=seed, **ZOO_PPO)
    model.learn(steps, callback=callback)
    return model, model.env


def _evaluator(spec, every: int, rows: list, episodes: int = 10):
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluate(BaseCallback):
        """The metric of the policy's mode every ``every`` env steps of the run."""

        def __init__(self, offset: int) -> None:
            super().__init__()
            self.offset = offset  # env steps spent before learn() (the wrapper's warm-up)

        def _on_step(self) -> bool:
            done = self.offset + self.num_timesteps
            if done // every > len(rows):
                rows.append((done, score(spec, self.model, episodes)))
            return True

    return Evaluate


def score(spec, model, episodes: int) -> float:
    return metricwrap.score_policy(
        spec, lambda o: model.predict(o, deterministic=True)[0], episodes=episodes, seed=1000
    )


def run_one(arm: str, seed: int, steps: int, every: int, episodes: int) -> dict:
    out = RUNS / arm / f"seed{seed}"
    done = out / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    spec = metricwrap.load_spec(ROOT / SPEC)
    start = time.perf_counter()
    if arm.startswith("metricwrap"):
        run = metricwrap.train(
            ROOT / SPEC, seed=seed, run_dir=out / "run", progress=False, train__total_steps=steps
        )
        act = lambda o: run.act(o, deterministic=True)  # noqa: E731
        final = metricwrap.score_policy(spec, act, episodes=episodes, seed=1000)
        (out / "metrics.csv").write_text((run.run_dir / "metrics.csv").read_text())
        env_steps, extra = run.env_steps, {"own_final_metric": run.final_metric}
    else:
        rows: list[tuple[int, float]] = []
        offset = {"sb3_wrapped": WARM_UP, "ppo_wrapped": PPO_WARM_UP}.get(arm, 0)
        callback = _evaluator(spec, every, rows)(offset)
        run_arm = {
            "sb3_wrapped": sb3_wrapped,
            "sb3_raw": sb3_raw,
            "ppo_wrapped": ppo_wrapped,
            "ppo_raw": ppo_raw,
            "zoo_wrapped": zoo_wrapped,
            "zoo_raw": zoo_raw,
        }[arm]
        model, env = run_arm(seed, steps, callback)
        final = score(spec, model, episodes)
        env_steps = offset + model.num_timesteps
        extra = {}
        if arm.endswith("_wrapped"):
            extra = {"refits": env.online.refits, "weights": env.online.weights.tolist()}
        with open(out / "metrics.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["env_steps", "metric"])
            writer.writerows([(0, "")] + [(s, f"{m:.6g}") for s, m in rows])
    result = {
        "arm": arm,
        "seed": seed,
        "metric": final,
        "env_steps": int(env_steps),
        "wall_s": round(time.perf_counter() - start, 1),
        "commit": git_commit(*MEASURED),
        **extra,
    }
    done.write_text(json.dumps(result, indent=1) + "\n")
    return result


def _mean_se(values: list[float]) -> str:
    v = np.asarray(values, dtype=float)
    se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
    return f"{v.mean():.3f} ± {se:.3f}"


def _commits(results: list[dict]) -> str:
    """The commits the runs were made at (+: with uncommitted changes)."""
    seen = []
    for r in results:
        mark = r["commit"].split()[0] + ("+" if "uncommitted" in r["commit"] else "")
        if mark not in seen:
            seen.append(mark)
    return ", ".join(seen)


def report(command: str, load: str) -> None:
    results = {
        arm: [json.loads(p.read_text()) for p in sorted((RUNS / arm).glob("seed*/result.json"))]
        for arm in ARMS
    }
    lines = [
        "# The wrapper example: SB3 PPO on `metricwrap.wrap` against the raw reward and "
        "`metricwrap train`",
        "",
        f"- command: `{command}`",
        f"- commit: {git_commit(*MEASURED)} (each run's own in the runs' result.json)",
        f"- date: {dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"- machine: {machine()}",
        f"- load average at the start (1 / 5 / 15 min): {load}",
        f"- spec: [`{SPEC}`](../../{SPEC})",
        "",
        "| arm | seeds | env steps | final ρ (mean ± s.e.) | per seed | wall s (mean) | "
        "measured at |",
        "|---|---:|---:|---:|---|---:|---|",
    ]
    for arm, rs in results.items():
        if not rs:
            continue
        lines.append(
            f"| {arm} | {len(rs)} | {int(np.mean([r['env_steps'] for r in rs])):,} | "
            f"{_mean_se([r['metric'] for r in rs])} | "
            f"{', '.join(f'{m:.3f}' for m in (r['metric'] for r in rs))} | "
            f"{np.mean([r['wall_s'] for r in rs]):.0f} | {_commits(rs)} |"
        )
    rows = aggregate(RUNS.parent, [f"wrapper_example/{arm}" for arm in ARMS])
    rows = [r for r in rows if not r["arm"].endswith("/run")]  # metricwrap: seed<k>/metrics.csv
    curves = PAGE.with_suffix(".curves.csv")
    with open(curves, "w", newline="") as fh:
        writer = csv.DictWriter(fh, FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    text = "\n".join(lines) + "\n"
    marker = "\n## Reading\n"
    if PAGE.exists() and marker in PAGE.read_text():
        text += marker + PAGE.read_text().split(marker, 1)[1]
    PAGE.write_text(text)
    print(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arms", default=",".join(ARMS))
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--steps", type=int, default=60_000, help="the PPO arms' budget")
    parser.add_argument("--short-steps", type=int, default=20_000, help="the SAC example's")
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--report", action="store_true", help="only write the page")
    args = parser.parse_args()
    load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    if not args.report:
        for seed in [int(s) for s in args.seeds.split(",")]:
            for arm in args.arms.split(","):
                short = arm in SHORT
                steps = args.short_steps if short else args.steps
                every = args.eval_every // 2 if short else args.eval_every
                r = run_one(arm, seed, steps, every, args.episodes)
                print(json.dumps(r), flush=True)
    report(
        ".venv/bin/python -m bench.wrapper_example --seeds 0,1,2 "
        f"--steps {args.steps} --short-steps {args.short_steps}",
        load,
    )


if __name__ == "__main__":
    main()
