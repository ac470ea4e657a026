"""Actor and critic MLPs, and a numpy forward pass of them for the per-step hot path.

A torch call costs about 30 µs of overhead whatever its size, so a 64×64 MLP at batch 1 costs
about 31 µs in torch against 6 µs in numpy. Rollout collection therefore runs the actor through
`numpy_forward` on weights copied once (`numpy_params`), and everything that can wait for the
end of the rollout (critic values, log-probabilities) runs batched in torch.

`ActorNetwork` is the policy's shape as a spec chooses it (``agent.params.actor``): one network
or one shared by every action dimension, how fast its state-reading weights learn, and where
its first policy acts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from itertools import pairwise
from typing import Annotated, Any, Literal

import gymnasium as gym
import numpy as np
import pydantic
import torch
from torch import nn

from .protocol import AgentConfigError

Activation = Literal["tanh", "relu"]

# one hidden layer: 1 to 8192 units (metricwrap.names.MAX_WIDTH)
Width = Annotated[int, pydantic.Field(ge=1, le=8192)]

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


Distribution = Literal["gaussian", "squashed", "beta"]

# Beta samples are kept this far inside (0, 1): float32 rounds draws near the ends onto 0 or 1,
# where log x or log(1 − x) is infinite.
_BETA_EPS = 1e-6


class Actor(nn.Module):
    """The policy: categorical, or one of three distributions over a Box.

    * ``gaussian`` — u ~ N(μ(s), σ), σ a state-independent learned vector. The agent clips u
      (or rescales [-1, 1]) onto the bounds; the log-probability is that of u.
    * ``squashed`` — u ~ N(μ(s), σ), a = low + (tanh u + 1)·(high − low)/2 (SAC's squashing,
      mapped onto the bounds). Every a lies inside the bounds and the log-probability is that
      of a, with the change of variables:
      log π(a) = log N(u; μ, σ) − Σ_i log(1 − tanh² u_i) − Σ_i log((high_i − low_i)/2).
    * ``beta`` — x ~ Beta(α(s), β(s)) per dimension, α, β = 1 + softplus(·) ≥ 1 (unimodal, as
      in Chou, Maturana & Scherer 2017), a = low + x·(high − low);
      log π(a) = Σ_i log Beta(x_i; α_i, β_i) − Σ_i log(high_i − low_i).

    The rollout stores the distribution's own sample (u, or x) — what `log_prob_entropy`
    takes — so no arctanh of a rounded tanh is ever needed.

    Entropy (the PPO bonus): the Gaussian's and the Beta's are exact (the Beta's plus the
    constant log-scale of the bounds mapping); the squashed Gaussian has no closed form and
    reports the entropy of its base N(μ, σ), which differs from the true one by
    E[log |∂a/∂u|] — the bonus still acts on σ, as it does for the Gaussian.

    Args:
        obs_dim: input features (normalised observations).
        act_dim: action dimensions (Box) or number of actions (Discrete).
        discrete: categorical over `act_dim` actions instead of a Box distribution.
        hidden_sizes, activation: of the MLP giving the mean, the logits or (α, β).
        init_log_std: the initial log σ (``gaussian`` and ``squashed``).
        generator: the source of the initial weights.
        distribution: over a Box, see above.
        low, high: ``(act_dim,)`` finite bounds, needed by ``squashed`` and ``beta``.
        shared: one network for every action dimension (parameter sharing across
            homogeneous agents): the observation is ``act_dim`` equal blocks and dimension
            ``i``'s output (its mean, or its (α, β)) is the network of block ``i``.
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
        distribution: Distribution = "gaussian",
        low: np.ndarray | None = None,
        high: np.ndarray | None = None,
        shared: bool = False,
    ) -> None:
        super().__init__()
        if shared and (discrete or obs_dim % act_dim):
            raise ValueError(
                "a shared actor needs a Box action and an observation of act_dim equal blocks; "
                f"got {'a Discrete action' if discrete else f'{obs_dim} for {act_dim} blocks'}"
            )
        self.blocks = act_dim if shared else None
        self.discrete = discrete
        self.distribution = None if discrete else distribution
        bounded = self.distribution in ("squashed", "beta")
        if bounded and (
            low is None or high is None or not (np.isfinite(low).all() and np.isfinite(high).all())
        ):
            raise ValueError(
                f"distribution={distribution!r} needs finite action bounds; got low={low!r}, "
                f"high={high!r} (use distribution='gaussian' for an unbounded Box)"
            )
        out_dim = 2 * act_dim if self.distribution == "beta" else act_dim
        if shared:  # one block in, its dimension's outputs out
            obs_dim, out_dim = obs_dim // act_dim, out_dim // act_dim
        self.net = MLP(obs_dim, hidden_sizes, out_dim, activation, 0.01, generator)
        with_std = self.distribution in ("gaussian", "squashed")
        self.log_std = nn.Parameter(torch.full((act_dim,), init_log_std)) if with_std else None
        if bounded:
            width = np.asarray(high, np.float64) - np.asarray(low, np.float64)
            scale = width / 2.0 if self.distribution == "squashed" else width
            # Σ_i log(scale_i): the bounds mapping's log-Jacobian, a constant
            self.log_scale = float(np.log(scale).sum())
        else:
            self.log_scale = 0.0

    def log_prob_entropy(
        self, obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """log π(a | s) ``(B,)`` and the entropy (``(B,)`` categorical and beta, ``()`` else).

        `actions`: the stored samples, ``(B, act_dim)`` float — u for ``gaussian`` and
        ``squashed``, x ∈ (0, 1) for ``beta`` — or ``(B,)`` int64 (categorical).
        """
        return self.head(shared_forward(self.net, obs, self.blocks), actions, self.log_std)

    def head(
        self, out: torch.Tensor, actions: torch.Tensor, log_std: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """`log_prob_entropy` from the network's output `out` ``(..., out_dim)``: log π(a | s)
        ``(...)`` and the entropy (``(...)`` categorical and beta; the Gaussians' is
        state-independent, summed over `log_std`'s last axis). `log_std` broadcasts against
        `out`: the actor's own ``(act_dim,)``, or a stack of m copies' ``(m, 1, act_dim)``
        (:mod:`~metricwrap.agents.ppo.stacked`)."""
        if self.discrete:
            log_p = torch.log_softmax(out, dim=-1)
            entropy = -(log_p.exp() * log_p).sum(-1)
            return log_p.gather(-1, actions.unsqueeze(-1)).squeeze(-1), entropy
        if self.distribution == "beta":
            alpha, beta = beta_concentrations(out)
            # log Beta(x; α, β) = (α−1) log x + (β−1) log(1−x) − log B(α, β)
            log_norm = torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)
            log_density = (
                (alpha - 1) * torch.log(actions) + (beta - 1) * torch.log1p(-actions) - log_norm
            )
            entropy = torch.distributions.Beta(alpha, beta).entropy().sum(-1) + self.log_scale
            return log_density.sum(-1) - self.log_scale, entropy
        # log N(u; μ, σ) = −½((u − μ)/σ)² − log σ − ½ log 2π, summed over action dimensions
        z = (actions - out) * torch.exp(-log_std)
        log_prob = (-0.5 * z.square() - log_std - _LOG_SQRT_2PI).sum(-1)
        entropy = (log_std + 0.5 + _LOG_SQRT_2PI).sum(-1)
        if self.distribution == "squashed":
            # log(1 − tanh² u) = 2·(log 2 − u − softplus(−2u)), stable for large |u|
            log_det = 2.0 * (math.log(2.0) - actions - nn.functional.softplus(-2.0 * actions))
            log_prob = log_prob - log_det.sum(-1) - self.log_scale
        return log_prob, entropy

    def snapshot(self) -> NumpyActor:
        """A numpy copy of the current policy for per-step acting."""
        std = None if self.log_std is None else self.log_std.detach().exp().numpy().copy()
        return NumpyActor(
            self.net.numpy_params(), std, self.net.activation, self.distribution, self.blocks
        )


def shared_forward(run: Callable[[Any], Any], obs: Any, blocks: int | None) -> Any:
    """``run(obs)`` on ``(B, obs_dim)``, or with ``blocks`` = A, ``run`` on each of the A blocks
    of every row: ``(B·A, k)`` → ``(B·A, o)``, laid out as ``(B, A·o)`` with output j of every
    block together (the Beta's α of every dimension, then β), as an unshared actor lays them
    out. ``run``: the network on torch tensors, or its numpy forward on arrays."""
    if blocks is None:
        return run(obs)
    rows = obs.shape[0]
    out = run(obs.reshape(rows * blocks, -1)).reshape(rows, blocks, -1)
    return out.swapaxes(1, 2).reshape(rows, -1)  # (B, o, A): output j of every block together


def beta_concentrations(out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(α, β) = 1 + softplus of the two halves of the actor's output ``(B, 2·act_dim)``."""
    alpha, beta = out.chunk(2, dim=-1)
    return 1.0 + nn.functional.softplus(alpha), 1.0 + nn.functional.softplus(beta)


class NumpyActor:
    """A frozen numpy copy of an `Actor`; the random draws are passed in, not made here."""

    def __init__(
        self,
        params: list[tuple[np.ndarray, np.ndarray]],
        std: np.ndarray | None,
        activation: Activation,
        distribution: Distribution | None = "gaussian",
        blocks: int | None = None,
    ) -> None:
        self.params, self.std, self.activation = params, std, activation
        self.distribution, self.blocks = distribution, blocks

    def _forward(self, obs: np.ndarray) -> np.ndarray:
        return shared_forward(
            lambda x: numpy_forward(self.params, x, self.activation), obs, self.blocks
        )

    def _concentrations(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        half = out.shape[1] // 2
        # softplus(y) = log(1 + e^y) = logaddexp(0, y)
        return 1.0 + np.logaddexp(0.0, out[:, :half]), 1.0 + np.logaddexp(0.0, out[:, half:])

    def mode(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action's sample: the Gaussian mean μ ``(N, act_dim)`` (u of the
        squashed one), the Beta mean α/(α + β), or the most likely action ``(N,)`` int64."""
        out = self._forward(obs)
        if self.distribution is None:
            return out.argmax(axis=1)
        if self.distribution == "beta":
            alpha, beta = self._concentrations(out)
            return (alpha / (alpha + beta)).astype(np.float32)
        return out

    def sample(self, obs: np.ndarray, draws: np.ndarray | np.random.Generator) -> np.ndarray:
        """A sample per row: μ + σ·ε for standard normal `draws` ε ``(N, act_dim)``; for a
        Beta, x ~ Beta(α, β) from the numpy Generator `draws`, kept in [1e-6, 1 − 1e-6]; the
        inverse-CDF draw ``(N,)`` int64 of the categorical for uniform `draws` ``(N,)``."""
        out = self._forward(obs)
        if self.distribution == "beta":
            alpha, beta = self._concentrations(out)
            x = draws.beta(alpha, beta)
            return np.clip(x, _BETA_EPS, 1.0 - _BETA_EPS).astype(np.float32)
        if self.std is not None:
            out += self.std * draws
            return out
        p = np.exp(out - out.max(axis=1, keepdims=True))
        cdf = np.cumsum(p, axis=1)
        index = (cdf < draws[:, None] * cdf[:, -1:]).sum(axis=1)
        return np.minimum(index, out.shape[1] - 1).astype(np.int64)


_FIELD = "agent.params.actor"


class ActorNetwork(pydantic.BaseModel, extra="forbid", allow_inf_nan=False):
    """The actor's shape: one network, or one shared by every action dimension; how fast the
    weights that read the state learn; where the first policy acts.

    ``agent.params.actor`` of the built-in PPO; the hidden layers are the agent's.

    Example:
        >>> from gymnasium.spaces import Box
        >>> shape = ActorNetwork(shared=True)
        >>> actor = shape.build(6, Box(-1, 1, (3,)), [8], "tanh", 0.0, torch.Generator())
        >>> actor.net[0].in_features, actor.blocks
        (2, 3)
    """

    shared: bool = pydantic.Field(
        False,
        description="one actor network for every action dimension (parameter sharing across "
        "homogeneous agents, e.g. Iroko's hosts with env.kwargs.observation: hosts): the "
        "observation must be act_dim equal blocks, dimension i's action reads block i; σ stays "
        "one per dimension; the critic still reads the whole observation",
    )
    state_lr_scale: float = pydantic.Field(
        1.0,
        ge=0,
        le=1,
        description="the actor's learning rate for its weights that read the observation, as "
        "a fraction of learning_rate; the state-independent part (the output layer's bias, and "
        "a learned log σ) keeps learning_rate. Below 1 the policy moves first as a whole "
        "(e.g. every host's rate) and only slowly by state; 0 keeps the initial policy's small "
        "state dependence (the output gain 0.01): an open-loop policy, the critic still sees "
        "the state",
    )
    init_action: float | list[float] | None = pydantic.Field(
        None,
        description="the initial policy's deterministic action, in the env's units (one "
        "number for every dimension, or one per dimension): the mean head's bias is set so "
        "that μ maps onto it (gaussian, squashed); null: the head's zero bias (the middle of "
        "the bounds when rescaled, 0 when clipped)",
    )

    def build(
        self,
        obs_dim: int,
        action_space: gym.Space,
        hidden_sizes: list[int],
        activation: Activation,
        init_log_std: float,
        generator: torch.Generator,
        **box: Any,
    ) -> Actor:
        """The `Actor` of this shape (``box``: its distribution and bounds over a Box).

        Raises:
            AgentConfigError: a shared actor on a Discrete action, or on an observation that is
                not act_dim equal blocks.
        """
        discrete = isinstance(action_space, gym.spaces.Discrete)
        act_dim = int(action_space.n) if discrete else action_space.shape[0]
        if self.shared and (discrete or obs_dim % act_dim):
            raise AgentConfigError(
                f"{_FIELD}.shared needs a Box action and an observation of act_dim equal "
                "blocks (one per action dimension); this env has "
                + (
                    f"a Discrete action ({action_space})"
                    if discrete
                    else f"{obs_dim} observations for {act_dim} action dimensions"
                )
                + " — set actor.shared: false, or give the env a per-dimension view"
            )
        return Actor(
            obs_dim, act_dim, discrete, hidden_sizes, activation, init_log_std, generator,
            shared=self.shared, **box,
        )  # fmt: skip

    def learning_rates(self, learning_rate: float) -> list[float]:
        """One rate per group of `param_groups`, in its order."""
        if self.state_lr_scale == 1.0:
            return [learning_rate]
        return [learning_rate, self.state_lr_scale * learning_rate]

    def param_groups(self, actor: Actor, learning_rate: float) -> list[dict]:
        """Adam's groups for `actor`: one at ``learning_rate``, or, with ``state_lr_scale``
        below 1, the state-independent parameters (output bias, log σ) at ``learning_rate``
        and the weights that read the observation at ``state_lr_scale × learning_rate``."""
        params = list(actor.parameters())
        if self.state_lr_scale == 1.0:
            return [{"params": params}]
        free = {id(actor.net[-1].bias)}
        if actor.log_std is not None:
            free.add(id(actor.log_std))
        return [
            {"params": [p for p in params if id(p) in free]},
            {
                "params": [p for p in params if id(p) not in free],
                "lr": self.state_lr_scale * learning_rate,
            },
        ]

    def set_initial_mean(self, actor: Actor, sample: np.ndarray) -> None:
        """Set the mean head's bias to ``sample`` ``(act_dim,)``, the distribution's sample
        whose action is ``init_action`` (a shared actor's one output serves every dimension).

        Raises:
            AgentConfigError: a shared actor given different actions for its dimensions.
        """
        if self.shared:
            if not np.allclose(sample, sample[0]):
                raise AgentConfigError(
                    f"{_FIELD}.init_action: a shared actor ({_FIELD}.shared) has one output "
                    f"for every dimension; {self.init_action!r} differs between them — give "
                    "one number"
                )
            sample = sample[:1]
        with torch.no_grad():
            actor.net[-1].bias.copy_(torch.as_tensor(sample, dtype=torch.float32))
