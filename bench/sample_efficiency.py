"""Sample efficiency of LR4GPM, every env step counted: the paper-faithful selection against
metricwrap's default (a race within 20 % of the steps, the winner's episodes reused, every
episode in 𝔅), beside PPO on the true reward, read off the runs that
``bench.reproduce --suite mujoco`` writes under ``bench/runs/reproduce/``.

    .venv/bin/python -m bench.sample_efficiency --budget 300000

For each env: the metric at ``--budget`` env steps (the mean of each seed's last 3 evaluations
at or before it; mean ± s.e. over seeds), as a multiple of PPO's where both are positive and as
a share of PPO's gain over the initial policy (any sign); the env steps each arm needed to
reach 90 % of the way from the initial policy's score to PPO's final score (PPO's full-budget
runs; for a metric that starts near 0 this is about 0.9 × PPO's final); and the shares of the
steps spent on the random fill and on selection at that budget. Runs longer than the budget
are read up to it (their counters are cumulative), so arms run at different budgets compare at
the same steps.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from bench.compare import ROOT, header, mean_se, one_experiment
from bench.reproduce import OUT, budget

ENVS = ("hopper", "halfcheetah", "walker2d", "reacher")
ARMS = (
    ("ppo (true reward)", "ppo"),
    ("lr4gpm (paper selection)", "lr4gpm"),
    ("lr4gpm (metricwrap default)", "lr4gpm-default"),
    ("metricwrap default, decompose: auto (exact reward)", "lr4gpm-default-auto"),
)
#: arms shown only where run: seeds of the default arm run with ``reward.decompose: auto``
OPTIONAL = {"lr4gpm-default-auto"}
RESULT = ROOT / "bench/results/sample_efficiency.md"
SOURCES = [
    "## Curves and raw runs",
    "",
    "The runs are the mujoco suite's (not committed): `.venv/bin/python -m bench.reproduce "
    "--suite mujoco --envs <env> --seeds 3 --steps <budget>` writes them under "
    "`bench/runs/reproduce/<env>-<arm>-<budget>`. Their curves, mean ± s.e. over seeds at each "
    "evaluation: `bench/results/reproduce/mujoco-<env>-<budget>.curves.csv`.",
    "",
]


def runs_of(env: str, arm: str, at: int) -> list[Path]:
    """The finished seeds of one of the arm's sweeps (``<env>-<arm>-<budget>``): of those whose
    runs reach ``at`` steps (else of all), the one with the most finished seeds, the longer on a
    tie — so that a 1M sweep with one seed done does not displace a finished 300k one at 300k."""
    folders = [
        p for p in OUT.glob(f"{env}-{arm}-*") if p.name[len(env) + len(arm) + 2 :][:1].isdigit()
    ]
    sweeps = [
        one_experiment(sorted(p.parent for p in f.glob("base/seed*/outcome.json"))) for f in folders
    ]
    sweeps = [done for done in sweeps if done]
    reaching = [done for done in sweeps if steps_of(done[0]) >= at] or sweeps
    return max(reaching, key=lambda done: (len(done), steps_of(done[0])), default=[])


def rows(run: Path) -> list[dict]:
    with open(run / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


def steps_of(run: Path) -> int:
    return int(rows(run)[-1]["env_steps"])


def curve(run: Path, until: int) -> list[tuple[int, float]]:
    return [
        (int(r["env_steps"]), float(r["metric"]))
        for r in rows(run)
        if r["metric"] and int(r["env_steps"]) <= until
    ]


def shares(run: Path, until: int) -> tuple[float, float, float]:
    """(fill, selection, of which reused) as shares of the steps at the last row ≤ until."""
    last = [r for r in rows(run) if int(r["env_steps"]) <= until][-1]
    pick = lambda key: float(last.get(key) or 0.0)  # noqa: E731 - a column, absent as 0
    total = int(last["env_steps"])
    select = pick("steps/candidate") + pick("steps/select")
    return pick("steps/random") / total, select / total, pick("steps/select_reused") / total


def table(env: str, at: int) -> list[str]:
    arms = {}
    for label, arm in ARMS:
        runs = runs_of(env, arm, at)
        if arm in OPTIONAL and not (runs and steps_of(runs[0]) >= at):
            continue  # an optional arm only where its runs reach the budget
        arms[label] = runs
    ppo = arms["ppo (true reward)"]
    if not ppo or not any(arms.values()):
        return []
    start = float(np.mean([curve(r, 10**12)[0][1] for r in ppo]))
    final = float(np.mean([curve(r, 10**12)[-1][1] for r in ppo]))
    target = start + 0.9 * (final - start)
    out = [
        f"### {env}",
        "",
        f"PPO's final score {final:.3f} (at {steps_of(ppo[0]):,} steps, {len(ppo)} seeds); "
        f"target {target:.3f} (90 % of the way from {start:.3f}).",
        "",
        f"| arm | seeds | run length | metric at {at:,} (last 3) | × PPO's at {at:,} | "
        f"share of PPO's gain at {at:,} | steps to target (mean ± s.e.) | reached | fill | "
        "selection (reused) | fill + selection |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    ppo_at = mean_se([np.mean([m for _, m in curve(r, at)[-3:]]) for r in ppo])[0]

    def ratio(value: float) -> str:  # a ratio of scores means something where both are > 0
        return f"{value / ppo_at:.2f}" if value > 0 and ppo_at > 0 else "—"

    for label, done in arms.items():
        if not done:
            out.append(f"| {label} | 0 | not run | | | | | | | | |")
            continue
        at_budget = mean_se([np.mean([m for _, m in curve(r, at)[-3:]]) for r in done])
        hits = [next((s for s, m in curve(r, 10**12) if m >= target), None) for r in done]
        reached = [h for h in hits if h is not None]
        m, se = mean_se(reached) if reached else (0.0, 0.0)
        fill, select, reused = (float(np.mean(v)) for v in zip(*(shares(r, at) for r in done)))
        out.append(
            f"| {label} | {len(done)} | {steps_of(done[0]):,} | {at_budget[0]:.3f} ± "
            f"{at_budget[1]:.3f} | {ratio(at_budget[0])} | "
            f"{(at_budget[0] - start) / (ppo_at - start):.2f} | "
            + (f"{m:,.0f} ± {se:,.0f}" if reached else "not reached")
            + f" | {len(reached)} of {len(done)} | {fill:.1%} | {select:.1%} ({reused:.1%}) "
            f"| {fill + select:.1%} |"
        )
    return out + [""]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=int, default=1_000_000, help="compare at these env steps")
    ap.add_argument("--envs", default=",".join(ENVS))
    ap.add_argument("--out", type=Path, default=RESULT, help=f"default: {RESULT.name}")
    args = ap.parse_args()
    lines = []
    for env in args.envs.split(","):
        lines += table(env, args.budget)
    command = (
        f".venv/bin/python -m bench.sample_efficiency --budget {args.budget} --envs {args.envs}"
    )
    command += f" --out {args.out}" if args.out != RESULT else ""
    args.out.write_text("\n".join(header("LR4GPM sample efficiency", command) + lines + SOURCES))
    print("\n".join(lines))
    print(f"→ {args.out} ({budget(args.budget)})")


if __name__ == "__main__":
    main()
