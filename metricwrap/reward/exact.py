"""Exact rewards where ν decomposes (``reward.decompose: auto``), learned ones elsewhere.

A ν component that is a (discounted) sum of a per-step expression e (:mod:`metricwrap.expr.
decompose`) has the known per-step reward r_t = e_t: its return is ν itself, so nothing about
it needs learning. Under ``auto`` LR4GPM gives those components their exact rewards and r_ψ
learns only the rest; the agent's reward vector keeps ν's component order,

    r_t = (r_t,1, …, r_t,D),   r_t,i = e_i(step t) if component i decomposes, else r_ψ(s_t, a_t)_i

so that ρ̂ and ∇ρ̂ line up with ν. In the reward fit the exact components enter ρ̂ as their
ν values (their returns), beside the learned returns R_ψ:

    L = mean_B ( ρ(mean_B ν) − ρ̂(mean_B [ν_exact ; R_ψ]) )²

When every component decomposes nothing is learned: no random fill of 𝔅, no fit, and ρ̂ = ρ
itself (the metric's compiled, differentiable ρ) — with the chain-rule advantage the exact
policy gradient of ρ(J(π)).

Two caveats, both printed by ``metricwrap check``: the agent's critic discounts every component
with the plan's γ (``reward.gamma``, else the agent's), so a ``discounted_sum(e, γ′)`` with
γ′ ≠ γ, or a ``sum(e)`` with γ < 1, is given r_t = e_t but optimised under γ; and a ``mean(e)``
is r_t = e_t / L over episodes of the fixed length L that the spec states
(``env.max_episode_steps``; a registered limit or a ``TimeLimit`` only bounds episodes that may
end sooner, and does not count) — a run that meets an episode of another length stops with a
message (set ``reward.decompose: learned`` there, or remove ``env.max_episode_steps``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..errors import RunError
from ..expr.decompose import Decomposition, decompose
from .source import rollout_fields, step_fields, with_info

if TYPE_CHECKING:
    from ..agents.rollout import Rollout
    from ..data.runner import StepResult
    from ..metrics import Metric
    from ..spec import EnvSpec, Spec
    from .learner import RewardLearner


def fixed_length(env: EnvSpec) -> int | None:
    """The episode length L a ``mean`` decomposes over: ``env.max_episode_steps``, the spec's
    statement that its episodes last that long (None: not stated). A ``TimeLimit`` wrapper's or
    the env's registered limit does not count: it bounds episodes that may end sooner
    (CartPole's 500, Hopper's 1000), and a mean over them is not a fixed sum. The run still
    checks the stated length (:meth:`ExactTerms.check_lengths`)."""
    return env.max_episode_steps


def decompositions(metric: Metric, length: int | None) -> list[Decomposition]:
    """Each ν component's per-step form; a ``mean`` without a fixed episode length is refused."""
    out = []
    for comp in metric.components.values():
        d = decompose(comp)
        if d.decomposes and d.per_length and length is None:
            d = Decomposition(
                d.source,
                reason="mean() needs episodes of a fixed length, which the spec does not "
                "state (env.max_episode_steps)",
            )
        out.append(d)
    return out


