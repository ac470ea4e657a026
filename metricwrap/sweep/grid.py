"""A sweep's trials: the cartesian product of every ``--set key.path=v1,v2`` list, × seeds.

Each configuration gets a folder name (its *label*) made of the keys that vary, so that the
run directories read ``DIR/<label>/seed<k>/``; keys given a single value apply to every
configuration and stay out of the label.

Example:
    >>> grid = dict([parse_grid_override("agent.params.learning_rate=0.001,0.0003"),
    ...              parse_grid_override("train.total_steps=2048")])
    >>> [c.label for c in configurations(grid)]
    ['agent.params.learning_rate=0.001', 'agent.params.learning_rate=0.0003']
    >>> [(t.label, t.seed) for t in expand_grid(grid, [0, 1], "out")][:2]
    [('agent.params.learning_rate=0.001', 0), ('agent.params.learning_rate=0.001', 1)]
"""

from __future__ import annotations

import itertools
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from ..errors import SpecError
from ..loader import plain

BASE_LABEL = "base"
_UNSAFE = re.compile(r"[^A-Za-z0-9._=,+-]")


@dataclass(frozen=True)
class Configuration:
    """One point of the grid: its folder name and every override it applies."""

    label: str
    overrides: dict[str, Any] = field(hash=False)


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep: a configuration and a seed, in its own run directory."""

    label: str
    overrides: dict[str, Any] = field(hash=False)
    seed: int = 0
    run_dir: str = ""

    @property
    def key(self) -> tuple[str, int]:
        return self.label, self.seed


def parse_grid_override(text: str) -> tuple[str, list[Any]]:
    """``key.path=v1,v2`` → ``("key.path", [v1, v2])``; the values are read as one YAML flow
    list, so ``hidden_sizes=[64,64],[32,32]`` gives two lists and strings may be quoted."""
    if "=" not in text:
        raise SpecError(f"--set '{text}' must look like key.path=value or key.path=v1,v2,...")
    key, _, raw = text.partition("=")
    key = key.strip()
    try:
        values = plain(YAML(typ="safe").load(f"[{raw}]"))
    except YAMLError:
        raise SpecError(
            f"--set '{text}': the values must be a comma-separated list of YAML "
            f"values (quote a string that contains a comma)"
        ) from None
    if not key or not values:
        raise SpecError(f"--set '{text}' must give a key and at least one value")
    return key, values


def configurations(grid: dict[str, list[Any]]) -> list[Configuration]:
    """The cartesian product of the grid's value lists, in the order given."""
    varying = [k for k, values in grid.items() if len(values) > 1]
    configs, seen = [], set()
    for combo in itertools.product(*grid.values()):
        overrides = dict(zip(grid, combo))
        label = ",".join(f"{k}={_show(overrides[k])}" for k in varying) or BASE_LABEL
        label = _UNSAFE.sub("_", label)
        if label in seen:
            raise SpecError(
                f"two configurations of the grid share the folder name '{label}': "
                f"give each value of a --set list once"
            )
        seen.add(label)
        configs.append(Configuration(label, overrides))
    return configs


def expand_grid(grid: dict[str, list[Any]], seeds: Sequence[int], out: str | Path) -> list[Trial]:
    """Every configuration × every seed, each with its run directory ``out/<label>/seed<k>``."""
    out = Path(out)
    return [
        Trial(c.label, c.overrides, s, str(out / c.label / f"seed{s}"))
        for c in configurations(grid)
        for s in seeds
    ]


def _show(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))
