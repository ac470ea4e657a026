"""Training: the outer loop, the run directory, checkpoints and resume."""

from .loop import Trainer, derive_seed
from .run import RunResult, train

__all__ = ["RunResult", "Trainer", "derive_seed", "train"]
