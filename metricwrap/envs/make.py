"""Build the vector env a spec describes."""

from __future__ import annotations

import importlib

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from ..errors import UserError
from ..spec import EnvSpec
from ..trust import check_module
from .env_wrappers import apply_wrappers, wrapper_class
from .vector_reward import with_vector_reward


def make_vector_env(
    spec: EnvSpec, autoreset: AutoresetMode = AutoresetMode.SAME_STEP, num_envs: int | None = None
) -> gym.vector.VectorEnv:
    """A Sync/AsyncVectorEnv of ``spec.num_envs`` copies of ``spec.id``, each wrapped in
    ``spec.wrappers`` (see :mod:`metricwrap.envs.env_wrappers`).

    Example:
        >>> from metricwrap.spec import EnvSpec
        >>> envs = make_vector_env(EnvSpec(id="CartPole-v1", num_envs=2))
        >>> envs.num_envs, envs.metadata["autoreset_mode"].name
        (2, 'SAME_STEP')
    """
    kwargs = dict(spec.kwargs)
    if spec.max_episode_steps is not None:
        kwargs["max_episode_steps"] = spec.max_episode_steps

    def thunk() -> gym.Env:
        # a vector reward (MO-Gymnasium) would fail in SyncVectorEnv's (N,) float64 rewards
        env = with_vector_reward(gym.make(spec.id, **kwargs))
        return apply_wrappers(env, spec.wrappers)

    if ":" in spec.id:  # "package.module:Env-v0": the module registers the env when imported
        module, _, name = spec.id.partition(":")
        why = check_module(module, None)  # the spec's declaration was checked when loaded
        if why is not None:
            raise UserError(f"env.id: {why}")
        try:
            importlib.import_module(module)
        except ImportError as err:
            raise UserError(f"env.id: cannot import {module!r}: {err}") from None
    else:
        name = spec.id
    try:
        env_spec = gym.spec(name)
    except gym.error.Error as err:
        raise UserError(f"env.id: {spec.id}: {err}") from None
    for i, wrapper in enumerate(spec.wrappers):  # imported (and refused) here, not in a worker
        wrapper_class(wrapper, f"env.wrappers[{i}] ({wrapper.name})")
    n = num_envs or spec.num_envs
    cls = gym.vector.SyncVectorEnv if spec.vectorization == "sync" else gym.vector.AsyncVectorEnv
    try:
        envs = cls([thunk] * n, autoreset_mode=autoreset)
    except (TypeError, ValueError) as err:  # an unknown argument, or a value the env refuses
        raise UserError(f"env.kwargs: {spec.id} rejected its kwargs: {err}") from None
    envs.spec = env_spec  # gymnasium leaves a vector env's spec None; errors name the env by it
    return envs


def time_limit(spec: EnvSpec) -> int | None:
    """The episode limit an env of ``spec`` runs under: ``env.max_episode_steps``, else its
    registration's (None: none), once :func:`make_vector_env` has imported its module."""
    if spec.max_episode_steps is not None:
        return spec.max_episode_steps
    try:
        return gym.spec(spec.id.partition(":")[2] or spec.id).max_episode_steps
    except gym.error.Error:
        return None
