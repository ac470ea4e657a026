"""The paper's driving platform: SMARTS on a closed multi-lane loop (``metricwrap/SmartsLoop-v0``).

Needs the optional extra ``metricwrap[smarts]`` (SMARTS 2.0.1 with SUMO and pybullet) when an
env is built; importing this package does not.

- :mod:`.loop`: the loop's description, exact geometry and SUMO plain-XML map (pure Python);
- :mod:`.cache`, :mod:`.scenario`: building it into a SMARTS scenario in the cache;
- :mod:`.observation`: SMARTS's raw observation → a flat vector and the ego's loop state;
- :mod:`.env`: :class:`SmartsLoopEnv`.
"""

from metricwrap.envs.smarts.env import SmartsLoopEnv
from metricwrap.envs.smarts.loop import LoopMap

__all__ = ["LoopMap", "SmartsLoopEnv"]
