"""Experience as data: recording episodes, stepping envs, the replay buffer, action encoding.

- :mod:`.trajectory` cuts a vector env's stream of steps into whole episodes;
- :mod:`.runner` steps a vector env for an agent, counts every step by phase and returns the
  episodes that finish with each step;
- :mod:`.replay` is 𝔅, the buffer of whole trajectories with their ν;
- :mod:`.actions` encodes actions as the reward network sees them (one-hot, clipped).
"""

from .actions import ActionEncoder
from .replay import FlatBatch, TrajectoryBuffer
from .runner import METHOD_PHASES, EnvRunner, StepCounter, StepResult
from .trajectory import EpisodeRecorder, Trajectory, autoreset_mode

__all__ = [
    "METHOD_PHASES",
    "ActionEncoder",
    "EnvRunner",
    "EpisodeRecorder",
    "FlatBatch",
    "StepCounter",
    "StepResult",
    "Trajectory",
    "TrajectoryBuffer",
    "autoreset_mode",
]
