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
from ..reward.exact import ExactTerms

#: what a wrapper's step returned besides the observation: (env reward, terminated, truncated,
#: info), one env's values or a vector env's ``(N,)`` arrays
Step = tuple[Any, Any, Any, Mapping[str, Any]]


def exact_rewards(
    exact: ExactTerms, obs: np.ndarray, actions: Any, step: Step | None
) -> np.ndarray:
    """``(B, k)`` float32 exact rewards of one step of B envs: s_t ``(B, obs_dim)``, the actions
    ``(B, ...)`` and what the step returned."""
    if step is None:
        raise ValueError(
            "step: the exact terms (reward.decompose: auto) read the env's step; pass "
            "(env reward, terminated, truncated, info) as the step returned them"
        )
    reward, terminated, truncated, info = step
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
