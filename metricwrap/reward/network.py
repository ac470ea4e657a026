"""The reward network r_ψ(s, a) ∈ R^D' (an MLP) with its input normaliser."""

from __future__ import annotations

import copy
from collections.abc import Callable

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
        self.dim, self.obs_dim, self.act_dim = dim, obs_dim, act_dim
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

    The K nets are fused into one MLP, so the target-smoothed reward mix·r_ψ + (1 − mix)·r_ψ⁻
    costs one pass. Where the K nets share their input normaliser (the target copies the
    net's at every soft update, so after each fit) the input is normalised once and the first
    layers sit side by side; otherwise it is tiled K times and each net's layers sit on the
    diagonal of one wider layer. The last layers are stacked with their coefficients c_k folded
    in:

        z_k = clip((x − μ_k) / sqrt(σ²_k + 1e-8), −10, 10),   x = [s, a]
        h   = act(W_1 [z_1; …; z_K] + b_1) …,   r = Σ_k c_k (W_L,k h_k + b_L,k)

    :meth:`one` is the same function for a single (s, a), in preallocated buffers, with the
    action space's clip folded into the normaliser's. Both agree with the torch nets to float32
    precision (the sums run in another order).

    Example:
        >>> import torch
        >>> net = RewardNet(3, 2, dim=2, hidden_sizes=[8])
        >>> x, a = torch.randn(5, 3), torch.randn(5, 2)
        >>> fast = NumpyReward([net, net.copy()], [0.25, 0.75])
        >>> bool(np.allclose(fast(x.numpy(), a.numpy()), net(x, a).detach().numpy(), atol=1e-6))
        True
        >>> one = fast.one(low=np.full(2, -1.0), high=np.full(2, 1.0))
        >>> bool(np.allclose(one(x[0].numpy(), a[0].numpy()),
        ...                  fast(x[:1].numpy(), a[:1].clamp(-1, 1).numpy())[0], atol=1e-6))
        True
    """

    def __init__(self, nets: list[RewardNet], coefficients: list[float]):
        with torch.no_grad():
            means = np.stack([n.in_mean.numpy() for n in nets]).astype(np.float32)
            stds = np.stack([torch.sqrt(n.in_var + 1e-8).numpy() for n in nets]).astype(
                np.float32
            )  # the torch net's float32 sqrt, bit for bit
            shared = bool((means == means[0]).all() and (stds == stds[0]).all())
            self.tiles = 1 if shared else len(nets)  # copies of x the first layer reads
            self.mean, self.std = means[: self.tiles], stds[: self.tiles]
            linears = [[m for m in n.body if isinstance(m, nn.Linear)] for n in nets]
            self.activation = next(
                (type(m) for m in nets[0].body if not isinstance(m, nn.Linear)), None
            )
            self.layers: list[tuple[np.ndarray, np.ndarray]] = []
            depth = len(linears[0])
            for d in range(depth):
                ws = [lin[d].weight.numpy().T for lin in linears]  # (in, out) each
                bs = [lin[d].bias.numpy() for lin in linears]
                last = d == depth - 1
                if last:  # r = Σ_k c_k (W_k h_k + b_k): coefficients folded in
                    ws = [c * wk for c, wk in zip(coefficients, ws)]
                    b = sum(c * bk for c, bk in zip(coefficients, bs))
                    # one shared input: the nets' outputs summed; K inputs: stacked rows
                    w = sum(ws) if d == 0 and shared else np.concatenate(ws, axis=0)
                else:
                    b = np.concatenate(bs)
                    # one shared input feeds every net's first layer: side by side
                    w = np.concatenate(ws, axis=1) if d == 0 and shared else _block_diagonal(ws)
                self.layers.append((w.astype(np.float32), np.asarray(b, np.float32)))
        self.width = self.mean.shape[1]
        self.obs_dim = nets[0].obs_dim
        # x = [s, a] tiled by one concatenate; the normalisers flattened to match
        self._mean = self.mean.reshape(-1)
        self._std = self.std.reshape(-1)
        self._relu = self.activation is nn.ReLU

    def __call__(self, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """``(B, obs_dim)``, ``(B, act_dim)`` → ``(B, D')`` float32."""
        # ufuncs with out=, not np.clip: a microsecond each matters at batch 1
        h = np.concatenate((obs, action) * self.tiles, axis=-1, dtype=np.float32)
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

    def one(
        self, low: np.ndarray | None = None, high: np.ndarray | None = None
    ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """r(s, a) of one pair, ``(obs_dim,)``, ``(act_dim,)`` → ``(D',)`` float32 (a new array),
        for the per-step path at batch 1: about one ufunc call per layer and per input part,
        each layer's bias folded into its matmul (a constant 1 at the end of every layer's input),
        and a Box action's clip to ``[low, high]`` folded into the normaliser's, which is
        monotone: clip((clip(a, l, h) − μ)/σ, −10, 10) = clip((a − μ)/σ, L, H) with
        L = clip((l − μ)/σ, −10, 10), H likewise. The returned function writes into buffers
        of its own: one caller at a time (every :meth:`one` call makes a new one). Without
        ``low``/``high`` the action is taken as encoded (a Discrete action's one-hot row)."""
        width, obs_dim = self.width, self.obs_dim
        z = np.ones(self.tiles * width + 1, np.float32)  # [z_1; …; z_K; 1]
        std = np.concatenate([self._std, [1.0]]).astype(np.float32)
        lo = np.full(len(z), -10.0, np.float32)
        hi = np.full(len(z), 10.0, np.float32)
        lo[-1] = hi[-1] = 1.0
        parts = []
        if low is not None:
            low32 = np.asarray(low, np.float32).reshape(-1)
            high32 = np.asarray(high, np.float32).reshape(-1)
        for k in range(self.tiles):
            o, a = (
                slice(k * width, k * width + obs_dim),
                slice(k * width + obs_dim, (k + 1) * width),
            )
            parts.append((z[o], self.mean[k, :obs_dim], z[a], self.mean[k, obs_dim:]))
            if low is not None:
                mu, sd = self.mean[k, obs_dim:], self.std[k, obs_dim:]
                with np.errstate(invalid="ignore", over="ignore"):
                    lo[a] = np.clip((low32 - mu) / sd, -10.0, 10.0)
                    hi[a] = np.clip((high32 - mu) / sd, -10.0, 10.0)
        weights, hidden = [], []
        for w, b in self.layers:
            weights.append(np.concatenate([w, b[None]], axis=0))
            out = np.ones(w.shape[1] + 1, np.float32)  # [h; 1]
            hidden.append((out, out[:-1], np.zeros(w.shape[1], np.float32)))
        last = weights.pop()
        hidden.pop()
        relu = self._relu
        # np.dot, not matmul: ~2× cheaper for a vector at batch 1; array operands, not Python
        # scalars (each scalar is converted on every call)
        subtract, divide, maximum, minimum, dot, tanh = (
            np.subtract,
            np.divide,
            np.maximum,
            np.minimum,
            np.dot,
            np.tanh,
        )

        def reward(obs: np.ndarray, action: np.ndarray) -> np.ndarray:
            for z_obs, mu_obs, z_act, mu_act in parts:
                subtract(obs, mu_obs, out=z_obs)
                subtract(action, mu_act, out=z_act)
            divide(z, std, out=z)
            maximum(z, lo, out=z)
            minimum(z, hi, out=z)
            h = z
            for w, (full, body, zero) in zip(weights, hidden):
                dot(h, w, out=body)
                if relu:
                    maximum(body, zero, out=body)
                else:
                    tanh(body, out=body)
                h = full
            return dot(h, last)

        return reward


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
