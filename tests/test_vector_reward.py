"""Vector-reward envs (MO-Gymnasium's convention) as first-class input: ``reward`` is (T, k) in a
ν component and ``reward[i]`` selects a component, from the recorder through ``check`` and
``train``."""

import csv
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

from metricwrap.data.trajectory import EpisodeRecorder, autoreset_mode
from metricwrap.envs.vector_reward import VectorRewardInfo, with_vector_reward
from metricwrap.expr import NuExpr
from metricwrap.metrics import Metric
from metricwrap.metrics.metric import ComponentError
from metricwrap.spec import MetricSpec

ROOT = Path(__file__).resolve().parents[1]

# Written to a module the spec declares (`code: [two_obj_env]`): an env the project did not
# write, made through the trust rule's "module:Env-v0" form.
ENV_MODULE = '''\
import gymnasium as gym
import numpy as np


class TwoObjective(gym.Env):
    """reward = [1, a] (a vector, MO-Gymnasium style); obs = [t]; 5 steps an episode."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    reward_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        a = float(np.clip(action[0], -1.0, 1.0))
        reward = np.array([1.0, a], np.float32)
        return np.array([self.t], np.float32), reward, self.t >= 5, False, {}


gym.register("TwoObjective-v0", entry_point=TwoObjective)
'''


def two_objective(offset=0):
    namespace = {}
    exec(
        ENV_MODULE.replace('gym.register("TwoObjective-v0", entry_point=TwoObjective)', ""),
        namespace,
    )
    return namespace["TwoObjective"]()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_recorder_stores_the_reward_vector_exactly(mode):
    envs = gym.vector.SyncVectorEnv(
        [lambda: with_vector_reward(two_objective())] * 2, autoreset_mode=mode
    )
    rec = EpisodeRecorder(2, set(), autoreset_mode(envs))
    obs, _ = envs.reset(seed=0)
    rec.start(obs)
    finished, scalar = [], []
    for k in range(13):  # two whole episodes per sub-env, the second reset crossed
        act = np.array([[0.25 * (k % 4)], [-0.5]], np.float32)
        nxt, r, term, trunc, info = envs.step(act)
        scalar.append(r)
        finished += rec.add(act, nxt, r, term, trunc, info)
    assert len(finished) == 4
    for t in finished:
        assert t.fields["reward"].shape == (5, 2)
        assert t.fields["reward"][:, 0].tolist() == [1.0] * 5
        # reward[1] is the action the step was taken with: exact, no fake reset row
        assert t.fields["reward"][:, 1].tolist() == t.fields["action"][:, 0].tolist()
        assert NuExpr("sum(reward[0])").evaluate(t.fields) == 5.0
        assert NuExpr("sum(reward[1]) - sum(action[0])").evaluate(t.fields) == 0.0
    # what SyncVectorEnv (and a method on the env's own reward) sees is the sum 1 + a
    assert np.allclose(scalar[0], [1.0, 0.5])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_an_episode_that_ends_at_its_first_step_keeps_its_reward_vector(mode):
    # deep-sea-treasure: action 1 (down) from the start reaches the 0.7 treasure at once, a
    # one-step episode with the vector reward (treasure, time) = (0.7, −1)
    mo_gym = pytest.importorskip("mo_gymnasium", reason="needs the optional extra metricwrap[mo]")
    envs = gym.vector.SyncVectorEnv(
        [lambda: with_vector_reward(mo_gym.make("deep-sea-treasure-v0"))] * 2,
        autoreset_mode=mode,
    )
    rec = EpisodeRecorder(2, set(), autoreset_mode(envs))
    obs, _ = envs.reset(seed=0)
    rec.start(obs)
    finished = []
    for _ in range(4):  # under NEXT_STEP every other step is the reset transition
        nxt, r, term, trunc, info = envs.step(np.array([1, 1]))
        finished += rec.add(np.array([1, 1]), nxt, r, term, trunc, info)
    assert len(finished) == (4 if mode == AutoresetMode.NEXT_STEP else 8)  # two envs
    for t in finished:
        assert t.length == 1
        assert t.fields["reward"].tolist() == [[pytest.approx(0.7), -1.0]]
        assert NuExpr("sum(reward[0])").evaluate(t.fields) == pytest.approx(0.7)


