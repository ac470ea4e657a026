"""Agent backends by name: built-ins, lazy ``"module:attr"`` entries and installed plugins.

Lookup order in `get`: an explicit ``"package.module:attr"`` reference, then the names
registered in this process (`register`, `register_lazy`), then the entry points of the group
``metricwrap.agents`` that installed distributions declare, each loading to a `Backend`::

    [project.entry-points."metricwrap.agents"]
    my_ppo = "my_package.backend:BACKEND"
"""

from __future__ import annotations

import importlib
import importlib.metadata

from .protocol import Backend

ENTRY_POINT_GROUP = "metricwrap.agents"

_backends: dict[str, Backend] = {}
_lazy: dict[str, str] = {}


class UnknownBackendError(KeyError):
    """No backend of that name; the message lists the known ones."""

    def __str__(self) -> str:
        # KeyError would print the repr of its argument, quotes and escaped newlines included.
        return str(self.args[0]) if self.args else ""


def register(backend: Backend, *, replace: bool = False) -> Backend:
    """Make `backend` available under ``backend.name``; returns it.

    Raises:
        TypeError: `backend` is not a `Backend`.
        ValueError: the name is taken and `replace` is false.
    """
    if not isinstance(backend, Backend):
        raise TypeError(f"register() takes a Backend; got {type(backend).__name__}")
    if not replace and (backend.name in _backends or backend.name in _lazy):
        raise ValueError(f"an agent backend named {backend.name!r} is already registered")
    _lazy.pop(backend.name, None)
    _backends[backend.name] = backend
    return backend


def register_lazy(name: str, target: str) -> None:
    """Register `name` as ``"package.module:attr"``, imported only when `get(name)` asks.

    For backends whose dependencies are optional (rsl-rl): listing them costs no import.
    """
    if ":" not in target:
        raise ValueError(f"a lazy backend target must read 'package.module:attr'; got {target!r}")
    if name in _backends or name in _lazy:
        raise ValueError(f"an agent backend named {name!r} is already registered")
    _lazy[name] = target


def get(name: str) -> Backend:
    """The backend called `name`, or the `Backend` that ``"package.module:attr"`` names.

    Raises:
        UnknownBackendError: no such name, or the reference cannot be imported.
        TypeError: the name resolves to something that is not a `Backend`.
    """
    if name in _backends:
        return _backends[name]
    if name in _lazy:
        backend = _load_reference(_lazy[name], f"lazy entry {name!r}")
        _check_name(backend, name, f"lazy entry {name!r}")
        _backends[name] = backend
        del _lazy[name]
        return backend
    if ":" in name:
        return _load_reference(name, "reference")
    for ep in _entry_points():
        if ep.name == name:
            backend = ep.load()
            where = f"entry point {ep.name} = {ep.value!r} (group {ENTRY_POINT_GROUP})"
            if not isinstance(backend, Backend):
                raise TypeError(f"{where} loads a {type(backend).__name__}, not a Backend")
            _check_name(backend, name, where)
            _backends[name] = backend
            return backend
    known = ", ".join(names()) or "(none)"
    raise UnknownBackendError(
        f"unknown agent backend {name!r}; known backends: {known} "
        f"(or give a 'package.module:attr' reference)"
    )


def names() -> list[str]:
    """The known backend names, sorted: registered, lazy and installed entry points."""
    return sorted({*_backends, *_lazy, *(ep.name for ep in _entry_points())})


def _entry_points() -> list[importlib.metadata.EntryPoint]:
    return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))


def _load_reference(reference: str, what: str) -> Backend:
    module_name, _, attr = reference.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name is None or not module_name.startswith(err.name):
            raise
        raise UnknownBackendError(
            f"agent backend {what} {reference!r}: no module {module_name!r}"
        ) from err
    try:
        backend = getattr(module, attr)
    except AttributeError as err:
        raise UnknownBackendError(
            f"agent backend {what} {reference!r}: module {module_name!r} has no attribute {attr!r}"
        ) from err
    if not isinstance(backend, Backend):
        raise TypeError(
            f"agent backend {what} {reference!r} is a {type(backend).__name__}, not a Backend"
        )
    return backend


def _check_name(backend: Backend, name: str, where: str) -> None:
    if backend.name != name:
        raise ValueError(f"{where} loads a Backend named {backend.name!r}, not {name!r}")
