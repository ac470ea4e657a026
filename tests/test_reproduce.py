"""The reproduction suites (bench/reproduce.py): every sweep they issue is a valid spec that
switches exactly what its name says, and budgets name their folders."""

from __future__ import annotations

import json

import pytest

from bench.reproduce import ESTIMATOR_SPECS, PPO_TABLE, budget, suite
from metricwrap.loader import load_spec
from metricwrap.sweep.commands import _grid
from metricwrap.sweep.grid import configurations


def _resolved(sweep, steps=1000):
    (config,) = configurations(_grid([f"train.total_steps={steps}", *sweep.sets]))
    return load_spec(sweep.spec, config.overrides)


def test_budget_names():
    assert [budget(n) for n in (1_000_000, 60_000, 2_000_000, 1500)] == ["1M", "60k", "2M", "1500"]


@pytest.mark.parametrize(
    "name,envs",
    [
        ("mujoco", list(PPO_TABLE)),
        ("ablation", []),
        ("ablation-defaults", []),
        ("ablation-diversity", []),
        ("estimators", list(ESTIMATOR_SPECS)),
    ],
)
def test_every_sweep_resolves(name, envs):
    sweeps = suite(name, envs)
    assert len({s.out(1000) for s in sweeps}) == len(sweeps)
    for s in sweeps:
        assert _resolved(s).train.total_steps == 1000


@pytest.mark.parametrize("name", ["ablation", "ablation-defaults", "ablation-diversity"])
def test_switches_do_what_they_say(name):
    ab = {s.label: _resolved(s).model_dump() for s in suite(name, [])}
    full = ab["full"]
    assert full["outer"]["candidates"] > 0 and full["outer"]["extra_sets"] > 0
    assert full["reward"]["diversity"]["weight"] > 0 and full["reward"]["use_target"]
    assert full["reward"]["diversity"]["distance"] == "l2"
    diversity = full["reward"]["diversity"]
    switched = {
        "no-optimistic-update": ("outer", "candidates", 0),
        "no-optimistic-sampling": ("outer", "extra_sets", 0),
        "no-reward-diversity": ("reward", "diversity", {**diversity, "weight": 0}),
        "no-target-network": ("reward", "use_target", False),
        **{
            f"diversity-{d}": ("reward", "diversity", {**diversity, "distance": d})
            for d in ("wasserstein", "kl", "js")
        },
    }
    assert set(ab) - {"full"} <= set(switched)
    if name == "ablation":
        assert set(ab) - {"full"} == set(switched)  # the paper's eight
    for label in set(ab) - {"full"}:
        section, field, value = switched[label]
        doc = ab[label]
        assert doc[section][field] == value != full[section][field], label
        doc[section][field] = full[section][field]
        assert doc == full, label  # nothing else differs from the full method


def test_defaults_ablations_split_the_variants_by_what_r_psi_learns():
    """At metricwrap's settings: the variants that act through the selection, the sampling and
    the target network on specs/driving.yaml (r_ψ learns one component, where diversity is 0:
    no-reward-diversity is run to show it), the diversity variants on specs/driving_hybrid.yaml
    (two learned components); all eight, each at the default selection."""
    from bench.reproduce import ABLATIONS
    from metricwrap.plan import Plan

    defaults, diversity = suite("ablation-defaults", []), suite("ablation-diversity", [])
    assert {s.label for s in defaults} | {s.label for s in diversity} == set(ABLATIONS)
    for sweeps, learned in ((defaults, ["lane"]), (diversity, ["safe", "lane"])):
        spec = _resolved(sweeps[0])
        assert spec.reward.decompose == "auto" and spec.outer.selection_budget is not None
        assert spec.train.eval_every == 25000
        plan = Plan.of(spec)
        assert [plan.metric.names[i] for i in plan.exact.learned] == learned
    assert _resolved(suite("ablation", [])[0]).outer.selection_budget is None  # the paper's


def test_diversity_is_zero_for_one_learned_component():
    import torch

    from metricwrap.reward import diversity

    one = torch.randn(16, 1, requires_grad=True)
    for distance in ("l2", "wasserstein", "kl", "js"):
        assert float(diversity(one, distance)) == 0.0
    two = torch.tensor([[0.0, 1.0], [1.0, 3.0]])
    assert float(diversity(two, "l2")) == pytest.approx(((1 + 4) / 2) / (0.5 + 5))


def test_switches_mujoco():
    mujoco = {s.name: _resolved(s) for s in suite("mujoco", ["hopper"])}
    assert mujoco["hopper-lr4gpm"].train.method == "lr4gpm"
    assert mujoco["hopper-ppo"].train.method == "ppo"


def test_estimator_arms_differ_only_in_the_advantage():
    sweeps = suite("estimators", list(ESTIMATOR_SPECS))
    for chain, paper in zip(sweeps[::2], sweeps[1::2]):
        a, b = _resolved(chain).model_dump(), _resolved(paper).model_dump()
        assert a["agent"]["params"].get("advantage", "chain_rule") == "chain_rule"
        assert b["agent"]["params"]["advantage"] == "paper"
        b["agent"]["params"].pop("advantage")
        a["agent"]["params"].pop("advantage", None)
        assert a == b
        # a non-affine ρ̂: where the two estimators are one function the study says nothing
        assert a["reward"]["aggregator"]["family"] == "polynomial"


