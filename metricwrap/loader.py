"""Load a YAML spec, validate it, and locate every error as ``file:line:col: field: message``.

ruamel.yaml's round-trip loader keeps the position of every key and value; a Pydantic
``ValidationError``'s ``loc`` (or a semantic error's field path) is walked through the loaded
document to find them. Semantic checks after the models validate: the metric's expressions
compile, the declared dimensions agree, a required concavity is certified, the agent
backend's own model accepts ``agent.params``, the learning rates are ordered.
"""

from __future__ import annotations

import ast
import dataclasses
import keyword
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError
from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap

from . import document, trust
from .agents import registry
from .agents.protocol import Backend
from .document import SpecSource
from .errors import ExprError, MethodError, SpecError
from .expr import NuExpr, StepExpr
from .methods import Method, get_method
from .metrics import Metric, certify
from .plan import Plan, RewardPlan, TrainingPlan
from .reward.exact import exact_terms
from .reward.shaping import shaping_expr
from .spec import PolynomialAggregator, RewardSpec, Spec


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
    """Set dotted paths (``train.seed``) in the loaded document before validation. A value set
    here has no position in the file (an error there names the override, not a line)."""
    for dotted, value in overrides.items():
        node = doc
        parts = dotted.split(".")
        for part in parts[:-1]:
            if part not in node or not isinstance(node[part], dict):
                node[part] = CommentedMap()
            node = node[part]
        node[parts[-1]] = value
        if isinstance(node, CommentedMap) and node.lc.data:
            node.lc.data.pop(parts[-1], None)


def parse_override(text: str) -> tuple[str, Any]:
    """``key.path=value`` → (path, value parsed as a YAML scalar)."""
    if "=" not in text:
        raise SpecError(f"override '{text}' must look like key.path=value")
    key, _, raw = text.partition("=")
    return key.strip(), plain(document.load_yaml(raw, f"--set {key.strip()}", "value"))


def load_plan(path: str | Path, overrides: dict[str, Any] | None = None) -> Plan:
    """Load, validate and resolve a spec file into its :class:`~metricwrap.plan.Plan`.

    Example:
        >>> plan = load_plan("specs/hopper.yaml", {"train.seed": 3})
        >>> plan.spec.env.id, plan.spec.train.seed, plan.source.file
        ('Hopper-v5', 3, 'specs/hopper.yaml')
    """
    return load_plan_text(document.read_text(path), str(path), overrides)


def load_spec(path: str | Path, overrides: dict[str, Any] | None = None) -> Spec:
    """Load, validate and resolve a spec file; the spec alone (its method's overrides applied).

    Example:
        >>> spec = load_spec("specs/hopper.yaml", {"train.seed": 3})
        >>> spec.env.id, spec.train.seed
        ('Hopper-v5', 3)
    """
    return load_plan(path, overrides).spec


def read_mapping(text: str, file: str, what: str) -> CommentedMap:
    """Parse YAML text that must be a mapping, keeping positions; errors are located.

    ``what`` completes "a ... must be a YAML mapping" (e.g. "spec with env, metric, ...").
    """
    doc = document.load_yaml(text, file, what.split(" (")[0])  # bounded, composed once
    if not isinstance(doc, CommentedMap):
        raise SpecError(f"a {what} must be a YAML mapping", file=file, line=1, col=1)
    return doc


def load_plan_text(
    text: str, file: str = "<spec>", overrides: dict[str, Any] | None = None
) -> Plan:
    """:func:`load_plan` of YAML text; errors are located in ``file``."""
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
    trust.check_spec(spec, source)  # before resolve imports anything the spec names
    return resolve(spec, source)


def load_spec_text(
    text: str, file: str = "<spec>", overrides: dict[str, Any] | None = None
) -> Spec:
    """:func:`load_spec` of YAML text; errors are located in ``file``."""
    return load_plan_text(text, file, overrides).spec


