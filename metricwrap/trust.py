"""The trust rule: which code a spec may run, enforced in one place.

A spec is data, often written by someone else. Everything in it is parsed with a whitelist
and never evaluated by Python, except three kinds of reference to Python code:

- a ν component ``"package.module:function"`` (the function is called with each trajectory),
- an env id ``"package.module:Env-v0"`` (Gymnasium imports the module, which registers the env),
- an agent backend ``"package.module:ATTR"`` (the module is imported, ATTR must be a Backend),
- an env wrapper ``"package.module:Class"`` in ``env.wrappers`` (the class wraps each sub-env).

The rule for all three:

1. **Declared.** The module (or a package above it) is listed in the spec's top-level
   ``code:`` field — the one place a reader looks to see what a spec runs. A reference to an
   undeclared module is refused *before anything is imported*.
2. **Never the standard library.** ``subprocess``, ``os``, ``builtins``, ``code``, ``pty``,
   ``this``... cannot be declared nor referenced: no standard-library callable was written to
   be called with a trajectory.
3. **Written for a spec.** A component's function must be marked with
   :func:`spec_function` by its own package; an importable callable that is not marked is
   refused. A backend must be a ``Backend`` record (checked by the registry); an env module
   must register the id (checked by Gymnasium); a wrapper class must subclass
   ``gymnasium.Wrapper``.

Gymnasium's own wrappers are named bare (``FlattenObservation``) and need no ``code:`` entry,
but only those in :data:`GYMNASIUM_WRAPPERS`: wrappers that transform observations, actions,
rewards or time limits of the env in memory. Left out are those that write files or open
windows (``RecordVideo``, ``HumanRendering``), take a callable (``TransformObservation``,
``TransformAction``, ``TransformReward``: a spec holds no code) or need another framework
(``AtariPreprocessing``, ``JaxToNumpy``, ``NumpyToTorch``, ...).

Backends installed through the ``metricwrap.agents`` entry-point group are registered by the
package that was installed — the same "written for metricwrap" mark — and are named by
``metricwrap check`` with the module they load, like the declared modules.

Example:
    >>> import metricwrap
    >>> @metricwrap.spec_function
    ... def episode_length(trajectory):
    ...     return float(len(trajectory["reward"]))
    >>> is_spec_function(episode_length), is_spec_function(len)
    (True, False)
    >>> check_module("subprocess", ["subprocess"])
    "'subprocess' is a standard-library module: a spec never runs standard-library code"
    >>> check_module("my_pkg.metrics", ["my_pkg"]) is None
    True
"""

from __future__ import annotations

import importlib
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from .errors import ExprError

F = TypeVar("F", bound=Callable[..., Any])

# ASCII dotted identifiers only: import does not NFKC-normalise names as the parser does, and
# a fullwidth look-alike of a module name must not pass a comparison with its ASCII form.
MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
# what a ν component that is a reference looks like (no call, no subscript: not an expression)
REFERENCE = re.compile(r"^(?P<module>[^:\s()\[\]]+):(?P<attr>[^:\s()\[\]]+)$")

#: Gymnasium wrappers (``gymnasium.wrappers``) a spec may name bare in ``env.wrappers``
GYMNASIUM_WRAPPERS: tuple[str, ...] = (
    "ClipAction",
    "ClipReward",
    "DelayObservation",
    "DiscretizeAction",
    "DiscretizeObservation",
    "DtypeObservation",
    "FilterObservation",
    "FlattenObservation",
    "FrameStackObservation",
    "MaxAndSkipObservation",
    "NormalizeObservation",
    "NormalizeReward",
    "RepeatAction",
    "RescaleAction",
    "RescaleObservation",
    "ReshapeObservation",
    "StickyAction",
    "TimeAwareObservation",
    "TimeLimit",
)

# Keyed by identity, holding the object: a marker attribute could be faked by any object
# whose __getattr__ answers everything.
_SPEC_FUNCTIONS: dict[int, Callable[..., Any]] = {}


def spec_function(fn: F) -> F:
    """Mark ``fn`` as callable from a spec as a ν component ``"package.module:fn"``.

    ``fn(trajectory)`` receives a mapping of field names to ``(T, ...)`` numpy arrays and
    returns a float.
    """
    if not callable(fn):
        raise TypeError(f"spec_function() takes a callable; got {type(fn).__name__}")
    _SPEC_FUNCTIONS[id(fn)] = fn
    return fn


def is_spec_function(obj: Any) -> bool:
    """Whether ``obj`` was marked with :func:`spec_function`."""
    return _SPEC_FUNCTIONS.get(id(obj)) is obj


def is_stdlib(module: str) -> bool:
    """Whether ``module``'s top-level package belongs to the standard library."""
    top = module.split(".", 1)[0]
    return top in sys.stdlib_module_names or top in sys.builtin_module_names


