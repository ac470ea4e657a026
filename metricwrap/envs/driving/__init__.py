"""The driving loop: highway-env's racetrack with a cheap observation and metric-ready info.

Needs the optional extra ``metricwrap[driving]`` (highway-env) when an env is built; importing
this package does not.
"""

from metricwrap.envs.driving.env import DrivingLoopEnv

__all__ = ["DrivingLoopEnv"]
