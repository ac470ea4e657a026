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

import ast
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..envs.vector_reward import VECTOR_REWARD
from ..errors import RunError
from ..expr.agents import agent_form, agent_rewards
from ..expr.compile import step_function
from ..expr.decompose import Decomposition, decompose
from ..expr.functions import STEP_FIELDS
from .fields import rollout_fields, step_fields, with_info

if TYPE_CHECKING:
    from ..agents.rollout import Rollout
    from ..data.runner import StepResult
    from ..metrics import Metric
    from ..spec import EnvSpec, Spec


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
        #: r_t reads objectives of a vector reward: the step's ``reward`` is its vector
        self.reward_entries = any(d.reads_reward_entries for d in self.parts)
        if self.reward_entries:
            self.info_keys |= {VECTOR_REWARD}
        self._per_length = [(metric.names[i], d) for i, d in zip(self.index, self.parts)
                            if d.per_length]  # fmt: skip
        # one env's step: each part's r_t, compiled at the first call (closures do not pickle);
        # None: some part is left to the walker
        self._one: list[Callable[[Mapping], Any]] | None | bool = False
        #: the fields the compiled per-step terms read (``obs``, ``info.<key>``, ...)
        self.step_reads = frozenset().union(*(reads(d) for d in self.parts))

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_one": False}  # compiled again after a copy or a pickle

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

    def rewards_one(self, fields: Mapping[str, Any]) -> np.ndarray | None:
        """``(k,)`` float32 exact rewards of one env's step, from the per-step terms compiled
        once (:func:`one_step`): :meth:`rewards` of that one row, to the bit. ``fields`` maps
        :attr:`step_reads` to the step's values (``obs`` and ``action`` 1-D float64 arrays, the
        rest float64 scalars; :func:`metricwrap.wrappers.step.one_step_fields`). None where
        :meth:`rewards` must answer instead: a part without a compiled form, a field the step
        lacks, a value that is not one finite number (its message names the component)."""
        if self._one is False:
            compiled = [one_step(d, self.length) for d in self.parts]
            self._one = None if any(c is None for c in compiled) else compiled
        if self._one is None:
            return None
        try:
            out = np.array([r(fields) for r in self._one], dtype=np.float32)
        except (KeyError, IndexError, TypeError, ValueError):  # a field missing or not a number
            return None
        if out.shape != (self.dim,) or not all(map(math.isfinite, out)):
            return None
        return out

    def agent_refusal(self) -> tuple[str, str] | None:
        """The first ν component that is not an exact sum over agents, and why (None: every
        one is): per-agent rewards (``agent.params.per_agent``) need each component's r_t to be
        Σ_i r_t,i (:mod:`metricwrap.expr.agents`)."""
        for i in self.learned:
            return self.metric.names[i], "it has no exact per-step reward (r_ψ learns it)"
        for i, d in zip(self.index, self.parts):
            reason = agent_form(d)
            if reason is not None:
                return self.metric.names[i], reason
        return None

    def agent_rewards(self, fields: dict[str, np.ndarray]) -> np.ndarray:
        """``(R, H, k)`` float32 per-agent exact rewards of R steps (each component's r_t,i,
        Σ_i = :meth:`rewards`), where :meth:`agent_refusal` is None."""
        cols = []
        for i, d in zip(self.index, self.parts):
            try:
                cols.append(agent_rewards(d, fields, self.length))
            except ValueError as err:  # parts of the wrong shape, or not summing to the total
                raise RunError(f"metric.components.{self.metric.names[i]}: {err}") from None
        out = np.stack(cols, axis=-1).astype(np.float32)
        if not np.isfinite(out).all():
            bad = self.metric.names[self.index[int(np.argwhere(~np.isfinite(out))[0][-1])]]
            raise RunError(
                f"metric.components.{bad}: its per-agent reward is not finite at some step"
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
        fields = with_info(*rollout_fields(rollout), self.info_keys, "reward.decompose: auto")
        return self._vector_reward(fields)

    def step_fields(self, obs: np.ndarray, actions: np.ndarray, result: StepResult) -> dict:
        """One vector step's fields, ``(N, ...)``."""
        fields = with_info(
            *step_fields(obs, actions, result), self.info_keys, "reward.decompose: auto"
        )
        return self._vector_reward(fields)

    def _vector_reward(self, fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        # as ν reads it: on a vector-reward env ``reward`` is the vector, ``reward[i]`` one entry
        if self.reward_entries:
            fields["reward"] = fields[f"info.{VECTOR_REWARD}"]
        return fields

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

    @property
    def read_at_nu(self) -> list[int]:
        """ν positions of the components whose return the agent's critic cannot take for ν:
        a declared discount that is not the plan's γ (a ``sum`` under γ < 1), or a constant
        term (the return is ν − c). LR4GPM reads them at the policy's own ν."""
        return [i for i, d in zip(self.index, self.parts) if d.gamma != self.gamma or d.offset]

    @property
    def offsets(self) -> torch.Tensor:
        """``(D,)`` float64: c of each exact component (ν = c + its return), 0 elsewhere."""
        out = torch.zeros(self.dim + self.learned_dim, dtype=torch.float64)
        for i, d in zip(self.index, self.parts):
            out[i] = d.offset
        return out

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


def one_step(d: Decomposition, length: int | None) -> Callable[[Mapping], Any] | None:
    """r_t of one decomposed component for one step, compiled once:
    ``fields -> Σ_j c_j · e_j(fields)`` (``c_j / L`` for a mean), the float64 operations of
    :meth:`Decomposition.evaluate` in its order; None where a term has no compiled form
    (:func:`~metricwrap.expr.compile.step_function`). A term that divides, raises to a power
    or calls a function runs with numpy's floating-point warnings off, as the walker does (an
    overflow inside may still give a finite r_t)."""
    assert d.nu is not None
    terms = []
    for t in d.terms:
        fn = None if t.node is None else step_function(t.node, d.nu.kinds, d.nu.scope)
        if t.node is not None and fn is None:
            return None
        terms.append((t.coef / length if t.per_length else t.coef, fn))

    def reward(fields: Mapping[str, Any]) -> Any:
        total = 0.0
        for scale, fn in terms:
            total = total + scale * (1.0 if fn is None else fn(fields))
        return total

    nodes = [n for t in d.terms if t.node is not None for n in ast.walk(t.node)]
    if not any(isinstance(n, (ast.Div, ast.Pow, ast.Call)) for n in nodes):
        return reward

    def guarded(fields: Mapping[str, Any]) -> Any:
        with np.errstate(all="ignore"):
            return reward(fields)

    return guarded


def reads(d: Decomposition) -> frozenset[str]:
    """The step fields a decomposed component's r_t reads: ``obs``, ``action``, ``reward``,
    ``terminated``, ``truncated``, ``info.<key>``."""
    nodes = [n for t in d.terms if t.node is not None for n in ast.walk(t.node)]
    names = {n.id for n in nodes if isinstance(n, ast.Name) and n.id in STEP_FIELDS}
    return frozenset(names | {f"info.{k}" for k in d.info_keys})


def exact_terms(spec: Spec, metric: Metric, gamma: float) -> ExactTerms | None:
    """The exact terms of a run under ``reward.decompose: auto``, or None where every
    component is learned (``learned``, or nothing decomposes).

    The loader asks for them only where the method gives exact rewards (lr4gpm) and the
    backend computes a whole rollout's rewards and applies ρ̂ to its vector critic (the
    built-in ppo); a backend of its own loop (rsl-rl) scalarises a learned reward by ∇ρ̂ at a Ĵ
    it estimates from r_ψ(s, a) alone, which exact rewards (read from the step's fields)
    cannot feed."""
    if spec.reward.decompose == "learned":
        return None
    length = fixed_length(spec.env)
    exact = ExactTerms(metric, decompositions(metric, length), length, gamma)
    return exact if exact.dim else None
