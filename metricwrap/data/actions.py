"""Actions as the reward network r_ψ(s, a) sees them: the one place they are encoded.

A Box action enters r_ψ as the env applies it (clipped to the bounds); a Discrete action as a
one-hot vector. The trainer's replay buffer, the built-in PPO's rollouts and the wrappers all
encode through :class:`ActionEncoder`, so a reward learned in one is the same function in all.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class ActionEncoder:
    """Encodes one action space's actions as ``(..., dim)`` float32 rows.

    Example:
        >>> from gymnasium.spaces import Box, Discrete
        >>> ActionEncoder(Discrete(3)).encode([2, 0]).tolist()
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
        >>> ActionEncoder(Box(-1, 1, (2,))).encode([[3.0, -0.5]]).tolist()
        [[1.0, -0.5]]
    """

    def __init__(self, space: gym.Space):
        if isinstance(space, gym.spaces.Discrete):
            self.discrete, self.dim = True, int(space.n)
            self._start = int(space.start)
        elif isinstance(space, gym.spaces.Box):
            self.discrete, self.dim = False, int(np.prod(space.shape))
            self._low = space.low.reshape(-1).astype(np.float32)
            self._high = space.high.reshape(-1).astype(np.float32)
        else:
            raise TypeError(
                f"env.action_space: a {type(space).__name__} is not supported; metricwrap "
                "learns rewards for Box or Discrete actions (flatten others with a wrapper)"
            )
        self.space = space

    @property
    def bounds(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """A Box's flat float32 ``(low, high)``, which :meth:`encode` clips to; ``(None, None)``
        for Discrete."""
        return (None, None) if self.discrete else (self._low, self._high)

    def encode(self, actions: Any) -> np.ndarray:
        """``(B...)`` indices (Discrete) or ``(B..., *shape)`` values (Box) → ``(B..., dim)``
        float32."""
        a = np.asarray(actions)
        if self.discrete:
            return np.eye(self.dim, dtype=np.float32)[a.astype(np.int64) - self._start]
        batch = a.shape[: a.ndim - len(self.space.shape)]
        out = a.reshape(*batch, self.dim).astype(np.float32)  # a copy: clipped in place
        np.maximum(out, self._low, out=out)  # ufuncs: np.clip costs several µs more per call
        return np.minimum(out, self._high, out=out)
