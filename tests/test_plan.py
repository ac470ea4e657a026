"""The resolved plan: decided once at load time, read everywhere downstream."""

from __future__ import annotations

import pytest

from metricwrap.errors import SpecError
from metricwrap.loader import load_spec, load_spec_text
from metricwrap.methods import LR4GPM, PPO, Reinforce, SingleReward
from metricwrap.plan import Plan
from metricwrap.spec import Spec

TWO = """\
env: {id: Pendulum-v1}
metric:
  components: {a: "sum(reward)", b: "length()"}
  aggregator: "a + log(b)"
reward: {aggregator: {family: known_form}}
agent: {params: {gamma: 0.9}}
"""


def test_load_spec_resolves_the_plan_once():
    spec = load_spec("specs/reacher.yaml")
    plan = Plan.of(spec)
    assert Plan.of(spec) is plan  # cached on the spec: nothing downstream re-resolves
    assert plan.metric.names == ["ret"] and plan.method is LR4GPM
    assert plan.backend.name == "ppo" and plan.agent_config.num_steps == 1024  # typed
    assert plan.gamma == 0.99 and plan.engineered is None


@pytest.mark.parametrize(
    ("method", "cls", "dim", "family"),
    [
        ("lr4gpm", LR4GPM, 2, "known_form"),
        ("single_reward", SingleReward, 1, "polynomial"),  # one reward cannot feed ρ of D = 2
        ("ppo", PPO, 1, "polynomial"),  # (unused: no learned reward)
        ("reinforce", Reinforce, 1, "polynomial"),
    ],
)
def test_each_method_decides_its_reward_dimension(method, cls, dim, family):
    plan = Plan.of(load_spec_text(TWO, overrides={"train.method": method}))
    assert (plan.method, plan.reward_dim, plan.reward.aggregator.family) == (cls, dim, family)


def test_gamma_of_the_learned_returns():
    assert Plan.of(load_spec_text(TWO)).gamma == 0.9  # the agent's γ when reward.gamma is unset
    assert Plan.of(load_spec_text(TWO, overrides={"reward.gamma": 0.5})).gamma == 0.5
    bare = "env: {id: Pendulum-v1}\nmetric: {components: {a: 'sum(reward)'}, aggregator: a}"
    assert Plan.of(load_spec_text(bare)).gamma == 0.99


def test_a_spec_built_in_code_is_resolved_on_first_use():
    spec = Spec.model_validate({"env": {"id": "CartPole-v1"}, "metric": {"catalog": "standard_rl"}})
    assert Plan.of(spec).metric.names == ["ret"]


def test_a_backend_without_vector_rewards_is_refused_at_agent_backend(tmp_path):
    from metricwrap.agents import Backend, PPOConfig, registry

    registry.register(
        Backend("scalar_only_test", PPOConfig, lambda *a: None, supports_vector_critic=False),
        replace=True,
    )
    with pytest.raises(SpecError, match="learns from one reward component only") as err:
        load_spec_text(TWO, "two.yaml", {"agent.backend": "scalar_only_test"})
    assert err.value.path == "agent.backend"
    # ... while its methods with D′ = 1 resolve
    overrides = {"agent.backend": "scalar_only_test", "train.method": "ppo"}
    assert Plan.of(load_spec_text(TWO, "two.yaml", overrides)).reward_dim == 1


def test_the_two_timescale_warning_is_lr4gpm_s_only():
    bad = {"reward.learning_rate": 1e-4, "agent.params.learning_rate": 1e-2}
    with pytest.warns(UserWarning, match="two-timescale"):
        load_spec_text(TWO, "two.yaml", bad)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_spec_text(TWO, "two.yaml", {**bad, "train.method": "ppo"})
