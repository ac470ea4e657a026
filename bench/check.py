"""The bench's self-check, run by hand (the test suite does not import ``bench``):

    .venv/bin/python -m bench.check

Every sweep the reproduction suites issue is a valid spec that switches exactly what its name
says; budgets name their folders; the selection probe's arms differ from the default in their
one field; the tune report ranks trials; and the bench modules' docstring examples run. A
failed check raises (a traceback); the last line says how many ran.
"""

from __future__ import annotations

import doctest
import importlib
import json
import math
import sys
import tempfile
from pathlib import Path

from bench.reproduce import ABLATIONS, ESTIMATOR_SPECS, PPO_TABLE, budget, suite
from metricwrap.loader import load_spec
from metricwrap.sweep.commands import _grid
from metricwrap.sweep.grid import configurations

#: bench modules whose docstring examples run here
DOCTESTED = (
    "bench.curves",
    "bench.reproduce",
    "bench.driving_tune",
    "bench.tune_report",
    "bench.iroko_tune",
)


def _resolved(sweep, steps=1000):
    (config,) = configurations(_grid([f"train.total_steps={steps}", *sweep.sets]))
    return load_spec(sweep.spec, config.overrides)


def check_budget_names():
    assert [budget(n) for n in (1_000_000, 60_000, 2_000_000, 1500)] == ["1M", "60k", "2M", "1500"]


def check_every_sweep_resolves():
    for name, envs in (
        ("mujoco", list(PPO_TABLE)),
        ("ablation", []),
        ("ablation-defaults", []),
        ("ablation-diversity", []),
        ("estimators", list(ESTIMATOR_SPECS)),
    ):
        sweeps = suite(name, envs)
        assert len({s.out(1000) for s in sweeps}) == len(sweeps), name
        for s in sweeps:
            assert _resolved(s).train.total_steps == 1000, s.name


def check_ablation_switches_do_what_they_say():
    for name in ("ablation", "ablation-defaults", "ablation-diversity"):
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


def check_defaults_ablations_split_the_variants_by_what_r_psi_learns():
    """At metricwrap's settings: the variants that act through the selection, the sampling and
    the target network on specs/driving.yaml (r_ψ learns one component, where diversity is 0:
    no-reward-diversity is run to show it), the diversity variants on specs/driving_hybrid.yaml
    (two learned components); all eight, each at the default selection."""
    from metricwrap.loader import resolve

    defaults, diversity = suite("ablation-defaults", []), suite("ablation-diversity", [])
    assert {s.label for s in defaults} | {s.label for s in diversity} == set(ABLATIONS)
    for sweeps, learned in ((defaults, ["lane"]), (diversity, ["safe", "lane"])):
        spec = _resolved(sweeps[0])
        assert spec.reward.decompose == "auto" and spec.outer.selection_budget is not None
        assert spec.train.eval_every == 25000
        plan = resolve(spec)
        assert [plan.metric.names[i] for i in plan.reward.exact.learned] == learned
    assert _resolved(suite("ablation", [])[0]).outer.selection_budget is None  # the paper's


def check_mujoco_switches():
    mujoco = {s.name: _resolved(s) for s in suite("mujoco", ["hopper"])}
    assert mujoco["hopper-lr4gpm"].train.method == "lr4gpm"
    assert mujoco["hopper-ppo"].train.method == "ppo"


def check_estimator_arms_differ_only_in_the_advantage():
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


def check_selection_probe_arms_differ_from_the_default_in_their_one_field():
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


def check_selection_probe_heldout_is_the_mean_of_the_last_fits():
    from bench.selection_probe import heldout

    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp)
        rows = ["iteration,reward/heldout"] + [f"{i},{'' if i % 2 else i / 100}" for i in range(30)]
        (run / "metrics.csv").write_text("\n".join(rows) + "\n")
        # the fits at even iterations 0.00 ... 0.28; the last 10 of them are 0.10 ... 0.28
        assert math.isclose(heldout(run), 0.19)
        assert math.isclose(heldout(run, last=2), 0.27)
        (run / "metrics.csv").write_text("iteration,reward/heldout\n0,\n1,\n")
        assert heldout(run) is None  # nothing learned (decompose: auto on a decomposable ν)


