"""LR4GPM's selection under a budget (successive halving) and the reuse of the kept policy's
selection episodes as its next training batch — counted exactly on fixed-length episodes."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box

from metricwrap.agents.ppo import PPOAgent, PPOConfig
from metricwrap.agents.rollout import Rollout
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.envs import make_vector_env
from metricwrap.loader import load_spec_text
from metricwrap.methods.selection import plan_race, rounds
from metricwrap.reward.source import EnvReward
from metricwrap.train import train

# every episode lasts exactly 20 steps; the training rollout is 40 steps (two episodes)
SPEC = """\
env: {id: Pendulum-v1, max_episode_steps: 20}
metric: {catalog: standard_rl, set_size: 2}
reward: {hidden_sizes: [8], updates: 2, decompose: learned}  # the learned path under test
outer: {batch_sets: 2, extra_sets: 1, candidates: 4, replay_capacity: 64,
        initial_trajectories: 4, inner_iterations: 1, selection_budget: 0.5}
agent: {params: {num_steps: 40, hidden_sizes: [8], update_epochs: 1, minibatch_size: 40}}
train: {total_steps: 400, eval_every: 100000, eval_sets: 1}
"""
COLUMNS = ("steps/train", "steps/select", "steps/select_reused", "candidates/raced", "buffer/added")


def rows_of(tmp_path, **overrides):
    spec = load_spec_text(SPEC, overrides=overrides)
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


def test_the_race_spends_its_share_and_the_winner_trains_on_its_episodes(tmp_path):
    rows = rows_of(tmp_path)
    got = [tuple(r[c] for c in COLUMNS) for r in rows[1:]]
    # selection_budget 0.5: the race may spend what training spent (s / (1 − s) = 1), less
    # what selection already spent. L = 20; 4 candidates cannot all race (4·R·L = 160), two can
    # play one episode each (40 steps). The winner's episode (20 steps) opens its next batch, so
    # that iteration trains on 20 fresh steps. 𝔅 gets every episode: the training rollout's, the
    # winner's and the loser's.
    assert got == [
        ("40", "40", "0.0", "2.0", "4.0"),  # allowance 40: a race of 2 × 1 episode
        ("60", "40", "20.0", "", "1.0"),  # 20 reused + 20 fresh; allowance 60 − 40 = 20: none
        ("100", "80", "20.0", "2.0", "4.0"),  # 40 fresh (nothing to reuse); allowance 60
        ("120", "120", "40.0", "2.0", "3.0"),  # 20 reused + 20 fresh; allowance 40
        ("140", "120", "60.0", "", "1.0"),  # 20 reused + 20 fresh; allowance 20
        ("180", "120", "60.0", "", "2.0"),  # only 20 steps left of train.total_steps
        ("220", "120", "60.0", "", "2.0"),
    ]
    last = rows[-1]
    share = int(last["steps/select"]) / (int(last["steps/train"]) + int(last["steps/select"]))
    assert share <= 0.5


def test_successive_halving_plays_more_episodes_with_a_larger_share(tmp_path):
    rows = rows_of(tmp_path, **{"outer.selection_budget": 0.9, "train.total_steps": 1200})
    raced = [(r["candidates/raced"], r["candidates/rounds"]) for r in rows[1:]]
    # s/(1 − s) = 9: after the first 40 training steps the allowance is 360 ≥ 4 · 2 · 20, so
    # all four candidates race in two rounds (4 → 2 → 1)
    assert raced[0] == ("4.0", "2.0")
    # round 1: 4 × e₀ episodes, round 2: 2 × 2e₀ — e₀ = min(n_η, 360 // 160) = 2
    assert rows[1]["candidates/selection_steps"] == str(float((4 * 2 + 2 * 4) * 20))


def test_the_paper_selection_reuses_the_kept_policys_episodes(tmp_path):
    rows = rows_of(
        tmp_path,
        **{
            "outer.selection_budget": None,
            "outer.candidates": 3,
            "outer.new_trajectories": 3,
            "outer.candidate_data": "fresh",
            "train.total_steps": 800,
        },
    )
    first, second = rows[1], rows[2]
    # 3 fresh candidate rollouts of 40 steps; each candidate plays n_η = 2 episodes, the
    # winner one more for n_E = 3: (3·2 + 1)·20 selection steps, of which the winner's
    # 3·20 = 60 open its next batch of 40 — which then needs no fresh step
    assert first["steps/candidate"] == "120" and first["steps/select"] == "140"
    assert second["steps/train"] == first["steps/train"] == "40"
    assert second["steps/select_reused"] == "60.0"


def test_reuse_off_collects_every_batch_anew(tmp_path):
    rows = rows_of(tmp_path, **{"outer.selection_reuse": False})
    trains = [int(r["steps/train"]) for r in rows[1:]]
    assert trains == [40 * k for k in range(1, len(trains) + 1)]
    assert all(r["steps/select_reused"] == "0.0" for r in rows[1:])


def test_a_backend_without_rollouts_is_refused_reuse_only_when_asked():
    pytest.importorskip("rsl_rl")
    spec = load_spec_text(SPEC, overrides={"agent.backend": "rsl_rl", "agent.params": {}})
    from metricwrap.loader import resolve

    plan = resolve(spec)  # defaults fall back: fresh candidate rollouts, no reuse
    assert plan.spec.outer.candidate_data == "fresh" and not plan.spec.outer.selection_reuse
    from metricwrap.errors import SpecError

    with pytest.raises(SpecError, match="outer.selection_reuse"):
        resolve(
            load_spec_text(
                SPEC,
                overrides={
                    "agent.backend": "rsl_rl",
                    "agent.params": {},
                    "outer.selection_reuse": True,
                },
            )
        )


@pytest.mark.parametrize(
    ("m", "allowance", "length", "expected"),
    [
        (8, 2400, 100, (8, 1, 3)),  # exactly m·R·L
        (8, 2399, 100, (7, 1, 3)),
        (3, 10_000, 100, (3, 5, 2)),  # e₀ capped at n_η = 5
        (2, 199, 100, None),
        (5, 1500, 100, (5, 1, 3)),
    ],
)
def test_the_race_plan(m, allowance, length, expected):
    plan = plan_race(m, allowance, length, most_episodes=5)
    got = None if plan is None else (plan.candidates, plan.first_episodes, plan.rounds)
    assert got == expected
    assert [rounds(k) for k in (2, 3, 4, 5, 8, 9)] == [1, 2, 2, 3, 3, 4]


def runner_of(steps: int) -> EnvRunner:
    spec = load_spec_text(
        f"env: {{id: Pendulum-v1, max_episode_steps: {steps}}}\nmetric: {{catalog: standard_rl}}"
    )
    return EnvRunner(make_vector_env(spec.env, num_envs=2), StepCounter(), set())


def agent() -> PPOAgent:
    config = PPOConfig(num_steps=30, hidden_sizes=[8], update_epochs=1, minibatch_size=30)
    return PPOAgent(Box(-np.inf, np.inf, (3,)), Box(-2, 2, (1,)), 1, config, seed=0)


def test_collect_stops_once_every_env_has_finished_its_share():
    runner = runner_of(7)
    runner.reset(0)
    rollout = agent().collect(runner, 100, "select", episodes=3)
    # ⌈3 / 2⌉ = 2 episodes per env of 7 steps: 14 vector steps, 28 env steps
    assert rollout.num_steps == 14 and runner.counter["select"] == 28
    assert len(rollout.episodes) == 4 and rollout.terminated.sum() + rollout.truncated.sum() == 4


def test_a_reused_rollout_opens_the_batch_and_saves_its_steps():
    runner, a = runner_of(7), agent()
    runner.reset(0)
    reuse = a.collect(runner, 100, "select", episodes=2)  # 7 vector steps, both envs done
    runner.reset(1)
    learned = a.learn(runner, EnvReward(), lambda y: y[..., 0], reuse=reuse)
    batch = learned.rollout
    assert batch.num_steps == 30 and runner.counter["train"] == 2 * (30 - 7)
    assert torch.equal(batch.obs[:7], reuse.obs) and torch.equal(batch.logprobs[:7], reuse.logprobs)


def test_concat_cuts_an_open_episode_at_the_seam():
    runner, a = runner_of(50), agent()
    runner.reset(0)
    first = a.collect(runner, 5)
    runner.reset(1)
    both = Rollout.concat([first, a.collect(runner, 4)])
    assert both.num_steps == 9
    assert both.truncated[4].all() and not both.truncated[:4].any()
    assert torch.equal(both.bootstrap_values[4], first.next_value)
    assert both.episode_start[5].all()  # the second part starts from a reset


# Iroko's episodes last exactly 20 intervals here; its throughput component is exact (it reads
# info.bytes_delivered per step), its delay is learned (a ratio of sums)
HYBRID_SPEC = """\
env: {id: metricwrap/Iroko-v0, max_episode_steps: 20,
      kwargs: {topology: dumbbell, traffic: incast, interval_s: 0.1, episode_s: 2.0}}
metric:
  components:
    throughput: "1e-6 * mean(info.bytes_delivered)"
    delay: "1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)"
  aggregator: "throughput - delay"
  set_size: 2
reward: {hidden_sizes: [8], updates: 2, decompose: auto}
outer: {batch_sets: 2, extra_sets: 1, candidates: 4, replay_capacity: 64,
        initial_trajectories: 4, inner_iterations: 1, selection_budget: 0.5}
agent: {params: {num_steps: 40, hidden_sizes: [8], update_epochs: 1, minibatch_size: 40}}
train: {total_steps: 400, eval_every: 100000, eval_sets: 1}
"""


def test_the_reused_selection_episodes_carry_the_info_an_exact_reward_reads(tmp_path):
    # The kept policy's selection episodes, played on the evaluation runner, open its next
    # batch; the exact throughput reward reads info.bytes_delivered from them. (It stopped the
    # run before: "reads info.bytes_delivered, which the env does not provide".)
    spec = load_spec_text(HYBRID_SPEC)
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    with open(result.run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert int(rows[-1]["env_steps"]) >= 400
    assert float(rows[-1]["steps/select_reused"]) > 0  # the reused batches were rewarded
