"""Choosing among candidate policies on the true metric under a step budget: successive
halving (Jamieson & Talwalkar 2016; Karnin et al. 2013), as LR4GPM's optimistic update uses it
with ``outer.selection_budget``.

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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import RunError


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
    agent: Any
    episodes: list = field(default_factory=list)  # the scored ones
    extra: list = field(default_factory=list)  # finished meanwhile by other envs: for 𝔅 only
    rollouts: list = field(default_factory=list)

    def score(self, metric: Any) -> float:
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


def survivors(entrants: list[Entrant], metric: Any) -> list[Entrant]:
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
