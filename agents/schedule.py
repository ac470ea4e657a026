"""Schedules: one callable type for every value that changes as an agent trains.

A `Schedule` maps the number of transitions the agent has trained on (its updates' batches,
summed) to a value, as Stable-Baselines3's ``Schedule`` maps training progress to one. A spec
declares a schedule as an `Anneal` (where the value ends, and after how many transitions); the
agent turns it into a `Linear` from the value the field starts at.

Example:
    >>> s = Anneal(end=0.0, steps=100).schedule(start=1.0)
    >>> [s(0), s(25), s(100), s(200)]
    [1.0, 0.75, 0.0, 0.0]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import pydantic

#: trained transitions → value
Schedule = Callable[[int], float]


@dataclass(frozen=True)
class Linear:
    """v_k = v_0 + min(1, k / K)·(v_K − v_0) after k trained transitions, then v_K held.

    Attributes:
        start: v_0.
        end: v_K.
        steps: K, the transitions over which the value moves.
    """

    start: float
    end: float
    steps: int

    def __call__(self, trained: int) -> float:
        progress = min(1.0, trained / self.steps)
        return self.start + progress * (self.end - self.start)


class Anneal(pydantic.BaseModel, extra="forbid", allow_inf_nan=False):
    """A linear schedule as a spec declares it: the field's own value is the start."""

    end: float = pydantic.Field(description="the value after `steps` trained transitions")
    steps: int = pydantic.Field(
        gt=0, description="trained transitions (the updates' batches, summed) to reach `end`"
    )

    def schedule(self, start: float) -> Linear:
        """The `Schedule` from `start` to `end`."""
        return Linear(start, self.end, self.steps)
