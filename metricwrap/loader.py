"""Load a YAML spec, validate it, and locate every error as ``file:line:col: field: message``.

ruamel.yaml's round-trip loader keeps the position of every key and value; a Pydantic
``ValidationError``'s ``loc`` (or a semantic error's field path) is walked through the loaded
document to find them. Semantic checks after the models validate: the metric's expressions
compile, the declared dimensions agree, a required concavity is certified, the agent
backend's own model accepts ``agent.params``, the learning rates are ordered.
"""

from __future__ import annotations

import keyword
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError
from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.scalarstring import DoubleQuotedScalarString, SingleQuotedScalarString

from . import document, trust
from .errors import ExprError, SpecError
from .plan import Plan, build_plan
from .spec import Spec


@dataclass
class SpecSource:
    """The loaded YAML document with positions, for locating errors by field path."""

    file: str
    doc: Any

    def locate(
        self, path: Sequence[str | int], col_in_value: int | None = None
    ) -> tuple[int | None, int | None]:
        """1-based (line, col) of the value at ``path``, or of its nearest present parent.

        ``col_in_value`` (1-based, within a string value) points inside an expression.
        """
        node, pos = self.doc, None
        for i, part in enumerate(path):
            last = i == len(path) - 1
            if isinstance(node, CommentedMap) and part in node:
                value = node[part]
                if not _has_position(node, part):  # set by an override: not in the file
                    node = value
                    continue
                scalar = not isinstance(value, (CommentedMap, CommentedSeq))
                pos = node.lc.value(part) if (last and scalar) else node.lc.key(part)
                if last and scalar and col_in_value is not None and isinstance(value, str):
                    quoted = isinstance(value, (DoubleQuotedScalarString, SingleQuotedScalarString))
                    pos = (pos[0], pos[1] + col_in_value - 1 + int(quoted))
                node = value
            elif isinstance(node, CommentedSeq) and isinstance(part, int) and part < len(node):
                pos, node = node.lc.item(part), node[part]
            # otherwise a union tag or a missing key: keep the parent's position
        return (None, None) if pos is None else (pos[0] + 1, pos[1] + 1)

    def key_position(self, path: Sequence[str | int]) -> tuple[int | None, int | None]:
        """1-based position of the *key* at the end of ``path`` (for unknown fields)."""
        node = self.doc
        for part in path[:-1]:
            if isinstance(node, CommentedMap) and part in node:
                node = node[part]
            elif isinstance(node, CommentedSeq) and isinstance(part, int) and part < len(node):
                node = node[part]
        last = path[-1] if path else None
        if isinstance(node, CommentedMap) and last in node and _has_position(node, last):
            line, col = node.lc.key(last)
            return line + 1, col + 1
        return self.locate(path[:-1])

    def unknown_field(
        self, path: Sequence[str | int], allowed: Iterable[str] | None, what: str = "field"
    ) -> SpecError:
        """An ``extra="forbid"`` error at the offending key, listing what is expected."""
        line, col = self.key_position(path)
        expected = f" (expected one of: {', '.join(allowed)})" if allowed is not None else ""
        return SpecError(
            f"unknown {what} '{path[-1]}'{expected}",
            file=self.file,
            line=line,
            col=col,
            path=".".join(map(str, path)),
        )

    def error(
        self, path: Sequence[str | int], message: str, col_in_value: int | None = None
    ) -> SpecError:
        line, col = self.locate(path, col_in_value)
        return SpecError(
            message, file=self.file, line=line, col=col, path=".".join(str(p) for p in path) or None
        )


def _has_position(node: CommentedMap, key: Any) -> bool:
    return key in (node.lc.data or {})


def plain(node: Any) -> Any:
    if isinstance(node, dict):
        return {str(k): plain(v) for k, v in node.items()}
    if isinstance(node, list):
        return [plain(v) for v in node]
    if isinstance(node, str):
        return str(node)
    return node


def _model_at(model: type[BaseModel], path: Sequence[str | int]) -> type[BaseModel] | None:
    for part in path:
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return None
    return model


def format_validation(err: dict[str, Any]) -> str:
    kind, msg = err["type"], err["msg"]
    if kind == "missing":
        return f"required field '{err['loc'][-1]}' is missing"
    msg = msg.removeprefix("Value error, ")  # a validator's own message reads as written
    received = err.get("input")
    shown = repr(received) if not isinstance(received, dict) else "a mapping"
    return f"{msg[0].lower() + msg[1:]}; got {shown}"


def yaml_rt() -> YAML:
    """ruamel.yaml round-trip loader: keeps positions and quoting for located errors."""
    y = YAML(typ="rt")
    y.preserve_quotes = True
    return y