def test_selection_probe_arms_differ_from_the_default_in_their_one_field():
    from bench.selection_probe import ARMS, Probe
    from metricwrap.spec import OuterSpec

    def resolved(probe, arm):
        (config,) = configurations(_grid(list(probe.sets(arm))))
        return load_spec(f"specs/{probe.env}.yaml", config.overrides).model_dump()

    probe = Probe("halfcheetah", "auto", 1000)
    default = resolved(probe, "default")
    fields = OuterSpec.model_fields
    for name in ("candidate_data", "selection_budget", "selection_reuse", "candidate_episodes"):
        assert default["outer"][name] == fields[name].default  # the spec's Algorithm 1 undone
    assert default["reward"]["decompose"] == "auto" and default["train"]["total_steps"] == 1000
    changed = {"cand1": ("outer", "candidates", 1), "cand0": ("outer", "candidates", 0),
               "noreuse": ("outer", "selection_reuse", False),
               "rrd": ("reward", "fit_loss", "rrd")}  # fmt: skip
    assert set(changed) == set(ARMS) - {"default"}
    for arm, (section, field, value) in changed.items():
        doc = resolved(probe, arm)
        assert doc[section][field] == value != default[section][field]
        doc[section][field] = default[section][field]
        assert doc == default, arm
    learned = resolved(Probe("hopper", "learned", 1000), "default")
    assert learned["reward"]["decompose"] == "learned"


def test_selection_probe_heldout_is_the_mean_of_the_last_fits(tmp_path):
    from bench.selection_probe import heldout

    rows = ["iteration,reward/heldout"] + [f"{i},{'' if i % 2 else i / 100}" for i in range(30)]
    (tmp_path / "metrics.csv").write_text("\n".join(rows) + "\n")
    # the fits at even iterations 0.00 ... 0.28; the last 10 of them are 0.10 ... 0.28
    assert heldout(tmp_path) == pytest.approx(0.19)
    assert heldout(tmp_path, last=2) == pytest.approx(0.27)
    (tmp_path / "metrics.csv").write_text("iteration,reward/heldout\n0,\n1,\n")
    assert heldout(tmp_path) is None  # nothing learned (decompose: auto on a decomposable ν)


@pytest.mark.parametrize(
    "module", ["bench.reproduce", "bench.driving_tune", "bench.tune_report", "bench.iroko_tune"]
)
def test_bench_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module))
    assert result.attempted > 0 and result.failed == 0


def _trial(folder, name, objective, values, curve, status="done"):
    import json

    run = folder / name / "seed0"
    run.mkdir(parents=True)
    rows = ["iteration,env_steps,metric"] + [f"{i},{s},{m}" for i, (s, m) in enumerate(curve)]
    (run / "metrics.csv").write_text("\n".join(rows) + "\n")
    overrides = {"train.total_steps": 1000, "train.eval_every": 500, **values}
    outcome = {"status": status, "overrides": overrides, "objective": objective,
               "final": curve[-1][1], "error": None if status == "done" else "boom"}  # fmt: skip
    (run / "outcome.json").write_text(json.dumps(outcome))


def test_study_table_ranks_trials_and_names_the_stopped(tmp_path):
    from bench.tune_report import study_table

    _trial(tmp_path, "trial0000", 0.25, {"agent.params.learning_rate": 1e-4},
           [(0, 0.1), (500, 0.5), (1000, 0.2)])  # fmt: skip
    _trial(tmp_path, "trial0001", 0.75, {"agent.params.learning_rate": 3e-4},
           [(0, 0.1), (500, 0.7), (1000, 0.8)])  # fmt: skip
    stopped = tmp_path / "trial0002" / "seed0"
    stopped.mkdir(parents=True)
    (stopped / "metrics.csv").write_text("iteration,env_steps,metric\n0,0,0.1\n1,256,\n")
    lines = study_table(tmp_path, "s.yaml", "a study")
    assert lines[0] == "## a study"
    assert "2 trials, one seed (0) each, 1,000 env steps, an evaluation every 500" in lines[2]
    assert lines[4] == "| trial | learning_rate | objective | final | peak (at steps) |"
    assert lines[6] == "| trial0001 | 0.0003 | 0.7500 | 0.8000 | 0.8000 (1,000) |"
    assert lines[7] == "| trial0000 | 0.0001 | 0.2500 | 0.2000 | 0.5000 (500) |"
    assert lines[9] == "Stopped before they finished, not in the table: trial0002 (256 env steps)."
    start = {"agent.params.learning_rate": 1e-4}  # the spec's own values name their trial
    marked = study_table(tmp_path, "s.yaml", "a study", start=start)
    assert marked[7] == "| trial0000 (the spec) | 0.0001 | 0.2500 | 0.2000 | 0.5000 (500) |"
    assert marked[6] == lines[6]
    assert lines[2].endswith("Objective: the mean of the last 3 evaluations.")  # no provenance
    entries = [("b4c6e93", "2026-12-22 15:05 UTC"), ("b4c6e93", "2026-12-22 15:15 UTC"),
               ("5c82522", "2026-12-24 10:06 UTC")]  # fmt: skip
    (tmp_path / "provenance.jsonl").write_text(
        "".join(json.dumps({"commit": c, "date": d, "command": "tune"}) + "\n" for c, d in entries)
    )
    assert study_table(tmp_path, "s.yaml", "a study")[2].endswith(
        "evaluations. Run at b4c6e93 (2026-12-22 15:05 UTC), 5c82522 (2026-12-24 10:06 UTC): "
        "each command in `provenance.jsonl`."
    )
