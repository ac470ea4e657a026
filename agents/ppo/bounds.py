"""A Box policy's samples onto the env's action bounds, and back (for ``actor.init_action``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.spaces import Box

from ..networks import Distribution
from ..protocol import AgentConfigError
from .config import resolve_distribution


def read_action_space(
    space: gym.Space, distribution: str, rescale_actions: bool
) -> tuple[bool, int, Distribution | None, ActionBounds | None]:
    """(discrete, act_dim, the policy's distribution (None: a categorical), its
    `ActionBounds` over a Box) for a `Discrete` or 1-D `Box` action space and the config's
    ``distribution`` and ``rescale_actions``.

    Raises:
        AgentConfigError: a bounded distribution on infinite bounds.
    """
    if isinstance(space, gym.spaces.Discrete):
        return True, int(space.n), None, None
    if not isinstance(space, Box) or len(space.shape) != 1:
        raise ValueError(f"PPOAgent needs a 1-D Box or a Discrete action space; got {space}")
    low, high = space.low.astype(np.float32), space.high.astype(np.float32)
    chosen = resolve_distribution(distribution, low, high)
    if chosen != "gaussian" and not np.isfinite([low, high]).all():
        raise AgentConfigError(
            f"agent.params.distribution: {chosen!r} needs finite action bounds; the action "
            f"space is {space} — use 'gaussian' (or 'auto')"
        )
    return False, space.shape[0], chosen, ActionBounds(space, chosen, rescale_actions)


class ActionBounds:
    """What the env receives from a Box policy's samples, and the sample that gives an action.

    Args:
        space: the 1-D `Box`.
        distribution: the policy over it.
        rescale_actions: map a Gaussian's [-1, 1] onto the bounds (where they are finite)
            instead of clipping to them.

    Example:
        >>> bounds = ActionBounds(Box(0.0, 2.0, (2,)), "gaussian", rescale_actions=True)
        >>> bounds.to_env(np.array([[0.0, 3.0]], np.float32)).tolist()
        [[1.0, 2.0]]
        >>> bounds.sample_of(0.5, "init_action").tolist()
        [-0.5, -0.5]
    """

    def __init__(self, space: Box, distribution: Distribution, rescale_actions: bool) -> None:
        self.low = space.low.astype(np.float32)
        self.high = space.high.astype(np.float32)
        self.distribution = distribution
        self.rescale = bool(
            rescale_actions and np.isfinite(self.low).all() and np.isfinite(self.high).all()
        )

    def actor_kwargs(self) -> dict:
        """What `~metricwrap.agents.networks.Actor` takes of them: distribution and bounds."""
        return {"distribution": self.distribution, "low": self.low, "high": self.high}

    def to_env(self, samples: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The env's actions for the distribution's samples ``(N, act_dim)``.

        ``gaussian``: a = low + (clip(u, -1, 1) + 1)·(high − low)/2 when rescaling, else
        clip(u, low, high); the log-probability stays that of the unclipped sample u.
        ``squashed``: a = low + (tanh u + 1)·(high − low)/2. ``beta``: a = low + x·(high − low).
        The last two land inside the bounds and their log-probabilities are those of a.
        """
        if self.distribution == "squashed":
            u = np.tanh(samples, out=out)
            u += 1.0
            u *= 0.5 * (self.high - self.low)
            u += self.low
            return u
        if self.distribution == "beta":
            x = np.multiply(samples, self.high - self.low, out=out)
            x += self.low
            return x
        if not self.rescale:
            return np.clip(samples, self.low, self.high, out=out)
        u = np.clip(samples, -1.0, 1.0, out=out)
        u += 1.0
        u *= 0.5 * (self.high - self.low)
        u += self.low
        return u

    def sample_of(self, value: float | list[float], field: str) -> np.ndarray:
        """The Gaussian sample u ``(act_dim,)`` float64 whose action is `value` (one number for
        every dimension, or one per dimension): the inverse of `to_env` (rescaled onto
        [low, high], u = 2(a − low)/(high − low) − 1; squashed, u = atanh of that).

        Raises:
            AgentConfigError: naming `field`, for the wrong number of values or one outside the
                bounds.
        """
        act_dim = self.low.shape[0]
        if np.ndim(value) and len(value) != act_dim:
            raise AgentConfigError(f"{field}: {len(value)} values for {act_dim} action dimensions")
        a = np.broadcast_to(np.asarray(value, np.float64), (act_dim,)).copy()
        if ((a < self.low) | (a > self.high)).any():
            raise AgentConfigError(
                f"{field}: {value!r} is outside the action bounds "
                f"[{_bounds_text(self.low)}, {_bounds_text(self.high)}]"
            )
        if self.distribution == "squashed" or self.rescale:
            a = 2.0 * (a - self.low) / (self.high - self.low) - 1.0
        if self.distribution == "squashed":
            a = np.arctanh(np.clip(a, -1 + 1e-6, 1 - 1e-6))
        return a


def _bounds_text(bound: np.ndarray) -> str:
    """One number where every dimension shares it, else the list (float32 shown as set)."""
    values = [float(f"{v:.6g}") for v in bound.tolist()]
    return f"{values[0]:g}" if len(set(values)) == 1 else str(values)
