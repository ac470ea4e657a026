"""The methods ``train.method`` names, by name."""

from __future__ import annotations

from ..errors import MethodError
from .lr4gpm import LR4GPM, SingleReward
from .ppo import PPO
from .protocol import Method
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
