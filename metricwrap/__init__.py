"""metricwrap: train RL agents from a declared global performance metric (LR4GPM)."""

__version__ = "0.1.0"
