"""The resolved plan: decided once at load time, read everywhere downstream."""

from __future__ import annotations

import pytest

from metricwrap.errors import SpecError
from metricwrap.loader import load_plan, load_plan_text, load_spec_text, resolve
from metricwrap.methods import LR4GPM, PPO, Reinforce, SingleReward
from metricwrap.spec import Spec

TWO = """\
env: {id: Pendulum-v1}
metric:
  components: {a: "sum(reward)", b: "length()"}
  aggregator: "a + log(b)"
reward: {aggregator: {family: known_form}}
agent: {params: {gamma: 0.9}}
"""


def test_loading_returns_the_spec_with_its_plan():
    plan = load_plan("specs/reacher.yaml")
    assert plan.source.file == "specs/reacher.yaml" and plan.spec.env.id == "Reacher-v5"
    assert plan.metric.names == ["ret"] and plan.training.method is LR4GPM
    training = plan.training
    assert training.backend.name == "ppo" and training.agent_config.num_steps == 1024  # typed
    assert plan.reward.gamma == 0.99 and training.engineered is None
    assert plan.reward.metric is plan.metric and plan.reward.outer is plan.spec.outer
    assert not hasattr(plan.spec, "_plan")  # the spec holds no resolved state: it pickles
    import dataclasses
    import pickle

    assert pickle.loads(pickle.dumps(plan.spec)) == plan.spec
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.reward = None


def test_a_method_states_its_overrides_and_the_loader_applies_them():
    # a backend that keeps no rollouts: LR4GPM takes fresh candidate rollouts and no reuse
    # where the spec left them at their defaults; the spec loaded is not changed in place
    from types import SimpleNamespace

    bare = {"env": {"id": "CartPole-v1"}, "metric": {"catalog": "standard_rl"}}
    spec = Spec.model_validate(bare)
    keeps = SimpleNamespace(rollouts=True, outer_defaults=())
    loses = SimpleNamespace(rollouts=False, outer_defaults=())
    assert LR4GPM.overrides(spec, keeps) == {}
    assert LR4GPM.overrides(spec, loses) == {
        "outer.candidate_data": "fresh", "outer.selection_reuse": False,
    }
    stated = Spec.model_validate({**bare, "outer": {"candidate_data": "rollout"}})
    assert LR4GPM.overrides(stated, loses) == {"outer.selection_reuse": False}
    # the defaults a backend states for the outer loop (sac: no candidates), where not set
    sac = SimpleNamespace(rollouts=False, outer_defaults=(("candidates", 0),))
    assert LR4GPM.overrides(spec, sac)["outer.candidates"] == 0
    told = Spec.model_validate({**bare, "outer": {"candidates": 3}})
    assert "outer.candidates" not in LR4GPM.overrides(told, sac)
    assert resolve(stated).spec is stated  # the built-in ppo keeps its rollouts: nothing to do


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
    plan = load_plan_text(TWO, overrides={"train.method": method})
    family_used = plan.reward.settings.aggregator.family
    assert (plan.training.method, plan.reward.dim, family_used) == (cls, dim, family)


def test_gamma_of_the_learned_returns():
    assert load_plan_text(TWO).reward.gamma == 0.9  # the agent's γ when reward.gamma is unset
    assert load_plan_text(TWO, overrides={"reward.gamma": 0.5}).reward.gamma == 0.5
    bare = "env: {id: Pendulum-v1}\nmetric: {components: {a: 'sum(reward)'}, aggregator: a}"
    assert load_plan_text(bare).reward.gamma == 0.99


def test_a_spec_built_in_code_is_resolved_by_the_loader():
    spec = Spec.model_validate({"env": {"id": "CartPole-v1"}, "metric": {"catalog": "standard_rl"}})
    plan = resolve(spec)
    assert plan.metric.names == ["ret"] and plan.source.file == "<spec>"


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
    assert load_plan_text(TWO, "two.yaml", overrides).reward.dim == 1


def test_the_two_timescale_warning_is_lr4gpm_s_only():
    bad = {"reward.learning_rate": 1e-4, "agent.params.learning_rate": 1e-2}
    with pytest.warns(UserWarning, match="two-timescale"):
        load_spec_text(TWO, "two.yaml", bad)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_spec_text(TWO, "two.yaml", {**bad, "train.method": "ppo"})
