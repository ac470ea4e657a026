"""The backend registry: built-ins, "module:attr" references, entry-point plugins, errors."""

from __future__ import annotations

import doctest
import importlib.metadata
import sys
import types

import pydantic
import pytest
from gymnasium.spaces import Box

import metricwrap.agents
from metricwrap.agents import (
    AgentBackend,
    Backend,
    PPOAgent,
    PPOConfig,
    UnknownBackendError,
    registry,
)


class ToyConfig(pydantic.BaseModel, extra="forbid"):
    width: int = 3


def toy_backend(name: str) -> Backend:
    return Backend(
        name=name, config_model=ToyConfig, factory=lambda *args: args, supports_vector_critic=False
    )


@pytest.fixture
def clean_registry(monkeypatch):
    """Registrations made by a test vanish after it."""
    monkeypatch.setattr(registry, "_backends", dict(registry._backends))
    monkeypatch.setattr(registry, "_lazy", dict(registry._lazy))


def test_builtin_ppo_registered_on_import():
    backend = registry.get("ppo")
    assert backend.config_model is PPOConfig
    assert backend.supports_vector_critic
    assert "ppo" in registry.names()


def test_create_validates_params_and_builds_an_agent():
    agent = registry.get("ppo").create(
        Box(-1, 1, (3,)), Box(-1, 1, (1,)), 2, {"hidden_sizes": [8], "advantage": "paper"}, seed=1
    )
    assert isinstance(agent, PPOAgent) and isinstance(agent, AgentBackend)
    assert agent.config.advantage == "paper" and agent.reward_dim == 2
    with pytest.raises(pydantic.ValidationError, match="learning_rte"):
        registry.get("ppo").create(Box(-1, 1, (3,)), Box(-1, 1, (1,)), 1, {"learning_rte": 1.0})


def test_scalar_only_backend_refuses_vector_rewards(clean_registry):
    backend = registry.register(toy_backend("scalar"))
    with pytest.raises(ValueError, match="reward_dim=2"):
        backend.create(None, None, 2)


def test_unknown_name_lists_known_names(clean_registry):
    registry.register(toy_backend("other"))
    with pytest.raises(UnknownBackendError) as info:
        registry.get("ppo2")
    assert isinstance(info.value, KeyError)
    message = str(info.value)
    assert message.startswith("unknown agent backend 'ppo2'; known backends: other, ppo")


def test_register_rejects_duplicates_and_non_backends(clean_registry):
    registry.register(toy_backend("dup"))
    with pytest.raises(ValueError, match="already registered"):
        registry.register(toy_backend("dup"))
    registry.register(toy_backend("dup"), replace=True)
    with pytest.raises(TypeError, match="takes a Backend"):
        registry.register("dup")


def test_module_attr_reference(monkeypatch):
    module = types.ModuleType("toy_plugin_module")
    module.BACKEND = toy_backend("toy")
    module.NOT_A_BACKEND = 3
    monkeypatch.setitem(sys.modules, "toy_plugin_module", module)
    assert registry.get("toy_plugin_module:BACKEND") is module.BACKEND
    with pytest.raises(UnknownBackendError, match="has no attribute 'MISSING'"):
        registry.get("toy_plugin_module:MISSING")
    with pytest.raises(TypeError, match="is a int, not a Backend"):
        registry.get("toy_plugin_module:NOT_A_BACKEND")
    with pytest.raises(UnknownBackendError, match="no module 'no_such_module_xyz'"):
        registry.get("no_such_module_xyz:BACKEND")


def test_lazy_entry_imports_on_first_get(clean_registry, monkeypatch):
    module = types.ModuleType("toy_lazy_module")
    module.BACKEND = toy_backend("lazy")
    monkeypatch.setitem(sys.modules, "toy_lazy_module", module)
    registry.register_lazy("lazy", "toy_lazy_module:BACKEND")
    assert "lazy" in registry.names()
    assert registry.get("lazy") is module.BACKEND


def fake_entry_points(monkeypatch, *entries: importlib.metadata.EntryPoint) -> None:
    def entry_points(*, group: str):
        return [ep for ep in entries if ep.group == group]

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)


def test_entry_point_backend_is_discovered(clean_registry, monkeypatch):
    module = types.ModuleType("toy_entry_module")
    module.BACKEND = toy_backend("thirdparty")
    monkeypatch.setitem(sys.modules, "toy_entry_module", module)
    fake_entry_points(
        monkeypatch,
        importlib.metadata.EntryPoint(
            "thirdparty", "toy_entry_module:BACKEND", "metricwrap.agents"
        ),
        importlib.metadata.EntryPoint("elsewhere", "toy_entry_module:BACKEND", "other.group"),
    )
    assert registry.names() == ["ppo", "rsl_rl", "sac", "thirdparty"]
    assert registry.get("thirdparty") is module.BACKEND
    with pytest.raises(UnknownBackendError, match="known backends: ppo, rsl_rl, sac, thirdparty"):
        registry.get("elsewhere")


def test_entry_point_must_load_a_matching_backend(clean_registry, monkeypatch):
    module = types.ModuleType("toy_bad_entry_module")
    module.BACKEND = toy_backend("real_name")
    module.OTHER = object()
    monkeypatch.setitem(sys.modules, "toy_bad_entry_module", module)
    fake_entry_points(
        monkeypatch,
        importlib.metadata.EntryPoint("alias", "toy_bad_entry_module:BACKEND", "metricwrap.agents"),
        importlib.metadata.EntryPoint("junk", "toy_bad_entry_module:OTHER", "metricwrap.agents"),
    )
    with pytest.raises(ValueError, match="named 'real_name', not 'alias'"):
        registry.get("alias")
    with pytest.raises(TypeError, match="not a Backend"):
        registry.get("junk")


def test_package_docstring_example():
    result = doctest.testmod(metricwrap.agents)
    assert result.attempted > 0 and result.failed == 0
