"""Iroko data-centre network environment: a fluid-level simulation of Iroko's scenarios.

Iroko (github dcgym/iroko) emulates its networks on Mininet; this package simulates the same
topologies, traffic patterns, observations, actions and reward with a vectorised fluid model.
"""

from metricwrap.envs.iroko.env import IrokoConfig, IrokoEnv
from metricwrap.envs.iroko.reference import (
    AIMDController,
    Controller,
    DCTCPController,
    MaxMinFairController,
    OracleController,
    ProportionalFairController,
    UniformController,
    evaluate_controller,
)

__all__ = [
    "AIMDController",
    "Controller",
    "DCTCPController",
    "IrokoConfig",
    "IrokoEnv",
    "MaxMinFairController",
    "OracleController",
    "ProportionalFairController",
    "UniformController",
    "evaluate_controller",
]
