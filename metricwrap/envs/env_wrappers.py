"""The wrappers a spec declares in ``env.wrappers``, applied to each sub-env.

Which wrappers a spec may name follows :mod:`metricwrap.trust`: Gymnasium's in-memory
transforms by bare name (:data:`metricwrap.trust.GYMNASIUM_WRAPPERS`), anything else as
``"package.module:Class"`` from a module the spec lists in ``code:``, and only a subclass of
``gymnasium.Wrapper``. They wrap the env innermost first (the first in the list sees the raw
env), after a vector reward has been made Gymnasium-vector-ready
(:mod:`metricwrap.envs.vector_reward`). The metric is computed on what the wrapped env returns.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import gymnasium.wrappers

from ..errors import UserError
from ..spec import WrapperSpec
from ..trust import GYMNASIUM_WRAPPERS, RefusedImport, import_trusted, split_reference


def wrapper_class(wrapper: WrapperSpec, where: str) -> type[gym.Wrapper]:
    """The class ``wrapper.name`` names, imported only if the trust rule lets it.

    Example:
        >>> wrapper_class(WrapperSpec(name="FlattenObservation"), "env.wrappers[0]").__name__
        'FlattenObservation'
    """
    parts = split_reference(wrapper.name)
    if parts is None:
        if wrapper.name not in GYMNASIUM_WRAPPERS:
            raise UserError(f"{where}: {wrapper.name!r} is not a wrapper a spec may name")
        return getattr(gymnasium.wrappers, wrapper.name)
    try:
        cls = import_trusted(*parts)
    except RefusedImport as err:
        raise UserError(f"{where}: {err}") from None
    if not (isinstance(cls, type) and issubclass(cls, gym.Wrapper)):
        raise UserError(
            f"{where}: {wrapper.name!r} is not a gymnasium.Wrapper subclass: a spec wraps its "
            "env only in classes written as Gymnasium wrappers"
        )
    return cls


def _plain(value: Any) -> Any:
    """YAML values as plain Python ones: a wrapper may check ``type(x) is float``, and the
    loader's round-trip scalars are subclasses."""
    if isinstance(value, bool) or value is None:
        return value
    for kind in (int, float, str):
        if isinstance(value, kind):
            return kind(value)
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def apply_wrappers(env: gym.Env, wrappers: list[WrapperSpec]) -> gym.Env:
    """``env`` wrapped in each declared wrapper, the first innermost.

    Example:
        >>> env = apply_wrappers(gym.make("CartPole-v1"), [WrapperSpec(name="TimeLimit",
        ...                      kwargs={"max_episode_steps": 3})])
        >>> _ = env.reset(seed=0)
        >>> [env.step(0)[3] for _ in range(3)]
        [False, False, True]
    """
    for i, wrapper in enumerate(wrappers):
        where = f"env.wrappers[{i}] ({wrapper.name})"
        cls = wrapper_class(wrapper, where)
        try:
            env = cls(env, **_plain(dict(wrapper.kwargs)))
        except Exception as err:  # noqa: BLE001 - the wrapper's own checks: a user error
            raise UserError(
                f"{where}: the wrapper rejected its kwargs {wrapper.kwargs}: "
                f"{type(err).__name__}: {err}"
            ) from None
    return env
