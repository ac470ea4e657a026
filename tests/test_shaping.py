"""Exploration shaping where ρ is flat (reward.shaping): β's schedule, the shaped reward and ρ̂
by hand, and a run on a metric no random episode moves — on, logged, resumed exactly, off."""

import csv
import io

import numpy as np
import pytest
import torch

from metricwrap.check import metric_warnings
from metricwrap.data.runner import StepResult
from metricwrap.errors import RunError, SpecError
from metricwrap.expr import StepExpr
from metricwrap.loader import load_plan_text, load_spec_text
from metricwrap.reward.chain_rule import rho_gradient
from metricwrap.reward.shaping import Shaping, flat_rho
from metricwrap.train import checkpoint, train
from metricwrap.train.loop import Trainer

TINY = """\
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
  decompose: learned
  hidden_sizes: [16]
  updates: 4
outer:
  batch_sets: 4
  extra_sets: 2
  candidates: 2
  new_trajectories: 3
  replay_capacity: 16
  initial_trajectories: 8
  inner_iterations: 1
agent:
  params: {num_steps: 128, minibatch_size: 64, update_epochs: 2, hidden_sizes: [16]}
train:
  total_steps: 2000
  eval_every: 1000
  eval_sets: 2
"""
# ρ = an indicator no random Pendulum episode reaches: flat on every episode of the fill
FLAT = TINY.replace('upright: "mean(obs[0] > 0.9)"', 'upright: "max(obs[0] > 5)"').replace(
    'aggregator: "ret / 100 + upright"', 'aggregator: "upright"'
)


