"""reward.decompose: which ν components have an exact per-step reward, and LR4GPM with them."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from metricwrap.check import describe_reward as describe
from metricwrap.errors import RunError, SpecError
from metricwrap.expr import NuExpr
from metricwrap.expr.decompose import decompose
from metricwrap.loader import load_plan, load_plan_text, load_spec_text, resolve
from metricwrap.reward.exact import ExactTerms, decompositions, fixed_length
from metricwrap.train import train

ROOT = Path(__file__).resolve().parents[1]
PARAMS = {"gamma": 0.99, "c": 2.0}

# (component, r_t it yields, γ′) — every form that decomposes
DECOMPOSE = [
    ("sum(reward)", "reward", 1.0),
    ("discounted_sum(reward, gamma)", "reward", 0.99),
    ("discounted_sum(info.a, 0.5)", "info.a", 0.5),
    ("mean(obs[0] > 0.9)", "(obs[0] > 0.9) / L", 1.0),
    ("length()", "1", 1.0),
    ("-sum(reward)", "-reward", 1.0),
    ("2 * sum(info.a) - sum(info.b) / 4", "2 * info.a - 0.25 * info.b", 1.0),
    ("c * discounted_sum(reward, gamma)", "2 * reward", 0.99),
    ("log(2) * sum(reward)", "0.693147 * reward", 1.0),
    ("sum(discounted_sum(reward, gamma), discounted_sum(info.x, gamma))", "reward + info.x", 0.99),
    ("mean(sum(reward), sum(info.a))", "0.5 * reward + 0.5 * info.a", 1.0),
    ("mean(reward) + sum(reward)", "reward / L + reward", 1.0),
    ("sum(obs[0] * action[1])", "obs[0] * action[1]", 1.0),
]

# (component, a fragment of the reason it does not decompose)
REFUSE = [
    ("max(reward)", "max() over time"),
    ("min(reward)", "min() over time"),
    ("first(info.x)", "first() over time"),
    ("last(info.x)", "last() over time"),
    ("any(info.crashed)", "any() over time"),
    ("all(info.on_road)", "all() over time"),
    ("std(reward)", "std() over time"),
    ("sum(reward) / length()", "a ratio of trajectory values"),
    ("sum(reward) * sum(info.a)", "a product of trajectory values"),
    ("sum(reward) ** 2", "a power of trajectory values"),
    ("log(sum(reward))", "log() of a trajectory value"),
    ("square(discounted_sum(reward, gamma))", "square() of a trajectory value"),
    ("exp(0.1 * discounted_sum(reward, gamma))", "exp() of a trajectory value"),
    ("max(sum(reward), sum(info.a))", "max() of a trajectory value"),
    ("sum(reward) > 0", "a comparison"),
    ("3.0", "a constant"),
    ("c * gamma", "a constant"),
    ("sum(reward) + discounted_sum(reward, gamma)", "different discounts (0.99, 1)"),
    ("sum(reward - mean(reward))", "reads a trajectory value (mean(reward))"),
    ("sum(reward * length())", "reads a trajectory value (length())"),
    ("sum(next_obs[0])", "next_obs"),
    ("sum(info.v[1])", "info.v[1], an entry of a vector info field"),
    ("sum(reward) / (c - 2)", "divides by zero"),
]


@pytest.mark.parametrize(
    "source, step, offset",
    [
        ("sum(reward) + 1", "reward", 1.0),
        ("1 + sum(obs[0]) / 19", "0.0526316 * obs[0]", 1.0),
        ("2 * (3 - mean(obs[0]))", "-2 * obs[0] / L", 6.0),
        ("sum(sum(reward), 4, sum(info.a))", "reward + info.a", 4.0),
    ],
)
def test_a_constant_term_is_the_component_s_offset(source, step, offset):
    d = decompose(NuExpr(source, PARAMS))
    assert d.decomposes and (d.step_source(), d.offset) == (step, offset)
    fields = {"reward": np.array([1.0, -2.0, 0.5]), "obs": np.array([[0.2], [0.4], [0.9]]),
              "info.a": np.array([3.0, 0.0, 1.0])}  # fmt: skip
    nu = NuExpr(source, PARAMS).evaluate(fields)
    assert d.offset + d.evaluate(fields, length=3).sum() == pytest.approx(nu)


def test_an_objective_of_a_vector_reward_decomposes():
    d = decompose(NuExpr("sum(reward[1]) + 2 * sum(reward[0])", PARAMS))
    assert d.decomposes and d.step_source() == "reward[1] + 2 * reward[0]"
    assert d.reads_reward_entries and not decompose(NuExpr("sum(reward)")).reads_reward_entries


@pytest.mark.parametrize("source, step, gamma", DECOMPOSE)
def test_components_that_decompose(source, step, gamma):
    d = decompose(NuExpr(source, PARAMS))
    assert d.decomposes, d.reason
    assert (d.step_source(), d.gamma) == (step, gamma)


@pytest.mark.parametrize("source, fragment", REFUSE)
def test_components_that_do_not_decompose(source, fragment):
    d = decompose(NuExpr(source, PARAMS))
    assert not d.decomposes and fragment in d.reason, d.reason


def test_every_reducer_has_a_row():
    from metricwrap.expr import REDUCERS

    rows = " ".join(s for s, *_ in DECOMPOSE + REFUSE)
    assert all(f"{name}(" in rows for name in REDUCERS), set(REDUCERS)


@pytest.mark.parametrize("source, step, gamma", DECOMPOSE)
def test_the_per_step_reward_sums_to_the_component(source, step, gamma):
    """Σ_t γ′^t r_t over a recorded trajectory is ν itself (L = its length for a mean)."""
    rng = np.random.default_rng(0)
    T = 7
    fields = {
        "reward": rng.normal(size=T),
        "obs": rng.uniform(0.5, 1.0, size=(T, 2)),
        "action": rng.normal(size=(T, 2)),
        "info.a": rng.normal(size=T),
        "info.b": rng.normal(size=T),
        "info.x": rng.normal(size=T),
    }
    nu = NuExpr(source, PARAMS)
    r = decompose(nu).evaluate(fields, length=T)
    assert float(np.sum(gamma ** np.arange(T) * r)) == pytest.approx(nu.evaluate(fields), 1e-12)


def test_a_mean_needs_a_fixed_episode_length():
    spec = load_spec_text(TWO.replace("  max_episode_steps: 20\n", ""))
    # Pendulum-v1 registers a TimeLimit of 200 steps: a bound, not a stated length
    assert fixed_length(spec.env) is None
    assert fixed_length(load_spec_text(TWO).env) == 20
    metric = resolve(spec).metric
    refused = decompositions(metric, fixed_length(spec.env))[1]
    assert "fixed length" in refused.reason and "env.max_episode_steps" in refused.reason
    exact = ExactTerms(metric, decompositions(metric, 20), 20, gamma=0.99)

    class Ep:
        length = 13

    with pytest.raises(RunError, match="upright.*lasted 13 steps.*decompose: learned"):
        exact.check_lengths([Ep()])


TWO = """\
env:
  id: Pendulum-v1
  max_episode_steps: 20
