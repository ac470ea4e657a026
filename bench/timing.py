"""Timing an env's steps, shared by the wrapper benches (no metricwrap import: the before/after
bench imports metricwrap from the checkout it measures)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def time_steps(env: Any, actions: np.ndarray) -> float:
    """Seconds for ``len(actions)`` steps after a seeded reset; the resets at episode ends are
    timed too (they are part of use)."""
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return time.perf_counter() - t0
