"""What every method shares: the protocol, the located capability error, the divergence check."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import torch

from ..errors import RunError

if TYPE_CHECKING:
    from ..agents.protocol import Backend
    from ..metrics import Metric
    from ..spec import Spec
    from ..train.loop import Trainer


class MethodError(Exception):
    """The spec asks a method of a backend that cannot do it; located at ``path``."""

    def __init__(self, path: list[str], message: str):
        super().__init__(message)
        self.path, self.message = path, message


class Method(Protocol):
    name: ClassVar[str]
    #: warn when the learning rates break reward ≥ critic ≥ actor (the paper's condition)
    two_timescale: ClassVar[bool]

    @classmethod
    def reward_dim(cls, spec: Spec, metric: Metric) -> int:
        """D′, the dimension of the reward the agent learns from."""
        ...

    @classmethod
    def check(cls, spec: Spec, backend: Backend) -> None:
        """Raise :class:`MethodError` where ``backend`` lacks what this method needs."""
        ...

    @classmethod
    def budget(cls, spec: Spec, rollout: int, episode_length: float) -> tuple[int, dict]:
        """(random-fill steps, one outer iteration's steps by phase) for rollouts of
        ``rollout`` env steps and episodes of ``episode_length`` (see metricwrap.budget)."""
        ...

    def __init__(self, trainer: Trainer) -> None: ...

    def start(self) -> None:
        """Before the first outer iteration (e.g. the random fill of 𝔅)."""
        ...

    def iterate(self) -> dict[str, float]:
        """One outer iteration; the diagnostics for metrics.csv."""
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


class MethodBase:
    """Defaults for a method: no capability requirements, nothing to do at the start, no
    state of its own beyond the trainer's."""

    name: ClassVar[str]
    two_timescale: ClassVar[bool] = False

    def __init__(self, trainer: Trainer) -> None:
        self.trainer = trainer

    @classmethod
    def check(cls, spec: Spec, backend: Backend) -> None:
        return None

    @classmethod
    def budget(cls, spec: Spec, rollout: int, episode_length: float) -> tuple[int, dict]:
        return 0, {"train": rollout}  # one rollout per iteration

    def start(self) -> None:
        return None

    def episode_length(self) -> float | None:
        """The mean length of the episodes the method has seen so far (None: none), for the
        budget's episode-counted phases."""
        return None

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        return None


def identity_rho(v: torch.Tensor) -> torch.Tensor:
    """ρ̂(y) = y for one reward component: ``(..., 1)`` → ``(...)``."""
    return v[..., 0]


def checked(stats: dict[str, float], what: str) -> dict[str, float]:
    """``stats`` unchanged, or a RunError naming the non-finite ones (a diverged update)."""
    bad = {k: v for k, v in stats.items() if isinstance(v, float) and not math.isfinite(v)}
    if bad:
        raise RunError(f"the {what} diverged ({', '.join(f'{k}={v}' for k, v in bad.items())})")
    return stats