metric:
  components:
    ret: "discounted_sum(reward, 0.99)"
    upright: "mean(obs[0] > 0.9)"
    peak: "max(obs[1])"
  aggregator: "ret / 100 + upright + peak"
  set_size: 2
reward: {hidden_sizes: [8], updates: 2}
outer: {batch_sets: 4, extra_sets: 2, candidates: 0, new_trajectories: 2, replay_capacity: 8,
        initial_trajectories: 4, inner_iterations: 1}
agent: {params: {num_steps: 64, minibatch_size: 32, update_epochs: 1, hidden_sizes: [8]}}
train: {total_steps: 400, eval_every: 400, eval_sets: 1}
"""


def test_hybrid_reward_keeps_nu_order_and_the_fit_sees_exact_nu(tmp_path):
    plan = load_plan_text(TWO)
    assert plan.reward.exact.index == [0, 1] and plan.reward.exact.learned == [2]
    from metricwrap.train.loop import Trainer

    trainer = Trainer(plan, seed=0)
    try:
        trainer.start()
        trainer.runner.reset(0)
        loop = trainer.method.loop
        assert loop.learner.dim == 1 and loop.reward.dim == 3  # r_ψ learns peak only
        rollout = trainer.agent.collect(trainer.runner)
        r = loop.reward.rollout(rollout)
        assert r.shape == (64, 1, 3)
        obs = rollout.obs[:, 0]
        assert torch.equal(r[:, 0, 0], rollout.env_reward[:, 0])  # ret: r_t = reward
        assert torch.equal(r[:, 0, 1], (obs[:, 0] > 0.9).float() / 20)  # upright: / L
        learned = loop.learner.rewards(rollout.obs, rollout.env_actions)
        assert torch.equal(r[..., 2], learned[..., 0])
        fit = loop.fit()
        assert np.isfinite(fit.loss)
        # ρ̂ takes the whole D = 3 vector: [ν_ret, ν_upright, R_ψ]
        assert loop.learner.rho_hat(torch.zeros(5, 3)).shape == (5,)
    finally:
        trainer.close()


PENDULUM = """\
env: {id: Pendulum-v1, max_episode_steps: 50}
metric: {catalog: standard_rl, params: {gamma: 0.99}, set_size: 2}
outer: {candidates: 0, inner_iterations: 1}
agent: {params: {num_steps: 128, minibatch_size: 64, update_epochs: 2, hidden_sizes: [16]}}
train: {total_steps: 1024, eval_every: 256, eval_sets: 1, method: METHOD}
"""


def _rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


def test_fully_decomposed_lr4gpm_trains_exactly_like_ppo(tmp_path):
    """ν = the discounted return, ρ = identity, γ′ = the agent's γ: LR4GPM under auto learns
    nothing and is PPO on the env's reward — the same numbers, and not one env step more."""
    runs = {}
    for method in ("lr4gpm", "ppo"):
        spec = load_spec_text(PENDULUM.replace("METHOD", method))
        result = train(spec, seed=3, run_dir=tmp_path / method, progress=False)
        runs[method] = _rows(result.run_dir)
    auto, ppo = runs["lr4gpm"], runs["ppo"]
    assert len(auto) == len(ppo) == 9
    skip = {"wall_time", "fps", "buffer/added"}
    for a, p in zip(auto, ppo):
        same = {k for k in p if not k.startswith("time/") and k not in skip}
        assert {k: a[k] for k in same} == {k: p[k] for k in same}
    last = auto[-1]
    assert (last["env_steps"], last["steps/train"]) == ("1024", "1024")
    assert (last["steps/random"], last["steps/select"], last["steps/candidate"]) == ("0", "0", "0")
    assert not any(k.startswith("reward/") and k != "reward/learned_mean" for k in last)
    assert float(auto[-1]["metric"]) == float(ppo[-1]["metric"])


