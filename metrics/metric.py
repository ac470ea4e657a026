"""A compiled metric: ν components and the aggregator ρ, ready to evaluate.

performance(π) = ρ( E_{η~π}[ ν(η) ] ),   ν: trajectory → R^D,   ρ: R^D → R
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..errors import ExprError, UserError
from ..expr import NuExpr, RhoExpr
from ..spec import MetricSpec
from ..trust import load_spec_function, split_reference
from . import catalog
from .curvature import Certificate, certify


class ComponentError(UserError):
    """A ν component could not be evaluated (a missing field, or NaN/inf from user data)."""

    def __init__(self, component: str, message: str):
        self.component = component
        super().__init__(f"metric.components.{component}: {message}")


class _UserComponent:
    """A ν component given as "package.module:function" — user code, imported and run.

    Only a function marked ``@metricwrap.spec_function`` is called (see metricwrap.trust).
    """

    def __init__(self, ref: str):
        self.fn: Callable[[Mapping[str, np.ndarray]], float] = load_spec_function(ref)
        self.source = ref
        self.fields: set[str] = {"*"}  # user code may read any field: record them all

    def evaluate(self, trajectory: Mapping[str, np.ndarray]) -> float:
        """The function's number for ``trajectory``; what it raises (its own bug, or a field
        it reads that is not there: KeyError, left to :meth:`Metric.nu`) says where."""
        try:
            return float(self.fn(trajectory))
        except KeyError:
            raise
        except Exception as err:  # user code: its error, located in its own file
            raise UserCodeError(self.source, err) from err


class UserCodeError(Exception):
    """A ν function of user code raised: the function, the error and its innermost frame
    of user code (the line to fix)."""

    def __init__(self, source: str, err: Exception):
        import traceback

        ours = str(Path(__file__).resolve().parent)
        frames = [f for f in traceback.extract_tb(err.__traceback__) if ours not in f.filename]
        user = [f for f in frames if "site-packages" not in f.filename]  # not a library's
        where = (user or frames or [None])[-1]
        at = f" at {where.filename}:{where.lineno}" if where is not None else ""
        super().__init__(f"'{source}' raised {type(err).__name__}: {err}{at}")


def resolve_definition(spec: MetricSpec) -> tuple[dict[str, str], str, dict[str, Any]]:
    """Merge a catalog entry (if named) with the spec's own params/components/aggregator."""
    components, aggregator, params = dict(spec.components), spec.aggregator, dict(spec.params)
    if spec.catalog is not None:
        fn = catalog.CATALOG.get(spec.catalog)
        if fn is None:
            raise ExprError(
                f"unknown catalog metric '{spec.catalog}' (known: {', '.join(catalog.CATALOG)})"
            )
        import inspect

        accepted = set(inspect.signature(fn).parameters)
        try:
            entry = fn(**{k: v for k, v in params.items() if k in accepted})
        except (TypeError, ValueError) as err:  # a parameter out of its range
            raise ExprError(f"catalog metric '{spec.catalog}': {err}") from None
        params = {
            **entry.params,
            **{k: v for k, v in params.items() if k not in accepted or k in entry.params},
        }
        components = components or dict(entry.components)
        aggregator = aggregator or entry.aggregator
    params = {k: v for k, v in params.items() if not isinstance(v, str)}
    return components, aggregator, params


class Metric:
    """ν and ρ compiled from a :class:`MetricSpec`.

    Example:
        >>> import numpy as np
        >>> from metricwrap.spec import MetricSpec
        >>> m = Metric(MetricSpec(catalog="standard_rl", params={"gamma": 0.5}))
        >>> m.nu({"reward": np.array([1.0, 1.0, 1.0])})
        array([1.75])
        >>> float(m.rho(np.array([1.75])))
        1.75
    """

    def __init__(self, spec: MetricSpec):
        self.spec = spec
        components, aggregator, self.params = resolve_definition(spec)
        if not components:
            raise ExprError("no components: give metric.components or metric.catalog")
        if aggregator is None:
            raise ExprError("no aggregator: give metric.aggregator or metric.catalog")
        self.names = list(components)
        self.components: dict[str, Any] = {}
        for name, source in components.items():
            try:
                self.components[name] = (
                    _UserComponent(source)
                    if split_reference(source) is not None
                    else NuExpr(source, self.params)
                )
            except ExprError as err:
                err.source = f"components.{name}"
                raise
        self.aggregator = RhoExpr(aggregator, self.names, self.params)
        self.set_size = spec.set_size

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def fields(self) -> set[str]:
        """Per-step fields the components read ('*' if user code reads any)."""
        out: set[str] = set()
        for c in self.components.values():
            out |= c.fields
        return out

    @property
    def info_keys(self) -> set[str] | None:
        """The env's info keys the components read (None: all, when user code may read any)."""
        fields = self.fields
        if "*" in fields:
            return None
        return {f.split(".", 1)[1] for f in fields if f.startswith("info.")}

    def nu(self, trajectory: Mapping[str, np.ndarray]) -> np.ndarray:
        """ν(η) of one recorded trajectory, shape ``(D,)``; raises ComponentError on NaN/inf."""
        out = np.empty(self.dim)
        for i, (name, comp) in enumerate(self.components.items()):
            try:
                out[i] = comp.evaluate(trajectory)
            except KeyError as err:
                raise ComponentError(name, str(err.args[0] if err.args else err)) from None
            except UserCodeError as err:
                raise ComponentError(name, str(err)) from None
            if not math.isfinite(out[i]):
                raise ComponentError(
                    name,
                    f"'{comp.source}' gave {out[i]} on a trajectory of "
                    f"{len(next(iter(trajectory.values())))} steps",
                )
        return out

    def rho(self, nu_mean: np.ndarray) -> np.ndarray:
        """ρ of mean ν: ``(..., D)`` → ``(...)``."""
        return self.aggregator.numpy(nu_mean)

    def rho_torch(self, nu_mean: torch.Tensor) -> torch.Tensor:
        return self.aggregator.torch(nu_mean)

    def score(self, nus: np.ndarray) -> float:
        """ρ(mean ν) of a set of trajectories' ν values ``(n, D)``."""
        return float(self.rho(np.asarray(nus).mean(0)))

    def certificate(self) -> Certificate:
        return certify(self.aggregator)
