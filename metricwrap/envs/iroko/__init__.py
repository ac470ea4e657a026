"""Iroko data-centre network environment: a fluid-level simulation of Iroko's scenarios.

Iroko (github dcgym/iroko) emulates its networks on Mininet; this package simulates the same
topologies, traffic patterns, observations, actions and reward with a vectorised fluid model.
"""

from metricwrap.envs.iroko.env import IrokoConfig, IrokoEnv
from metricwrap.envs.iroko.reference import (
    AIMDController,
    Controller,
    MaxMinFairController,
    OracleController,
    ProportionalFairController,
    UniformController,
    evaluate_controller,
)

__all__ = [
    "AIMDController",
    "Controller",
    "IrokoConfig",
    "IrokoEnv",
    "MaxMinFairController",
    "OracleController",
    "ProportionalFairController",
    "UniformController",
    "evaluate_controller",
]
