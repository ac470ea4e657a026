"""What check warns of in ν and ρ on its random episodes, each warning naming the field."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from metricwrap.check import metric_warnings
from metricwrap.errors import SpecError
from metricwrap.loader import load_plan_text

ROOT = Path(__file__).resolve().parents[1]
TWO = """\
env: {id: CartPole-v1}
metric:
  components: {goal: "max(obs[0] > 5)", steps: "length()"}
  aggregator: "goal + steps / 1000"
"""


def metric(aggregator="goal + steps / 1000"):
    return load_plan_text(TWO.replace("goal + steps / 1000", aggregator)).metric


def test_a_rho_the_same_on_every_episode():
    nus = np.array([[0.0, 20.0], [0.0, 9.0], [0.0, 31.0]])
    (warning,) = metric_warnings(metric("goal"), nus)
    assert warning.startswith("ρ is 0 on every one of the 3 random episodes")
    assert "metric.components" in warning and "metric.aggregator" in warning
    assert metric_warnings(metric(), nus) == []  # steps / 1000 tells them apart


def test_a_scale_beyond_a_million_and_components_a_hundredfold_apart():
    nus = np.array([[1.0, 3e6], [0.0, 2e6]])
    scale, apart = metric_warnings(metric(), nus)
    assert scale.startswith("ν component steps reaches 3e+06 on random episodes")
    assert "metric.components" in scale and "metric.params" in scale
    assert apart.startswith("ν's components differ more than 100× in scale (goal ~0.5, steps")
    assert "steps ~2.5e+06)" in apart
    assert metric_warnings(metric(), np.array([[1.0, 20.0], [0.5, 30.0]])) == []  # 50×


def test_check_prints_them(tmp_path):
    spec = tmp_path / "flat.yaml"
    spec.write_text(TWO.replace("goal + steps / 1000", "goal"))
    proc = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "check", str(spec), "--episodes", "2"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, "COLUMNS": "300"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "warning: ρ is 0 on every one of the 2 random episodes" in proc.stdout


def test_an_env_whose_episodes_never_end_is_one_message():
    from metricwrap.check import run_check
    from metricwrap.errors import UserError

    plan = load_plan_text(
        "env: {id: Pendulum-v1, max_episode_steps: 1000000000000}\n"
        "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}",
        "endless.yaml",
    )
    with pytest.raises(UserError) as err:
        run_check(plan, episodes=1, max_steps=500)
    assert str(err.value).startswith("endless.yaml:1:43: env.max_episode_steps: no episode of")
    assert "ended within 500 steps, and episodes run up to 1,000,000,000,000 steps" in str(
        err.value
    )
    from metricwrap.check import preflight

    with pytest.raises(UserError, match="env.max_episode_steps: no episode"):  # train's too
        preflight(plan, max_steps=500)
    bounded = load_plan_text(  # a limit within the run's budget: left to the run
        "env: {id: Pendulum-v1, max_episode_steps: 800}\n"
        "metric: {components: {ret: 'sum(reward)'}, aggregator: ret}\ntrain: {total_steps: 5000}"
    )
    assert preflight(bounded, max_steps=500) == 500


def test_train_validates_as_check_does_before_it_makes_a_run_directory(tmp_path):
    spec = tmp_path / "far.yaml"
    spec.write_text(
        "env: {id: CartPole-v1}\nmetric:\n  components: {far: 'max(obs[99])'}\n"
        "  aggregator: far\ntrain: {total_steps: 2000}\n"
    )
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "train", str(spec), "--out", str(out),
         "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2
    assert f"{spec}:3:21: metric.components.far: obs[99] is out of range" in proc.stderr
    assert not out.exists()


def test_train_refuses_an_engineered_reward_reading_an_info_field_the_env_lacks(tmp_path):
    from metricwrap.check import preflight

    plan = load_plan_text(
        "env: {id: CartPole-v1}\nmetric: {catalog: standard_rl}\n"
        "train: {method: ppo, engineered_reward: 'reward + info.speed'}\n",
        "eng.yaml",
    )
    with pytest.raises(SpecError) as err:
        preflight(plan)
    assert str(err.value).startswith("eng.yaml:3:41: train.engineered_reward: reads info.speed")
    assert "CartPole-v1's steps do not carry" in str(err.value)


def test_train_refuses_a_rollout_whose_observations_cannot_fit_in_memory():
    from metricwrap.check import preflight

    # 1,000,000 steps × 1,024 envs × 4 CartPole values × 4 bytes = 15.3 GiB
    plan = load_plan_text(
        "env: {id: CartPole-v1, num_envs: 1024}\nmetric: {catalog: standard_rl}\n"
        "agent: {params: {num_steps: 1000000}}\n",
        "big.yaml",
    )
    with pytest.raises(SpecError, match=r"big.yaml:3:9: agent.params: one rollout of "
                       r"1,000,000 steps × 1024 envs × 4 observation values needs 15.3 GiB"):
        preflight(plan)  # fmt: skip
