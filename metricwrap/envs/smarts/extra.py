"""SMARTS is the optional extra ``metricwrap[smarts]``: imported on first use, or one clear error.

Example:
    >>> issubclass(MissingExtraError, ImportError), EXTRA_HINT
    (True, "pip install 'metricwrap[smarts]'")
"""

from __future__ import annotations

import importlib
import types

from metricwrap.errors import MissingExtraError

EXTRA_HINT = "pip install 'metricwrap[smarts]'"
# Top-level modules of the extra's distributions: smarts, eclipse-sumo (sumo, sumolib, traci),
# pybullet. A ModuleNotFoundError naming any other module is a bug, not a missing extra.
EXTRA_MODULES = ("smarts", "envision", "sumo", "sumolib", "traci", "pybullet")


def import_smarts(module: str = "smarts") -> types.ModuleType:
    """Import ``module`` from the SMARTS extra, or raise :class:`MissingExtraError`."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as err:
        if (err.name or "").split(".")[0] not in EXTRA_MODULES:
            raise
        raise MissingExtraError(
            f"metricwrap/SmartsLoop-v0 needs SMARTS and SUMO, which are not installed "
            f"(no module named {err.name!r}); install them with: {EXTRA_HINT}"
        ) from err
