"""Running mean / variance of observations, merged one batch at a time.

The agent normalises what the networks see as clip((obs - mean) / sqrt(var + eps), ±clip).
Statistics are merged from a whole rollout at once (Chan et al.'s parallel form of Welford's
update), never per step, so that a rollout is collected and trained on with one frozen set.
"""

from __future__ import annotations

import numpy as np
import torch


class RunningNormalizer:
    """Per-feature running mean and variance with batched merges.

    Args:
        shape: the feature shape, ``(obs_dim,)``.
        clip: normalised values are clipped to ``[-clip, clip]``.
        eps: added to the variance before the square root.

    Example:
        >>> import numpy as np
        >>> norm = RunningNormalizer((2,))
        >>> norm.update(np.array([[0.0, 10.0], [2.0, 30.0]]))
        >>> norm.mean.tolist(), norm.var.tolist()
        ([1.0, 20.0], [1.0, 100.0])
        >>> norm.normalize_numpy(np.array([[1.0, 20.0]], dtype=np.float32)).tolist()
        [[0.0, 0.0]]
    """

    def __init__(self, shape: tuple[int, ...], clip: float = 10.0, eps: float = 1e-8) -> None:
        self.mean = np.zeros(shape, dtype=np.float64)
        self.var = np.ones(shape, dtype=np.float64)
        self.count = 0.0
        self.clip = float(clip)
        self.eps = float(eps)
        self._refresh()

    def _refresh(self) -> None:
        # float32 copies used on the hot paths: one subtraction and one multiplication per call.
        self._mean32 = self.mean.astype(np.float32)
        self._inv_std32 = (1.0 / np.sqrt(self.var + self.eps)).astype(np.float32)
        self._mean_t = torch.from_numpy(self._mean32)
        self._inv_std_t = torch.from_numpy(self._inv_std32)

    def update(self, batch: np.ndarray) -> None:
        """Merge a batch ``(B, *shape)`` into the running statistics."""
        batch = np.asarray(batch, dtype=np.float64).reshape(-1, *self.mean.shape)
        n = batch.shape[0]
        if n == 0:
            return
        batch_mean = batch.mean(axis=0)
        batch_var = batch.var(axis=0)
        total = self.count + n
        delta = batch_mean - self.mean
        # M2 = M2_a + M2_b + δ²·n_a·n_b / n  (parallel variance merge)
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.mean = self.mean + delta * n / total
        self.var = m2 / total
        self.count = total
        self._refresh()

    def normalize_numpy(self, obs: np.ndarray) -> np.ndarray:
        """``(..., *shape)`` float32 → normalised and clipped float32."""
        out = (obs - self._mean32) * self._inv_std32
        return np.clip(out, -self.clip, self.clip, out=out)

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """``(..., *shape)`` float32 tensor → normalised and clipped tensor."""
        return ((obs - self._mean_t) * self._inv_std_t).clamp_(-self.clip, self.clip)

    def state_dict(self) -> dict:
        return {
            "mean": torch.from_numpy(self.mean.copy()),
            "var": torch.from_numpy(self.var.copy()),
            "count": self.count,
        }

    def load_state_dict(self, state: dict) -> None:
        self.mean = state["mean"].numpy().astype(np.float64).copy()
        self.var = state["var"].numpy().astype(np.float64).copy()
        self.count = float(state["count"])
        self._refresh()
