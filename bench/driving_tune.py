"""Issue 14's fair search on the driving loop: `metricwrap tune` over one space
(``specs/spaces/driving_space.yaml``: the policy's knobs) with the same trials and steps for
metricwrap's LR4GPM (``specs/driving.yaml``) and for PPO on the best engineered reward at 300k
(RG2, ``specs/driving_rg2.yaml``), then each study's best configuration on fresh seeds at the
target's budget — the tuned seed (0) is not among them.

    .venv/bin/python -m bench.driving_tune --trials 8 --steps 100000      # the studies
    .venv/bin/python -m bench.driving_tune --report                       # their tables
    .venv/bin/python -m bench.driving_tune --confirm --seeds 1,2,3 --confirm-steps 300000

The studies run in turn, ``--stage`` trials at a time (both studies to 2, then both to 4, …),
so that a stopped search leaves the two with as many trials each; rerunning completes them
(`metricwrap tune` resumes a study). Studies under ``bench/runs/driving_tune/<study>-<budget>``
(each with a ``provenance.jsonl``: commit, date, machine, command); results
``bench/results/driving_tune_<budget>.md`` and ``bench/results/driving_tune_confirm.md``.

Each study holds the spec's own values as one trial: `metricwrap tune` runs them first in a
new study, and a study begun before it did (the 100k studies of 2026-12-22) gets them as its
next trial, so both studies have the same number of trials and their tables show how far each
search moved from the spec.
"""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

from bench.compare import ROOT, Method, header, plot_grouped, run_matrix, table
from bench.reproduce import budget, record_start
from bench.tune_report import study_table
from metricwrap.sweep.space import load_space, spec_point

SPACE = "specs/spaces/driving_space.yaml"
STUDIES = {
    "lr4gpm": ("specs/driving.yaml", "metricwrap's LR4GPM (specs/driving.yaml)"),
    "ppo_rg2": ("specs/driving_rg2.yaml", "PPO on RG2 (specs/driving_rg2.yaml)"),
}
TUNE = ROOT / "bench/runs/driving_tune"
EVAL_EVERY = 25_000


def folder(study: str, steps: int) -> Path:
    return TUNE / f"{study}-{budget(steps)}"


def stages(trials: int, stage: int) -> list[int]:
    """The trial counts the studies are brought to in turn.

    >>> stages(8, 2), stages(5, 2), stages(3, 8)
    ([2, 4, 6, 8], [2, 4, 5], [3])
    """
    return sorted({*range(stage, trials, stage), trials})


def start(spec: str) -> dict:
    """The spec's own values in the space (the trial `metricwrap tune` runs first).

    >>> start("specs/driving_rg2.yaml")["agent.params.clip_coef"]
    0.4
    """
    point, why = spec_point(load_space(ROOT / SPACE), (ROOT / spec).read_text(), spec)
    if point is None:
        raise SystemExit(f"{spec} lies outside {SPACE}: {why}")
    return point


def add_spec_trial(out: Path, spec: str) -> None:
    """Queue the spec's own values in a study begun without them (as its next trial)."""
    if not (out / "optuna.db").exists():
        return  # a new study: `metricwrap tune` runs them first
    import optuna

    study = optuna.load_study(study_name="metricwrap", storage=f"sqlite:///{out / 'optuna.db'}")
    if not any(t.user_attrs.get("origin") == "spec" for t in study.trials):
        study.enqueue_trial(start(spec), user_attrs={"origin": "spec"})


def search(trials: int, stage: int, steps: int, concurrent: int) -> None:
    for study, (spec, _) in STUDIES.items():
        add_spec_trial(folder(study, steps), spec)
    for upto in stages(trials, stage):
        for study, (spec, _) in STUDIES.items():
            out = folder(study, steps)
            cmd = [
                str(ROOT / ".venv/bin/metricwrap"),
                "tune",
                spec,
                "--space",
                SPACE,
                "--trials",
                str(upto),
                "--max-concurrent",
                str(concurrent),
                "--num-cpus",
                str(concurrent),
                "--out",
                str(out),
                "--set",
                f"train.total_steps={steps}",
                "--set",
                f"train.eval_every={EVAL_EVERY}",
            ]
            record_start(out, cmd)
            subprocess.run(cmd, cwd=ROOT, check=True)


def report(steps: int) -> None:
    lines = header(
        "Driving loop: the fair search (metricwrap tune) — LR4GPM vs PPO on RG2",
        f".venv/bin/python -m bench.driving_tune --report --steps {steps}",
    )
    lines += [
        f"One space for both (`{SPACE}`), the same trials and env steps (every step counted). "
        "Each evaluation: the spec's 5 sets of 5 fresh episodes.",
        "",
    ]
    for study, (spec, title) in STUDIES.items():
        lines += study_table(folder(study, steps), SPACE, title, start=start(spec))
    out = ROOT / f"bench/results/driving_tune_{budget(steps)}.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def confirm(steps: int, seeds: list[int], confirm_steps: int, workers: int) -> None:
    methods = []
    for study, (_, title) in STUDIES.items():
        best = folder(study, steps) / "best.yaml"
        if not best.exists():
            raise SystemExit(
                f"{best.relative_to(ROOT)} is missing: run the search first "
                "(`python -m bench.driving_tune --trials N --steps S` completes a stopped one)"
            )
        methods.append(Method(f"{title}, tuned", str(best.relative_to(ROOT))))
    out = TUNE / f"confirm-{budget(confirm_steps)}"
    grouped = run_matrix(methods, seeds, confirm_steps, out, workers)
    plot = ROOT / "bench/results/driving_tune_confirm.png"
    plot_grouped(grouped, plot, "Driving loop, each study's best on fresh seeds", {})
    command = (
        f".venv/bin/python -m bench.driving_tune --confirm --steps {steps} --seeds "
        f"{','.join(map(str, seeds))} --confirm-steps {confirm_steps}"
    )
    lines = header("Driving loop: each study's best configuration on fresh seeds", command)
    lines += [
        f"Runs: `{out.relative_to(ROOT)}`; seeds {seeds} (the studies tuned on seed 0) at "
        f"{confirm_steps:,} env steps, every step counted.",
        "",
        *(f"- `{m.label}`: `{m.spec}`" for m in methods),
        "",
        "Final evaluation:",
        "",
        *table(grouped),
        "",
        "Mean of the last 3 evaluations:",
        "",
        *table(grouped, last=3),
        "",
        f"![curves]({plot.name})",
        "",
    ]
    (ROOT / "bench/results/driving_tune_confirm.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=8, help="trials per study")
    ap.add_argument("--stage", type=int, default=2, help="trials per study per turn")
    ap.add_argument("--steps", type=int, default=100_000, help="env steps per trial")
    ap.add_argument("--max-concurrent", type=int, default=2)
    ap.add_argument("--report", action="store_true", help="only tabulate the studies")
    ap.add_argument("--confirm", action="store_true", help="run each best on fresh seeds")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--confirm-steps", type=int, default=300_000)
    args = ap.parse_args()
    if args.confirm:
        seeds = [int(s) for s in args.seeds.split(",")]
        confirm(args.steps, seeds, args.confirm_steps, args.max_concurrent)
        return
    if not args.report:
        search(args.trials, args.stage, args.steps, args.max_concurrent)
    report(args.steps)


if __name__ == "__main__":
    main()