class ExactTerms:
    """The decomposed components of a metric: their positions in ν, r_t per step, and the
    merge of exact and learned values in ν's order.

    Example:
        >>> import numpy as np, torch
        >>> from metricwrap.metrics import Metric
        >>> from metricwrap.spec import MetricSpec
        >>> m = Metric(MetricSpec(components={"a": "sum(reward)", "b": "max(reward)"},
        ...                       aggregator="a + b"))
        >>> exact = ExactTerms(m, decompositions(m, None), None, gamma=1.0)
        >>> exact.index, exact.learned
        ([0], [1])
        >>> exact.merge(torch.tensor([[5.0]]), torch.tensor([[7.0]])).tolist()
        [[5.0, 7.0]]
    """

    def __init__(
        self, metric: Metric, parts: Sequence[Decomposition], length: int | None, gamma: float
    ):
        self.metric, self.length, self.gamma = metric, length, gamma
        self.index = [i for i, d in enumerate(parts) if d.decomposes]
        self.learned = [i for i, d in enumerate(parts) if not d.decomposes]
        self.parts = [parts[i] for i in self.index]
        self.dim, self.learned_dim = len(self.index), len(self.learned)
        self.info_keys = frozenset().union(*(d.info_keys for d in self.parts))
        self._per_length = [(metric.names[i], d) for i, d in zip(self.index, self.parts)
                            if d.per_length]  # fmt: skip

    @property
    def learns(self) -> bool:
        """Is any component left for r_ψ to learn?"""
        return self.learned_dim > 0

    def rewards(self, fields: dict[str, np.ndarray]) -> np.ndarray:
        """``(R, k)`` float32 exact rewards of R steps, one column per decomposed component."""
        cols = [d.evaluate(fields, self.length) for d in self.parts]
        out = np.stack(cols, axis=-1).astype(np.float32)
        if not np.isfinite(out).all():
            bad = self.metric.names[self.index[int(np.argwhere(~np.isfinite(out))[0][1])]]
            raise RunError(
                f"metric.components.{bad}: its per-step reward is not finite at some step "
                "(reward.decompose: auto evaluates it per step; guard a division or a log)"
            )
        return out

    def check_lengths(self, episodes: Iterable[Any]) -> None:
        """A ``mean`` is exact only over episodes of L steps: stop at one of another length."""
        if not self._per_length:
            return
        for ep in episodes:
            if ep.length != self.length:
                name, d = self._per_length[0]
                raise RunError(
                    f"metric.components.{name}: '{d.source}' is given r_t = e_t / {self.length} "
                    f"(a mean over episodes of {self.length} steps), but an episode lasted "
                    f"{ep.length} steps; set reward.decompose: learned for this env"
                )

    def rollout_fields(self, rollout: Rollout) -> dict[str, np.ndarray]:
        """A rollout's steps as flat ``(T·N, ...)`` fields."""
        return with_info(*rollout_fields(rollout), self.info_keys, "reward.decompose: auto")

    def step_fields(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> dict:
        """One vector step's fields, ``(N, ...)``."""
        return with_info(
            *step_fields(obs, actions, result), self.info_keys, "reward.decompose: auto"
        )

    def merge(self, exact: torch.Tensor, learned: torch.Tensor | None) -> torch.Tensor:
        """``(..., k)`` exact and ``(..., D − k)`` learned values as ``(..., D)`` in ν's order."""
        if learned is None or not self.learned:
            return exact
        out = exact.new_empty(*exact.shape[:-1], self.dim + self.learned_dim)
        out[..., self.index] = exact
        out[..., self.learned] = learned.to(exact.dtype)
        return out

    def set_values(self, nu: np.ndarray) -> torch.Tensor:
        """The exact components' ν averaged over each set: ``(S, n_η, D)`` → ``(S, k)``."""
        return torch.as_tensor(nu[..., self.index].mean(axis=-2))

    def notes(self) -> list[str]:
        """The discount mismatches (r_t = e_t optimised under the plan's γ)."""
        out = []
        for i, d in zip(self.index, self.parts):
            if d.gamma != self.gamma:
                what = "sum" if d.gamma == 1.0 else f"discount {d.gamma:g}"
                out.append(
                    f"{self.metric.names[i]}: ν is a {what} but the agent discounts its "
                    f"rewards with γ = {self.gamma:g} (reward.gamma, else the agent's gamma)"
                )
        return out


def resolve(
    spec: Spec, metric: Metric, method: str, gamma: float, backend: Any
) -> ExactTerms | None:
    """The exact terms of a run, or None where every component is learned (``learned``, a
    method other than lr4gpm, a backend that does not keep its rollouts, or nothing
    decomposes).

    The exact rewards need a backend that computes a whole rollout's rewards and applies ρ̂ to
    its vector critic (the built-in ppo); a backend of its own loop (rsl-rl) scalarises a
    learned reward by ∇ρ̂ at a Ĵ it estimates from r_ψ(s, a) alone, which exact rewards (read
    from the step's fields) cannot feed."""
    if spec.reward.decompose == "learned" or method != "lr4gpm" or not backend.rollouts:
        return None
    length = fixed_length(spec.env)
    exact = ExactTerms(metric, decompositions(metric, length), length, gamma)
    return exact if exact.dim else None


class ExactReward:
    """Every ν component's exact reward (D = ``metric.dim``): nothing is learned."""

    flat = None  # the env's step defines it

    def __init__(self, exact: ExactTerms):
        self.exact, self.dim, self.info_keys = exact, exact.dim, exact.info_keys

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        self.exact.check_lengths(rollout.episodes)
        T, N = rollout.num_steps, rollout.num_envs
        return torch.from_numpy(self.exact.rewards(self.exact.rollout_fields(rollout))).reshape(
            T, N, self.dim
        )

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        self.exact.check_lengths(result.episodes)
        return self.exact.rewards(self.exact.step_fields(obs, actions, result))


class HybridReward:
    """Exact rewards for the decomposed components, r = mix·r_ψ + (1 − mix)·r_ψ⁻ for the rest,
    in ν's order (D = ``metric.dim``)."""

    flat = None  # the exact part needs the step's fields, not only (s, a)

    def __init__(self, exact: ExactTerms, learner: RewardLearner, encoder: Any):
        self.exact, self.learner, self.encoder = exact, learner, encoder
        self.dim, self.info_keys = exact.dim + exact.learned_dim, exact.info_keys
        self.gamma = learner.gamma

    def rollout(self, rollout: Rollout) -> torch.Tensor:
        self.exact.check_lengths(rollout.episodes)
        T, N = rollout.num_steps, rollout.num_envs
        exact = torch.from_numpy(self.exact.rewards(self.exact.rollout_fields(rollout)))
        learned = self.learner.rewards(rollout.obs, rollout.env_actions)
        return self.exact.merge(exact.reshape(T, N, -1), learned)

    def step(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> np.ndarray:
        self.exact.check_lengths(result.episodes)
        exact = torch.from_numpy(self.exact.rewards(self.exact.step_fields(obs, actions, result)))
        obs = np.asarray(obs, dtype=np.float32)
        learned = self.learner.numpy_rewards()(obs, self.encoder.encode(actions))
        return self.exact.merge(exact, torch.from_numpy(np.asarray(learned))).numpy()


def describe(
    plan: Any, lengths: Sequence[int] = (), nu_means: Sequence[float] | None = None
) -> list[str]:
    """What ``metricwrap check`` prints about ``reward.decompose``: per ν component, its exact
    per-step reward or why it has none; the discount mismatches; ``lengths``, the episode
    lengths check saw, against a mean's fixed L; the fitted polynomial ρ̂ beside exact
    components; and, from ``nu_means`` (ν's mean over those
    episodes), exact components whose per-step rewards differ by more than 100× in scale.

    Example:
        >>> from metricwrap.loader import load_spec
        >>> from metricwrap.plan import Plan
        >>> lines = describe(Plan.of(load_spec("specs/reacher_fairness.yaml")))
        >>> lines[0].split(": ", 2)[2]
        '2 of 2 ν components exact — nothing is learned (no random fill, no reward fit; ρ̂ = ρ)'
        >>> for line in lines[1:]:
        ...     print(line)
          distance: exact, r_t = info.reward_dist, discount 0.99
          control: exact, r_t = info.reward_ctrl, discount 0.99
    """
    spec, metric = plan.spec, plan.metric
    length = fixed_length(spec.env)
    parts = decompositions(metric, length)
    k = sum(d.decomposes for d in parts)
    applied = plan.exact is not None
    mode = spec.reward.decompose
    if applied:
        rest = (
            "nothing is learned (no random fill, no reward fit; ρ̂ = ρ)"
            if not plan.exact.learns
            else f"r_ψ learns the other {metric.dim - k}"
        )
        head = (
            f"reward.decompose: auto (train.method lr4gpm): {k} of {metric.dim} ν components "
            f"exact — {rest}"
        )
    elif mode == "learned":
        head = (
            f"reward.decompose: learned: r_ψ learns every ν component ({k} of {metric.dim} "
            "would be exact under auto)"
        )
    elif spec.train.method == "lr4gpm" and not plan.backend.rollouts:
        head = (
            f"reward.decompose: auto needs the built-in ppo backend (agent.backend "
            f"{plan.backend.name!r}): r_ψ learns every ν component ({k} of {metric.dim} would "
            "be exact)"
        )
    elif spec.train.method != "lr4gpm":
        head = (
            f"reward.decompose: applies to train.method lr4gpm only (this spec: "
            f"{spec.train.method}); {k} of {metric.dim} ν components decompose"
        )
    else:
        head = f"reward.decompose: auto: no ν component decomposes; r_ψ learns all {metric.dim}"
    out = [head]
    for name, d in zip(metric.names, parts):
        if d.decomposes:
            disc = "none (a sum)" if d.gamma == 1.0 else f"{d.gamma:g}"
            per = f" (L = {length})" if d.per_length else ""
            word = "exact" if applied else "decomposes"
            out.append(f"  {name}: {word}, r_t = {d.step_source()}{per}, discount {disc}")
        else:
            out.append(f"  {name}: learned — {d.reason}")
    if applied:
        out += [f"  note: {n}" for n in plan.exact.notes()]
        if plan.exact.learns and spec.reward.aggregator.family == "polynomial":
            out.append(
                "  note: ρ̂ is a polynomial fitted over the exact components' ν and r_ψ's "
                "returns, so ∇ρ̂ on the exact components is fitted, not ρ's: where they move "
                "together over episodes (time and distance of a drive) the fit cannot split "
                "their weights; reward.aggregator.family: known_form keeps the declared ρ "
                "(specs/driving_hybrid.yaml)"
            )
        if nu_means is not None and lengths:
            out += _scale_warning(metric.names, parts, nu_means, float(np.mean(lengths)))
        means = [n for n, d in zip(metric.names, parts) if d.decomposes and d.per_length]
        odd = sorted({n for n in lengths if n != length})
        if means and odd:
            out.append(
                f"  warning: {', '.join(means)} divide by L = {length}, but episodes here lasted "
                f"{', '.join(map(str, odd))} steps: a run stops at such an episode (set "
                "reward.decompose: learned)"
            )
    out += _diversity_note(plan)
    return out


def _diversity_note(plan: Any) -> list[str]:
    """A note where ``reward.diversity`` has no effect: it is a distance between r_ψ's learned
    components (:mod:`metricwrap.reward.diversity`), 0 where r_ψ learns one.

    Example:
        >>> from metricwrap.loader import load_spec
        >>> from metricwrap.plan import Plan
        >>> (note,) = _diversity_note(Plan.of(load_spec("specs/driving.yaml")))
        >>> print(note[:60])
          note: r_ψ learns one component (lane): reward.diversity, a
        >>> _diversity_note(Plan.of(load_spec("specs/driving_hybrid.yaml")))
        []
    """
    from ..methods.lr4gpm import LR4GPM

    spec = plan.spec
    if not issubclass(plan.method, LR4GPM) or plan.learned_dim != 1:
        return []  # no learned reward (ppo, reinforce, nothing left to learn), or several
    if spec.reward.diversity.weight == 0:
        return []
    exact = plan.exact
    which = plan.metric.names[exact.learned[0]] if exact is not None else "a single reward"
    return [
        f"  note: r_ψ learns one component ({which}): reward.diversity, a distance between "
        f"learned components, is 0, and its weight {spec.reward.diversity.weight:g} has no "
        "effect"
    ]


def _scale_warning(
    names: Sequence[str], parts: Sequence[Decomposition], nu_means: Sequence[float], steps: float
) -> list[str]:
    """A warning where exact per-step rewards (≈ |ν| / episode length) differ > 100× in scale:
    the built-in PPO's critic fits every component with one summed squared error, so the small
    ones — and Ĵ = V(s_0) with them, where ∇ρ is taken — come out as noise."""
    scale = {
        n: abs(float(v)) / max(steps, 1.0)
        for n, d, v in zip(names, parts, nu_means)
        if d.decomposes and abs(float(v)) > 0
    }
    if len(scale) < 2 or max(scale.values()) <= 100 * min(scale.values()):
        return []
    sizes = ", ".join(f"{n} ~{v:.2g}" for n, v in scale.items())
    return [
        f"  warning: the exact per-step rewards differ more than 100× in scale ({sizes} per "
        "step): the critic fits all of them with one summed squared error, so the small ones "
        "are fitted poorly; multiply components by constants and divide them out in "
        "metric.aggregator (as specs/iroko_exact.yaml does)"
    ]
