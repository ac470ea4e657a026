"""Environments metricwrap provides, registered with Gymnasium on ``import metricwrap``.

- ``metricwrap/Iroko-v0``: a fluid-level simulation of Iroko's data-centre scenarios.
- ``metricwrap/IrokoEmu-v0``: the same scenarios on the Linux network stack, in real time
  (needs root and the optional extra ``metricwrap[emu]``).
- ``metricwrap/DrivingLoop-v0``: a closed driving loop over highway-env's racetrack
  (needs the optional extra ``metricwrap[driving]``).
- ``metricwrap/SmartsLoop-v0``: the same kind of loop in SMARTS, the paper's driving platform
  (needs the optional extra ``metricwrap[smarts]``).
"""

import gymnasium as gym

from .make import make_vector_env

for _id, _entry in [
    ("metricwrap/Iroko-v0", "metricwrap.envs.iroko:IrokoEnv"),
    ("metricwrap/IrokoEmu-v0", "metricwrap.envs.iroko_emu:IrokoEmuEnv"),
    ("metricwrap/DrivingLoop-v0", "metricwrap.envs.driving:DrivingLoopEnv"),
    ("metricwrap/SmartsLoop-v0", "metricwrap.envs.smarts:SmartsLoopEnv"),
]:
    if _id not in gym.registry:
        gym.register(_id, entry_point=_entry)

__all__ = ["make_vector_env"]
