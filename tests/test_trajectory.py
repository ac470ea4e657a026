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