def test_a_vector_reward_env_fails_in_syncvectorenv_without_the_wrapper():
    # the user's traceback of issue 18: SyncVectorEnv's rewards are a float64 (N,) array
    envs = gym.vector.SyncVectorEnv([two_objective])
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="sequence"):
        envs.step(np.zeros((1, 1), np.float32))


def test_a_reduced_vector_must_select_a_component():
    metric = Metric(MetricSpec(components={"both": "sum(reward)"}, aggregator="both"))
    fields = {"reward": np.ones((4, 3)), "obs": np.zeros((4, 1))}
    with pytest.raises(ComponentError, match=r"reward has several entries per step.*reward\[0\]"):
        metric.nu(fields)


def test_reward_index_on_a_scalar_reward_says_so():
    metric = Metric(MetricSpec(components={"c": "sum(reward[1])"}, aggregator="c"))
    with pytest.raises(ComponentError, match=r"reward is one number per step; reward\[1\]"):
        metric.nu({"reward": np.ones(4)})


def test_wrapper_checks_the_declared_reward_space():
    class Liar(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (1,))
        action_space = gym.spaces.Discrete(2)
        reward_space = gym.spaces.Box(-1, 1, (3,))

        def reset(self, *, seed=None, options=None):
            return np.zeros(1, np.float32), {}

        def step(self, action):
            return np.zeros(1, np.float32), np.zeros(2), False, False, {}

    env = VectorRewardInfo(Liar())
    env.reset()
    with pytest.raises(ValueError, match=r"reward_space of shape \(3,\).*shape \(2,\)"):
        env.step(0)


SPEC = """\
code: [two_obj_env]
env:
  id: "two_obj_env:TwoObjective-v0"
metric:
  components:
    steps: "sum(reward[0])"
    push: "mean(reward[1])"
  aggregator: "steps + push"
  set_size: 2
reward: {hidden_sizes: [8], updates: 2}
outer: {batch_sets: 2, extra_sets: 1, candidates: 2, new_trajectories: 2, replay_capacity: 8,
        initial_trajectories: 4, inner_iterations: 1}
agent:
  params: {num_steps: 64, minibatch_size: 32, update_epochs: 1, hidden_sizes: [8]}
train: {total_steps: 600, eval_every: 300, eval_sets: 1, torch_threads: 1}
"""


def evaluated(run: Path, column: str) -> list[float]:
    with open(run / "metrics.csv") as fh:
        return [float(row[column]) for row in csv.DictReader(fh) if row[column]]


def run_cli(args, tmp_path):
    env = {"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
    )


