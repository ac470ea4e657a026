"""The search space of ``metricwrap tune``: a YAML file of distributions over spec paths,
validated like a spec (Pydantic, ``extra="forbid"``, errors located as ``file:line:col``).

    # specs/spaces/tiny_space.yaml
    params:
      agent.params.learning_rate: {type: loguniform, low: 1.0e-4, high: 3.0e-3}
      agent.params.clip_coef:     {type: uniform, low: 0.1, high: 0.3}
      agent.params.update_epochs: {type: int, low: 1, high: 4}
      agent.params.activation:    {type: categorical, choices: [tanh, relu]}

Each key is a dotted spec path, as in ``--set``. :func:`check_against_spec` loads the spec at
both ends of every range (and at every choice), so a path or a bound the spec rejects is an
error located in the space file before any trial runs.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, ValidationInfo, field_validator, model_validator
from ruamel.yaml.comments import CommentedMap

from ..errors import SpecError
from ..loader import (
    SpecSource,
    format_validation,
    load_plan_text,
    load_spec_text,
    plain,
    read_mapping,
)
from ..spec import Strict

Scalar = bool | int | float | str | None


def _above_low(high: float, info: ValidationInfo) -> float:
    low = info.data.get("low")
    if low is not None and not high > low:
        raise ValueError(f"high must be greater than low ({low})")
    return high


class LogUniform(Strict):
    """A float drawn log-uniformly from [low, high] (learning rates)."""

    type: Literal["loguniform"]
    low: float = Field(gt=0)
    high: float
    _check_high = field_validator("high")(_above_low)

    def suggest(self, trial: Any, name: str) -> float:
        return trial.suggest_float(name, self.low, self.high, log=True)

    def contains(self, value: Any) -> bool:
        return _number(value) and self.low <= value <= self.high

    def probes(self) -> dict[str, Any]:
        return {"low": self.low, "high": self.high}


class Uniform(Strict):
    """A float drawn uniformly from [low, high]."""

    type: Literal["uniform"]
    low: float
    high: float
    _check_high = field_validator("high")(_above_low)

    def suggest(self, trial: Any, name: str) -> float:
        return trial.suggest_float(name, self.low, self.high)

    def contains(self, value: Any) -> bool:
        return _number(value) and self.low <= value <= self.high

    def probes(self) -> dict[str, Any]:
        return {"low": self.low, "high": self.high}


class IntRange(Strict):
    """An integer from low to high inclusive, in steps of ``step`` (or log-uniformly)."""

    type: Literal["int"]
    low: int
    high: int
    step: int = Field(1, ge=1)
    log: bool = False
    _check_high = field_validator("high")(_above_low)

    @model_validator(mode="after")
    def _log_needs_unit_step(self) -> IntRange:
        if self.log and (self.step != 1 or self.low < 1):
            raise ValueError("log: true needs step 1 and low ≥ 1")
        return self

    def suggest(self, trial: Any, name: str) -> int:
        return trial.suggest_int(name, self.low, self.high, step=self.step, log=self.log)

    def contains(self, value: Any) -> bool:
        return (
            _number(value)
            and float(value).is_integer()
            and self.low <= value <= self.high
            and (int(value) - self.low) % self.step == 0
        )

    def probes(self) -> dict[str, Any]:
        return {"low": self.low, "high": self.high}


class Categorical(Strict):
    """One of a list of values (numbers, strings, booleans)."""

    type: Literal["categorical"]
    choices: list[Scalar] = Field(min_length=1)

    def suggest(self, trial: Any, name: str) -> Any:
        return trial.suggest_categorical(name, self.choices)

    def contains(self, value: Any) -> bool:
        # a flag is not a number here: True == 1 in Python, not in a spec
        return any(value == c and (type(value) is bool) == (type(c) is bool) for c in self.choices)

    def probes(self) -> dict[str | int, Any]:
        return dict(enumerate(self.choices))


Distribution = Annotated[LogUniform | Uniform | IntRange | Categorical, Field(discriminator="type")]


class SearchSpace(Strict):
    """A search space: ``params`` maps dotted spec paths to distributions."""

    description: str | None = None
    params: dict[str, Distribution] = Field(min_length=1)

    _source: Any = None

    @property
    def source(self) -> SpecSource | None:
        return self._source

    def suggest(self, trial: Any) -> dict[str, Any]:
        """Ask an Optuna trial for one value per path: the overrides of one trial."""
        return {path: dist.suggest(trial, path) for path, dist in self.params.items()}


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def load_space(path: str | Path) -> SearchSpace:
    """Load and validate a search-space file; errors are located ``file:line:col``."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise SpecError(f"cannot read search space: {err.strerror}", file=str(path)) from None
    return load_space_text(text, str(path))


