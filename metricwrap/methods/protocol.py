"""What the loader asks of a method before any env is built: its name, its decisions about D′
and the spec, and its budget. A leaf: it imports no module that builds a run.

The run side (a method instance given a :class:`~metricwrap.methods.base.Context`) is in
:mod:`.base`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Protocol

if TYPE_CHECKING:
    from ..agents.protocol import Backend
    from ..metrics import Metric
    from ..spec import Spec


class Method(Protocol):
    name: ClassVar[str]
    #: warn when the learning rates break reward ≥ critic ≥ actor (the paper's condition)
    two_timescale: ClassVar[bool]
    #: the ν components that decompose get their exact per-step reward (reward.decompose)
    exact_rewards: ClassVar[bool]

    @classmethod
    def reward_dim(cls, spec: Spec, metric: Metric) -> int:
        """D′, the dimension of the reward the agent learns from."""
        ...

    @classmethod
    def overrides(cls, spec: Spec, backend: Backend) -> dict[str, Any]:
        """The spec fields (``section.field`` → value) this method sets on ``backend`` where
        the spec left them at their defaults; the loader applies them once."""
        ...

    @classmethod
    def check(cls, spec: Spec, backend: Backend) -> None:
        """Raise :class:`~metricwrap.errors.MethodError` where ``backend`` lacks what this
        method needs."""
        ...

    @classmethod
    def budget(
        cls, spec: Spec, rollout: int, episode_length: float, learns: bool
    ) -> tuple[int, dict, list[str]]:
        """(random-fill steps, one outer iteration's steps by phase, warnings about them) for
        rollouts of ``rollout`` env steps and episodes of ``episode_length``; ``learns``: is
        anything left for r_ψ to learn (see metricwrap.budget)."""
        ...
