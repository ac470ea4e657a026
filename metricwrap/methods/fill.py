"""The random fill of 𝔅 that LR4GPM starts from: how many whole random-policy episodes, by one
rule that the fill itself and the budget estimate both read.

- By default: whole episodes until they hold 2 % of ``train.total_steps`` **and** number at
  least 4 sets of n_η (so that the first fits draw varied sets), or until 𝔅 is full, and never
  past 10 % of ``train.total_steps`` — where 4 sets do not fit in that, ``check`` and ``train``
  say so and what to change.
- ``outer.initial_trajectories`` n: n whole episodes; ``outer.initial_steps`` s: whole episodes
  until they hold s steps. A stated fill stops at half of ``train.total_steps`` (a budget the
  user states is a ceiling), with a warning.
- Either way the fill ends with at least one whole episode (ν is scored on whole episodes, and
  the first fit and the shaping decision read them): where one episode is longer than the
  ceiling, it is taken whole all the same, and ``check`` and ``train`` say so.

Example:
    >>> from metricwrap.loader import load_spec
    >>> spec = load_spec("specs/tiny.yaml", {"train.method": "lr4gpm", "train.total_steps": 5000})
    >>> plan = fill_plan(spec)
    >>> plan.target, plan.least_episodes, plan.most_episodes, plan.most_steps
    (100, 8, 64, 500)
    >>> plan.estimate(episode_length=20.0)
    160
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..spec import Spec

#: the default fill: its target share of train.total_steps, the sets of n_η it holds at least,
#: and the share it never passes; a stated fill's ceiling
TARGET_SHARE, LEAST_SETS, MOST_SHARE, STATED_CEILING = 0.02, 4, 0.10, 0.5


@dataclass(frozen=True)
class FillPlan:
    """Whole episodes until they hold ``target`` steps and number ``least_episodes``, or number
    ``most_episodes`` (None: no bound), or hold ``most_steps``; ``field`` is the spec field that
    sized it (None: the default)."""

    target: int
    least_episodes: int
    most_episodes: int | None
    most_steps: int
    field: str | None

    def estimate(self, episode_length: float) -> int:
        """The fill's steps at episodes of ``episode_length`` steps."""
        length = max(episode_length, 1.0)
        steps = max(self.target, self.least_episodes * length)
        if self.most_episodes is not None:
            steps = min(steps, self.most_episodes * length)
        return round(max(min(steps, self.most_steps), length))  # one whole episode at least

    def warnings(self, episode_length: float, set_size: int) -> list[str]:
        """What the fill cannot do at episodes of ``episode_length`` steps, and the fix."""
        length = max(episode_length, 1.0)
        if length > self.most_steps:
            share = MOST_SHARE if self.field is None else STATED_CEILING
            return [
                f"one whole episode (~{length:,.0f} steps) is longer than the random fill's "
                f"ceiling, {share:.0%} of train.total_steps ({self.most_steps:,} steps): the "
                "fill takes one episode whole, and the first reward fits see only it — raise "
                "train.total_steps, or shorten episodes (env.max_episode_steps)"
            ]
        if self.field is None:
            held = int(self.most_steps // length)
            if held < self.least_episodes:
                return [
                    f"the random fill holds ~{held} whole episodes of ~{length:.0f} steps "
                    f"within {MOST_SHARE:.0%} of train.total_steps ({self.most_steps:,} steps), "
                    f"fewer than {LEAST_SETS} sets of metric.set_size {set_size}: the first "
                    "reward fits see few distinct sets — raise train.total_steps, lower "
                    "metric.set_size, or state outer.initial_trajectories"
                ]
            return []
        wanted = max(self.target, self.least_episodes * length)
        if wanted > self.most_steps:
            return [
                f"outer.{self.field} asks for ~{round(wanted):,} random steps, more than "
                f"{STATED_CEILING:.0%} of train.total_steps: the fill stops at "
                f"{self.most_steps:,} steps — lower outer.{self.field} or raise "
                "train.total_steps"
            ]
        return []


def fill_plan(spec: Spec) -> FillPlan:
    """The fill ``spec`` asks for (see the module docstring)."""
    o, total = spec.outer, spec.train.total_steps
    ceiling = max(1, round(STATED_CEILING * total))
    if o.initial_steps is not None:
        return FillPlan(o.initial_steps, 0, None, ceiling, "initial_steps")
    if o.initial_trajectories is not None:
        n = o.initial_trajectories
        return FillPlan(0, n, n, ceiling, "initial_trajectories")
    least = min(LEAST_SETS * spec.metric.set_size, o.replay_capacity)
    target = max(1, round(TARGET_SHARE * total))
    return FillPlan(target, least, o.replay_capacity, max(1, round(MOST_SHARE * total)), None)
