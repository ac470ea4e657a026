"""Is the reward fit the bottleneck, and does randomized return decomposition help?

Fills 𝔅 with episodes of Reacher-v5 and Hopper-v5 from a mixture of behaviours (uniform random
actions and random linear policies a = clip(g·W s + noise) of several gains g, so that returns
spread), fits r_ψ and ρ̂ with the env's spec (specs/reacher.yaml, specs/hopper.yaml) under
``reward.fit_loss: sets`` (the paper's loss) and ``rrd`` settings, and reports the fit error
on sets of *held-out* episodes of the same mixture, never trained on:

    err = 1/S Σ_B ((ρ(mean_B ν) − ρ̂(mean_B R_ψ)) / σ)²       (the logged reward/heldout)

with σ the spread of the held-out set scores (err = 1: no better than predicting the mean),
beside the same error on random sets of the training episodes (the generalisation gap).

    nice -n 10 .venv/bin/python -m bench.reward_fit --seeds 2 --steps 640
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from datetime import datetime, timezone

import gymnasium as gym
import numpy as np
import torch

from bench.provenance import ROOT, git_commit, machine
from metricwrap.data.replay import TrajectoryBuffer
from metricwrap.data.trajectory import Trajectory
from metricwrap.loader import load_spec, resolve
from metricwrap.plan import Plan
from metricwrap.reward.loop import RewardLoop
from metricwrap.spec import Spec

ENVS = {"Reacher-v5": "specs/reacher.yaml", "Hopper-v5": "specs/hopper.yaml"}
GAINS = (None, 0.3, 1.0, 3.0)  # None: uniform random actions
CONFIGS: list[tuple[str, dict]] = [
    ("sets", {"fit_loss": "sets"}),
    *[
        (f"rrd K={k} λ={w:g}", {"fit_loss": "rrd", "rrd": {"subsequence": k, "weight": w}})
        for k in (8, 32)
        for w in (0.3, 1.0)
    ],
]


def episodes(env_id: str, count: int, seed: int) -> list[Trajectory]:
    """``count`` episodes, the behaviours of GAINS in turn, each with its own random W."""
    env = gym.make(env_id)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    out = []
    for k in range(count):
        gain = GAINS[k % len(GAINS)]
        w = rng.normal(size=(act_dim, obs_dim)) / np.sqrt(obs_dim)
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        rows: dict[str, list] = {f: [] for f in ("obs", "next_obs", "action", "reward")}
        done = False
        while not done:
            noise = rng.uniform(low, high)
            a = noise if gain is None else np.clip(gain * w @ obs + 0.3 * noise, low, high)
            nxt, r, term, trunc, _ = env.step(a.astype(np.float32))
            for f, v in zip(rows, (obs, nxt, a, r), strict=True):
                rows[f].append(v)
            obs, done = nxt, term or trunc
        fields = {
            f: np.asarray(v, np.float32 if f != "reward" else np.float64) for f, v in rows.items()
        }
        fields["terminated"] = np.zeros(len(fields["reward"]), bool)
        fields["terminated"][-1] = term
        fields["truncated"] = np.zeros(len(fields["reward"]), bool)
        fields["truncated"][-1] = trunc
        out.append(Trajectory(fields, np.asarray(obs, np.float32)))
    env.close()
    return out


def plan_with(path: str, reward: dict) -> Plan:
    data = load_spec(ROOT / path).model_dump()
    data["reward"].update(reward)
    return resolve(Spec.model_validate(data))


def set_errors(loop: RewardLoop, buffer: TrajectoryBuffer, seed: int, num_sets: int = 256):
    """The fit term on ``num_sets`` random sets of ``buffer``, σ their own spread."""
    rng = np.random.default_rng(seed)
    sets = buffer.sample_sets(rng, num_sets, loop.metric.set_size)
    sigma = float(loop.metric.rho(buffer.nus[sets].mean(axis=1)).std())
    return loop.learner.set_error(buffer, sets, sigma)


def measure(env_id: str, seed: int, steps: int, train: int, test: int) -> list[dict]:
    train_eps = episodes(env_id, train, seed)
    test_eps = episodes(env_id, test, 10_000 + seed)
    rows = []
    for name, reward in CONFIGS:
        plan = plan_with(ENVS[env_id], reward)
        env = gym.make(env_id)
        loop = RewardLoop(
            plan.reward, env.observation_space, env.action_space, learner_seed=seed, rng_seed=seed
        )
        held = RewardLoop(plan.reward, env.observation_space, env.action_space)
        loop.buffer = TrajectoryBuffer(train)
        held.buffer = TrajectoryBuffer(test)
        loop.add([Trajectory(t.fields, t.final_obs) for t in train_eps])
        held.add([Trajectory(t.fields, t.final_obs) for t in test_eps], observe=False)
        t0 = time.perf_counter()
        for _ in range(-(-steps // plan.reward.settings.updates)):  # ⌈steps / H⌉ fits
            stats = loop.fit()
        rows.append(
            {
                "env": env_id,
                "seed": seed,
                "config": name,
                "heldout": set_errors(loop, held.buffer, seed),
                "train": set_errors(loop, loop.buffer, seed),
                "fit": stats.fit,
                "seconds": time.perf_counter() - t0,
            }
        )
        print(rows[-1], flush=True)
    return rows


def report(rows: list[dict], args: argparse.Namespace, lengths: dict) -> str:
    cmd = "nice -n 10 .venv/bin/python -m bench.reward_fit " + shlex.join(sys.argv[1:])
    lines = [
        "# Reward fit: held-out error of `reward.fit_loss: sets` vs `rrd`",
        "",
        f"- command: `{cmd}`",
        f"- commit: {git_commit('metricwrap', 'bench/reward_fit.py')}",
        f"- date: {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC",
        f"- machine: {machine()}",
        f"- data per seed: {args.train} training and {args.test} held-out episodes, behaviours "
        "in turn: uniform random actions, random linear policies of gain 0.3, 1, 3 (mean "
        + ", ".join(f"{k} {v:.0f}" for k, v in lengths.items())
        + " steps per episode)",
        f"- fit: ⌈{args.steps} / H⌉ × `RewardLoop.fit` (H gradient steps each; H, n_B, K, "
        "learning rate, ρ̂ family from the env's spec), then the fit term on 256 random sets "
        "of n_η episodes",
        "",
        "Error = mean ((ρ(mean ν) − ρ̂(mean R_ψ))/σ)² over sets, σ the spread of those sets' "
        "true scores: 1 is no better than predicting the mean, 0 is exact. Mean ± s.e. over "
        "seeds.",
        "",
        "| env | config | held-out error | training-set error | last fit term | seconds |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for env_id in ENVS:
        for name, _ in CONFIGS:
            sel = [r for r in rows if r["env"] == env_id and r["config"] == name]
            if not sel:
                continue

            def ms(key, sel=sel):
                v = np.array([r[key] for r in sel])
                se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
                return f"{v.mean():.4f} ± {se:.4f}"

            secs = np.mean([r["seconds"] for r in sel])
            lines.append(
                f"| {env_id} | {name} | {ms('heldout')} | {ms('train')} | {ms('fit')} | "
                f"{secs:.1f} |"
            )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--steps", type=int, default=640, help="reward gradient steps (≥)")
    parser.add_argument("--train", type=int, default=256)
    parser.add_argument("--test", type=int, default=128)
    parser.add_argument("--envs", nargs="*", default=list(ENVS))
    parser.add_argument("--configs", nargs="*", default=[name for name, _ in CONFIGS])
    parser.add_argument("--out", default="bench/results/reward_fit.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    CONFIGS[:] = [c for c in CONFIGS if c[0] in args.configs]
    rows, lengths = [], {}
    for env_id in args.envs:
        lengths[env_id] = np.mean([t.length for t in episodes(env_id, 16, 99)])
        for seed in range(args.seeds):
            rows += measure(env_id, seed, args.steps, args.train, args.test)
    text = report(rows, args, lengths)
    (ROOT / args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
