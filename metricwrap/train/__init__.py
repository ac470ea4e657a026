"""Training: the trainer, the run directory, checkpoints and resume."""

from ..seeding import derive_seed
from .loop import Trainer
from .run import RunResult, train

__all__ = ["RunResult", "Trainer", "derive_seed", "train"]