def resolve(spec: Spec, source: SpecSource | None = None) -> Plan:
    """Semantic checks beyond the models, then the :class:`~metricwrap.plan.Plan`: the only
    place a spec is resolved. ``source`` locates errors (a spec built in code,
    ``Spec.model_validate``, has none: its errors read ``<spec>``); raises a located SpecError.
    """
    src = source or SpecSource("<spec>", CommentedMap())
    metric = _resolve_metric(spec, src)
    engineered = None
    if spec.train.engineered_reward is not None:
        try:
            engineered = StepExpr(spec.train.engineered_reward, metric.params)
        except ExprError as err:
            raise src.error(["train", "engineered_reward"], err.message, err.col) from None
    backend, config = _resolve_agent(spec, src)
    try:
        method = get_method(spec.train.method)
        # a method states where the backend changes a default of the spec; applied here, once
        spec = _with(spec, method.overrides(spec, backend))
        reward = resolve_reward(spec, metric, method, backend, config)
        method.check(spec, backend)
    except MethodError as err:
        raise src.error(err.path, err.message) from None
    reward = _with_shaping(spec, metric, method, backend, reward, src)
    training = TrainingPlan(method, backend, config, engineered)
    plan = Plan(spec, src, reward, training)
    _warn_learning_rates(plan, src)
    return plan


def resolve_reward(
    spec: Spec, metric: Metric, method: type[Method], backend: Backend, config: BaseModel
) -> RewardPlan:
    """The reward side for ``method`` on ``backend``: D′, the ρ̂ family used, γ and the exact
    terms; raises MethodError (located by the caller)."""
    dim = method.reward_dim(spec, metric)
    if dim > 1 and not backend.vector_rewards:
        raise MethodError(
            ["agent", "backend"],
            f"agent backend {backend.name!r} learns from one reward component only; "
            f"train.method {method.name} learns {dim} (set reward.dim: 1, or use a "
            "vector-reward backend such as ppo)",
        )
    settings = reward_settings(spec.reward, dim, metric.dim)
    gamma = settings.gamma
    if gamma is None:
        gamma = float(backend.discount(config)) if backend.discount is not None else 0.99
    exact = None
    if method.exact_rewards and (backend.rollouts or backend.exact_rewards):
        exact = exact_terms(spec, metric, gamma)
    if exact is not None and settings.dim not in (None, metric.dim):
        raise MethodError(
            ["reward", "decompose"],
            f"reward.dim {settings.dim} learned components, but under reward.decompose: auto "
            f"the agent's reward is ν's {metric.dim} components (exact where they decompose, "
            "learned elsewhere): drop reward.dim, or set reward.decompose: learned",
        )
    return RewardPlan(metric, settings, spec.outer, gamma, dim, exact)


def _with_shaping(
    spec: Spec,
    metric: Metric,
    method: type[Method],
    backend: Backend,
    reward: RewardPlan,
    src: SpecSource,
) -> RewardPlan:
    """``reward`` with ``reward.shaping`` compiled where ``method`` shapes on a backend that
    trains on whole rollouts of vector rewards (the built-in ppo: the shaping term is one more
    column of them) and it is not 'none' (:mod:`metricwrap.reward.shaping`); a located
    SpecError where it does not parse."""
    text = shaping_expr(spec.reward.shaping)
    shapes = getattr(method, "shapes", False) and backend.rollouts and backend.vector_rewards
    if text is None or not shapes:
        return reward
    try:
        expr = StepExpr(text, metric.params)
    except ExprError as err:
        raise src.error(["reward", "shaping"], err.message, err.col) from None
    return dataclasses.replace(reward, shaping=expr)


def wrapper_reward(plan: Plan) -> RewardPlan:
    """The reward side the wrappers take, whatever ``train.method`` decided for the trainer
    (the method belongs to the user's code): every ν component reaches the user, D′ = D.
    Under ``reward.decompose: auto`` the components that decompose get their exact per-step
    terms, as lr4gpm's plan on a backend that keeps its rollouts gives them, and r_ψ learns
    the rest; under ``learned`` (or where nothing decomposes) r_ψ learns all D (``reward.dim``
    where the spec sets it). Raises a located SpecError where ``reward.dim`` asks for another
    D′ beside exact terms."""
    spec, metric, gamma = plan.spec, plan.metric, plan.reward.gamma
    exact = exact_terms(spec, metric, gamma)
    if exact is not None and spec.reward.dim not in (None, metric.dim):
        raise plan.source.error(
            ["reward", "decompose"],
            f"reward.dim {spec.reward.dim} learned components, but under reward.decompose: "
            f"auto the wrapped env's reward is ν's {metric.dim} components (exact where they "
            "decompose, learned elsewhere): drop reward.dim, or set reward.decompose: learned",
        )
    dim = metric.dim if exact is not None else (spec.reward.dim or metric.dim)
    settings = reward_settings(spec.reward, dim, metric.dim)
    return RewardPlan(metric, settings, spec.outer, gamma, dim, exact)