def test_nothing_learned_costs_no_fill_and_no_top_up():
    from metricwrap.budget import estimate

    text = PENDULUM.replace("METHOD", "lr4gpm").replace("candidates: 0", "candidates: 2")
    paper = {"outer.candidate_data": "fresh", "outer.selection_budget": None}
    b = estimate(load_plan_text(text, overrides=paper), episode_length=50)
    # no random fill and no 𝔅 top-up: only the candidates' evaluation, 2 × n_η episodes of 50
    assert (b.random_fill, b.iteration) == (0, {"train": 128, "candidate": 256, "select": 200})
    # the default race: no fill either, an allowance of 0.2 / 0.8 of the training steps
    b = estimate(load_plan_text(text), episode_length=50)
    assert (b.random_fill, b.iteration) == (0, {"train": 128, "candidate": 0, "select": 32})


def test_learned_keeps_the_paper_method():
    spec = load_spec_text(PENDULUM.replace("METHOD", "lr4gpm") + "reward: {decompose: learned}\n")
    assert resolve(spec).reward.exact is None


def test_a_backend_without_rollouts_learns_every_component():
    from types import SimpleNamespace

    from metricwrap.loader import resolve_reward
    from metricwrap.methods import LR4GPM, SingleReward

    plan = load_plan_text(TWO)
    spec, metric, config = plan.spec, plan.metric, plan.training.agent_config

    def exact(method, rollouts):
        backend = SimpleNamespace(
            rollouts=rollouts, vector_rewards=True, discount=None, exact_rewards=False
        )
        return resolve_reward(spec, metric, method, backend, config).exact

    assert exact(LR4GPM, True).index == [0, 1]
    assert exact(LR4GPM, False) is None
    assert exact(SingleReward, True) is None


def test_reward_dim_contradicts_auto():
    with pytest.raises(SpecError, match="reward.decompose.*drop reward.dim"):
        load_spec_text(TWO.replace("reward: {", "reward: {dim: 2, "))


def test_describe_names_each_component():
    lines = describe(load_plan_text(TWO), [20, 20, 17])
    assert lines == [
        "reward.decompose: auto (train.method lr4gpm): 2 of 3 ν components exact — r_ψ learns "
        "the other 1",
        "  ret: exact, r_t = reward, discount 0.99",
        "  upright: exact, r_t = (obs[0] > 0.9) / L (L = 20), discount none (a sum)",
        "  peak: learned — max() over time has no per-step reward",
        "  note: upright: ν is a sum but the agent discounts its rewards with γ = 0.99 "
        "(reward.gamma, else the agent's gamma)",
        "  note: ρ̂ is a polynomial fitted over the exact components' ν and r_ψ's returns, so "
        "∇ρ̂ on the exact components is fitted, not ρ's: where they move together over "
        "episodes (time and distance of a drive) the fit cannot split their weights; "
        "known_form (the declared ρ) is advised only once check has tried it",
        "  warning: upright divide by L = 20, but episodes here lasted 17 steps: a run stops at "
        "such an episode (set reward.decompose: learned)",
    ]


