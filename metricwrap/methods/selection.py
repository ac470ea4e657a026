"""The optimistic policy update's choice among candidate policies on the true metric: one
:class:`Selector` protocol, two strategies.

- :class:`OptimisticUpdate` — the paper's: every candidate plays n_η fresh episodes, the best is
  kept, and its episodes are topped up to n_E for 𝔅;
- :class:`Race` — within ``outer.selection_budget``: successive halving (Jamieson & Talwalkar
  2016; Karnin et al. 2013), as below.

Both play → score → top-up → keep on an :class:`Arena` the method lends them (make candidates,
play episodes, the step counter) and return a :class:`Selection`; what keeping means (the
winner's rollouts, its episodes for 𝔅) is the method's.

Candidates race in rounds. In round r every surviving candidate plays e₀·2ʳ more episodes
from a fresh reset; its score is ρ of the mean ν of **all** the episodes it has played; the
better half (rounded up) goes on, until one is left. With m candidates and R = ⌈log₂ m⌉
rounds, the race costs about

    Σ_r ⌈m / 2ʳ⌉ · e₀ · 2ʳ · L  ≈  m · R · e₀ · L  env steps       (L: an episode's length)

so for an allowance A the plan picks the most candidates m' ≤ m with m'·R(m')·L ≤ A, then the
most episodes e₀ ≤ n_η with m'·R·e₀·L ≤ A. A clearly worse candidate costs e₀ episodes, not
n_η; the winner has played the most.

Example:
    >>> plan_race(8, allowance=4800, length=100, most_episodes=5)
    RacePlan(candidates=8, first_episodes=2, rounds=3)
    >>> plan_race(8, allowance=450, length=100, most_episodes=5)
    RacePlan(candidates=2, first_episodes=2, rounds=1)
    >>> plan_race(8, allowance=150, length=100, most_episodes=5) is None
    True
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..errors import RunError

if TYPE_CHECKING:
    from ..agents.protocol import AgentBackend
    from ..agents.rollout import Rollout
    from ..data.runner import StepCounter
    from ..metrics import Metric
    from ..spec import OuterSpec


@dataclass(frozen=True)
class RacePlan:
    candidates: int  # m' ≤ m
    first_episodes: int  # e₀: episodes per candidate in the first round
    rounds: int  # R = ⌈log₂ m'⌉

    def episodes(self, round_: int) -> int:
        """e₀·2ʳ: each survivor's episodes in round r."""
        return self.first_episodes * 2**round_


def rounds(candidates: int) -> int:
    """R = ⌈log₂ m⌉ halvings leave one of m candidates (at least one round)."""
    return max(1, math.ceil(math.log2(candidates)))