def load_space_text(text: str, file: str = "<space>") -> SearchSpace:
    doc = read_mapping(text, file, "search space (with 'params')")
    source = SpecSource(file, doc)
    try:
        space = SearchSpace.model_validate(plain(doc))
    except ValidationError as exc:
        # an unknown field first: a misspelt key also makes its intended field "missing"
        first = min(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        loc = _without_tag(list(first["loc"]))
        if first["type"] == "extra_forbidden":
            model = (
                _TAGS.get(str(first["loc"][2]))
                if len(loc) == 3 and loc[0] == "params"
                else SearchSpace
            )
            raise source.unknown_field(loc, model.model_fields if model else None) from None
        message = (
            str(first["ctx"]["error"])
            if first["type"] == "value_error"
            else format_validation(first)
        )
        if first["type"] in ("union_tag_invalid", "union_tag_not_found"):
            missing = first["type"] == "union_tag_not_found"
            message = (
                f"{'required field type is missing; ' if missing else ''}type must be "
                f"one of: {', '.join(_TAGS)}"
            )
            loc = loc + ["type"]
        elif "choices" in loc[:-1] and len(loc) > loc.index("choices") + 2:
            loc = loc[: loc.index("choices") + 2]  # drop the Scalar union's member name
            message = "each choice must be a number, a string, a boolean or null"
        raise source.error(loc, message) from None
    space._source = source
    return space


_TAGS = {"loguniform": LogUniform, "uniform": Uniform, "int": IntRange, "categorical": Categorical}


def _without_tag(loc: list[Any]) -> list[Any]:
    """Pydantic puts the union's tag after the path (``params.<path>.<tag>.low``): drop it."""
    if len(loc) > 2 and loc[0] == "params" and loc[2] in _TAGS:
        return loc[:2] + loc[3:]
    return loc


def check_against_spec(
    space: SearchSpace, spec_text: str, spec_file: str, fixed: dict[str, Any] | None = None
) -> None:
    """Load the spec at every probe of every distribution (both ends of a range, every
    choice); the first value the spec rejects is raised, located in the space file."""
    src = space.source or SpecSource("<space>", CommentedMap())
    for path, dist in space.params.items():
        for where, value in dist.probes().items():
            try:
                with warnings.catch_warnings():  # a probe's advice is not the spec's own
                    warnings.simplefilter("ignore")
                    load_spec_text(spec_text, spec_file, {**(fixed or {}), path: value})
            except SpecError as err:
                field = ["choices", where] if isinstance(where, int) else [where]
                raise src.error(
                    ["params", path, *field], f"{path}={value!r} is rejected by the spec: {err}"
                ) from None


def spec_point(
    space: SearchSpace, spec_text: str, spec_file: str, fixed: dict[str, Any] | None = None
) -> tuple[dict[str, Any] | None, str]:
    """Where the spec itself lies in the space: its value at every path (``agent.params.*`` as
    the backend resolves them, its defaults included), or ``None`` and why where one of them
    lies outside its distribution. ``metricwrap tune`` runs this point first, so a search
    never reports a best worse, on its own seeds, than the spec it started from.

    >>> space = load_space("specs/spaces/tiny_space.yaml")
    >>> text = open("specs/tiny.yaml").read()
    >>> spec_point(space, text, "specs/tiny.yaml")[0]["agent.params.clip_coef"]
    0.2
    >>> spec_point(space, text, "specs/tiny.yaml", {"agent.params.update_epochs": 5})[1]
    'agent.params.update_epochs = 5 is outside the space (int from 1 to 3)'
    """
    plan = load_plan_text(spec_text, spec_file, fixed)
    spec, config = plan.spec, plan.training.agent_config
    point: dict[str, Any] = {}
    for path, dist in space.params.items():
        if path.startswith("agent.params."):
            value = getattr(config, path.removeprefix("agent.params."), None)
        else:
            value = _value_at(spec, path.split("."))
        if value is _MISSING:
            return None, (
                f"{path} is not set in the spec, and its default is the env's: set it in the "
                "spec or with --set to start the search there"
            )
        if not dist.contains(value):
            return None, f"{path} = {value!r} is outside the space ({_describe(dist)})"
        point[path] = value
    return point, ""


_MISSING = object()


def _value_at(node: Any, parts: list[str]) -> Any:
    for part in parts:
        if isinstance(node, dict):
            node = node.get(part, _MISSING)
        else:
            node = getattr(node, part, _MISSING)
        if node is _MISSING:
            return _MISSING
    return node


def _describe(dist: Distribution) -> str:
    if isinstance(dist, Categorical):
        return f"one of {dist.choices}"
    if isinstance(dist, IntRange):
        return f"int from {dist.low} to {dist.high}" + (
            f" in steps of {dist.step}" if dist.step > 1 else ""
        )
    return f"{dist.type} from {dist.low:g} to {dist.high:g}"
