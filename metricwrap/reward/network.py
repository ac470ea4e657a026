"""The reward network r_ψ(s, a) ∈ R^D' (an MLP) with its input normaliser."""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

_ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


class RewardNet(nn.Module):
    """r_ψ(s, a): ``(..., obs_dim)``, ``(..., act_dim)`` → ``(..., D')``.

    Inputs are standardised with running statistics of the trajectories added to the replay
    buffer (``observe``); the last layer starts small so that learned returns start O(1).

    Example:
        >>> net = RewardNet(3, 2, dim=4, hidden_sizes=[16])
        >>> net(torch.zeros(5, 3), torch.zeros(5, 2)).shape
        torch.Size([5, 4])
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        dim: int,
        hidden_sizes: list[int],
        activation: str = "relu",
    ):
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim + act_dim
        for h in hidden_sizes:
            layers += [nn.Linear(width, h), _ACTIVATIONS[activation]()]
            width = h
        last = nn.Linear(width, dim)
        nn.init.uniform_(last.weight, -1e-2, 1e-2)
        nn.init.zeros_(last.bias)
        self.body = nn.Sequential(*layers, last)
        self.dim = dim
        self.register_buffer("in_mean", torch.zeros(obs_dim + act_dim))
        self.register_buffer("in_var", torch.ones(obs_dim + act_dim))
        self.register_buffer("in_count", torch.zeros(()))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, action], dim=-1)
        x = ((x - self.in_mean) / torch.sqrt(self.in_var + 1e-8)).clamp(-10.0, 10.0)
        return self.body(x)

    @torch.no_grad()
    def observe(self, obs: torch.Tensor, action: torch.Tensor) -> None:
        """Fold a batch of rows into the input statistics (parallel Welford)."""
        x = torch.cat([obs, action.reshape(len(obs), -1)], dim=-1).double()
        n_b = x.shape[0]
        if n_b == 0:
            return
        mean_b, var_b = x.mean(0), x.var(0, unbiased=False)
        n = self.in_count.double()
        total = n + n_b
        delta = mean_b - self.in_mean.double()
        mean = self.in_mean.double() + delta * n_b / total
        m2 = self.in_var.double() * n + var_b * n_b + delta**2 * n * n_b / total
        self.in_mean.copy_(mean.float())
        self.in_var.copy_((m2 / total).float())
        self.in_count.fill_(float(total))

    def predict(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """numpy in, numpy out, no gradients."""
        with torch.no_grad():
            return self(
                torch.as_tensor(obs, dtype=torch.float32),
                torch.as_tensor(action, dtype=torch.float32),
            ).numpy()

    def copy(self) -> RewardNet:
        return copy.deepcopy(self)


class NumpyReward:
    """r = Σ_k c_k · r_k(s, a) of one or more :class:`RewardNet`s, in numpy, from weights copied
    once: the per-step path of the wrappers and of backends that score one vector step at a
    time (a torch call costs ~30 µs whatever its size; these few numpy ops a few µs).

    The K nets are fused into one MLP (the input tiled K times, each net's layers on the
    diagonal of one wider layer, the last layers stacked with their coefficients c_k folded
    in), so the target-smoothed reward mix·r_ψ + (1 − mix)·r_ψ⁻ costs one pass:

        z_k = clip((x − μ_k) / sqrt(σ²_k + 1e-8), −10, 10),   x = [s, a]
        h   = act(W_1 [z_1; …; z_K] + b_1) …,   r = Σ_k c_k (W_L,k h_k + b_L,k)

    Agrees with the torch nets to float32 precision (the sums run in another order).

    Example:
        >>> import torch
        >>> net = RewardNet(3, 2, dim=2, hidden_sizes=[8])
        >>> x, a = torch.randn(5, 3), torch.randn(5, 2)
        >>> fast = NumpyReward([net, net.copy()], [0.25, 0.75])
        >>> bool(np.allclose(fast(x.numpy(), a.numpy()), net(x, a).detach().numpy(), atol=1e-6))
        True
    """

    def __init__(self, nets: list[RewardNet], coefficients: list[float]):
        with torch.no_grad():
            self.mean = np.stack([n.in_mean.numpy() for n in nets]).astype(np.float32)
            self.std = np.stack([torch.sqrt(n.in_var + 1e-8).numpy() for n in nets]).astype(
                np.float32
            )  # the torch net's float32 sqrt, bit for bit
            linears = [[m for m in n.body if isinstance(m, nn.Linear)] for n in nets]
            self.activation = next(
                (type(m) for m in nets[0].body if not isinstance(m, nn.Linear)), None
            )
            self.layers: list[tuple[np.ndarray, np.ndarray]] = []
            depth = len(linears[0])
            for d in range(depth):
                ws = [lin[d].weight.numpy().T for lin in linears]  # (in, out) each
                bs = [lin[d].bias.numpy() for lin in linears]
                if d < depth - 1:
                    w = _block_diagonal(ws)
                    b = np.concatenate(bs)
                else:  # r = Σ_k c_k (W_k h_k + b_k): stacked rows, coefficients folded in
                    w = np.concatenate([c * wk for c, wk in zip(coefficients, ws)], axis=0)
                    b = sum(c * bk for c, bk in zip(coefficients, bs))
                self.layers.append((w.astype(np.float32), np.asarray(b, np.float32)))
        self.k, self.width = len(nets), self.mean.shape[1]
        # x = [s, a] tiled K times by one concatenate; the K normalisers flattened to match
        self._mean = self.mean.reshape(-1)
        self._std = self.std.reshape(-1)
        self._relu = self.activation is nn.ReLU

    def __call__(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """``(B, obs_dim)``, ``(B, act_dim)`` → ``(B, D')`` float32."""
        # ufuncs with out=, not np.clip: a microsecond each matters at batch 1
        h = np.concatenate((obs, action) * self.k, axis=-1, dtype=np.float32)
        h -= self._mean
        h /= self._std
        np.maximum(h, -10.0, out=h)
        np.minimum(h, 10.0, out=h)
        last = len(self.layers) - 1
        for d, (w, b) in enumerate(self.layers):
            h = h @ w
            h += b
            if d < last:
                if self._relu:
                    np.maximum(h, 0.0, out=h)
                else:
                    np.tanh(h, out=h)
        return h


def _block_diagonal(blocks: list[np.ndarray]) -> np.ndarray:
    rows, cols = sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols), np.float32)
    r = c = 0
    for b in blocks:
        out[r : r + b.shape[0], c : c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """ψ⁻ ← τ·ψ + (1 − τ)·ψ⁻ (buffers copied)."""
    for t, s in zip(target.parameters(), source.parameters()):
        t.mul_(1.0 - tau).add_(s, alpha=tau)
    for t, s in zip(target.buffers(), source.buffers()):
        t.copy_(s)
