"""One evaluation module: the same spec scores the same episodes in training, eval and
score_policy; evaluate_run loads a policy without building a trainer."""

from __future__ import annotations

import numpy as np
import pytest

from metricwrap import score_policy
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.envs import make_vector_env
from metricwrap.evaluation import collect_episodes, evaluate_run
from metricwrap.loader import load_spec, load_spec_text, resolve
from metricwrap.train import train


def test_score_policy_respects_max_episode_steps():
    # specs/tiny.yaml caps CartPole at 100 steps; pushing towards the pole's lean balances it
    # for longer, so an uncapped env would score episodes longer than 100 steps.
    spec = load_spec("specs/tiny.yaml")
    plan = resolve(spec)

    def balance(obs):
        return int(obs[2] + obs[3] > 0)  # push towards the pole's lean

    score = score_policy(spec, balance, episodes=2, seed=0)
    runner = EnvRunner(make_vector_env(spec.env, num_envs=1), StepCounter(), plan.metric.info_keys)

    class Balance:
        def act(self, obs):
            return np.array([balance(obs[0])])

    eps = [collect_episodes(Balance(), runner, 1, "eval", k)[0] for k in range(2)]
    runner.envs.close()
    assert [t.length for t in eps] == [100, 100]  # the spec's cap, not CartPole's 500
    expected = plan.metric.score(np.stack([plan.metric.nu(t.fields) for t in eps]))
    assert score == expected == pytest.approx((1 - 0.99**100) / (1 - 0.99))  # γ = 0.99


def test_evaluate_run_loads_the_saved_policy(tmp_path):
    spec = load_spec_text(
        "env: {id: CartPole-v1, max_episode_steps: 30}\n"
        "metric: {catalog: standard_rl, set_size: 2}\n"
        "agent: {params: {num_steps: 64, hidden_sizes: [8], update_epochs: 1}}\n"
        "train: {method: ppo, total_steps: 64, eval_every: 64, eval_sets: 1}\n"
    )
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    plan, ev = evaluate_run(result.run_dir, sets=2, seed=3)
    assert plan.metric.names == ["ret"] and len(ev.trajectories) == 4
    assert all(t.length <= 30 for t in ev.trajectories)
    again = evaluate_run(result.run_dir, sets=2, seed=3)[1]
    assert ev.score == again.score  # fresh envs, same seed: the same episodes


def test_evaluate_run_scores_the_same_episodes_on_another_spec_s_metric(tmp_path):
    """--metric: the run's policy, the other spec's ν and ρ (here the episode length, which
    CartPole's summed reward of 1 per step equals); an env that differs is refused by field."""
    from metricwrap.errors import UserError

    base = "env: {id: CartPole-v1, max_episode_steps: 30}\n"
    spec = load_spec_text(
        base + "metric: {catalog: standard_rl, set_size: 2, params: {gamma: 1.0}}\n"
        "agent: {params: {num_steps: 64, hidden_sizes: [8], update_epochs: 1}}\n"
        "train: {method: ppo, total_steps: 64, eval_every: 64, eval_sets: 1}\n"
    )
    result = train(spec, seed=0, run_dir=tmp_path / "run", progress=False)
    other = tmp_path / "length.yaml"
    other.write_text(base + 'metric: {components: {steps: "length()"}, aggregator: "-steps", '
                     "set_size: 2}\n")  # fmt: skip
    own = evaluate_run(result.run_dir, sets=2, seed=3)[1]
    plan, ev = evaluate_run(result.run_dir, sets=2, seed=3, metric_spec=other)
    assert plan.metric.names == ["steps"]
    assert [t.length for t in ev.trajectories] == [t.length for t in own.trajectories]
    assert ev.score == pytest.approx(-own.score)  # −length = −(Σ of rewards of 1)
    other.write_text(other.read_text().replace("30", "40"))
    with pytest.raises(UserError, match="env.max_episode_steps"):
        evaluate_run(result.run_dir, sets=2, seed=3, metric_spec=other)
