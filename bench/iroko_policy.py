"""What a trained Iroko policy does: its deterministic per-host rates over a few episodes,
against the backlog and link load on each host's paths — for the results notes.

    .venv/bin/python -m bench.iroko_policy RUN [--episodes 5]

RUN is a run directory with ``policy.pt`` whose env is ``metricwrap/Iroko-v0``. The first 10
intervals of each episode (the ramp from the lowest rate) are left out of the statistics.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from metricwrap.envs.iroko import IrokoEnv
from metricwrap.evaluation import load_run_agent
from metricwrap.loader import load_plan

WARM_UP = 10  # intervals left out at the start of each episode


def rollout(run: Path, episodes: int) -> dict[str, np.ndarray]:
    """Per host-step: rate, and its paths' largest backlog and bw_tx (read from a second env
    with the hosts view, fed the same actions)."""
    plan = load_plan(run / "spec.yaml")
    env = IrokoEnv(**plan.spec.env.kwargs)
    agent = load_run_agent(run, plan, env.observation_space, env.action_space)
    hosts = IrokoEnv(**{**plan.spec.env.kwargs, "observation": "hosts", "flow_matrix": False})
    features = list(env.config.state_features)
    out: dict[str, list] = {"rate": [], "backlog": [], "bw_tx": []}
    for episode in range(episodes):
        obs, _ = env.reset(seed=100 + episode)
        view, _ = hosts.reset(seed=100 + episode)
        for t in range(env.config.num_steps):
            action = agent.act(obs, deterministic=True)
            if t >= WARM_UP:
                blocks = view.reshape(env.num_hosts, -1)
                out["rate"].append(np.clip(action, env.action_space.low, 1.0))
                for name in ("backlog", "bw_tx"):
                    column = 1 + features.index(name) if name in features else None
                    out[name].append(
                        blocks[:, column] if column else np.full(env.num_hosts, np.nan)
                    )
            obs, *_ = env.step(action)
            view, *_ = hosts.step(action)
    return {key: np.asarray(value).ravel() for key, value in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--episodes", type=int, default=5)
    args = ap.parse_args()
    d = rollout(args.run, args.episodes)
    rate, backlog, load = d["rate"], d["backlog"], d["bw_tx"]
    lo, hi = np.percentile(rate, [10, 90])
    print(f"{args.run}: {args.episodes} episodes, deterministic actions, intervals {WARM_UP}+")
    print(f"rate: mean {rate.mean():.3f}, 10th-90th percentile {lo:.3f}-{hi:.3f}")
    print(f"host-steps with a backlog on their paths: {np.mean(backlog > 0):.1%}")
    print(f"corr(rate, paths' largest bw_tx) = {np.corrcoef(rate, load)[0, 1]:.2f}")


if __name__ == "__main__":
    main()
