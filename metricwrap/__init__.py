"""metricwrap: train RL agents from a declared global performance metric (LR4GPM).

The public API; everything else is an implementation detail.
"""

from . import envs as _envs  # noqa: F401  (registers metricwrap/Iroko-v0, metricwrap/DrivingLoop-v0)
from . import train
from .errors import ExprError, RunError, SpecError, UserError
from .evaluation import evaluate_run, score_policy
from .loader import load_plan, load_spec
from .metrics import Metric, certify
from .spec import Spec
from .trust import spec_function
from .wrappers import wrap

__version__ = "0.1.0"

__all__ = [
    "ExprError",
    "Metric",
    "RunError",
    "Spec",
    "SpecError",
    "UserError",
    "certify",
    "evaluate_run",
    "load_plan",
    "load_spec",
    "score_policy",
    "spec_function",
    "train",
    "wrap",
]
