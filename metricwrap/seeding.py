"""Derived seeds: every random stream of a run comes from (seed, purpose, ...), so a run
resumed from a checkpoint continues exactly as the uninterrupted run would."""

from __future__ import annotations

import numpy as np

#: purposes of derived seeds (the second key after the iteration)
RESET, EVAL, SELECT, RANDOM = 1, 2, 3, 4
#: fixed per-run streams: the agent's initial weights, r_ψ's weights, 𝔅's set sampling
AGENT, REWARD_NET, REPLAY = 0, 5, 6


def derive_seed(seed: int, *keys: int) -> int:
    """A 31-bit seed derived from ``seed`` and integer keys (iteration, purpose, ...).

    Example:
        >>> derive_seed(0, 1) == derive_seed(0, 1) != derive_seed(0, 2)
        True
    """
    return int(np.random.SeedSequence([seed, *keys]).generate_state(1)[0] & 0x7FFFFFFF)
