"""The rsl_rl backend: the VecEnv adapter on a toy env, the chain-rule weights and Ĵ, copies,
checkpoints, the optional import, and one short real training run through the trainer."""

from __future__ import annotations

import csv
import doctest
import io
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from metricwrap.agents import AgentBackend, RolloutAgent, registry
from metricwrap.agents.rsl_rl import BACKEND, MissingExtraError, RslRlAgent, RslRlConfig
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.errors import UserError
from metricwrap.reward.source import EnvReward

pytest.importorskip("rsl_rl")
from metricwrap.agents.rsl_rl_env import (  # needs rsl-rl: after the skip
    UNLIMITED_EPISODE_LENGTH,
    RunnerVecEnv,
    _max_episode_length,
)

GAMMA = 0.5


class CountEnv(gym.Env):
    """obs = [t, 10·id]; reward = the action; terminates at t = `terminate_at` if given."""

    observation_space = Box(-100.0, 100.0, (2,), np.float32)
    action_space = Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, ident: int, terminate_at: int | None = None) -> None:
        self.ident, self.terminate_at, self.t = ident, terminate_at, 0

    def _obs(self) -> np.ndarray:
        return np.array([self.t, 10 * self.ident], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), float(action[0]), self.t == self.terminate_at, False, {}


def toy_runner() -> EnvRunner:
    """Env 0 terminates at its 2nd step; env 1 is truncated (time limit) at its 3rd."""
    envs = SyncVectorEnv(
        [
            lambda: gym.wrappers.TimeLimit(CountEnv(0, terminate_at=2), 10),
            lambda: gym.wrappers.TimeLimit(CountEnv(1), 3),
        ],
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    runner = EnvRunner(envs, StepCounter(), None)
    runner.reset(seed=0)
    return runner


class FlatReward:
    """A learned-style reward source from a flat function r(s, a): ``(..., obs), (..., act) ->
    (..., D)``, with the learned returns' γ."""

    info_keys = frozenset()
    gamma = GAMMA

    def __init__(self, fn, dim: int) -> None:
        self.flat, self.dim = fn, dim

    def rollout(self, rollout):
        return self.flat(rollout.obs, rollout.env_actions)

    def step(self, obs, actions, result):
        return self.flat(torch.from_numpy(obs), torch.from_numpy(actions)).numpy()


def constant_reward(value: list[float]) -> FlatReward:
    """r_ψ(s, a) = `value` for every step."""
    return FlatReward(lambda obs, a: torch.tensor(value).expand(*obs.shape[:-1], len(value)), 2)


#: r_ψ(s, a) = (t, a): D' = 2, known per step
obs_reward = FlatReward(lambda obs, a: torch.stack([obs[..., 0], a[..., 0]], dim=-1), 2)


def log_plus_twice(x: torch.Tensor) -> torch.Tensor:
    return torch.log(x[..., 0]) + 2.0 * x[..., 1]  # ∇ = (1/x0, 2)


def linear(x: torch.Tensor) -> torch.Tensor:
    return x[..., 0] - 0.5 * x[..., 1]


SMALL = {
    "num_steps_per_env": 6,
    "num_mini_batches": 2,
    "num_learning_epochs": 1,
    "actor_hidden_dims": [8],
    "critic_hidden_dims": [8],
    "gamma": GAMMA,
}


def agent(reward_dim: int = 2, seed: int = 0, **params) -> RslRlAgent:
    return BACKEND.create(
        CountEnv.observation_space, CountEnv.action_space, reward_dim, {**SMALL, **params}, seed
    )


# ---- the adapter ------------------------------------------------------------------------------


def test_adapter_step_gives_obs_rewards_dones_and_time_outs():
    runner = toy_runner()
    env = RunnerVecEnv(CountEnv.observation_space, CountEnv.action_space, 1)
    env.bind(runner, EnvReward(), None, "candidate")
    assert env.num_envs == 2 and env.num_actions == 1
    assert env.get_observations()["policy"].tolist() == [[0, 0], [0, 10]]
    actions = torch.tensor([[5.0], [-0.5]])  # env 0's is clipped to the bound 1
    expected = [  # (obs after the step, dones, time_outs)
        ([[1, 0], [1, 10]], [False, False], [False, False]),
        ([[0, 0], [2, 10]], [True, False], [False, False]),  # env 0 terminates: reset obs
        ([[1, 0], [0, 10]], [False, True], [False, True]),  # env 1 is truncated
        ([[0, 0], [1, 10]], [True, False], [False, False]),
    ]
    for obs, dones, time_outs in expected:
        td, rewards, d, extras = env.step(actions)
        assert td["policy"].tolist() == obs and td.batch_size == torch.Size([2])
        assert rewards.tolist() == [1.0, -0.5]  # the env's own reward of the clipped action
        assert rewards.shape == (2,) and d.dtype == torch.bool
        assert d.tolist() == dones and extras["time_outs"].tolist() == time_outs
        assert set(extras["log"]) == {"/reward/scalarised"}
    assert runner.counter["candidate"] == 8 and runner.counter["train"] == 0
    assert env.episode_length_buf.tolist() == [0, 1]


def test_max_episode_length_comes_from_the_env_spec():
    from metricwrap.envs import make_vector_env
    from metricwrap.spec import EnvSpec

    runner = EnvRunner(
        make_vector_env(EnvSpec(id="Pendulum-v1", max_episode_steps=40)), StepCounter(), None
    )
    env = RunnerVecEnv(Box(-8, 8, (3,)), Box(-2, 2, (1,)), 1)
    env.bind(runner, EnvReward(), None, "train")
    assert env.max_episode_length == 40
    assert _max_episode_length(toy_runner()) == UNLIMITED_EPISODE_LENGTH  # no spec to read


def test_adapter_feeds_weighted_learned_reward_of_the_clipped_action():
    env = RunnerVecEnv(CountEnv.observation_space, CountEnv.action_space, 2)
    env.bind(toy_runner(), obs_reward, torch.tensor([0.25, 2.0]), "train")
    env.step(torch.tensor([[0.5], [3.0]]))  # s_0: t = 0
    _, rewards, _, _ = env.step(torch.tensor([[0.5], [3.0]]))  # s_1: t = 1
    # r = 0.25·t + 2·clip(a): env 0: 0.25 + 1, env 1: 0.25 + 2 (a clipped to 1)
    assert rewards.tolist() == [1.25, 2.25]


def test_adapter_keeps_the_episodes_the_runner_finished():
    env = RunnerVecEnv(CountEnv.observation_space, CountEnv.action_space, 2)
    env.bind(toy_runner(), constant_reward([1.0, 2.0]), torch.ones(2), "train")
    for _ in range(6):
        env.step(torch.zeros(2, 1))
    # env 0 terminates every 2 steps, env 1 is truncated every 3: 3 + 2 whole episodes
    assert sorted((t.env, t.length) for t in env.episodes) == [(0, 2)] * 3 + [(1, 3)] * 2
    assert env.reward_count == 12 and env.reward_sum.tolist() == [12.0, 24.0]


def test_j_hat_without_a_finished_episode_is_the_stationary_approximation():
    a = agent(num_steps_per_env=1, num_mini_batches=1)
    a.j_hat = torch.tensor([4.0, 1.0])
    a.learn(toy_runner(), constant_reward([1.0, 2.0]), log_plus_twice)  # 1 step: none ends
    assert a.j_hat.tolist() == [2.0, 4.0]  # r / (1 − γ)


# ---- the agent ------------------------------------------------------------------------------


def test_docstring_examples_run():
    from metricwrap.agents import rsl_rl as module

    assert doctest.testmod(module).failed == 0


def test_config_defaults_match_the_builtin_ppo_and_errors_name_the_field():
    c = RslRlConfig()
    assert (c.learning_rate, c.gamma, c.lam, c.clip_param, c.num_steps_per_env) == (
        8e-4,
        0.99,
        0.95,
        0.2,
        2048,
    )
    assert c.num_steps_per_env // c.num_mini_batches == 128
    with pytest.raises(Exception, match="num_steps"):
        RslRlConfig(num_steps=10)
    with pytest.raises(UserError, match="num_mini_batches=20 is more than the 12 samples"):
        agent(num_mini_batches=20).learn(toy_runner(), EnvReward(), log_plus_twice)


def test_chain_rule_weights_at_a_known_j_hat():
    a = agent()
    a.j_hat = torch.tensor([4.0, 1.0])
    learned = a.learn(toy_runner(), constant_reward([1.0, 2.0]), log_plus_twice)
    stats = learned.stats
    assert len(learned.episodes) == 5 and learned.rollout is None
    assert a.weights.tolist() == [0.25, 2.0]  # ∇(log x0 + 2 x1) at (4, 1) = (1/4, 2)
    assert stats["rho_hat_of_j_hat"] == pytest.approx(np.log(4.0) + 2.0)
    assert stats["reward/learned_mean"] == pytest.approx(0.25 * 1 + 2 * 2)
    # Ĵ re-estimated from this rollout's whole episodes: env 0's 3 of length 2,
    # R = 1 + γ = 1.5, env 1's 2 of length 3, R = 1.75 (× (1, 2))
    expected = (3 * 1.5 + 2 * 1.75) / 5
    assert a.j_hat.tolist() == pytest.approx([expected, 2 * expected])


def test_first_call_j_hat_is_mean_reward_over_one_minus_gamma():
    a = agent()
    a.learn(toy_runner(), constant_reward([1.0, 2.0]), log_plus_twice)
    assert a.weights.tolist() == [0.5, 2.0]  # Ĵ₀ = (1, 2) / (1 − 0.5) = (2, 4)


def test_learn_counts_steps_and_reports_losses_and_times():
    runner = toy_runner()
    stats = agent(reward_dim=1).learn(runner, EnvReward(), lambda v: v[..., 0], "candidate").stats
    assert runner.counter["candidate"] == 12
    for key in (
        "policy_loss",
        "value_loss",
        "entropy",
        "action_std",
        "time/rollout",
        "time/ppo_update",
    ):
        assert np.isfinite(stats[key]), key


def test_act_clips_to_the_bounds():
    actions = agent(init_noise_std=100.0).act(np.zeros((64, 2), np.float32))
    assert actions.shape == (64, 1) and actions.min() == -1.0 and actions.max() == 1.0


def test_state_dict_round_trips_through_weights_only_load():
    a = agent()
    a.learn(toy_runner(), obs_reward, linear)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    b = agent(seed=7)
    b.load_state_dict(torch.load(buf, weights_only=True))
    obs = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    assert np.array_equal(a.act(obs, deterministic=True), b.act(obs, deterministic=True))
    assert np.array_equal(a.act(obs), b.act(obs))  # the RNG state travels too
    assert torch.equal(a.j_hat, b.j_hat)


def test_clone_is_independent_and_reseeds():
    a = agent()
    a.learn(toy_runner(), obs_reward, linear)
    obs = np.ones((3, 2), np.float32)
    before = a.act(obs, deterministic=True)
    c = a.clone(seed=1)
    assert np.array_equal(c.act(obs, deterministic=True), before)
    c.learn(toy_runner(), obs_reward, linear)
    assert not np.array_equal(c.act(obs, deterministic=True), before)
    assert np.array_equal(a.act(obs, deterministic=True), before)
    assert not np.array_equal(a.clone(seed=1).act(obs), a.clone(seed=2).act(obs))


def test_same_seed_same_training():
    results = []
    for _ in range(2):
        a = agent(seed=3)
        a.learn(toy_runner(), obs_reward, linear)
        results.append(a.act(np.ones((2, 2), np.float32)))
    assert np.array_equal(*results)


def test_protocol_and_capability_flags_tell_the_truth():
    a = agent()
    assert isinstance(a, AgentBackend) and not isinstance(a, RolloutAgent)
    assert not BACKEND.rollouts and not BACKEND.supports_vector_critic
    assert BACKEND.scalarizes_rewards and BACKEND.vector_rewards


@pytest.mark.parametrize(
    ("override", "where"),
    [
        ({"train.method": "reinforce"}, "train.method"),
        ({"outer.candidate_data": "rollout"}, "outer.candidate_data"),
    ],
)
def test_methods_needing_rollouts_are_refused_at_the_field(override, where):
    from metricwrap.errors import SpecError
    from metricwrap.loader import load_spec_text

    with pytest.raises(SpecError, match=where) as err:
        load_spec_text(TINY, "tiny.yaml", override)
    # the field once, and the override that set it (no line of the file holds the value)
    assert str(err.value).startswith(f"tiny.yaml: {where}: ") and err.value.line is None
    assert str(err.value).count(f"{where}:") == 1
    assert str(err.value).endswith(f"(the value given by --set {where}, not in the file)")


def test_discrete_actions_are_refused_with_the_fix():
    with pytest.raises(UserError, match="built-in ppo backend"):
        BACKEND.create(Box(-1, 1, (2,)), gym.spaces.Discrete(3), 1, SMALL, 0)


def test_lazy_entry_imports_rsl_rl_only_when_an_agent_is_built():
    code = (
        "import sys; from metricwrap.agents import registry; b = registry.get('rsl_rl'); "
        "assert 'rsl_rl' not in sys.modules; import gymnasium as gym; "
        "b.create(gym.spaces.Box(-1, 1, (2,)), gym.spaces.Box(-1, 1, (1,)), 1); "
        "assert 'rsl_rl' in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    assert registry.get("rsl_rl") is BACKEND


def test_missing_rsl_rl_tells_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "rsl_rl", None)
    monkeypatch.delitem(sys.modules, "metricwrap.agents.rsl_rl_env", raising=False)
    for name in [m for m in sys.modules if m.startswith("rsl_rl.")]:
        monkeypatch.delitem(sys.modules, name)
    with pytest.raises(MissingExtraError, match=r"pip install 'metricwrap\[rsl-rl\]'") as err:
        agent()
    assert isinstance(err.value, ImportError) and isinstance(err.value, UserError)


# ---- end to end -----------------------------------------------------------------------------

TINY = """\
name: tiny_pendulum_rsl_rl
env:
  id: Pendulum-v1
  max_episode_steps: 40
metric:
  components:
    ret: "discounted_sum(reward, 0.99)"
    upright: "mean(obs[0] > 0.9)"
  aggregator: "ret / 100 + upright"
  set_size: 2
reward:
  hidden_sizes: [16]
  updates: 4
outer:
  batch_sets: 4
  extra_sets: 2
  candidates: 2
  new_trajectories: 3
  replay_capacity: 16
  initial_trajectories: 8
  inner_iterations: 2
agent:
  backend: rsl_rl
  params: {num_steps_per_env: 64, num_mini_batches: 2, num_learning_epochs: 2,
           actor_hidden_dims: [16], critic_hidden_dims: [16]}
train:
  method: lr4gpm
  total_steps: 1500
  eval_every: 1000
  eval_sets: 1
"""


def test_short_lr4gpm_training_through_the_trainer(tmp_path):
    from metricwrap.loader import load_spec_text
    from metricwrap.train import checkpoint, train

    result = train(load_spec_text(TINY), seed=0, run_dir=tmp_path / "run", progress=False)
    assert result.env_steps >= 1500 and result.final_metric is not None
    with open(result.run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 2 and rows[-1]["policy_loss"] and rows[-1]["rho_hat_of_j_hat"]
    state = checkpoint.load(result.run_dir / "checkpoint.pt")
    assert state["agent"]["j_hat"].shape == (2,)
