"""A ``gymnasium.Wrapper`` whose reward is learned online from the declared metric."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from ..data.trajectory import StepRecorder
from ..envs.vector_reward import VECTOR_REWARD, with_vector_reward
from ..plan import Plan
from ..spec import Spec
from .online import REFIT_BUDGET, OnlineReward, OnlineState


class MetricReward(OnlineState, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Replaces the env's reward with the reward learned from ``spec``'s metric.

    ``step`` returns, for the action a_t taken in s_t (the observation of the previous
    ``reset``/``step``),

        vector=False:  w · r_t  as a Python float (SB3's check_env rejects np.float32)
        vector=True:   r_t      a ``(D,)`` float32 array; ``reward_space`` is Box (D,)

    with r_t the reward of every ν component in ν's order — its exact per-step term where it
    decomposes (``reward.decompose: auto``), else the target-smoothed learned r_ψ(s_t, a_t) —
    and w = ∇ρ̂(Ĵ) (see :mod:`.online`). Either way ``info["vector_reward"]`` holds r_t and
    ``info["env_reward"]`` the env's own reward (an MO-Gymnasium env's reward vector, which
    ν reads as ``reward``, ``(T, k)``). At an episode's last step ``info["metric"]`` holds its
    ν by component name (``"nu"``), the running ρ over the n_η·k latest finished episodes
    (``"rho"``), the refits done and the last fit's statistics (``"fit"``). Finished episodes
    train the reward online; ``self.online`` holds that state.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text("env: {id: Pendulum-v1}\\n"
        ...     "metric: {components: {ret: 'sum(reward)', top: 'max(obs[0])'},"
        ...     " aggregator: ret + top}")
        >>> env = MetricReward(gym.make("Pendulum-v1"), spec, vector=True)
        >>> obs, info = env.reset(seed=0)
        >>> obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        >>> r.shape, bool(np.isclose(r[0], info["env_reward"]))  # ret exact, top learned
        ((2,), True)
        >>> sorted(k for k in info if "reward" in k)
        ['env_reward', 'vector_reward']
    """

    def __init__(
        self,
        env: gym.Env,
        spec: Spec | Plan,
        *,
        vector: bool = False,
        refit_every: int | None = None,
        seed: int = 0,
        refit: str = "sync",
        refit_budget: float | None = REFIT_BUDGET,
    ):
        if not isinstance(env, gym.Env):
            raise TypeError(
                f"env: expected a gymnasium.Env; got {type(env).__name__} (for a "
                "vector env use MetricRewardVector)"
            )
        # the Spec, not its Plan, is recorded: gym.make copies these, and a compiled metric
        # does not survive a copy (a re-made env resolves the spec again)
        recorded = spec.spec if isinstance(spec, Plan) else spec
        gym.utils.RecordConstructorArgs.__init__(
            self,
            spec=recorded,
            vector=vector,
            refit_every=refit_every,
            seed=seed,
            refit=refit,
            refit_budget=refit_budget,
        )
        # an MO-Gymnasium env's reward vector goes to info["vector_reward"], where the
        # recorder takes it (the env's step then returns its sum)
        inner = with_vector_reward(env)
        self._env_vector = inner is not env
        gym.Wrapper.__init__(self, inner)
        self.online = OnlineReward(
            spec,
            env.observation_space,
            env.action_space,
            refit_every=refit_every,
            seed=seed,
            refit=refit,
            refit_budget=refit_budget,
        )
        self.vector = vector
        if vector:
            self.reward_space = gym.spaces.Box(-np.inf, np.inf, (self.online.dim,), np.float32)
        # A single env never autoresets: an episode runs from reset() to its end.
        self.recorder = StepRecorder(self.online.info_keys)
        self._obs: np.ndarray | None = None  # s_t, flat float32, as r(s, a) reads it

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env; an unfinished episode is dropped (it has no ν)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = np.array(obs, dtype=np.float32).reshape(-1)
        self.recorder.start(obs)
        return obs, info

    def step(
        self, action: Any
    ) -> tuple[Any, SupportsFloat | np.ndarray, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        obs_t = self._obs
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        step = (env_reward, terminated, truncated, info)
        vec, scalar = self.online.reward_one(obs_t, action, step)  # one consistent reward
        obs32 = np.array(obs, dtype=np.float32)  # a copy: the env may reuse its array
        self._obs = obs32 if obs32.ndim == 1 else obs32.reshape(-1)
        finished = self.recorder.add(
            action, obs32, env_reward, terminated, truncated, info, owned=True
        )
        out = dict(info)
        if finished is not None:
            rho = self.online.add_episodes([finished])
            out["metric"] = self.online.episode_info(finished.nu, rho)
        out["vector_reward"] = vec
        out["env_reward"] = info[VECTOR_REWARD] if self._env_vector else env_reward
        return obs, vec if self.vector else scalar, terminated, truncated, out

    def close(self) -> None:
        """Close the env (and, under ``refit="process"``, stop the reward-fit process)."""
        self.online.close()
        super().close()
