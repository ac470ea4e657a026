"""Episode recording is exact under NEXT_STEP and SAME_STEP autoreset."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from metricwrap.data.trajectory import EpisodeRecorder, autoreset_mode
from metricwrap.errors import ExprError
from metricwrap.expr import NuExpr, StepExpr


class Counter(gym.Env):
    """obs = [episode id, t]; reward = t; info.tag = 10·t; episode i lasts i + 2 steps."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, offset=0):
        self.episode = offset - 2  # env 0 plays episodes 0, 2, 4 ...; env 1 plays 1, 3, 5 ...

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 2
        self.t = 0
        return np.array([self.episode, 0], np.float32), {"tag": 0.0}

    def step(self, action):
        self.t += 1
        done = self.t >= self.episode + 2
        obs = np.array([self.episode, self.t], np.float32)
        return (
            obs,
            float(self.t),
            done and self.episode % 2 == 0,
            done and self.episode % 2 == 1,
            {"tag": 10.0 * self.t},
        )


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_recorded_episodes_are_exact(mode):
    envs = gym.vector.SyncVectorEnv([lambda: Counter(0), lambda: Counter(1)], autoreset_mode=mode)
    rec = EpisodeRecorder(2, {"tag"}, autoreset_mode(envs))
    obs, _ = envs.reset(seed=0)
    rec.start(obs)
    finished = []
    for _ in range(12):
        act = np.full((2, 1), 0.5, np.float32)
        finished += rec.add(act, *envs.step(act))
    by_episode = {int(t.obs[0, 0]): t for t in finished}
    for ep in (0, 1, 2, 3):
        t = by_episode[ep]
        n = ep + 2
        assert t.length == n
        assert t.fields["obs"][:, 1].tolist() == list(range(n))  # s_0 .. s_{T-1}
        assert t.fields["reward"].tolist() == [
            float(k) for k in range(1, n + 1)
        ]  # no fake 0 reward
        assert t.fields["info.tag"].tolist() == [10.0 * k for k in range(1, n + 1)]
        assert t.final_obs.tolist() == [ep, n]  # the true s_T
        # s_1 .. s_T: the last row is the true final observation, not s_0 of the next episode
        assert t.fields["next_obs"].tolist() == [[ep, k] for k in range(1, n + 1)]
        assert t.fields["terminated"][-1] == float(ep % 2 == 0)
        assert t.fields["truncated"][-1] == float(ep % 2 == 1)
        assert t.fields["terminated"][:-1].sum() == t.fields["truncated"][:-1].sum() == 0


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_final_state_metric_reads_the_true_final_observation(mode):
    # "ended at the goal": last(next_obs[1]) is t at the final step, i.e. the episode length;
    # last(obs[1]) is one short (s_{T-1}) — the silent error the next_obs field removes.
    envs = gym.vector.SyncVectorEnv([lambda: Counter(0), lambda: Counter(1)], autoreset_mode=mode)
    rec = EpisodeRecorder(2, set(), autoreset_mode(envs))
    obs, _ = envs.reset(seed=0)
    rec.start(obs)
    finished = []
    for _ in range(12):
        act = np.zeros((2, 1), np.float32)
        finished += rec.add(act, *envs.step(act))
    reached = NuExpr("last(next_obs[1]) >= 4")
    final, before = NuExpr("last(next_obs[1])"), NuExpr("last(obs[1])")
    by_episode = {int(t.obs[0, 0]): t for t in finished}
    for ep in (0, 1, 2, 3):
        t = by_episode[ep]
        assert final.evaluate(t.fields) == ep + 2
        assert before.evaluate(t.fields) == ep + 1
        assert reached.evaluate(t.fields) == float(ep + 2 >= 4)
        assert NuExpr("first(next_obs[1]) - first(obs[1])").evaluate(t.fields) == 1.0


def test_next_obs_is_refused_in_a_per_step_reward():
    with pytest.raises(ExprError, match="next_obs is recorded for ν components only"):
        StepExpr("next_obs[0]")


class Quirky(gym.Env):
    """Episodes of 3–6 steps with every kind of info field: always there ('tag'), missing at
    some steps ('sometimes'), non-numeric ('name'), a per-step vector ('vec'), a bool
    ('flag'), and a reward vector in info['vector_reward'] except at some steps."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2, 2), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self):
        self.rng = np.random.default_rng(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.length = 0, int(self.rng.integers(3, 7))
        return self.rng.normal(size=(2, 2)).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        info = {"tag": 0.5 * self.t, "name": "x", "vec": np.ones(3), "flag": self.t % 2 == 0}
        if self.rng.random() < 0.7:
            info["sometimes"] = float(self.t)
        if self.rng.random() < 0.9:
            info["vector_reward"] = self.rng.normal(size=2)
        end = self.t >= self.length
        obs = self.rng.normal(size=(2, 2))  # float64: recorded as float32
        return obs, float(self.rng.normal()), end and self.t % 2 == 0, end and self.t % 2 == 1, info


@pytest.mark.parametrize("info_keys", [None, {"tag", "sometimes", "name", "flag", "absent"}])
def test_the_single_env_recorder_gives_the_vector_recorders_episodes(info_keys):
    """StepRecorder (the single-env wrapper's, list appends) against EpisodeRecorder(1) under
    NEXT_STEP, field for field, bit for bit — a step after an episode's end without a reset
    included (the reset transition of NEXT_STEP: not recorded)."""
    from metricwrap.data.trajectory import StepRecorder

    env = Quirky()
    single = StepRecorder(info_keys)
    vector = EpisodeRecorder(1, info_keys, AutoresetMode.NEXT_STEP)
    obs, _ = env.reset(seed=0)
    single.start(obs)
    vector.start(np.asarray(obs, np.float32)[None])
    got, want = [], []
    rng = np.random.default_rng(1)
    for step in range(200):
        action = rng.uniform(-2, 2, size=2)
        obs, r, term, trunc, info = env.step(action)
        done = single.add(action, obs, r, term, trunc, info)
        got += [] if done is None else [done]
        batched = {
            k: (v,) if k != "vector_reward" else np.asarray(v)[None] for k, v in info.items()
        }
        want += vector.add(action[None], np.asarray(obs)[None], (r,), (term,), (trunc,), batched)
        if (term or trunc) and step % 3 != 0:  # else: step on without a reset
            obs, _ = env.reset()
            single.start(obs)
            vector.start(np.asarray(obs, np.float32)[None])
    assert len(got) == len(want) > 20
    keys = {k for t in got for k in t.fields}
    assert "info.tag" in keys and "info.flag" in keys and "info.name" not in keys
    assert "info.vec" not in keys and "info.absent" not in keys
    assert any("info.sometimes" in t.fields for t in got)  # kept where present at every step
    assert any("info.sometimes" not in t.fields for t in got)
    for a, b in zip(got, want):
        assert a.fields.keys() == b.fields.keys()
        for k in a.fields:
            assert a.fields[k].dtype == b.fields[k].dtype, k
            np.testing.assert_array_equal(a.fields[k], b.fields[k], err_msg=k)
        np.testing.assert_array_equal(a.final_obs, b.final_obs)
        assert (a.env, a.end_step) == (b.env, b.end_step)
        assert a.fields["reward"].shape == (a.length, 2)
