"""Declared env wrappers (``env.wrappers``): applied alike in check, score_policy and training;
which ones a spec may name follows the trust rule."""

import csv
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from metricwrap.check import run_check
from metricwrap.envs import make_vector_env
from metricwrap.errors import SpecError, UserError
from metricwrap.evaluation import score_policy
from metricwrap.loader import load_plan_text, load_spec_text

# A wrapper the spec's author wrote; its import leaves a trace (importing is running code).
MODULE = """\
import os
import gymnasium as gym
open(os.environ["TRACE_FILE"], "a").write("imported\\\\n")


class ScaleReward(gym.RewardWrapper):
    def __init__(self, env, factor):
        super().__init__(env)
        self.factor = factor

    def reward(self, reward):
        return self.factor * reward


class NotAWrapper:
    def __init__(self, env):
        pass
"""

# CartPole pays 1 a step and cannot fall within 5 steps: with TimeLimit(5) and ScaleReward(3)
# every episode is exactly 5 steps and ν = sum(reward) = 15, whatever the policy.
SPEC = """\
code: [my_wrappers]
env:
  id: CartPole-v1
  wrappers:
    - {name: TimeLimit, kwargs: {max_episode_steps: 5}}
    - {name: "my_wrappers:ScaleReward", kwargs: {factor: 3.0}}
metric:
  components:
    ret: "sum(reward)"
    n: "length()"
  aggregator: "ret"
  set_size: 2
agent:
  params: {num_steps: 64, minibatch_size: 32, update_epochs: 1, hidden_sizes: [8]}
train: {method: ppo, total_steps: 256, eval_every: 128, eval_sets: 1, torch_threads: 1}
"""


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_wrappers.py").write_text(MODULE)
    trace = tmp_path / "trace.txt"
    monkeypatch.setenv("TRACE_FILE", str(trace))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_wrappers", raising=False)
    return trace


def test_wrappers_apply_in_check_and_score_policy(user_module):
    plan = load_plan_text(SPEC, "s.yaml")
    report = run_check(plan, episodes=3)
    assert report.nus.tolist() == [[15.0, 5.0]] * 3
    assert score_policy(plan, lambda obs: 0, episodes=2, seed=0) == 15.0
    envs = make_vector_env(plan.spec.env)
    assert [type(e).__name__ for e in _chain(envs.envs[0])][:2] == ["ScaleReward", "TimeLimit"]


def _chain(env):
    while hasattr(env, "env"):
        yield env
        env = env.env


def test_wrappers_apply_in_training(tmp_path, user_module):
    (tmp_path / "spec.yaml").write_text(SPEC)
    proc = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "train", "spec.yaml", "--out", "run"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env={"PYTHONPATH": str(tmp_path), "TRACE_FILE": str(user_module), "PATH": "/usr/bin"},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(tmp_path / "run" / "metrics.csv") as fh:
        evals = [(float(r["nu/ret"]), float(r["nu/n"])) for r in csv.DictReader(fh) if r["nu/ret"]]
    assert evals == [(15.0, 5.0)] * 3  # at steps 0, 128, 256


def test_flatten_observation_changes_the_space_the_agent_sees():
    spec = load_spec_text(
        "env: {id: CartPole-v1, wrappers: [FlattenObservation, "
        "{name: FrameStackObservation, kwargs: {stack_size: 3}}, FlattenObservation]}\n"
        "metric: {components: {n: 'length()'}, aggregator: n}\n",
        "s.yaml",
    )
    envs = make_vector_env(spec.env)
    obs, _ = envs.reset(seed=0)
    assert envs.single_observation_space.shape == (12,) and obs.shape == (1, 12)
    # right after reset the stack holds the reset observation three times (padding "reset")
    assert obs[0, :4].tolist() == obs[0, 4:8].tolist() == obs[0, 8:].tolist()
    nxt, *_ = envs.step(np.array([1]))
    assert nxt[0, :8].tolist() == obs[0, 4:].tolist() and nxt[0, 8:].tolist() != obs[0, 8:].tolist()


def spec_error(text: str) -> SpecError:
    with pytest.raises(SpecError) as err:
        load_spec_text(textwrap.dedent(text), "s.yaml")
    return err.value


def with_wrapper(entry: str, code: str = "") -> str:
    return f"{code}env:\n  id: CartPole-v1\n  wrappers:\n    - {entry}\n" + (
        "metric: {components: {n: 'length()'}, aggregator: n}\n"
    )


def test_unknown_wrapper_is_located_with_a_suggestion():
    err = spec_error(with_wrapper("ClipActon"))
    assert str(err).startswith("s.yaml:4:7: env.wrappers.0.name: unknown wrapper 'ClipActon'")
    assert "did you mean 'ClipAction'?" in err.message


@pytest.mark.parametrize("name", ["RecordVideo", "TransformObservation", "HumanRendering"])
def test_wrappers_that_write_files_or_take_code_are_refused(name):
    assert f"unknown wrapper '{name}'" in spec_error(with_wrapper(name)).message


def test_a_standard_library_wrapper_is_refused():
    err = spec_error(with_wrapper('{name: "os:system"}', "code: [os]\n"))
    assert "standard-library" in err.message


def test_an_undeclared_wrapper_module_is_refused_before_import(user_module):
    err = spec_error(with_wrapper('{name: "my_wrappers:ScaleReward", kwargs: {factor: 2}}'))
    assert "env.wrappers.0.name" in str(err) and "code: [my_wrappers]" in err.message
    assert not user_module.exists()  # never imported


def test_a_declared_class_that_is_not_a_wrapper_is_refused(user_module):
    spec = load_spec_text(with_wrapper('"my_wrappers:NotAWrapper"', "code: [my_wrappers]\n"), "s")
    with pytest.raises(UserError, match=r"env.wrappers\[0\].*not a gymnasium.Wrapper subclass"):
        make_vector_env(spec.env)


def test_kwargs_a_wrapper_rejects_name_the_wrapper():
    spec = load_spec_text(with_wrapper("{name: TimeLimit, kwargs: {max_episod_steps: 3}}"), "s")
    with pytest.raises(UserError, match=r"env.wrappers\[0\] \(TimeLimit\): .*max_episod_steps"):
        make_vector_env(spec.env)
