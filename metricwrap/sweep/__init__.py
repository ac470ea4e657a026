"""Many seeds and hyperparameter searches: ``metricwrap sweep`` (a grid × seeds on Ray Tune)
and ``metricwrap tune`` (an Optuna search whose trials run on Ray).

Ray and Optuna are the optional extra ``metricwrap[sweep]``; only the modules that execute
(:mod:`.ray_runner`, :mod:`.tune`) import them, and only inside their functions, so the grid,
the search space and the summary work without the extra.
"""

from .grid import Trial, expand_grid, parse_grid_override
from .space import SearchSpace, load_space
from .summary import ConfigSummary, TrialOutcome, summarize

__all__ = [
    "ConfigSummary",
    "SearchSpace",
    "Trial",
    "TrialOutcome",
    "expand_grid",
    "load_space",
    "parse_grid_override",
    "summarize",
]
