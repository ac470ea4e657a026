"""The exact terms' per-step rewards from the step a wrapper sees.

Under ``reward.decompose: auto`` a ν component that decomposes has its exact per-step reward
r_t = e_t (:mod:`metricwrap.reward.exact`), read from the step's fields as the trainer reads
them from a :class:`~metricwrap.data.runner.StepResult`: ``obs`` (s_t, the observation the
action was taken in), ``action`` (as the env received it), ``reward`` (the env's),
``terminated``, ``truncated`` and ``info.<key>`` — at an episode's last step under SAME_STEP
autoreset, the key's value in ``info["final_info"]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..data.runner import StepResult, step_info
from ..envs.vector_reward import VECTOR_REWARD
from ..reward.exact import ExactTerms

#: what a wrapper's step returned besides the observation: (env reward, terminated, truncated,
#: info), one env's values or a vector env's ``(N,)`` arrays
Step = tuple[Any, Any, Any, Mapping[str, Any]]


def exact_rewards(
    exact: ExactTerms, obs: np.ndarray, actions: Any, step: Step | None
) -> np.ndarray:
    """``(B, k)`` float32 exact rewards of one step of B envs: s_t ``(B, obs_dim)``, the actions
    ``(B, ...)`` and what the step returned."""
    reward, terminated, truncated, info = _given(step)
    rows = len(obs)
    result = StepResult(
        None,  # the next and final observations: no per-step expression reads them
        None,
        np.asarray(reward, dtype=np.float32).reshape(rows),
        np.asarray(terminated, dtype=bool).reshape(rows),
        np.asarray(truncated, dtype=bool).reshape(rows),
        step_info(info, exact.info_keys, rows),
    )
    return exact.rewards(exact.step_fields(obs, np.asarray(actions), result))


def one_step_fields(exact: ExactTerms, obs: np.ndarray, action: Any, step: Step) -> dict[str, Any]:
    """One env's step as :meth:`ExactTerms.rewards_one` reads it: the fields its terms read, the
    values :func:`exact_rewards` gives that row (``obs`` s_t and the action as float64, the
    env's reward through float32, the flags and info values as float64; under a vector
    reward, ``reward`` is the vector of ``info["vector_reward"]``). An info key the step lacks
    is left out (:func:`exact_rewards` then says which)."""
    reward, terminated, truncated, info = _given(step)
    fields: dict[str, Any] = {}
    for name in exact.step_reads:
        if name == "obs":
            fields[name] = obs.astype(np.float64)
        elif name == "action":
            a = np.asarray(action, dtype=np.float64)
            fields[name] = a if a.ndim else a[()]
        elif name == "reward" and exact.reward_entries:
            fields[name] = np.asarray(info[VECTOR_REWARD], dtype=np.float64).reshape(-1)
        elif name == "reward":
            fields[name] = np.float64(np.float32(reward))
        elif name in ("terminated", "truncated"):
            fields[name] = np.float64(bool(terminated if name == "terminated" else truncated))
        elif name[5:] in info:
            fields[name] = _number(info[name[5:]])
    return fields


def _given(step: Step | None) -> Step:
    if step is None:
        raise ValueError(
            "step: the exact terms (reward.decompose: auto) read the env's step; pass "
            "(env reward, terminated, truncated, info) as the step returned them"
        )
    return step


def _number(value: Any) -> Any:
    """An info value as a float64 scalar (a 1-D float64 array if it holds several numbers)."""
    if isinstance(value, (float, int, np.number, np.bool_)):
        return np.float64(value)
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    return a[0] if a.size == 1 else a


def merge(exact: ExactTerms, values: np.ndarray, learned: np.ndarray | None) -> np.ndarray:
    """``(B, k)`` exact and ``(B, D − k)`` learned rewards as ``(B, D)`` in ν's order.

    Example:
        >>> from metricwrap.metrics import Metric
        >>> from metricwrap.reward.exact import decompositions
        >>> from metricwrap.spec import MetricSpec
        >>> m = Metric(MetricSpec(components={"a": "max(reward)", "b": "sum(reward)"},
        ...                       aggregator="a + b"))
        >>> exact = ExactTerms(m, decompositions(m, None), None, gamma=1.0)
        >>> merge(exact, np.array([[5.0]]), np.array([[7.0]])).tolist()
        [[7.0, 5.0]]
    """
    if learned is None:
        return values  # every component exact: ν's order is theirs
    out = np.empty((len(values), exact.dim + exact.learned_dim), np.float32)
    out[:, exact.index] = values
    out[:, exact.learned] = learned
    return out