def apply_overrides(doc: Any, overrides: dict[str, Any]) -> None:
    """Set dotted paths (``train.seed``) in the loaded document before validation."""
    for dotted, value in overrides.items():
        node = doc
        parts = dotted.split(".")
        for part in parts[:-1]:
            if part not in node or not isinstance(node[part], dict):
                node[part] = CommentedMap()
            node = node[part]
        node[parts[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    """``key.path=value`` → (path, value parsed as a YAML scalar)."""
    if "=" not in text:
        raise SpecError(f"override '{text}' must look like key.path=value")
    key, _, raw = text.partition("=")
    return key.strip(), plain(document.load_yaml(raw, f"--set {key.strip()}", "value"))


def load_spec(path: str | Path, overrides: dict[str, Any] | None = None) -> Spec:
    """Load, validate and resolve a spec file.

    Example:
        >>> spec = load_spec("specs/hopper.yaml", {"train.seed": 3})
        >>> spec.env.id, spec.train.seed
        ('Hopper-v5', 3)
    """
    return load_spec_text(document.read_text(path), str(path), overrides)


def read_mapping(text: str, file: str, what: str) -> CommentedMap:
    """Parse YAML text that must be a mapping, keeping positions; errors are located.

    ``what`` completes "a ... must be a YAML mapping" (e.g. "spec with env, metric, ...").
    """
    doc = document.load_yaml(text, file, what.split(" (")[0])  # bounded, composed once
    if not isinstance(doc, CommentedMap):
        raise SpecError(f"a {what} must be a YAML mapping", file=file, line=1, col=1)
    return doc


def load_spec_text(
    text: str, file: str = "<spec>", overrides: dict[str, Any] | None = None
) -> Spec:
    doc = read_mapping(text, file, "spec (env, metric, ...)")
    if overrides:
        apply_overrides(doc, overrides)
    source = SpecSource(file, doc)
    try:
        spec = Spec.model_validate(plain(doc))
    except ValidationError as exc:
        # an unknown field first: a misspelt key also makes its intended field "missing"
        first = min(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        loc = list(first["loc"])
        if first["type"] == "extra_forbidden":
            model = _model_at(Spec, loc[:-1])
            raise source.unknown_field(loc, model.model_fields if model else None) from None
        raise source.error(loc, format_validation(first)) from None
    spec._source = source
    trust.check_spec(spec, source)  # before resolve imports anything the spec names
    resolve(spec)
    return spec


def resolve(spec: Spec) -> Plan:
    """Semantic checks beyond the models, then the :class:`~metricwrap.plan.Plan` (kept on the
    spec: ``Plan.of(spec)``); raises a located SpecError."""
    from .metrics import Metric, certify

    src: SpecSource = spec.source or SpecSource("<spec>", CommentedMap())
    m = spec.metric
    for name in m.components:
        if not name.isidentifier() or keyword.iskeyword(name) or name.startswith("__"):
            raise src.error(
                ["metric", "components", name],
                f"component name '{name}' must be an identifier and not a keyword",
            )
    try:
        metric = Metric(m)
    except ExprError as err:
        where = err.source or "aggregator"
        if where == "aggregator" and m.aggregator is None:
            raise src.error(["metric", "catalog"], err.message) from None
        parts = ["metric", *where.split(".")]
        if where.startswith("components.") and where.split(".")[1] not in m.components:
            parts = ["metric", "catalog"]
            raise src.error(parts, err.message) from None
        raise src.error(parts, err.message, err.col) from None
    if m.dim is not None and m.dim != metric.dim:
        raise src.error(
            ["metric", "dim"],
            f"dim is {m.dim} but the metric has {metric.dim} "
            f"components ({', '.join(metric.names)})",
        )
    if m.concave == "required":
        cert = certify(metric.aggregator)
        if not cert.concave:
            raise src.error(
                ["metric", "aggregator"],
                f"concavity is required but cvxpy certifies ρ as {cert.describe()}",
            )
    r = spec.reward
    if r.aggregator.family == "known_form" and r.dim not in (None, metric.dim):
        raise src.error(
            ["reward", "dim"],
            f"the known_form aggregator needs reward.dim == "
            f"{metric.dim} (the metric's D), got {r.dim}",
        )
    if r.fit_loss == "rrd" and r.dim not in (None, 1, metric.dim):
        # each learned component decomposes its ν component, or one scalar reward ρ(ν)
        raise src.error(
            ["reward", "dim"],
            f"reward.fit_loss: rrd needs reward.dim {metric.dim} (the metric's D) or 1, "
            f"got {r.dim}; change reward.dim or use reward.fit_loss: sets",
        )
    engineered = None
    if spec.train.engineered_reward is not None:
        from .expr import StepExpr

        try:
            engineered = StepExpr(spec.train.engineered_reward, metric.params)
        except ExprError as err:
            raise src.error(["train", "engineered_reward"], err.message, err.col) from None
    backend, config = _resolve_agent(spec, src)
    from .methods import MethodError

    try:
        spec._plan = build_plan(spec, metric, backend, config, engineered)
    except MethodError as err:
        raise src.error(err.path, err.message) from None
    _warn_learning_rates(spec._plan, src)
    return spec._plan


def _resolve_agent(spec: Spec, src: SpecSource) -> tuple[Any, BaseModel]:
    from .agents import registry

    try:
        backend = registry.get(spec.agent.backend)
    except KeyError as err:
        raise src.error(["agent", "backend"], str(err.args[0])) from None
    try:
        config = backend.config_model.model_validate(spec.agent.params)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ["agent", "params", *first["loc"]]
        if first["type"] == "extra_forbidden":
            raise src.unknown_field(
                loc, backend.config_model.model_fields, f"parameter of backend '{backend.name}':"
            ) from None
        raise src.error(loc, format_validation(first)) from None
    return backend, config


def _warn_learning_rates(plan: Plan, src: SpecSource) -> None:
    """The paper's two-timescale condition, reward ≥ critic ≥ actor, for methods that learn
    the reward while the policy learns (a warning: it is a sufficient condition)."""
    if not plan.method.two_timescale:
        return
    lr_r = plan.reward.learning_rate
    lr_c = getattr(plan.agent_config, "critic_learning_rate", None)  # backends name them
    lr_a = getattr(plan.agent_config, "learning_rate", None)  # their own way, if at all
    if lr_c is not None and lr_a is not None and not lr_r >= lr_c >= lr_a:
        warnings.warn(
            f"{src.file}: learning rates should satisfy reward ({lr_r}) ≥ critic "
            f"({lr_c}) ≥ actor ({lr_a}) (the paper's two-timescale condition)",
            stacklevel=4,
        )
