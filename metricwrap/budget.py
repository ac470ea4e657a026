"""The step budget of a run, by phase, known before it runs — and the rule that holds it.

Every env step the method uses counts towards ``train.total_steps``. Before a run, one outer
iteration costs (N envs, T = the backend's rollout steps per env, L = an episode length):

    train       inner_iterations × T·N          (policy iterations)
    candidate   m × T·N                          (fresh candidate rollouts; 0 with 'rollout')
    select      s/(1 − s) × (train + candidate)  (the race's allowance, selection_budget s)
                or, with selection_budget null,
                (m·n_η + max(0, n_E − n_η)) × L  (the candidates' evaluation, then 𝔅's top-up)

and LR4GPM first fills 𝔅 with whole random-policy episodes (:mod:`metricwrap.methods.fill`:
by default 2 % of ``train.total_steps`` and at least 4 sets of n_η, never past 10 %).
Episode-counted phases depend on L, which a policy changes: ``check`` estimates it from its
random episodes, ``train`` from its random fill.

**The rule:** a run never exceeds ``train.total_steps`` by more than one rollout. The last outer
iteration shrinks to fit: a policy iteration starts only while steps remain, and the optimistic
update (candidates and their evaluation) runs only when its estimated cost fits in what
remains — otherwise the iteration ends with the policy it has.

Example:
    >>> from metricwrap.loader import load_plan
    >>> b = estimate(load_plan("specs/reacher.yaml"), episode_length=50)
    >>> b.iteration, b.random_fill
    ({'train': 4096, 'candidate': 0, 'select': 1250}, 3200)
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .plan import Plan

#: warn when the random fill, or one outer iteration, exceeds this share of train.total_steps
FILL_SHARE, ITERATION_SHARE = 0.10, 0.25


@dataclass
class Budget:
    total: int  # train.total_steps
    rollout: int | None  # env steps of one rollout (T·N), None when the backend does not say
    episode_length: float | None  # L used for the episode-counted phases
    random_fill: int  # estimated steps of the random fill
    iteration: dict[str, int] = field(default_factory=dict)  # one outer iteration, by phase
    notes: list[str] = field(default_factory=list)  # the method's warnings about its phases

    @property
    def per_iteration(self) -> int:
        return sum(self.iteration.values())

    def warnings(self) -> list[str]:
        out = list(self.notes)
        if self.random_fill > FILL_SHARE * self.total and not self.notes:
            out.append(
                f"the random fill (~{self.random_fill:,} steps) is more than "
                f"{FILL_SHARE:.0%} of train.total_steps ({self.total:,}): lower "
                "outer.initial_trajectories (or set outer.initial_steps), or raise "
                "train.total_steps"
            )
        if self.per_iteration > ITERATION_SHARE * self.total:
            out.append(
                f"one outer iteration (~{self.per_iteration:,} steps) is more than "
                f"{ITERATION_SHARE:.0%} of train.total_steps ({self.total:,}): the run makes "
                "few iterations (fewer candidates, inner iterations or rollout steps help)"
            )
        return out

    def lines(self) -> list[str]:
        """The budget as readable lines (what ``check`` and ``train`` print)."""
        at = f" at episodes of ~{self.episode_length:.0f} steps" if self.episode_length else ""
        parts = ", ".join(f"{k} {v:,}" for k, v in self.iteration.items())
        out = [
            f"step budget: train.total_steps {self.total:,}; one outer iteration ~"
            f"{self.per_iteration:,} ({parts}){at}",
        ]
        if self.random_fill:
            out.append(f"random fill: ~{self.random_fill:,} steps{at}")
        if self.rollout is None:
            out.append("(the backend does not declare its rollout length: train/candidate unknown)")
        return out + [f"warning: {w}" for w in self.warnings()]


def estimate(plan: Plan, episode_length: float | None) -> Budget:
    """The budget of ``plan`` with episodes of ``episode_length`` steps (None: unknown)."""
    spec, training = plan.spec, plan.training
    rollout = None
    if training.backend.rollout_steps is not None:
        rollout = int(training.backend.rollout_steps(training.agent_config)) * spec.env.num_envs
    fill, phases, notes = training.method.budget(
        spec, rollout or 0, episode_length or 0.0, plan.reward.learns
    )
    return Budget(spec.train.total_steps, rollout, episode_length, fill, phases, notes)
