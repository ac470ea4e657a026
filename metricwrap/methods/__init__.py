"""Training methods, one module each, chosen by ``train.method`` through :data:`METHODS`.

A method is a class with a ``name``, two class-level decisions the plan makes once —
``reward_dim(spec, metric)`` (D′) and ``check(spec, backend)`` (raises :class:`MethodError`,
located at a spec field, where the backend lacks a capability the method needs) — and, per
run, an instance built on the trainer with ``start()`` (before the first iteration),
``iterate() -> dict`` (one outer iteration; every key reaches metrics.csv) and its checkpoint
state.

- :mod:`.lr4gpm`: LR4GPM, Algorithm 1 of the paper (and ``single_reward``, D′ = 1);
- :mod:`.ppo`: PPO on the env's own reward or an engineered one (a reward source like any);
- :mod:`.reinforce`: REINFORCE directly on ρ.
"""

from __future__ import annotations

from .base import Method, MethodError
from .lr4gpm import LR4GPM, SingleReward
from .ppo import PPO
from .reinforce import Reinforce

METHODS: dict[str, type[Method]] = {m.name: m for m in (LR4GPM, PPO, SingleReward, Reinforce)}


def get_method(name: str) -> type[Method]:
    """The method class called ``name`` (``train.method``)."""
    try:
        return METHODS[name]
    except KeyError:
        raise MethodError(
            ["train", "method"], f"unknown method '{name}' (known: {', '.join(METHODS)})"
        ) from None


__all__ = ["METHODS", "LR4GPM", "PPO", "Method", "MethodError", "Reinforce", "SingleReward"]
