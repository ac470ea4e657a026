"""Training: the trainer, the run directory, checkpoints and resume.

The package is also the Python entry point of the whole method: ``metricwrap.train(spec,
...)`` calls :func:`.run.train` (for notebooks and scripts; ``metricwrap train`` is the CLI's).
"""

import sys
import types

from ..seeding import derive_seed
from .loop import Trainer
from .run import RunResult, train


class _Callable(types.ModuleType):
    """``metricwrap.train(...)`` is :func:`.run.train`: the package answers a call."""

    def __call__(self, *args, **kwargs) -> RunResult:
        return train(*args, **kwargs)


sys.modules[__name__].__class__ = _Callable

__all__ = ["RunResult", "Trainer", "derive_seed", "train"]