def rows(run):
    with open(run / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


class Fixed:
    """An inner reward source of known rewards: 2 components, (1, −1) a step."""

    dim, info_keys, flat = 2, frozenset(), None

    def step(self, obs, actions, result):
        return np.tile(np.array([1.0, -1.0], np.float32), (len(obs), 1))


def _step(reward):
    n = len(reward)
    z = np.zeros((n, 1), np.float32)
    return StepResult(z, z, np.asarray(reward, np.float32), np.zeros(n, bool), np.zeros(n, bool))


def test_flat_means_one_finite_value_on_two_episodes_or_more():
    assert flat_rho(np.array([0.5, 0.5, 0.5]))
    assert not flat_rho(np.array([0.5, 0.5, 0.6]))
    assert not flat_rho(np.array([0.5]))  # one episode says nothing
    assert not flat_rho(np.array([-np.inf, -np.inf]))  # outside ρ's domain: not "flat"


def test_beta_is_one_less_the_share_of_episodes_above_the_fill_s_rho_and_never_rises():
    s = Shaping(StepExpr("reward"))
    assert s.weight() == 0.0  # off until the fill says ρ is flat
    s.on, s.ref = True, 0.0
    assert s.observe(np.array([0.0, 0.0, -1.0]), steps=500) == 1.0  # none above: unchanged
    assert s.moved_at is None
    assert s.observe(np.array([0.0, 0.0, 0.0, 0.0, 2.0]), steps=2000) == 0.8  # 1 of 5
    assert s.moved_at == 2000
    assert s.observe(np.array([0.0, 0.0, 0.0, 0.0]), steps=2500) == 0.8  # never rises again
    assert s.observe(np.array([0.0, 1.0, 1.0, 1.0]), steps=3000) == 0.25
    assert s.observe(np.array([1.0, 1.0]), steps=3500) == 0.0 and s.moved_at == 2000


def test_the_shaped_reward_is_the_inner_rewards_then_the_scaled_shaping_reward():
    s = Shaping(StepExpr("2 * reward"))
    shaped = s.reward(Fixed(), horizon=4.0)
    out = shaped.step(np.zeros((2, 1)), np.zeros((2, 1)), _step([1.0, 3.0]))
    # s_t = 2·reward = (2, 6): |mean| 4 > std 2, times the horizon 4: scale 1/16, fixed once
    assert s.scale == pytest.approx(1 / 16)
    assert out.tolist() == [[1.0, -1.0, 0.125], [1.0, -1.0, 0.375]]
    again = shaped.step(np.zeros((1, 1)), np.zeros((1, 1)), _step([8.0]))
    assert again.tolist() == [[1.0, -1.0, 1.0]] and shaped.dim == 3


def test_a_shaping_reward_reading_an_info_key_the_env_lacks_names_reward_shaping():
    s = Shaping(StepExpr("info.progress"))
    with pytest.raises(RunError, match=r"^reward.shaping reads info.progress, which the env"):
        s.reward(Fixed(), horizon=4.0).step(np.zeros((1, 1)), np.zeros((1, 1)), _step([1.0]))


def test_the_shaped_rho_hat_mixes_the_metric_over_its_spread_and_the_last_component():
    s = Shaping(StepExpr("reward"))
    s.on, s.ref = True, 0.0
    s.observe(np.array([0.0, 0.0, 0.0, 4.0]), steps=10)  # β = 0.75, σ_ρ = std = √3
    assert s.beta == 0.75 and s.spread == pytest.approx(3**0.5)
    rho = s.rho(lambda y: (y**2).sum(-1))
    x = torch.tensor([1.0, -2.0, 4.0])
    assert float(rho(x)) == pytest.approx(0.25 * 5 / 3**0.5 + 0.75 * 4)
    k = 0.25 / 3**0.5
    assert rho_gradient(rho, x).tolist() == pytest.approx([2 * k, -4 * k, 0.75])
    s.observe(np.array([1.0, 1.0]), steps=20)  # every episode above: β = 0, σ_ρ 0 → 1
    assert s.weight() == 0.0 and s.spread == 1.0
    assert rho_gradient(s.rho(lambda y: (y**2).sum(-1)), x).tolist() == [2.0, -4.0, 0.0]


def test_check_says_what_training_does_where_rho_is_flat():
    plan = load_plan_text(FLAT)
    nus = np.array([[-3.0, 0.0], [-5.0, 0.0]])
    on = metric_warnings(plan.metric, nus, plan.spec.reward.shaping)
    assert on[0].startswith("ρ is 0 on every one of the 2 random episodes")
    assert "exploration shaping while ρ stays flat (reward.shaping: auto)" in on[0]
    off = metric_warnings(plan.metric, nus)
    assert "add a graded component" in off[0] and "reward.shaping" not in off[0]


def test_shaping_is_compiled_for_lr4gpm_only_and_a_bad_expression_is_located():
    assert set(load_plan_text(FLAT).reward.shaping.fields) == {"reward"}
    assert load_plan_text(FLAT, overrides={"train.method": "ppo"}).reward.shaping is None
    assert load_plan_text(FLAT, overrides={"reward.shaping": "none"}).reward.shaping is None
    sac = load_plan_text(FLAT, overrides={"agent.backend": "sac", "agent.params": {}})
    assert sac.reward.shaping is None  # a backend of its own loop: no shaping column
    bad = FLAT.replace("reward:\n", "reward:\n  shaping: 'reward +'\n", 1)
    with pytest.raises(SpecError) as err:
        load_plan_text(bad, "flat.yaml")
    assert str(err.value).startswith("flat.yaml:") and "reward.shaping" in str(err.value)


def test_a_flat_metric_trains_on_the_shaping_reward_and_says_so(tmp_path):
    result = train(load_spec_text(FLAT), seed=0, run_dir=tmp_path / "on", progress=False)
    trained = rows(result.run_dir)[1:]
    assert trained and all(r["reward/shaping"] == "1.0" for r in trained)  # ρ never moves
    log = (result.run_dir / "log.txt").read_text()
    assert log.count("shaping: ρ is the same on every episode of the random fill") == 1
    assert "warning: ρ is the same on every set" not in log  # the shaping line says it instead
    state = checkpoint.load(result.run_dir / "checkpoint.pt")
    assert state["agent_dim"] == 3 and state["shaping"]["on"] and state["shaping"]["ref"] == 0.0
    assert checkpoint.load(result.run_dir / "policy.pt")["agent_dim"] == 3

    off = train(
        load_spec_text(FLAT, overrides={"reward.shaping": "none"}),
        seed=0,
        run_dir=tmp_path / "off",
        progress=False,
    )
    assert "reward/shaping" not in rows(off.run_dir)[-1]
    assert checkpoint.load(off.run_dir / "checkpoint.pt")["agent_dim"] == 2
    assert "warning: ρ is the same on every set" in (off.run_dir / "log.txt").read_text()


def test_a_metric_that_moves_on_the_fill_leaves_the_agent_as_it_was(tmp_path):
    result = train(load_spec_text(TINY), seed=0, run_dir=tmp_path / "run", progress=False)
    assert "reward/shaping" not in rows(result.run_dir)[-1]
    assert checkpoint.load(result.run_dir / "checkpoint.pt")["agent_dim"] == 2
    assert "shaping:" not in (result.run_dir / "log.txt").read_text()


def test_a_shaped_run_resumes_exactly_with_its_wider_agent():
    plan = load_plan_text(FLAT)
    a = Trainer(plan, seed=1)
    a.start()
    assert a.agent_dim == 3
    a.iterate()
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    later = [a.iterate() for _ in range(2)]
    b = Trainer(plan, seed=1)
    buf.seek(0)
    b.load_state_dict(torch.load(buf, weights_only=False))
    again = [b.iterate() for _ in range(2)]
    timeless = [{k: v for k, v in r.items() if not k.startswith("time/")} for r in later]
    assert timeless == [{k: v for k, v in r.items() if not k.startswith("time/")} for r in again]
    assert b.agent_dim == 3
    a.close(), b.close()


# ---- w = ∇ρ̂ at the policy's own ν for exact undiscounted sums (chain_rule.pinned) ----------

BUDGET = """\
env: {id: Pendulum-v1, max_episode_steps: 40}
metric:
  params: {budget: 10}
  components:
    ret: "sum(reward) / 100"
    burn: "sum(action[0] > 0)"
  aggregator: "ret - 0.5 * max(burn - budget, 0)"
  set_size: 2
agent:
  params: {num_steps: 64, minibatch_size: 64, update_epochs: 1, hidden_sizes: [8]}
train: {total_steps: 400}
"""


def test_exact_sums_are_read_at_the_policy_s_nu_only_where_nothing_is_learned():
    plan = load_plan_text(BUDGET)  # both exact, both sums under γ = 0.99
    t = Trainer(plan, seed=0)
    m = t.method
    assert m.pin_index == [0, 1] and m.pin_nu is None
    t.start()
    out = t.iterate()  # the kept policy's episodes set ν̄
    assert m.pin_nu is not None and m.pin_nu[1] > 10  # ~half of 40 steps burn
    # at the critic's discounted Ĵ burn may sit under the budget; at ν̄ it is over: w_burn = −0.5
    w = rho_gradient(m._prepare(), torch.tensor([0.0, 5.0]))
    assert w.tolist() == [1.0, -0.5] and "rho_hat_of_j_hat" in out
    t.close()
    mixed = BUDGET.replace('burn: "sum(action[0] > 0)"', 'burn: "max(action[0] > 0) * 40"')
    t = Trainer(load_plan_text(mixed), seed=0)  # burn learned: the critic's point stands
    assert t.method.pin_index == []
    t.close()
    offset = mixed.replace('ret: "sum(reward) / 100"', 'ret: "1 + sum(reward) / 100"')
    t = Trainer(load_plan_text(offset), seed=0)  # ret's return is ν − 1: ρ̂ reads it plus 1
    assert t.method.offsets.tolist() == [1.0, 0.0]
    rho_hat, x = t.method.loop.rho_hat_fn(), torch.tensor([0.25, 5.0])  # a learned ρ̂
    assert float(t.method._prepare()(x)) == float(rho_hat(torch.tensor([1.25, 5.0])))
    t.close()
