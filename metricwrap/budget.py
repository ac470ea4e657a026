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

**Evaluation** (periodic, counted apart from ``train.total_steps``) scores ``sets`` sets of
n_η fresh episodes: sets × n_η × L env steps — for a long-episode env and a metric over sets
of 10, more than a short run trains on. So by default it is sized to the budget
(:class:`EvalSchedule`):

- ``train.eval_every`` unset: every ``train.total_steps`` / 10 env steps (and at the start and
  the end);
- ``train.eval_sets`` unset: at each evaluation, as many sets (1 to 5) as fit its share of an
  allowance of 10 % of ``train.total_steps``, spread over the evaluations still to come, at
  the latest episode length seen; an evaluation that cannot hold one set is skipped, except
  the last, which always plays one (a run ends with its metric).

Stated values are kept as stated (the paper's protocol: ``eval_sets: 5`` every 10k steps).

Example:
    >>> from metricwrap.loader import load_plan
    >>> b = estimate(load_plan("specs/reacher.yaml"), episode_length=50)
    >>> b.iteration, b.random_fill
    ({'train': 4096, 'candidate': 0, 'select': 1250}, 3200)
    >>> s = EvalSchedule.of(load_plan("specs/tiny.yaml", {"train.eval_every": None,
    ...     "train.eval_sets": None, "train.total_steps": 30_000}).spec)
    >>> s.every, s.allowance
    (3000, 3000.0)
    >>> s.sets(spent=0, steps=0, length=20.0, final=False)  # 3000 / 11 points: 6 sets fit
    5
    >>> s.sets(spent=2900, steps=27_000, length=100.0, final=False)  # 100 left for 2 points
    0
    >>> s.sets(spent=2900, steps=30_000, length=100.0, final=True)
    1
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from .plan import Plan

if TYPE_CHECKING:
    from .spec import Spec

#: warn when the random fill, one outer iteration, or evaluation exceeds this share of
#: train.total_steps
FILL_SHARE, ITERATION_SHARE, EVAL_WARN = 0.10, 0.25, 0.25


@dataclass
class Budget:
    total: int  # train.total_steps
    rollout: int | None  # env steps of one rollout (T·N), None when the backend does not say
    episode_length: float | None  # L used for the episode-counted phases
    random_fill: int  # estimated steps of the random fill
    iteration: dict[str, int] = field(default_factory=dict)  # one outer iteration, by phase
    notes: list[str] = field(default_factory=list)  # the method's warnings about its phases
    evaluation: int | None = None  # estimated periodic-evaluation steps (None: L unknown)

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
        if self.evaluation is not None and self.evaluation > EVAL_WARN * self.total:
            out.append(
                f"evaluation (~{self.evaluation:,} steps) costs more than {EVAL_WARN:.0%} of "
                f"train.total_steps ({self.total:,}): fewer train.eval_sets, a larger "
                "train.eval_every, or a smaller metric.set_size keep it lower"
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
        if self.evaluation is not None:
            out.append(
                f"evaluation: ~{self.evaluation:,} steps over the run{at} (periodic, counted "
                "apart from train.total_steps)"
            )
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
    evaluation = EvalSchedule.of(spec).estimate(episode_length) if episode_length else None
    return Budget(
        spec.train.total_steps, rollout, episode_length, fill, phases, notes, evaluation
    )


#: the default evaluation: its allowance as a share of train.total_steps, its points along the
#: run, and the most sets it plays at once
EVAL_SHARE, EVAL_POINTS, MOST_SETS = 0.10, 10, 5


@dataclass(frozen=True)
class EvalSchedule:
    """When a run evaluates, and on how many sets (see the module docstring): every ``every``
    env steps, ``fixed_sets`` sets each or (None) as many as the ``allowance`` of evaluation
    steps holds; ``set_size`` n_η, ``total`` train.total_steps."""

    every: int
    fixed_sets: int | None
    allowance: float
    set_size: int
    total: int

    @classmethod
    def of(cls, spec: Spec) -> EvalSchedule:
        t = spec.train
        every = t.eval_every or max(1, math.ceil(t.total_steps / EVAL_POINTS))
        allowance = math.inf if t.eval_sets is not None else EVAL_SHARE * t.total_steps
        return cls(every, t.eval_sets, allowance, spec.metric.set_size, t.total_steps)

    def points_left(self, steps: int) -> int:
        """Evaluations still to come from ``steps`` method steps on, this one and the last
        included."""
        return 1 + math.ceil(max(0, self.total - steps) / self.every)

    def sets(self, spent: int, steps: int, length: float, final: bool) -> int:
        """Sets to play at the evaluation due at ``steps``, with ``spent`` evaluation steps
        spent so far and episodes of about ``length`` steps (0: skip this evaluation)."""
        if self.fixed_sets is not None:
            return self.fixed_sets
        share = (self.allowance - spent) / self.points_left(steps)
        fits = int(share // (self.set_size * max(length, 1.0)))
        return max(1, min(MOST_SETS, fits)) if final else min(MOST_SETS, max(0, fits))

    def estimate(self, length: float) -> int:
        """Evaluation steps over the whole run at episodes of ``length`` steps."""
        steps, spent = 0, 0
        while True:
            final = steps >= self.total
            cost = self.sets(spent, steps, length, final) * self.set_size * max(length, 1.0)
            spent += round(cost)
            if final:
                return spent
            steps = min(self.total, steps + self.every)
