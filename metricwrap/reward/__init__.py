"""Learned rewards: the reward network r_ψ, the aggregator ρ̂_ξ, diversity and the fit."""

from .aggregator import KnownFormRhoHat, PolynomialRhoHat
from .diversity import diversity
from .learner import FitStats, RewardLearner, optimistic_sets
from .network import RewardNet, soft_update

__all__ = [
    "FitStats",
    "KnownFormRhoHat",
    "PolynomialRhoHat",
    "RewardLearner",
    "RewardNet",
    "diversity",
    "optimistic_sets",
    "soft_update",
]
