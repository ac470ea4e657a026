"""The candidates' PPO updates stacked into one computation (`agents/ppo/stacked.py`) leave every
number of the sequential updates unchanged, bit for bit: parameters, Adam's state, diagnostics,
normaliser, generators, schedules."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box, Discrete

from metricwrap.agents import PPOAgent, PPOConfig
from metricwrap.agents.ppo import stacked
from metricwrap.agents.protocol import update_each
from metricwrap.data.runner import StepResult


class NoiseRunner:
    """N envs of `obs_dim` Gaussian observations and a reward of the action's first entry;
    episodes of `horizon` steps (same-step autoreset)."""

    def __init__(self, obs_dim: int, action_space, num_envs: int = 2, horizon: int = 37) -> None:
        self.num_envs, self.horizon = num_envs, horizon
        self.single_observation_space = Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.single_action_space = action_space
        self.rng = np.random.default_rng(0)
        self.obs = self._draw()
        self.t = np.zeros(num_envs, dtype=int)
        self.episode_start = np.ones(num_envs, dtype=bool)

    def _draw(self) -> np.ndarray:
        return self.rng.normal(size=(self.num_envs, self.single_observation_space.shape[0])).astype(
            np.float32
        )

    def step(self, actions: np.ndarray, phase: str = "train") -> StepResult:
        reward = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)[:, 0]
        self.t += 1
        truncated = self.t >= self.horizon
        self.t[truncated] = 0
        final = self._draw()
        self.obs = final.copy()
        self.episode_start = truncated.copy()
        done = np.zeros(self.num_envs, dtype=bool)
        return StepResult(final.copy(), final, reward, done, truncated)


def rho_hat(x: torch.Tensor) -> torch.Tensor:
    """A concave ρ̂ over D = 2: its gradient weights differ per state of Ĵ."""
    return torch.log1p(x[..., 0].exp()) - 0.5 * x[..., 1].square()


BOX = Box(-1.0, 1.0, (3,), np.float32)
CASES = {
    # the default shape of a MuJoCo spec: 64×64 tanh, minibatch 128, half-windows of 1,024
    "gaussian": dict(obs_dim=11, space=BOX, config={}),
    "squashed": dict(obs_dim=11, space=BOX, config={"distribution": "squashed"}),
    "beta": dict(obs_dim=5, space=BOX, config={"distribution": "beta", "hidden_sizes": [32]}),
    "categorical": dict(obs_dim=4, space=Discrete(3), config={"activation": "relu"}),
    # tiny layers (a 1-wide input and output), where bmm and mm sum differently
    "tiny": dict(
        obs_dim=1,
        space=Box(-2.0, 2.0, (1,), np.float32),
        config={"hidden_sizes": [16], "minibatch_size": 16, "num_steps": 64},
    ),
    # two Adam groups, σ scheduled (log σ without a gradient), learning rates annealed
    "groups_and_schedules": dict(
        obs_dim=6,
        space=BOX,
        config={
            "actor": {"state_lr_scale": 0.25},
            "log_std_anneal": {"end": -1.0, "steps": 10_000},
            "lr_anneal": {"end": 0.1, "steps": 10_000},
        },
    ),
}


def trained_agent(case: dict, warm: int) -> tuple[PPOAgent, NoiseRunner]:
    """An agent after `warm` updates (0: Adam has no state yet) and its runner."""
    runner = NoiseRunner(case["obs_dim"], case["space"])
    config = PPOConfig(**{"num_steps": 512, **case["config"]})
    agent = PPOAgent(runner.single_observation_space, case["space"], 2, config, seed=3)
    for _ in range(warm):
        rollout = agent.collect(runner)
        agent.update(rollout, rewards_for(rollout, 99), rho_hat)
    return agent, runner


def rewards_for(rollout, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(rollout.num_steps, rollout.num_envs, 2, generator=g)


def snapshot(agent: PPOAgent) -> dict:
    """Every number an update changes."""
    state = agent.state_dict()
    return {
        "actor": state["actor"],
        "critic": state["critic"],
        "actor_optimizer": state["actor_optimizer"]["state"],
        "critic_optimizer": state["critic_optimizer"]["state"],
        "lrs": [
            g["lr"]
            for g in agent.actor_optimizer.param_groups + agent.critic_optimizer.param_groups
        ],
        "normalizer": state["obs_normalizer"],
        "rng": state["rng"],
        "trained_steps": state["trained_steps"],
    }


def assert_identical(a, b, path: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            assert_identical(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_identical(x, y, f"{path}/{i}")
    elif isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        assert torch.equal(a, b), f"{path}: max difference {(a.double() - b.double()).abs().max()}"
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, path


def candidates_both_ways(case: dict, warm: int, count: int = 4):
    """`count` clones of one agent updated on half-windows of its last rollout, one after
    another and stacked: (sequential agents, their stats, stacked agents, their stats)."""
    agent, runner = trained_agent(case, warm)
    rollout = agent.collect(runner)
    half = rollout.num_steps // 2
    starts = [0, 7, half - 3, half][:count]
    parts = [rollout.window(s, half) for s in starts]
    rewards = [rewards_for(p, 10 + k) for k, p in enumerate(parts)]
    one_by_one = [agent.clone(seed=100 + k) for k in range(count)]
    seq_stats = [a.update(p, r, rho_hat) for a, p, r in zip(one_by_one, parts, rewards)]
    together = [agent.clone(seed=100 + k) for k in range(count)]
    assert stacked.stackable(together, parts)
    stacked_stats = update_each(together, parts, rewards, rho_hat)
    return one_by_one, seq_stats, together, stacked_stats


@pytest.mark.parametrize("warm", [0, 2])
@pytest.mark.parametrize("name", list(CASES))
def test_stacked_candidates_equal_sequential_updates_bit_for_bit(name, warm):
    one_by_one, seq_stats, together, stacked_stats = candidates_both_ways(CASES[name], warm)
    for a, b in zip(one_by_one, together):
        assert_identical(snapshot(a), snapshot(b))
    assert seq_stats == stacked_stats
    # the candidates did learn different things (their own windows and minibatch orders)
    first, second = (torch.cat([p.flatten() for p in a.actor.parameters()]) for a in together[:2])
    assert not torch.equal(first, second)
    # and the agents act on after the update as their sequential twins do
    obs = np.random.default_rng(1).normal(size=(5, CASES[name]["obs_dim"])).astype(np.float32)
    for a, b in zip(one_by_one, together):
        np.testing.assert_array_equal(
            a.act(obs, deterministic=True), b.act(obs, deterministic=True)
        )


def test_where_stacking_does_not_apply_the_updates_run_one_after_another(monkeypatch):
    """Early stopping on the KL stops each candidate at its own step; per-agent credit and a
    shared actor have their own log-probabilities; windows of different sizes cannot stack.
    Each then updates one after another, with the same numbers as `update`."""
    calls = []
    monkeypatch.setattr(stacked, "_Stack", lambda agents: calls.append(agents))
    agent, runner = trained_agent(CASES["gaussian"], 1)
    rollout = agent.collect(runner)
    parts = [rollout.window(0, 256), rollout.window(10, 256)]
    assert stacked.stackable([agent.clone(), agent.clone()], parts)
    refused = {
        "target_kl": PPOConfig(num_steps=512, target_kl=0.01),
        "per_agent": PPOConfig(num_steps=512, per_agent=True),
        "shared actor": PPOConfig(num_steps=512, actor={"shared": True}),
    }
    for why, config in refused.items():
        runner = NoiseRunner(6, BOX)
        a = PPOAgent(runner.single_observation_space, BOX, 2, config, seed=0)
        ro = a.collect(runner)
        windows = [ro.window(0, 256), ro.window(10, 256)]
        assert not stacked.stackable([a.clone(), a.clone()], windows), why
    assert not stacked.stackable([agent.clone(), agent.clone()], [parts[0], rollout.window(0, 100)])
    assert not stacked.stackable([agent.clone()], parts[:1])  # one candidate: nothing to stack
    # a refused set runs `update` per agent: the same numbers as calling it directly
    config = PPOConfig(num_steps=512, target_kl=0.01)
    runner = NoiseRunner(6, BOX)
    a = PPOAgent(runner.single_observation_space, BOX, 2, config, seed=0)
    ro = a.collect(runner)
    windows = [ro.window(0, 256), ro.window(10, 256)]
    direct, through = [a.clone(seed=k) for k in range(2)], [a.clone(seed=k) for k in range(2)]
    expected = [c.update(w, rewards_for(w, 0), rho_hat) for c, w in zip(direct, windows)]
    assert update_each(through, windows, [rewards_for(w, 0) for w in windows], rho_hat) == expected
    for x, y in zip(direct, through):
        assert_identical(snapshot(x), snapshot(y))
    assert calls == []  # the stack was never built


SPEC = """\
env: {id: Pendulum-v1, max_episode_steps: 50}
metric: {catalog: standard_rl, set_size: 2}
reward: {hidden_sizes: [8], updates: 4, decompose: learned}
outer: {batch_sets: 2, extra_sets: 1, candidates: 4, replay_capacity: 32, initial_trajectories: 4}
agent: {params: {num_steps: 100, hidden_sizes: [16, 16], update_epochs: 2, minibatch_size: 25}}
train: {total_steps: 1500, eval_every: 100000, eval_sets: 1}
"""


def metrics_rows(tmp_path, name: str) -> list[dict]:
    import csv

    from metricwrap.loader import load_spec_text
    from metricwrap.train import train

    result = train(load_spec_text(SPEC), seed=0, run_dir=tmp_path / name, progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        return [
            {
                k: v
                for k, v in row.items()
                if not k.startswith("time/") and k not in ("wall_time", "fps")
            }
            for row in csv.DictReader(fh)
        ]


def test_lr4gpm_trains_the_same_run_with_the_candidates_stacked_or_not(tmp_path, monkeypatch):
    """A whole LR4GPM run — reward fits, candidates, races, kept policies — gives the same
    metrics.csv whether the backend stacks its candidates' updates or updates them one after
    another (the protocol's fallback, with ``update_each`` taken away)."""
    built = []
    real = stacked._Stack
    monkeypatch.setattr(stacked, "_Stack", lambda agents: built.append(len(agents)) or real(agents))
    together = metrics_rows(tmp_path, "stacked")
    assert built and min(built) >= 2  # the candidates spawned went through the stack
    monkeypatch.delattr(PPOAgent, "update_each")
    built.clear()
    one_by_one = metrics_rows(tmp_path, "sequential")
    assert built == []
    assert len(together) == len(one_by_one) > 3
    assert together == one_by_one
