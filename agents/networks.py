"""Actor and critic MLPs, and a numpy forward pass of them for the per-step hot path.

A torch call costs about 30 µs of overhead whatever its size, so a 64×64 MLP at batch 1 costs
about 31 µs in torch against 6 µs in numpy. Rollout collection therefore runs the actor through
`numpy_forward` on weights copied once (`numpy_params`), and everything that can wait for the
end of the rollout (critic values, log-probabilities) runs batched in torch.
"""

from __future__ import annotations

import math
from itertools import pairwise
from typing import Literal

import numpy as np
import torch
from torch import nn

Activation = Literal["tanh", "relu"]

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)

_ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


class MLP(nn.Sequential):
    """Linear layers with an activation between them, orthogonally initialised.

    Hidden layers get gain √2 and the output layer `output_gain`, biases zero (the usual PPO
    initialisation: 0.01 for the policy mean keeps the first policy near-uniform, 1.0 for the
    critic). All draws come from `generator`, never from torch's global RNG.

    Args:
        in_dim: input features.
        hidden_sizes: widths of the hidden layers.
        out_dim: outputs.
        activation: ``"tanh"`` or ``"relu"``.
        output_gain: orthogonal gain of the last layer.
        generator: the source of the initial weights.
    """

    def __init__(
        self,
        in_dim: int,
        hidden_sizes: list[int],
        out_dim: int,
        activation: Activation,
        output_gain: float,
        generator: torch.Generator,
    ) -> None:
        layers: list[nn.Module] = []
        sizes = [in_dim, *hidden_sizes]
        for fan_in, fan_out in pairwise(sizes):
            layers += [
                _linear(fan_in, fan_out, math.sqrt(2.0), generator),
                _ACTIVATIONS[activation](),
            ]
        layers.append(_linear(sizes[-1], out_dim, output_gain, generator))
        super().__init__(*layers)
        self.activation = activation

    def numpy_params(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Copies of the layers' ``(W^T, b)`` as float32 arrays, for `numpy_forward`."""
        return [
            (m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
            for m in self
            if isinstance(m, nn.Linear)
        ]


def _linear(fan_in: int, fan_out: int, gain: float, generator: torch.Generator) -> nn.Linear:
    # skip_init: nn.Linear's own initialisation would draw from (and advance) the global RNG.
    layer = torch.nn.utils.skip_init(nn.Linear, fan_in, fan_out)
    with torch.no_grad():
        nn.init.orthogonal_(layer.weight, gain, generator=generator)
        layer.bias.zero_()
    return layer


def numpy_forward(
    params: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray, activation: Activation
) -> np.ndarray:
    """The same function as `MLP.forward`, in numpy: ``(B, in_dim)`` → ``(B, out_dim)``."""
    last = len(params) - 1
    for i, (w, b) in enumerate(params):
        x = x @ w
        x += b
        if i < last:
            if activation == "tanh":
                np.tanh(x, out=x)
            else:
                np.maximum(x, 0.0, out=x)
    return x


class Actor(nn.Module):
    """The policy: a Gaussian with a state-independent learned log-std, or a categorical.

    Args:
        obs_dim: input features (normalised observations).
        act_dim: action dimensions (Box) or number of actions (Discrete).
        discrete: categorical over `act_dim` actions instead of a Gaussian.
        hidden_sizes, activation: of the MLP giving the Gaussian mean or the logits.
        init_log_std: the initial log σ (Gaussian only).
        generator: the source of the initial weights.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        discrete: bool,
        hidden_sizes: list[int],
        activation: Activation,
        init_log_std: float,
        generator: torch.Generator,
    ) -> None:
        super().__init__()
        self.discrete = discrete
        self.net = MLP(obs_dim, hidden_sizes, act_dim, activation, 0.01, generator)
        self.log_std = None if discrete else nn.Parameter(torch.full((act_dim,), init_log_std))

    def log_prob_entropy(
        self, obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """log π(a | s) ``(B,)`` and the entropy (``(B,)`` categorical, ``()`` Gaussian).

        `actions`: ``(B, act_dim)`` float (Gaussian) or ``(B,)`` int64 (categorical).
        """
        out = self.net(obs)
        if self.discrete:
            log_p = torch.log_softmax(out, dim=-1)
            entropy = -(log_p.exp() * log_p).sum(-1)
            return log_p.gather(-1, actions.unsqueeze(-1)).squeeze(-1), entropy
        # log N(a; μ, σ) = −½((a − μ)/σ)² − log σ − ½ log 2π, summed over action dimensions
        z = (actions - out) * torch.exp(-self.log_std)
        log_prob = (-0.5 * z.square() - self.log_std - _LOG_SQRT_2PI).sum(-1)
        entropy = (self.log_std + 0.5 + _LOG_SQRT_2PI).sum()
        return log_prob, entropy

    def snapshot(self) -> NumpyActor:
        """A numpy copy of the current policy for per-step acting."""
        std = None if self.log_std is None else self.log_std.detach().exp().numpy().copy()
        return NumpyActor(self.net.numpy_params(), std, self.net.activation)


class NumpyActor:
    """A frozen numpy copy of an `Actor`; the random draws are passed in, not made here."""

    def __init__(
        self,
        params: list[tuple[np.ndarray, np.ndarray]],
        std: np.ndarray | None,
        activation: Activation,
    ) -> None:
        self.params, self.std, self.activation = params, std, activation

    def mode(self, obs: np.ndarray) -> np.ndarray:
        """The Gaussian mean ``(N, act_dim)`` or the most likely action ``(N,)`` int64."""
        out = numpy_forward(self.params, obs, self.activation)
        return out if self.std is not None else out.argmax(axis=1)

    def sample(self, obs: np.ndarray, draws: np.ndarray) -> np.ndarray:
        """A sample per row: μ + σ·ε for standard normal `draws` ε ``(N, act_dim)``, or the
        inverse-CDF draw ``(N,)`` int64 of the categorical for uniform `draws` ``(N,)``."""
        out = numpy_forward(self.params, obs, self.activation)
        if self.std is not None:
            out += self.std * draws
            return out
        p = np.exp(out - out.max(axis=1, keepdims=True))
        cdf = np.cumsum(p, axis=1)
        index = (cdf < draws[:, None] * cdf[:, -1:]).sum(axis=1)
        return np.minimum(index, out.shape[1] - 1).astype(np.int64)
