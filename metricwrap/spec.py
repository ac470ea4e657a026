"""The spec: Pydantic v2 models of a metricwrap YAML file.

Every model forbids unknown fields; closed choices are ``Literal`` discriminated unions; the
agent backend's own parameters are validated by that backend's model when resolved (see
:func:`metricwrap.loader.load_spec`). Defaults follow the paper's hyperparameter tables
(Hopper column) where the paper gives one; the field descriptions name the paper's symbol.
"""

from __future__ import annotations

import difflib
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictInt, field_validator

from . import names

# Bounds on sizes: far above any sensible run, far below what exhausts memory while building
# it (a 10⁸-dimensional metric or a 10⁶-thread torch pool is a typo, not an experiment).
MAX_DIM = 1024  # ν components, learned reward components
MAX_ENVS = 1024
MAX_STEPS = 10**12
MAX_COUNT = 10**6  # sets, trajectories, gradient steps, ...


class Strict(BaseModel):
    # NaN and ±inf are never a valid setting: a learning rate of inf passes ``gt=0``
    model_config = ConfigDict(extra="forbid", validate_default=True, allow_inf_nan=False)


MAX_WRAPPERS = 32


class WrapperSpec(Strict):
    """One Gymnasium wrapper applied to each sub-env (a bare string is a wrapper without
    kwargs)."""

    name: str = Field(
        max_length=256,
        description="a Gymnasium wrapper (FlattenObservation, TimeLimit, ClipAction, ...) or "
        "'package.module:Class' from a module listed in code:",
    )
    kwargs: dict[str, Any] = Field(
        default_factory=dict, description="keyword arguments of the wrapper's constructor"
    )

    @field_validator("name")
    @classmethod
    def _check_name(cls, v: str) -> str:
        from .trust import GYMNASIUM_WRAPPERS, split_reference

        names.printable(v)
        if split_reference(v) is None and v not in GYMNASIUM_WRAPPERS:
            close = difflib.get_close_matches(v, GYMNASIUM_WRAPPERS, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ValueError(
                f"unknown wrapper '{v}': {hint}a spec may name the Gymnasium wrappers "
                f"{', '.join(GYMNASIUM_WRAPPERS)}, or 'package.module:Class' from a module "
                "listed in code:"
            )
        return v


def _wrapper_items(v: Any) -> Any:
    # a bare string in the list is a wrapper without kwargs
    if isinstance(v, list):
        return [{"name": w} if isinstance(w, str) else w for w in v]
    return v


class EnvSpec(Strict):
    """The environment: a Gymnasium id, its kwargs, and how many run in parallel."""

    id: str = Field(
        max_length=256,
        description="Gymnasium environment id, e.g. Hopper-v5 or metricwrap/Iroko-v0",
    )
    kwargs: dict[str, Any] = Field(
        default_factory=dict, description="keyword arguments of gym.make"
    )
    num_envs: StrictInt = Field(
        1, ge=1, le=MAX_ENVS, description="parallel environments (gymnasium vector env)"
    )
    vectorization: Literal["sync", "async"] = Field(
        "sync",
        description="SyncVectorEnv or AsyncVectorEnv (sync was faster in every "
        "measurement on 2 cores)",
    )
    max_episode_steps: StrictInt | None = Field(
        None, ge=1, le=MAX_STEPS, description="override the env's time limit"
    )
    wrappers: list[WrapperSpec] = Field(
        default_factory=list,
        max_length=MAX_WRAPPERS,
        description="Gymnasium wrappers applied to each sub-env, innermost first, in "
        "training, evaluation, check and score_policy alike",
    )

    @field_validator("wrappers", mode="before")
    @classmethod
    def _bare_wrappers(cls, v: Any) -> Any:
        return _wrapper_items(v)

    @field_validator("id")
    @classmethod
    def _check_id(cls, v: str) -> str:
        return names.env_id(v)

    @field_validator("kwargs")
    @classmethod
    def _check_render_mode(cls, v: dict[str, Any]) -> dict[str, Any]:
        # gym.make reads it itself (its suffix) before any env sees it
        mode = v.get("render_mode")
        if mode is not None and not isinstance(mode, str):
            raise ValueError(f"render_mode is a name such as 'rgb_array' or null, not {mode!r}")
        return v


# str only for catalog options (e.g. source)
Number = int | float | list[float] | str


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
    dim: StrictInt | None = Field(
        None, ge=1, le=MAX_DIM, description="D, the number of components (checked)"
    )
    set_size: StrictInt = Field(
        5, ge=1, le=MAX_COUNT, description="n_η: trajectories per set that ρ scores"
    )
    concave: Literal["required", "report"] = Field(
        "report",
        description="'required': an aggregator not certified concave by cvxpy's DCP "
        "analysis is an error",
    )

    @field_validator("params")
    @classmethod
    def _check_params(cls, v: dict[str, Any]) -> dict[str, Any]:
        for key, value in v.items():
            if isinstance(value, list) and len(value) > MAX_DIM:
                raise ValueError(f"'{key}' has {len(value)} entries; at most {MAX_DIM}")
        return v


class PolynomialAggregator(Strict):
    """ρ̂_ξ(y) = Σ_{|α| ≤ degree} ξ_α · y^α, a learnable polynomial (the paper's choice)."""

    family: Literal["polynomial"] = "polynomial"
    degree: StrictInt = Field(2, ge=1, le=4)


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


class RRDSpec(Strict):
    """Randomized return decomposition (Ren et al. 2022), the fit's option reward.fit_loss: rrd.

    Each trajectory's ν is regressed on T/|I| times its learned discounted rewards summed over
    a random sub-sequence I of its steps (metricwrap.reward.decomposition)."""

    subsequence: StrictInt = Field(
        32,
        ge=1,
        le=MAX_COUNT,
        description="|I|: steps drawn per trajectory (all if shorter); 32 with λ_RRD = 1 "
        "gave the lowest held-out error of the sizes compared (docs/RESULTS.md, MuJoCo)",
    )
    weight: float = Field(
        1.0, gt=0, description="λ_RRD: weight of the RRD term beside the set-level ρ̂ fit"
    )


class RewardSpec(Strict):
    """The learned vector reward r_ψ(s, a) ∈ R^D' and the approximate aggregator ρ̂_ξ."""

    dim: StrictInt | None = Field(
        None, ge=1, le=MAX_DIM, description="D', the learned reward dimension (default D)"
    )
    hidden_sizes: list[int] = Field(
        default_factory=lambda: [64, 64], max_length=16, description="NET_r"
    )
    activation: Literal["tanh", "relu"] = "relu"
    learning_rate: float = Field(0.008, gt=0, description="l_r")
    gamma: float | None = Field(
        None,
        gt=0,
        le=1,
        description="γ of the learned returns R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t); default: the "
        "agent backend's gamma, else 0.99",
    )
    updates: StrictInt = Field(
        32, ge=1, le=MAX_COUNT, description="H: reward gradient steps per outer iteration"
    )
    aggregator: AggregatorSpec = Field(default_factory=PolynomialAggregator)
    use_target: bool = Field(True, description="train the agent on a target-smoothed reward")
    target_rate: float = Field(0.1, gt=0, le=1, description="τ: ψ⁻ ← τ·ψ + (1−τ)·ψ⁻")
    target_mix: float = Field(0.5, ge=0, le=1, description="agent reward = mix·r_ψ + (1−mix)·r_ψ⁻")
    diversity: DiversitySpec = Field(default_factory=DiversitySpec)
    decompose: Literal["auto", "learned"] = Field(
        "auto",
        description="'auto': a ν component that is a sum, a discounted sum or a fixed-length "
        "mean of a per-step expression gets that exact per-step reward and r_ψ learns only the "
        "rest (nothing at all when every component decomposes; train.method lr4gpm); "
        "'learned': r_ψ learns every component (the paper's LR4GPM)",
    )
    fit_rows: StrictInt | None = Field(
        None,
        ge=1,
        le=MAX_COUNT,
        description="steps of each trajectory a reward gradient step back-propagates through "
        "in the trainer: one random step of each of fit_rows equal blocks, weighted by the "
        "block's length, while the loss is valued on every step (a forward pass only), so the "
        "gradient is an unbiased estimate of the every-step one (a trajectory of at most "
        "fit_rows steps is read whole); null: every step (the paper)",
    )
    fit_loss: Literal["sets", "rrd"] = Field(
        "sets",
        description="'sets': the paper's loss on sets only; 'rrd': plus λ_RRD times randomized "
        "return decomposition of each trajectory's ν (see reward.rrd)",
    )
    rrd: RRDSpec = Field(default_factory=RRDSpec)
    shaping: str = Field(
        "auto",
        max_length=2000,
        description="exploration shaping where ρ is the same on every random episode of the "
        "fill (a success or a threshold never reached): the agent's reward gets one more "
        "component, this per-step reward scaled to returns of order one, mixed into ρ̂ as "
        "(1 − β)·ρ̂/σ_ρ + β·shaping: β is 1 until an episode does better than the random ones, "
        "then 1 less the share of 𝔅's episodes that do, never rising again. 'auto': the env's "
        "own reward (a vector reward's sum); a per-step expression over the step's fields; "
        "'none': never (train.method lr4gpm, single_reward, on the built-in ppo backend)",
    )

    @field_validator("hidden_sizes")
    @classmethod
    def _check_sizes(cls, v: list[int]) -> list[int]:
        return names.hidden_sizes(v)


class OuterSpec(Strict):
    """The outer loop of Algorithm 1."""

    batch_sets: StrictInt = Field(
        32, ge=1, le=MAX_COUNT, description="n_B: sets per reward-learning minibatch"
    )
    extra_sets: StrictInt = Field(
        10,
        ge=0,
        le=MAX_COUNT,
        description="K: extra sets drawn for optimistic sampling (0 disables it)",
    )
    candidates: StrictInt = Field(
        8,
        ge=0,
        le=MAX_COUNT,
        description="m: candidate policies of the optimistic update (0 disables it)",
    )
    candidate_data: Literal["fresh", "rollout"] = Field(
        "rollout",
        description="'rollout': each candidate updates on a random half of the last rollout "
        "(no extra env steps); 'fresh': one new rollout per candidate (Algorithm 1)",
    )
    selection_budget: float | None = Field(
        0.2,
        gt=0,
        lt=1,
        description="the most the candidates' evaluation may spend, as a share of the steps "
        "spent on training and selection (a running account: what one iteration leaves unspent "
        "the next may use); candidates race by successive halving — a few episodes each, the "
        "better half goes on with twice as many — and the winner is kept. null: the paper's n_η "
        "fresh episodes per candidate, then n_E of the winner for 𝔅",
    )
    selection_reuse: bool = Field(
        True,
        description="the kept policy's selection episodes, sampled from it with their "
        "log-probabilities and values, open its next training batch instead of fresh steps "
        "(a backend that keeps rollouts: the built-in ppo; ignored by others unless set)",
    )
    new_trajectories: StrictInt = Field(
        10,
        ge=1,
        le=MAX_COUNT,
        description="n_E: trajectories of the kept policy added to the replay buffer",
    )
    replay_capacity: StrictInt = Field(
        64, ge=2, le=MAX_COUNT, description="n_𝔅: whole trajectories kept"
    )
    initial_trajectories: StrictInt | None = Field(
        None,
        ge=1,
        le=MAX_COUNT,
        description="random-policy trajectories to start with (the paper: n_𝔅). Default, with "
        "initial_steps unset too: whole random episodes until they hold 2% of "
        "train.total_steps and number 4 sets of metric.set_size, or 𝔅 is full, never past 10% "
        "of train.total_steps; a stated fill stops at 50% of it; either way at least one whole "
        "episode",
    )
    initial_steps: StrictInt | None = Field(
        None,
        ge=1,
        le=10**9,
        description="the random fill in env steps instead: whole random-policy episodes until "
        "they hold at least this many steps (overrides initial_trajectories; a fill sized in "
        "steps costs the same share of train.total_steps whatever the episode length)",
    )
    inner_iterations: StrictInt = Field(
        2, ge=1, le=MAX_COUNT, description="PPO iterations per outer iteration"
    )
    rollout_trajectories: bool = Field(
        True,
        description="also add the episodes that finish in the inner loop's training "
        "rollouts to 𝔅 (free data: no extra env steps; Algorithm 1 adds only "
        "the n_E trajectories of the kept policy — set false for the paper's)",
    )
    candidate_episodes: bool = Field(
        True,
        description="also add every candidate's episodes to 𝔅 — the evaluation episodes of "
        "the candidates not kept, and the episodes their fresh rollouts finish (free data for "
        "the reward fit, which is regression on (trajectory, ν) pairs whatever policy played "
        "them; 𝔅 stays first-in first-out, so it holds the most recent policies' episodes)",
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
    total_steps: StrictInt = Field(
        1_000_000, ge=1, le=MAX_STEPS, description="env steps, every step counted"
    )
    seed: StrictInt = Field(0, ge=0, le=2**32 - 1, description="seed of every random generator")
    eval_every: StrictInt | None = Field(
        None,
        ge=1,
        le=MAX_STEPS,
        description="env steps between evaluations (default: train.total_steps / 10)",
    )
    eval_sets: StrictInt | None = Field(
        None,
        ge=1,
        le=MAX_COUNT,
        description="sets of n_η fresh trajectories per evaluation (default: 1 to 5, as many "
        "as keep evaluation within 10% of train.total_steps; the last evaluation plays 1 at "
        "least)",
    )
    checkpoint_every: StrictInt = Field(
        1, ge=1, le=MAX_COUNT, description="outer iterations between checkpoints"
    )
    out: str = Field("runs", description="folder that receives the run directory")
    torch_threads: StrictInt = Field(
        1, ge=1, description="torch threads per process (at most the machine's cores)"
    )

    @field_validator("out")
    @classmethod
    def _check_out(cls, v: str) -> str:
        return names.out_folder(v)

    @field_validator("torch_threads")
    @classmethod
    def _check_threads(cls, v: int) -> int:
        return names.threads(v)


class Spec(Strict):
    """A metricwrap spec."""

    name: str | None = Field(
        None, max_length=200, description="the run's name (a folder under train.out)"
    )
    description: str | None = None
    code: list[str] = Field(
        default_factory=list,
        max_length=64,
        description="the modules whose code this spec may run ('pkg.mod:function' components, "
        "'pkg.mod:Env-v0' ids, 'pkg.mod:BACKEND' backends); never the standard library",
    )
    env: EnvSpec
    metric: MetricSpec
    reward: RewardSpec = Field(default_factory=RewardSpec)
    outer: OuterSpec = Field(default_factory=OuterSpec)
    agent: AgentSpec = Field(default_factory=AgentSpec)
    train: TrainSpec = Field(default_factory=TrainSpec)

    @field_validator("name")
    @classmethod
    def _check_name(cls, v: str | None) -> str | None:
        return v if v is None else names.run_name(v)

    @field_validator("code")
    @classmethod
    def _check_code(cls, v: list[str]) -> list[str]:
        return [names.module(m) for m in v]
