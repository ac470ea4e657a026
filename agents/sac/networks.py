"""SAC's networks: a tanh-squashed Gaussian actor and the twin vector critics as one network.

- `SquashedActor`: s → (μ, log σ) by an MLP; a = tanh(u), u ~ N(μ, σ²), a in [−1, 1]^A (the
  agent maps it onto the env's bounds). Its numpy forward reads **views** of the torch
  parameters (``Tensor.numpy()`` shares memory and the optimiser updates in place): acting on
  the N envs of a vector step costs no torch call and no copy, however often the actor learns.
- `TwinQ`: the two critics Q_1, Q_2: (s, a) → R^D, one output per reward component, held as
  stacked weights ``(2, in, out)`` so that both run as one batched matmul (``baddbmm``) per
  layer.

Initial weights follow ``torch.nn.Linear``'s default (U(−1/√fan_in, 1/√fan_in) for weights and
biases), drawn from the agent's generator.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # σ ∈ [2·10⁻⁹, 7.4]: keeps log π finite
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


def _uniform(shape: tuple[int, ...], fan_in: int, generator: torch.Generator) -> nn.Parameter:
    bound = 1.0 / math.sqrt(fan_in)
    return nn.Parameter((torch.rand(shape, generator=generator) * 2 - 1) * bound)


class SquashedActor(nn.Module):
    """π(a | s): a = tanh(u), u ~ N(μ(s), σ(s)²) per action dimension.

    log π(a | s) = Σ_i [log N(u_i; μ_i, σ_i) − log(1 − tanh²(u_i))], with the stable form
    log(1 − tanh² u) = 2 (log 2 − u − softplus(−2u)).

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> actor = SquashedActor(3, [8], 2, g)
        >>> a, logp = actor.sample(torch.zeros(4, 3), torch.zeros(4, 2))
        >>> a.shape, logp.shape
        (torch.Size([4, 2]), torch.Size([4]))
        >>> bool(np.allclose(actor.numpy_mean(np.zeros((4, 3), np.float32)), a.detach()))
        True
    """

    def __init__(self, obs_dim: int, hidden: list[int], act_dim: int, generator: torch.Generator):
        super().__init__()
        sizes = [obs_dim, *hidden, 2 * act_dim]
        self.layers = nn.ModuleList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            layer = nn.Linear(fan_in, fan_out)
            with torch.no_grad():
                layer.weight.copy_(_uniform((fan_out, fan_in), fan_in, generator))
                layer.bias.copy_(_uniform((fan_out,), fan_in, generator))
            self.layers.append(layer)
        self.act_dim = act_dim
        self._views: list[tuple[np.ndarray, np.ndarray]] | None = None

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """μ and log σ (clamped), each ``(B, A)``."""
        x = obs
        for layer in self.layers[:-1]:
            x = torch.relu(layer(x))
        mean, log_std = self.layers[-1](x).chunk(2, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(self, obs: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """a = tanh(μ + σ ε) ``(B, A)`` and log π(a | s) ``(B,)`` for standard normal `noise`
        ε ``(B, A)`` (reparameterised: gradients flow to μ and σ)."""
        mean, log_std = self(obs)
        u = mean + log_std.exp() * noise
        log_normal = -0.5 * noise.square() - log_std - _LOG_SQRT_2PI
        log_jacobian = 2.0 * (_LOG_2 - u - nn.functional.softplus(-2.0 * u))
        return torch.tanh(u), (log_normal - log_jacobian).sum(-1)

    # ---- numpy, for acting ----------------------------------------------------------------

    def _numpy_views(self) -> list[tuple[np.ndarray, np.ndarray]]:
        # Views, not copies: in-place optimiser steps and load_state_dict keep them current.
        if self._views is None:
            self._views = [
                (layer.weight.detach().numpy(), layer.bias.detach().numpy())
                for layer in self.layers
            ]
        return self._views

    def _numpy_out(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        views = self._numpy_views()
        x = obs
        for w, b in views[:-1]:
            x = np.maximum(x @ w.T + b, 0.0)
        w, b = views[-1]
        out = x @ w.T + b
        mean, log_std = out[:, : self.act_dim], out[:, self.act_dim :]
        return mean, np.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)

    def numpy_mean(self, obs: np.ndarray) -> np.ndarray:
        """tanh(μ(s)) ``(N, A)``: the deterministic action."""
        return np.tanh(self._numpy_out(obs)[0])

    def numpy_sample(self, obs: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """tanh(μ + σ ε) ``(N, A)`` for standard normal ``noise`` ``(N, A)``."""
        mean, log_std = self._numpy_out(obs)
        return np.tanh(mean + np.exp(log_std) * noise)


class TwinQ(nn.Module):
    """Q_j(s, a) ∈ R^D for j = 1, 2, as one network: weights ``(2, in, out)``, each layer one
    ``baddbmm`` over both critics.

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> q = TwinQ(3, 2, [8], reward_dim=4, generator=g)
        >>> q(torch.zeros(5, 3), torch.zeros(5, 2)).shape   # (twins, B, D)
        torch.Size([2, 5, 4])
    """

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: list[int], reward_dim: int,
        generator: torch.Generator,
    ) -> None:  # fmt: skip
        super().__init__()
        sizes = [obs_dim + act_dim, *hidden, reward_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            self.weights.append(_uniform((2, fan_in, fan_out), fan_in, generator))
            self.biases.append(_uniform((2, 1, fan_out), fan_in, generator))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``(B, obs_dim), (B, A) -> (2, B, D)``."""
        x = torch.cat([obs, action], dim=-1).expand(2, -1, -1)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if k < last:
                x = torch.relu(x)
        return x