def check_module(module: str, declared: Sequence[str] | None) -> str | None:
    """Why a spec may not import ``module`` (None if it may).

    ``declared`` is the spec's ``code:`` list; None skips that part of the rule (a spec
    built in Python by the programmer who also wrote the code).
    """
    if not MODULE.match(module):
        return f"{module!r} is not a module name (ASCII dotted identifiers only)"
    if is_stdlib(module):
        return f"{module!r} is a standard-library module: a spec never runs standard-library code"
    if declared is not None and not any(
        module == d or module.startswith(d + ".") for d in declared
    ):
        return (
            f"module {module!r} is not declared: a spec runs code only from the modules listed "
            f"in its top-level 'code:' field; add `code: [{module.split('.')[0]}]` if you "
            f"trust it"
        )
    return None


def split_reference(ref: str) -> tuple[str, str] | None:
    """``"pkg.mod:attr"`` → ``("pkg.mod", "attr")``; None if ``ref`` has no such form."""
    match = REFERENCE.match(ref)
    return (match["module"], match["attr"]) if match else None


class RefusedImport(Exception):
    """Why ``module:attr`` may not be, or could not be, imported (callers add where)."""


def import_trusted(module: str, attr: str) -> Any:
    """``module.attr``, imported only if the trust rule lets ``module`` be imported (its
    declaration in ``code:`` was checked when the spec loaded); the one place a reference from
    a spec is imported.

    Raises:
        RefusedImport: the rule refuses the module, or the module or attribute is missing.
    """
    why = check_module(module, None)
    if why is not None:
        raise RefusedImport(why)
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise RefusedImport(f"cannot import {module}:{attr}: {err}") from None


def load_spec_function(ref: str) -> Callable[..., Any]:
    """Import ``"package.module:function"`` and return the function, if it may be called.

    Raises ExprError (a user error) for a standard-library module, a missing module or
    attribute, and a callable not marked with :func:`spec_function`.
    """
    parts = split_reference(ref)
    if parts is None:
        raise ExprError(f"{ref!r} is not a 'package.module:function' reference")
    try:
        fn = import_trusted(*parts)
    except RefusedImport as err:
        raise ExprError(f"user code {ref!r}: {err}") from None
    if not is_spec_function(fn):
        raise ExprError(
            f"user code {ref!r} is not marked as callable from a spec: decorate it with "
            f"@metricwrap.spec_function in its own module"
        )
    return fn


@dataclass(frozen=True)
class CodeReference:
    """One place where a spec names Python code: the field path and the module it imports."""

    path: tuple[str | int, ...]
    module: str
    ref: str


def references(spec: Any) -> list[CodeReference]:
    """Every ``"module:attr"`` reference in a (validated) spec, in field order."""
    found: list[CodeReference] = []
    for name, source in spec.metric.components.items():
        parts = split_reference(source)
        if parts is not None:
            found.append(CodeReference(("metric", "components", name), parts[0], source))
    if ":" in spec.env.id:
        module = spec.env.id.split(":", 1)[0]
        found.append(CodeReference(("env", "id"), module, spec.env.id))
    for i, wrapper in enumerate(spec.env.wrappers):
        parts = split_reference(wrapper.name)
        if parts is not None:
            found.append(CodeReference(("env", "wrappers", i, "name"), parts[0], wrapper.name))
    if ":" in spec.agent.backend:
        module = spec.agent.backend.split(":", 1)[0]
        found.append(CodeReference(("agent", "backend"), module, spec.agent.backend))
    return found


def check_spec(spec: Any, src: Any) -> None:
    """Enforce the rule on a validated spec before anything it names is imported.

    ``src`` is the :class:`metricwrap.loader.SpecSource` that locates errors.
    """
    for i, module in enumerate(spec.code):
        if not MODULE.match(module) or is_stdlib(module):
            raise src.error(["code", i], check_module(module, None) or "")
    for ref in references(spec):
        why = check_module(ref.module, spec.code)
        if why is not None:
            raise src.error(list(ref.path), why)


def report(spec: Any) -> list[str]:
    """What ``metricwrap check`` lists under "this spec runs code from:" (empty: nothing).

    One line per declared module, per reference, and per entry-point backend it loads.
    """
    lines = [f"code: {m} (declared)" for m in spec.code]
    lines += [f"{'.'.join(map(str, r.path))}: {r.ref}" for r in references(spec)]
    backend = spec.agent.backend
    if ":" not in backend:
        import importlib.metadata

        from .agents.registry import ENTRY_POINT_GROUP

        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            if ep.name == backend:
                dist = ep.dist.name if ep.dist is not None else "an installed package"
                lines.append(f"agent.backend: {backend}, entry point {ep.value} of {dist}")
    return lines