def reward_settings(settings: RewardSpec, dim: int, metric_dim: int) -> RewardSpec:
    """``reward`` as the plan takes it: a ``known_form`` ρ̂ where D′ ≠ D becomes the
    polynomial (one scalar reward cannot feed the declared ρ of D > 1 components).

    Example:
        >>> from metricwrap.spec import KnownFormAggregator, RewardSpec
        >>> reward_settings(RewardSpec(aggregator=KnownFormAggregator()), 1, 2).aggregator.family
        'polynomial'
    """
    if dim != metric_dim and settings.aggregator.family == "known_form":
        return settings.model_copy(update={"aggregator": PolynomialAggregator()})
    return settings


def _with(spec: Spec, overrides: dict[str, Any]) -> Spec:
    """``spec`` with dotted ``section.field`` values replaced (a method's overrides)."""
    for dotted, value in overrides.items():
        section, name = dotted.split(".")
        part = getattr(spec, section).model_copy(update={name: value})
        spec = spec.model_copy(update={section: part})
    return spec


def _resolve_metric(spec: Spec, src: SpecSource) -> Metric:
    """The compiled metric, with the checks that need it (names, dims, concavity)."""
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
    unused = _unused_params(m, metric)
    if unused is not None:
        raise src.error(
            ["metric", "params", unused],
            f"no expression uses parameter '{unused}' (components: "
            f"{', '.join(metric.names)}; a misspelt name?) — use it or remove it",
        )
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
    if r.fit_loss == "rrd" and r.fit_rows is not None:
        raise src.error(
            ["reward", "fit_rows"],
            "RRD decomposes each ν over subsequences of the whole trajectory: with "
            "reward.fit_loss: rrd leave reward.fit_rows null (every step)",
        )
    if r.fit_loss == "rrd" and r.dim not in (None, 1, metric.dim):
        # each learned component decomposes its ν component, or one scalar reward ρ(ν)
        raise src.error(
            ["reward", "dim"],
            f"reward.fit_loss: rrd needs reward.dim {metric.dim} (the metric's D) or 1, "
            f"got {r.dim}; change reward.dim or use reward.fit_loss: sets",
        )
    return metric


def _unused_params(m: Any, metric: Metric) -> str | None:
    """The first of a metric's own ``params`` that none of its expressions names (None: all
    named). A catalog metric's parameters shape its expressions when it is built, and a
    component of user code may read any: neither is checked."""
    trees = [c.tree for c in metric.components.values() if isinstance(c, NuExpr)]
    if m.catalog is not None or len(trees) < len(metric.components):
        return None
    trees.append(metric.aggregator.tree)
    named = {n.id for t in trees for n in ast.walk(t) if isinstance(n, ast.Name)}
    return next((k for k in m.params if k not in named), None)


def _resolve_agent(spec: Spec, src: SpecSource) -> tuple[Backend, BaseModel]:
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
    refused = (
        None if backend.check_rollout is None else backend.check_rollout(config, spec.env.num_envs)
    )
    if refused is not None:
        raise src.error(["agent", "params", refused[0]], refused[1])
    return backend, config


def _warn_learning_rates(plan: Plan, src: SpecSource) -> None:
    """The paper's two-timescale condition, reward ≥ critic ≥ actor, for methods that learn
    the reward while the policy learns (a warning: it is a sufficient condition)."""
    if not plan.training.method.two_timescale:
        return
    lr_r = plan.reward.settings.learning_rate
    config = plan.training.agent_config
    lr_c = getattr(config, "critic_learning_rate", None)  # backends name them
    lr_a = getattr(config, "learning_rate", None)  # their own way, if at all
    if lr_c is not None and lr_a is not None and not lr_r >= lr_c >= lr_a:
        warnings.warn(
            f"{src.file}: learning rates should satisfy reward ({lr_r}) ≥ critic "
            f"({lr_c}) ≥ actor ({lr_a}) (the paper's two-timescale condition)",
            stacklevel=4,
        )