def test_describe_advises_the_declared_rho_only_where_it_was_tried():
    # ρ = ret / 100 + upright + peak is finite with a finite gradient everywhere: advised
    plan = load_plan_text(TWO)
    (note,) = [x for x in describe(plan, [20], np.array([[-5.0, 0.5, 1.0]])) if "polynomial" in x]
    assert note.endswith("reward.aggregator.family: known_form keeps the declared ρ")
    # sqrt(max(peak, 0)): its gradient at peak ≤ 0 is not finite — not advised
    rooted = load_plan_text(TWO.replace("+ peak", "+ sqrt(max(peak, 0))"))
    (note,) = [
        x for x in describe(rooted, [20], np.array([[-5.0, 0.5, -1.0]])) if "polynomial" in x
    ]
    assert "ρ or its gradient is not finite at some of these episodes' ν" in note
    assert note.endswith("keep polynomial")


def test_describe_says_nothing_of_a_polynomial_under_the_declared_rho():
    text = TWO.replace("reward: {", "reward: {aggregator: {family: known_form}, ")
    lines = describe(load_plan_text(text), [20, 20])
    assert lines[0].endswith("r_ψ learns the other 1")
    assert not [line for line in lines if "polynomial" in line]


def test_describe_warns_where_exact_rewards_differ_a_hundredfold_in_scale():
    """Per-step scale ≈ |mean ν| / mean length: ret −1200 over 20 steps is 60 a step, upright
    0.5 is 0.025 (2400×); the learned `peak` does not count. 0.6 against 0.025 (24×) is fine."""
    plan = load_plan_text(TWO)
    lines = describe(plan, [20, 20], np.array([[-1200.0, 0.5, 3.0]]))
    (warning,) = [line for line in lines if "100×" in line]
    assert "(ret ~60, upright ~0.025 per step)" in warning
    small = np.array([[-12.0, 0.5, 3.0]])
    assert not [line for line in describe(plan, [20, 20], small) if "100×" in line]
    assert not [line for line in describe(plan, [20, 20]) if "100×" in line]  # no ν: no check


def test_check_prints_the_decomposition():
    proc = subprocess.run(
        [sys.executable, "-m", "metricwrap.cli", "check", "specs/reacher_fairness.yaml",
         "--episodes", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, "COLUMNS": "200"},  # rich wraps at the terminal's width
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "2 of 2 ν components exact — nothing is learned" in proc.stdout
    assert "distance: exact, r_t = info.reward_dist, discount 0.99" in proc.stdout
    assert "control: exact, r_t = info.reward_ctrl, discount 0.99" in proc.stdout


def test_a_hybrid_run_trains_end_to_end(tmp_path):
    # the paper's selection: the one candidate plays n_η episodes (which feed 𝔅)
    paper = {"outer.candidate_data": "fresh", "outer.selection_budget": None}
    spec = load_spec_text(TWO.replace("candidates: 0", "candidates: 1"), overrides=paper)
    result = train(spec, seed=0, run_dir=tmp_path / "hybrid", progress=False)
    last = _rows(result.run_dir)[-1]
    assert np.isfinite(result.final_metric)
    assert last["steps/random"] == "80"  # 4 random episodes of 20 steps: r_ψ still learns peak
    assert float(last["steps/select"]) > 0 and np.isfinite(float(last["reward/loss"]))


def test_check_notes_diversity_without_effect(tmp_path):
    """reward.diversity is a distance between r_ψ's learned components: where r_ψ learns one,
    check says its weight does nothing; where it learns two, or the weight is 0, it says
    nothing."""
    def notes(path, *sets):
        return [
            line
            for line in describe(load_plan(path, dict(s.split("=") for s in sets)))
            if "reward.diversity" in line
        ]

    (note,) = notes("specs/driving.yaml")
    assert "learns one component (lane)" in note and "weight 0.43 has no effect" in note
    assert notes("specs/driving_hybrid.yaml") == []  # safe and lane: two
    assert notes("specs/driving.yaml", "reward.diversity.weight=0") == []
    assert notes("specs/driving_paper.yaml") == []  # learned: four components
    (single,) = notes("specs/driving_paper.yaml", "train.method=single_reward")
    assert "(a single reward)" in single
    assert notes("specs/driving_rg2.yaml") == []  # ppo learns no reward
