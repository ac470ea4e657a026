"""Issue 14's fair search on the driving loop: `metricwrap tune` over one space
(``specs/spaces/driving_space.yaml``: the policy's knobs) with the same trials and steps for
metricwrap's LR4GPM (``specs/driving.yaml``) and for PPO on the best engineered reward at 300k
(RG2, ``specs/driving_rg2.yaml``), then each study's best configuration on fresh seeds at the
target's budget — the tuned seed (0) is not among them.

    .venv/bin/python -m bench.driving_tune --trials 9 --steps 100000      # the studies
    .venv/bin/python -m bench.driving_tune --report                       # their tables
    .venv/bin/python -m bench.driving_tune --confirm --seeds 1,2,3 --confirm-steps 300000

The studies run side by side, each on its share of the cores (``--cpus``, one each on 2), so a
stopped search leaves the two with about as many trials each; rerunning completes them
(`metricwrap tune` resumes a study). The 100k studies' first trials ran in turns of 2 trials a
study at 2 at once (2026-12-22; each folder's ``provenance.jsonl`` lists every command with
its commit, date and machine). Studies under ``bench/runs/driving_tune/<study>-<budget>``;
results ``bench/results/driving_tune_<budget>.md`` and ``bench/results/driving_tune_confirm.md``.

Each study holds the spec's own values as one trial: `metricwrap tune` runs them first in a
new study, and a study begun before it did (the 100k studies of 2026-12-22) gets them as its
next trial, so both studies have the same number of trials and their tables show how far each
search moved from the spec.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bench.compare import ROOT, Method, header, plot_grouped, run_matrix, table
from bench.reproduce import budget
from bench.tune_report import add_spec_trial, run_side_by_side, study_table, tune_command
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


def start(spec: str) -> dict:
    """The spec's own values in the space (the trial `metricwrap tune` runs first).

    >>> start("specs/driving_rg2.yaml")["agent.params.clip_coef"]
    0.4
    """
    point, why = spec_point(load_space(ROOT / SPACE), (ROOT / spec).read_text(), spec)
    if point is None:
        raise SystemExit(f"{spec} lies outside {SPACE}: {why}")
    return point


def search(trials: int, steps: int, cpus: int) -> None:
    each = max(1, cpus // len(STUDIES))
    commands = {}
    for study, (spec, _) in STUDIES.items():
        out = folder(study, steps)
        if (out / "optuna.db").exists():  # begun before `metricwrap tune` ran the spec first
            add_spec_trial(out, start(spec))
        sets = (f"train.total_steps={steps}", f"train.eval_every={EVAL_EVERY}")
        commands[out] = tune_command(spec, SPACE, trials, each, out, sets)
    run_side_by_side(commands)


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
    for study, (spec, title) in STUDIES.items():
        best = folder(study, steps) / "best.yaml"
        if not best.exists():
            raise SystemExit(
                f"{best.relative_to(ROOT)} is missing: run the search first "
                "(`python -m bench.driving_tune --trials N --steps S` completes a stopped one)"
            )
        label = f"{title.split(' (')[0]}, tuned ({Path(spec).name})"
        methods.append(Method(label, str(best.relative_to(ROOT))))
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
    ap.add_argument("--steps", type=int, default=100_000, help="env steps per trial")
    ap.add_argument("--cpus", type=int, default=2, help="cores shared by the studies' runs")
    ap.add_argument("--report", action="store_true", help="only tabulate the studies")
    ap.add_argument("--confirm", action="store_true", help="run each best on fresh seeds")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--confirm-steps", type=int, default=300_000)
    args = ap.parse_args()
    if args.confirm:
        seeds = [int(s) for s in args.seeds.split(",")]
        confirm(args.steps, seeds, args.confirm_steps, args.cpus)
        return
    if not args.report:
        search(args.trials, args.steps, args.cpus)
    report(args.steps)


if __name__ == "__main__":
    main()