def plan_race(
    candidates: int, allowance: float, length: float, most_episodes: int
) -> RacePlan | None:
    """The race that fits ``allowance`` env steps at episodes of ``length`` steps, with at most
    ``most_episodes`` first-round episodes per candidate; None when not even two candidates can
    play one episode each."""
    length = max(float(length), 1.0)
    for m in range(candidates, 1, -1):
        r = rounds(m)
        if m * r * length <= allowance:
            e0 = int(min(most_episodes, allowance // (m * r * length)))
            return RacePlan(m, max(1, e0), r)
    return None


@dataclass
class Entrant:
    """One candidate in the race: its policy, the episodes it played (ν attached) and, where
    they were collected as rollouts, those rollouts (to reuse as its training batch)."""

    index: int
    agent: AgentBackend
    episodes: list = field(default_factory=list)  # the scored ones
    extra: list = field(default_factory=list)  # finished meanwhile by other envs: for 𝔅 only
    rollouts: list = field(default_factory=list)

    def add(self, scored: list, extra: list, rollout: Rollout | None = None) -> None:
        """What one more play gave: scored episodes, the others' episodes, its rollout."""
        self.episodes += scored
        self.extra += extra
        if rollout is not None:
            self.rollouts.append(rollout)

    def score(self, metric: Metric) -> float:
        """ρ(mean ν) over every episode played; −∞ before the first one finishes."""
        if not self.episodes:
            return -math.inf
        nus = np.stack([e.nu for e in self.episodes])
        score = metric.score(nus)
        if not math.isfinite(score):
            raise RunError(
                f"the metric ρ gave {score} on candidate {self.index}'s fresh trajectories "
                f"(mean ν = {nus.mean(0).tolist()})"
            )
        return score


def survivors(entrants: list[Entrant], metric: Metric) -> list[Entrant]:
    """The better half (rounded up) by score; ties keep the earlier candidate.

    Example:
        >>> class M:
        ...     def score(self, nus): return float(nus.mean())
        >>> class E:
        ...     def __init__(self, v): self.nu = np.array([v])
        >>> field = [Entrant(k, None, [E(v)]) for k, v in enumerate([1.0, 3.0, 2.0])]
        >>> [e.index for e in survivors(field, M())]
        [1, 2]
    """
    ranked = sorted(entrants, key=lambda e: (-e.score(metric), e.index))
    return ranked[: math.ceil(len(entrants) / 2)]


@dataclass
class Arena:
    """What a strategy may do: make ``count`` candidates, each updated on its own data
    (``spawn``: the candidates and their timings), have an entrant play ``count`` more fresh
    episodes from a reset seeded by ``salt`` (``play``), and read the steps spent (``counter``).
    ``incumbent`` is the current policy; ``length`` the episode length to plan by;
    ``steps_left`` what ``train.total_steps`` still allows; ``affordable`` whether the paper's
    update fits it at the conservative length."""

    metric: Metric
    counter: StepCounter
    incumbent: AgentBackend
    spawn: Callable[[int], tuple[list[Entrant], dict[str, float]]]
    play: Callable[..., None]
    length: float
    steps_left: int
    affordable: Callable[[], bool]


@dataclass
class Selection:
    """The entrant to keep (None: keep the current policy as it is), the others, the stats, and
    how many of the winner's episodes go to 𝔅 (None: all)."""

    winner: Entrant | None
    losers: list[Entrant]
    stats: dict[str, float]
    most_episodes: int | None = None


class Selector(Protocol):
    def select(self, arena: Arena) -> Selection: ...


@dataclass(frozen=True)
class OptimisticUpdate:
    """The paper's optimistic update: ``candidates`` candidates play n_η (``set_size``) fresh
    episodes each, the best is kept, and it plays on to n_E (``new_trajectories``) episodes for
    𝔅 where r_ψ ``learns`` (its evaluation episodes count towards them). With no candidates the
    current policy plays the n_E episodes."""

    candidates: int
    set_size: int
    new_trajectories: int
    learns: bool

    def select(self, arena: Arena) -> Selection:
        if not arena.affordable():  # it would overshoot train.total_steps
            return Selection(None, [], {"candidates/skipped": 1.0})
        if self.candidates == 0:
            if not self.learns:
                return Selection(None, [], {})  # 𝔅's n_E episodes would feed a fit there is not
            keeper = Entrant(0, arena.incumbent)
            arena.play(keeper, self.new_trajectories)
            return Selection(keeper, [], {}, self.new_trajectories)
        entrants, timing = arena.spawn(self.candidates)
        t0 = time.perf_counter()
        for ent in entrants:
            arena.play(ent, self.set_size, ent.index)
        timing["time/candidate_evaluation"] = time.perf_counter() - t0
        scores = [ent.score(arena.metric) for ent in entrants]
        winner = entrants[int(np.argmax(scores))]  # the first of equals
        more = self.new_trajectories - len(winner.episodes)
        if more > 0 and self.learns:  # the top-up feeds the fit only
            arena.play(winner, more, 10_000)
        stats = {"candidates/best": max(scores), "candidates/mean": float(np.mean(scores))}
        losers = [e for e in entrants if e is not winner]
        return Selection(winner, losers, {**stats, **timing}, self.new_trajectories)


@dataclass(frozen=True)
class Race:
    """Successive halving over ``candidates`` within a running allowance of ``share`` s of the
    steps (``outer.selection_budget``): s/(1 − s) of the steps spent on training and candidate
    rollouts, less those spent on selection so far, so that over the run
    select / (train + candidate + select) ≤ s. None races when the allowance cannot hold one
    episode for each of two candidates (it grows with the next iteration's training)."""

    candidates: int
    set_size: int
    share: float

    def allowance(self, counter: StepCounter) -> float:
        s = self.share
        return s / (1 - s) * (counter["train"] + counter["candidate"]) - counter["select"]

    def select(self, arena: Arena) -> Selection:
        metric, counter = arena.metric, arena.counter
        allowance = min(self.allowance(counter), float(arena.steps_left))
        stats: dict[str, float] = {"selection/allowance": allowance}
        if self.candidates == 1:  # nothing to choose between: the one update is kept
            (only,), timing = arena.spawn(1)
            return Selection(only, [], {**stats, **timing})
        plan = None
        if self.candidates:
            plan = plan_race(self.candidates, allowance, arena.length, self.set_size)
        if plan is None:
            return Selection(None, [], {**stats, "candidates/skipped": 1.0})
        entrants, timing = arena.spawn(plan.candidates)
        t0, before = time.perf_counter(), counter["select"]
        field, first_scores, played = entrants, [], 0
        for r in range(plan.rounds):
            count = plan.episodes(r)
            if r:  # the round must fit what is left, at the lengths seen in this race
                seen = [e.length for ent in entrants for e in ent.episodes]
                spent = counter["select"] - before
                if spent + len(field) * count * float(np.mean(seen)) > allowance:
                    break
            for ent in field:
                arena.play(ent, count, 1000 * (r + 1) + ent.index)
            if not r:
                first_scores = [ent.score(metric) for ent in entrants]
            played = r + 1
            field = survivors(field, metric)
        winner = field[0]
        timing["time/candidate_evaluation"] = time.perf_counter() - t0
        return Selection(winner, [e for e in entrants if e is not winner], {
            **stats,
            "candidates/best": winner.score(metric),
            "candidates/mean": float(np.mean(first_scores)),
            "candidates/raced": float(plan.candidates),
            "candidates/rounds": float(played),
            "candidates/selection_steps": float(counter["select"] - before),
            **timing,
        })


def selector(outer: OuterSpec, set_size: int, learns: bool) -> Selector:
    """The strategy ``outer`` asks for: the race with ``outer.selection_budget``, else the
    paper's optimistic update."""
    if outer.selection_budget is not None:
        return Race(outer.candidates, set_size, outer.selection_budget)
    return OptimisticUpdate(outer.candidates, set_size, outer.new_trajectories, learns)
