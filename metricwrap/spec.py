"""The spec: Pydantic v2 models of a metricwrap YAML file.

Every model forbids unknown fields; closed choices are ``Literal`` discriminated unions; the
agent backend's own parameters are validated by that backend's model when resolved (see
:func:`metricwrap.loader.load_spec`). Defaults follow the paper's hyperparameter tables
(Hopper column) where the paper gives one; the field descriptions name the paper's symbol.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


class EnvSpec(Strict):
    """The environment: a Gymnasium id, its kwargs, and how many run in parallel."""

    id: str = Field(description="Gymnasium environment id, e.g. Hopper-v5 or metricwrap/Iroko-v0")
    kwargs: dict[str, Any] = Field(
        default_factory=dict, description="keyword arguments of gym.make"
    )
    num_envs: int = Field(1, ge=1, description="parallel environments (gymnasium vector env)")
    vectorization: Literal["sync", "async"] = Field(
        "sync",
        description="SyncVectorEnv or AsyncVectorEnv (sync was faster in every "
        "measurement on 2 cores)",
    )
    max_episode_steps: int | None = Field(None, ge=1, description="override the env's time limit")


Number = int | float | list[float] | str  # str only for catalog options (e.g. source)


class MetricSpec(Strict):
    """The global performance metric ρ(E[ν(η)]).

    ``components`` maps each ν component name to an expression of trajectory reducers (or a
    ``"package.module:function"`` reference to user code, which is code execution);
    ``aggregator`` is ρ over the component names and ``params``.
    """

    catalog: str | None = Field(
        None,
        description="a ready-made metric from the catalog (see `metricwrap schema` docs); "
        "components/aggregator given here override it",
    )
    params: dict[str, Number] = Field(
        default_factory=dict, description="constants usable in ν and ρ"
    )
    components: dict[str, str] = Field(
        default_factory=dict, description="ν: name → expression of reducers, or 'pkg.mod:func'"
    )
    aggregator: str | None = Field(None, description="ρ: expression over the component names")
    dim: int | None = Field(None, ge=1, description="D, the number of components (checked)")
    set_size: int = Field(5, ge=1, description="n_η: trajectories per set that ρ scores")
    concave: Literal["required", "report"] = Field(
        "report",
        description="'required': an aggregator not certified concave by cvxpy's DCP "
        "analysis is an error",
    )


class PolynomialAggregator(Strict):
    """ρ̂_ξ(y) = Σ_{|α| ≤ degree} ξ_α · y^α, a learnable polynomial (the paper's choice)."""

    family: Literal["polynomial"] = "polynomial"
    degree: int = Field(2, ge=1, le=4)


class KnownFormAggregator(Strict):
    """ρ̂_ξ(y) = ρ(a ⊙ y + b): the declared ρ on a learnable per-component affine map of the
    learned returns (needs reward.dim == metric dim)."""

    family: Literal["known_form"] = "known_form"


AggregatorSpec = Annotated[
    PolynomialAggregator | KnownFormAggregator, Field(discriminator="family")
]


class DiversitySpec(Strict):
    """Reward diversity: λ_RD · Σ_{i<j} dist(R_i, R_j), *maximised* between the D' components."""

    weight: float = Field(0.0, ge=0.0, description="λ_RD (0 disables)")
    distance: Literal["l2", "wasserstein", "kl", "js"] = Field(
        "l2", description="squared L2 (the paper's choice), Wasserstein-1, KL or JS"
    )


class RewardSpec(Strict):
    """The learned vector reward r_ψ(s, a) ∈ R^D' and the approximate aggregator ρ̂_ξ."""

    dim: int | None = Field(None, ge=1, description="D', the learned reward dimension (default D)")
    hidden_sizes: list[int] = Field(default_factory=lambda: [64, 64], description="NET_r")
    activation: Literal["tanh", "relu"] = "relu"
    learning_rate: float = Field(0.008, gt=0, description="l_r")
    gamma: float | None = Field(
        None,
        gt=0,
        le=1,
        description="γ of the learned returns R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t); default: the "
        "agent backend's gamma, else 0.99",
    )
    updates: int = Field(32, ge=1, description="H: reward gradient steps per outer iteration")
    aggregator: AggregatorSpec = Field(default_factory=PolynomialAggregator)
    use_target: bool = Field(True, description="train the agent on a target-smoothed reward")
    target_rate: float = Field(0.1, gt=0, le=1, description="τ: ψ⁻ ← τ·ψ + (1−τ)·ψ⁻")
    target_mix: float = Field(0.5, ge=0, le=1, description="agent reward = mix·r_ψ + (1−mix)·r_ψ⁻")
    diversity: DiversitySpec = Field(default_factory=DiversitySpec)


class OuterSpec(Strict):
    """The outer loop of Algorithm 1."""

    batch_sets: int = Field(32, ge=1, description="n_B: sets per reward-learning minibatch")
    extra_sets: int = Field(
        10, ge=0, description="K: extra sets drawn for optimistic sampling (0 disables it)"
    )
    candidates: int = Field(
        8, ge=0, description="m: candidate policies of the optimistic update (0 disables it)"
    )
    candidate_data: Literal["fresh", "rollout"] = Field(
        "fresh",
        description="'fresh': one new rollout per candidate (Algorithm 1); 'rollout': "
        "each candidate updates on a random half of the last rollout",
    )
    new_trajectories: int = Field(
        10, ge=1, description="n_E: trajectories of the kept policy added to the replay buffer"
    )
    replay_capacity: int = Field(64, ge=2, description="n_𝔅: whole trajectories kept")
    initial_trajectories: int | None = Field(
        None, ge=1, description="random-policy trajectories to start with (default: capacity)"
    )
    inner_iterations: int = Field(2, ge=1, description="PPO iterations per outer iteration")
    rollout_trajectories: bool = Field(
        True,
        description="also add the episodes that finish in the inner loop's training "
        "rollouts to 𝔅 (free data: no extra env steps; Algorithm 1 adds only "
        "the n_E trajectories of the kept policy — set false for the paper's)",
    )


class AgentSpec(Strict):
    """The policy learner of the inner loop; ``params`` are validated by the backend's model."""

    backend: str = Field("ppo", description="'ppo', 'rsl_rl', a plugin name, or 'pkg.mod:attr'")
    params: dict[str, Any] = Field(default_factory=dict)


class TrainSpec(Strict):
    """The run: which method, how long, where."""

    method: Literal["lr4gpm", "ppo", "single_reward", "reinforce"] = Field(
        "lr4gpm",
        description="lr4gpm; ppo on the env's own (or engineered) reward; "
        "single_reward (D' = 1); reinforce directly on ρ",
    )
    engineered_reward: str | None = Field(
        None,
        description="method ppo: a per-step reward expression over fields, e.g. "
        "'info.progress_delta - 5 * info.crashed'",
    )
    total_steps: int = Field(1_000_000, ge=1, description="env steps, every step counted")
    seed: int = 0
    eval_every: int = Field(20_000, ge=1, description="env steps between evaluations")
    eval_sets: int = Field(5, ge=1, description="sets of n_η fresh trajectories per evaluation")
    checkpoint_every: int = Field(1, ge=1, description="outer iterations between checkpoints")
    out: str = Field("runs", description="folder that receives the run directory")
    torch_threads: int = Field(1, ge=1, description="torch threads per process")


class Spec(Strict):
    """A metricwrap spec."""

    name: str | None = None
    description: str | None = None
    env: EnvSpec
    metric: MetricSpec
    reward: RewardSpec = Field(default_factory=RewardSpec)
    outer: OuterSpec = Field(default_factory=OuterSpec)
    agent: AgentSpec = Field(default_factory=AgentSpec)
    train: TrainSpec = Field(default_factory=TrainSpec)

    _source: Any = PrivateAttr(default=None)
    _plan: Any = PrivateAttr(default=None)  # the metricwrap.plan.Plan that loading resolved

    @property
    def source(self) -> Any:
        """Where the spec came from (a :class:`metricwrap.loader.SpecSource`), if loaded."""
        return self._source
