"""Stable-Baselines3 PPO, unchanged, trained on a reward learned from a declared metric.

The metric is one Pendulum's own reward does not express: spin as fast as you can,
ν = mean_t |θ̇_t| (obs[2] is θ̇), ρ = identity. The wrapper learns r_ψ from whole episodes
as SB3 plays them and hands SB3 the scalar w · r_ψ(s, a).

    python examples/sb3_ppo.py --steps 20000            # about 20 s on 2 cores
    python examples/sb3_ppo.py --spec my.yaml --env Reacher-v5
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import torch
from stable_baselines3 import PPO

import metricwrap
from metricwrap.loader import load_spec_text

SPIN = """
env: {id: Pendulum-v1}
metric:
  components: {spin: "mean(abs(obs[2]))"}
  aggregator: "spin"
  set_size: 2
reward: {updates: 16, gamma: 0.99}   # γ of the learned returns: match the learner's
outer: {batch_sets: 8, extra_sets: 4, replay_capacity: 64}
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", help="a YAML spec (default: the spin metric)")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="sb3_metric", help="prefix of the saved files")
    args = parser.parse_args()
    torch.set_num_threads(1)  # small networks: more threads only contend (10x slower here)

    spec = metricwrap.load_spec(args.spec) if args.spec else load_spec_text(SPIN, "spin.yaml")
    env = metricwrap.wrap(gym.make(spec.env.id), spec, refit_every=5, seed=args.seed)
    model = PPO("MlpPolicy", env, n_steps=1024, batch_size=64, gamma=0.99, seed=args.seed)

    space = gym.make(spec.env.id).action_space
    space.seed(args.seed)
    before = metricwrap.score_policy(spec, lambda o: space.sample())
    print(f"random policy:  metric = {before:.3f}")
    model.learn(args.steps)
    policy = lambda o: model.predict(o, deterministic=True)[0]  # noqa: E731
    print(
        f"trained policy: metric = {metricwrap.score_policy(spec, policy):.3f} "
        f"({env.online.refits} reward refits, w = {env.online.weights.round(3)})"
    )

    # The reward learning state goes next to the learner's checkpoint; to resume, wrap a new env
    # with the same spec, env.load(...) and PPO.load(..., env=env).
    model.save(f"{args.out}_policy")
    env.save(f"{args.out}_reward.pt")
    print(f"saved {args.out}_policy.zip and {args.out}_reward.pt")


if __name__ == "__main__":
    main()