def _trial(folder, name, objective, values, curve, status="done"):
    run = folder / name / "seed0"
    run.mkdir(parents=True)
    rows = ["iteration,env_steps,metric"] + [f"{i},{s},{m}" for i, (s, m) in enumerate(curve)]
    (run / "metrics.csv").write_text("\n".join(rows) + "\n")
    overrides = {"train.total_steps": 1000, "train.eval_every": 500, **values}
    outcome = {"status": status, "overrides": overrides, "objective": objective,
               "final": curve[-1][1], "error": None if status == "done" else "boom"}  # fmt: skip
    (run / "outcome.json").write_text(json.dumps(outcome))


def check_study_table_ranks_trials_and_names_the_stopped():
    from bench.tune_report import study_table

    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp)
        _trial(study, "trial0000", 0.25, {"agent.params.learning_rate": 1e-4},
               [(0, 0.1), (500, 0.5), (1000, 0.2)])  # fmt: skip
        _trial(study, "trial0001", 0.75, {"agent.params.learning_rate": 3e-4},
               [(0, 0.1), (500, 0.7), (1000, 0.8)])  # fmt: skip
        stopped = study / "trial0002" / "seed0"
        stopped.mkdir(parents=True)
        (stopped / "metrics.csv").write_text("iteration,env_steps,metric\n0,0,0.1\n1,256,\n")
        lines = study_table(study, "s.yaml", "a study")
        assert lines[0] == "## a study"
        assert "2 trials, one seed (0) each, 1,000 env steps, an evaluation every 500" in lines[2]
        assert lines[4] == "| trial | learning_rate | objective | final | peak (at steps) |"
        assert lines[6] == "| trial0001 | 0.0003 | 0.7500 | 0.8000 | 0.8000 (1,000) |"
        assert lines[7] == "| trial0000 | 0.0001 | 0.2500 | 0.2000 | 0.5000 (500) |"
        assert (
            lines[9] == "Stopped before they finished, not in the table: trial0002 (256 env steps)."
        )
        start = {"agent.params.learning_rate": 1e-4}  # the spec's own values name their trial
        marked = study_table(study, "s.yaml", "a study", start=start)
        assert marked[7] == "| trial0000 (the spec) | 0.0001 | 0.2500 | 0.2000 | 0.5000 (500) |"
        assert marked[6] == lines[6]
        assert lines[2].endswith("Objective: the mean of the last 3 evaluations.")  # no provenance
        entries = [("b4c6e93", "2026-12-22 15:05 UTC"), ("b4c6e93", "2026-12-22 15:15 UTC"),
                   ("5c82522", "2026-12-24 10:06 UTC")]  # fmt: skip
        (study / "provenance.jsonl").write_text(
            "".join(
                json.dumps({"commit": c, "date": d, "command": "tune"}) + "\n" for c, d in entries
            )
        )
        assert study_table(study, "s.yaml", "a study")[2].endswith(
            "evaluations. Run at b4c6e93 (2026-12-22 15:05 UTC), 5c82522 (2026-12-24 10:06 UTC): "
            "each command in `provenance.jsonl`."
        )


def check_docstring_examples_run():
    for name in DOCTESTED:
        result = doctest.testmod(importlib.import_module(name))
        assert result.attempted > 0 and result.failed == 0, name


def main() -> None:
    checks = [(n, f) for n, f in globals().items() if n.startswith("check_") and callable(f)]
    for name, check in checks:
        check()
        print(f"ok  {name}")
    print(f"{len(checks)} checks passed")


if __name__ == "__main__":
    sys.exit(main())