def test_vector_reward_env_checks_and_trains_end_to_end(tmp_path):
    (tmp_path / "two_obj_env.py").write_text(ENV_MODULE)
    (tmp_path / "spec.yaml").write_text(SPEC)
    proc = run_cli(["check", "spec.yaml", "--episodes", "2"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "two_obj_env" in proc.stdout  # the declared module, listed
    assert "steps" in proc.stdout and "5" in proc.stdout
    proc = run_cli(["train", "spec.yaml", "--out", "run"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # ν_steps = sum(reward[0]) = 5 on every evaluation: the reward vector reached the metric
    assert evaluated(tmp_path / "run", "nu/steps") == [5.0] * 3  # at steps 0, 300, 600


def test_mo_gymnasium_worked_example_checks(tmp_path):
    pytest.importorskip("mo_gymnasium", reason="needs the optional extra metricwrap[mo]")
    import re

    from metricwrap.check import run_check
    from metricwrap.loader import load_plan_text
    from metricwrap.reference import DOC

    text = re.search(r"```yaml\n(name: mo_hopper.*?)```", DOC.read_text(), re.S).group(1)
    report = run_check(load_plan_text(text, "mo_hopper.yaml"), episodes=2)
    assert report.nus.shape == (2, 3)
    assert (report.nus[:, 1] > 0).all() and (report.nus[:, 2] <= 0).all()  # height, −cost


MO_SPEC = """\
code: [mo_gymnasium]
env:
  id: "mo_gymnasium:mo-mountaincar-v0"
  max_episode_steps: 20
metric:
  components:
    time: "sum(reward[0])"
    reverse: "sum(reward[1])"
  aggregator: "time + reverse"
  set_size: 2
agent:
  params: {num_steps: 64, minibatch_size: 32, update_epochs: 1, hidden_sizes: [8]}
train: {method: ppo, total_steps: 256, eval_every: 128, eval_sets: 1, torch_threads: 1}
"""


def test_mo_gymnasium_env_checks_and_trains_from_the_cli(tmp_path):
    pytest.importorskip("mo_gymnasium", reason="needs the optional extra metricwrap[mo]")
    (tmp_path / "spec.yaml").write_text(MO_SPEC)
    proc = run_cli(["check", "spec.yaml", "--episodes", "2"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    # mo-mountaincar's time penalty is −1 a step: 20 steps, ν_time = −20 exactly
    assert re.search(r"mean\s*│\s*│\s*-20\b", proc.stdout), proc.stdout
    proc = run_cli(["train", "spec.yaml", "--out", "run"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert evaluated(tmp_path / "run", "nu/time") == [-20.0] * 3  # at steps 0, 128, 256


# ---- MO-Gymnasium envs wrapped directly: metricwrap.wrap(mo_gym.make(...), spec) ---------------

DST_SPEC = """\
env: {id: deep-sea-treasure-v0}   # not made by the wrappers: the env is the one wrapped
metric:
  components: {treasure: "sum(reward[0])", time: "sum(reward[1])"}
  aggregator: "treasure + time"
  set_size: 2
outer: {batch_sets: 2, extra_sets: 1}
reward: {updates: 2}
"""
# deep-sea-treasure: the submarine starts at (0, 0); "down" (action 1) from there finds the
# 0.7 treasure at once (an episode of one step, ν = (0.7, −1)); "right, down, down" from the
# start reaches the 8.2 treasure at (2, 1) in three steps (ν = (8.2, −3))
TREASURE_07, TREASURE_82 = np.float32(0.7), np.float32(8.2)


@pytest.mark.parametrize("vector", [False, True])
def test_an_mo_gymnasium_env_is_wrapped_directly_one_step_episodes_included(vector):
    mo_gym = pytest.importorskip("mo_gymnasium", reason="needs the optional extra metricwrap[mo]")
    import warnings

    from metricwrap import wrap
    from metricwrap.loader import load_spec_text

    spec = load_spec_text(DST_SPEC, "dst.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the env's own Box precision notice
        env = wrap(mo_gym.make("deep-sea-treasure-v0"), spec, vector=vector, refit_every=1)
        ends = []
        for actions in ([1], [3, 1, 1], [1]):
            env.reset(seed=0)
            for a in actions:
                _, r, terminated, _, info = env.step(a)
            assert terminated and info["env_reward"].shape == (2,)  # the env's own vector
            ends.append(info["metric"])
    assert env.online.dim == 2 and (not vector or env.reward_space.shape == (2,))
    np.testing.assert_array_equal(
        env.online.buffer.nus, [[TREASURE_07, -1.0], [TREASURE_82, -3.0], [TREASURE_07, -1.0]]
    )
    assert ends[0]["nu"] == {"treasure": TREASURE_07, "time": -1.0}
    assert ends[1]["rho"] == pytest.approx((TREASURE_07 + TREASURE_82) / 2 - 2.0)
    assert env.online.refits == 2  # at the 2nd and 3rd episode ends (n_η = 2 in 𝔅)


def test_an_mo_gymnasium_vector_env_is_wrapped_directly():
    mo_gym = pytest.importorskip("mo_gymnasium", reason="needs the optional extra metricwrap[mo]")
    import warnings

    from metricwrap import wrap
    from metricwrap.loader import load_spec_text

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        envs = mo_gym.wrappers.vector.MOSyncVectorEnv(
            [lambda: mo_gym.make("deep-sea-treasure-v0") for _ in range(2)]
        )
        env = wrap(envs, load_spec_text(DST_SPEC, "dst.yaml"), vector=True, refit_every=100)
        env.reset(seed=0)
        infos = [env.step(np.array(a))[-1] for a in ([1, 3], [0, 1], [1, 1])]
    # sub-env 0 ends on its first step, fakes its reset at the 2nd (NEXT_STEP), ends again at
    # the 3rd; sub-env 1 ends at the 3rd step (right, down, down)
    assert [i.get("_metric", np.zeros(2, bool)).tolist() for i in infos] == [
        [True, False],
        [False, False],
        [True, True],
    ]
    np.testing.assert_array_equal(infos[2]["metric"]["nu"]["treasure"], [TREASURE_07, TREASURE_82])
    np.testing.assert_array_equal(infos[2]["metric"]["nu"]["time"], [-1.0, -3.0])
    np.testing.assert_array_equal(infos[0]["env_reward"], [[TREASURE_07, -1.0], [0.0, -1.0]])
    assert env.reward_space.shape == (2, 2) and infos[0]["vector_reward"].shape == (2, 2)


def test_a_per_step_reward_reads_one_objective_of_a_vector_reward(tmp_path):
    # the runner returns a vector info field (N, k) even where only final_info has it (an
    # episode of one step under SAME_STEP), and a rollout stores it (T, N, k)
    mo_gym = pytest.importorskip("mo_gymnasium", reason="needs the optional extra metricwrap[mo]")
    from metricwrap.data.runner import EnvRunner, StepCounter
    from metricwrap.loader import load_spec_text
    from metricwrap.train import train

    envs = gym.vector.SyncVectorEnv(
        [lambda: with_vector_reward(mo_gym.make("deep-sea-treasure-v0"))] * 2,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    runner = EnvRunner(envs, StepCounter(), set(), frozenset({"vector_reward"}))
    runner.reset(0)
    step = runner.step(np.array([1, 1]), "train")
    assert step.info["vector_reward"].tolist() == [[pytest.approx(0.7), -1.0]] * 2
    text = (
        "code: [mo_gymnasium]\nenv: {id: 'mo_gymnasium:deep-sea-treasure-v0'}\n"
        "metric: {components: {treasure: 'sum(reward[0])'}, aggregator: treasure}\n"
        "agent: {params: {num_steps: 64, minibatch_size: 32, update_epochs: 1}}\n"
        "train: {method: ppo, total_steps: 256,\n"
        "        engineered_reward: '0.5 * info.vector_reward[0] + 2 * info.vector_reward[1]'}\n"
    )
    result = train(load_spec_text(text), seed=0, run_dir=tmp_path / "run", progress=False)
    assert result.env_steps >= 256 and result.final_metric is not None


def test_objectives_of_a_vector_reward_get_their_exact_rewards(tmp_path):
    # ν = (sum(reward[0]), mean(reward[1])) decomposes: r_t = (reward[0], reward[1] / L), read
    # from the step's vector reward, in ν's order
    from metricwrap.loader import load_plan_text
    from metricwrap.train.loop import Trainer

    (tmp_path / "two_obj_env.py").write_text(ENV_MODULE)
    sys.path.insert(0, str(tmp_path))
    try:
        text = SPEC.replace(
            'id: "two_obj_env:TwoObjective-v0"', 'id: "two_obj_env:TwoObjective-v0"\n  '
            "max_episode_steps: 5"
        )  # a mean needs its fixed length
        plan = load_plan_text(text, "two.yaml")
        assert plan.reward.exact.index == [0, 1] and not plan.reward.learns
        trainer = Trainer(plan, seed=0)
        try:
            trainer.runner.reset(0)
            rollout = trainer.agent.collect(trainer.runner)
            r = trainer.method.loop.reward.rollout(rollout)
            vector = rollout.info["vector_reward"]  # (T, N, 2): what the env returned
            assert torch.equal(r[..., 0], vector[..., 0].float())
            assert torch.allclose(r[..., 1], vector[..., 1].float() / 5)
        finally:
            trainer.close()
    finally:
        sys.path.remove(str(tmp_path))
