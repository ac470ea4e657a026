"""Reproduce the paper's claims through `metricwrap sweep` (resumable), then aggregate.

    .venv/bin/python -m bench.reproduce --suite mujoco --envs hopper --seeds 3 --steps 1000000
    .venv/bin/python -m bench.reproduce --suite ablation --seeds 3 --steps 60000
    .venv/bin/python -m bench.reproduce --suite estimators --envs iroko --seeds 3 --steps 100000
    .venv/bin/python -m bench.reproduce --suite mujoco --envs walker2d --only walker2d-ppo ...
    .venv/bin/python -m bench.reproduce --suite ablation --steps 60000 --aggregate
    .venv/bin/python -m bench.reproduce --suite ablation-defaults --seeds 8 --steps 75000
    .venv/bin/python -m bench.reproduce --suite ablation-diversity --seeds 8 --steps 75000

Every suite is a list of sweeps (a spec, fixed `--set` values, seeds); each sweep's folder is
`bench/runs/reproduce/<name>-<budget>`; re-running a suite resumes it (finished trials are
kept; `metricwrap sweep` refuses a folder whose runs had other settings). Two invocations may
run different sweeps at once (`--only`). Each invocation then aggregates its suite: per group,
a table (final evaluation and mean of the last 3, mean ± s.e. over seeds, at the env steps the
runs reached, every env step counted) and a learning-curve PNG under
`bench/results/reproduce/`, with the commit each sweep was started at.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.compare import ROOT, curve, final_metrics, header, one_experiment

OUT = ROOT / "bench/runs/reproduce"
RESULTS = ROOT / "bench/results/reproduce"
PROVENANCE = "provenance.jsonl"
MEASURED = ("agents", "metrics", "metricwrap", "specs", "bench/*.py")

# PPO on the true reward: the paper's standard-PPO table, per env
PPO_TABLE = {
    "hopper": {
        "learning_rate": 0.0005,
        "num_steps": 1024,
        "minibatch_size": 64,
        "gae_lambda": 0.99,
        "clip_coef": 0.2,
        "ent_coef": 0.000001,
    },
    "halfcheetah": {
        "learning_rate": 0.0003,
        "num_steps": 2048,
        "minibatch_size": 64,
        "gamma": 0.99,
        "gae_lambda": 0.99,
        "clip_coef": 0.4,
        "ent_coef": 0.001,
    },
    "reacher": {
        "learning_rate": 0.0005,
        "num_steps": 2048,
        "minibatch_size": 64,
        "gae_lambda": 0.999,
        "clip_coef": 0.2,
        "ent_coef": 0.001,
    },
    "walker2d": {
        "learning_rate": 0.0003,
        "num_steps": 2048,
        "minibatch_size": 128,
        "hidden_sizes": [32, 32],
        "gamma": 0.99,
        "gae_lambda": 0.99,
        "clip_coef": 0.2,
        "ent_coef": 0.000001,
    },
}
ABLATIONS = {
    "full": (),
    "no-optimistic-update": ("outer.candidates=0",),
    "no-optimistic-sampling": ("outer.extra_sets=0",),
    "no-reward-diversity": ("reward.diversity.weight=0",),
    "no-target-network": ("reward.use_target=false",),
    "diversity-wasserstein": ("reward.diversity.distance=wasserstein",),
    "diversity-kl": ("reward.diversity.distance=kl",),
    "diversity-js": ("reward.diversity.distance=js",),
}

# The ablation at metricwrap's settings (specs/driving.yaml: time, distance and safe exact, r_ψ
# learns the lane offset; candidates raced within 20 % of the steps). Its runs plateau from ~75k
# steps (0.75-0.77 at 75-79k, 0.67-0.82 after, in its 300k runs). Evaluations every 25k steps:
# the tables read the final one, at the plateau; the others cost time.
DEFAULTS_ABLATION_SETS = ("train.eval_every=25000",)
# Reward diversity acts between r_ψ's learned components, and is 0 where it learns one
# (metricwrap.reward.diversity): on specs/driving.yaml its four variants are the full method bit
# for bit (no-reward-diversity is run there to show it). They are run on specs/driving_hybrid.yaml,
# the same settings with safe left to r_ψ too (two learned components).
DIVERSITY = ("no-reward-diversity", "diversity-wasserstein", "diversity-kl", "diversity-js")
ACTING = ("full", "no-optimistic-update", "no-optimistic-sampling", "no-target-network")

# the ablation figure's panels, as in the paper (full LR4GPM, L2 diversity, in each)
PANELS = {
    "driving-ablation": {
        "optimistic": ["full", "no-optimistic-update", "no-optimistic-sampling"],
        "diversity-target": ["full", "no-reward-diversity", "no-target-network"],
        "distances": ["full", "diversity-wasserstein", "diversity-kl", "diversity-js"],
    },
    "driving-defaults-ablation": {
        "optimistic": ["full", "no-optimistic-update", "no-optimistic-sampling"],
        "diversity-target": ["full", "no-reward-diversity", "no-target-network"],
    },
    "driving-hybrid-diversity": {
        "diversity": ["full", "no-reward-diversity"],
        "distances": ["full", "diversity-wasserstein", "diversity-kl", "diversity-js"],
    },
}


@dataclass(frozen=True)
class Sweep:
    name: str
    spec: str
    sets: tuple[str, ...] = ()
    group: str = ""  # the sweeps drawn in one figure and one table
    label: str = ""  # the curve's name there

    def out(self, steps: int) -> Path:
        """``bench/runs/reproduce/<name>-<budget>``: two budgets never share a folder, and
        two suites asking for the same runs (the driving ablation's full LR4GPM is the
        estimator study's chain-rule arm) share one."""
        return OUT / f"{self.name}-{budget(steps)}"


def budget(steps: int) -> str:
    """1000000 → '1M', 60000 → '60k'."""
    if steps % 1_000_000 == 0:
        return f"{steps // 1_000_000}M"
    if steps % 1000 == 0:
        return f"{steps // 1000}k"
    return str(steps)


def ppo_sets(env: str) -> tuple[str, ...]:
    params = dict(PPO_TABLE[env])
    params.setdefault("critic_learning_rate", params["learning_rate"])
    return ("train.method=ppo",) + tuple(
        f"agent.params.{k}={json.dumps(v)}" for k, v in params.items()
    )


def default_selection_sets() -> tuple[str, ...]:
    """``--set`` values restoring metricwrap's defaults for the selection block the MuJoCo
    specs carry (Algorithm 1's): the LR4GPM "metricwrap default" arm, read off the spec model
    so it always is the default."""
    from metricwrap.spec import OuterSpec

    fields = OuterSpec.model_fields
    names = ("candidate_data", "selection_budget", "selection_reuse", "candidate_episodes")
    sets = tuple(f"outer.{n}={json.dumps(fields[n].default)}" for n in names)
    return sets + ("outer.initial_trajectories=null",)


PAPER = "agent.params.advantage=paper"
# study → (spec, the chain-rule arm's sweep, its fixed --set values). specs/reacher.yaml learns
# an affine ρ̂ (known_form; ρ is the identity), for which the two estimators are the same
# function: the study runs Reacher with the paper's quadratic ρ̂. At the paper's Iroko settings
# no policy moves in 100k steps; iroko-lr3e-4 (actor lr 3e-4, initial σ 0.2) is a regime where
# it does. (Both on specs/iroko_paper.yaml, the spec these studies ran as specs/iroko.yaml.)
ESTIMATOR_STUDIES = {
    "reacher": ("reacher", "reacher-polynomial-lr4gpm", ("reward.aggregator.family=polynomial",)),
    "iroko": ("iroko_paper", "iroko-lr4gpm", ()),
    "iroko-lr3e-4": (
        "iroko_paper",
        "iroko-lr3e-4-lr4gpm",
        ("agent.params.learning_rate=0.0003", "agent.params.init_log_std=-1.6"),
    ),
    "driving": ("driving_paper", "driving-lr4gpm", ()),
}
ESTIMATOR_SPECS = tuple(ESTIMATOR_STUDIES)


def suite(name: str, envs: list[str]) -> list[Sweep]:
    if name == "mujoco":
        return [
            s
            for env in envs
            for s in (
                Sweep(f"{env}-lr4gpm", f"specs/{env}.yaml", (), env, "lr4gpm"),
                Sweep(f"{env}-ppo", f"specs/{env}.yaml", ppo_sets(env), env, "ppo (true reward)"),
                Sweep(
                    f"{env}-lr4gpm-default",
                    f"specs/{env}.yaml",
                    default_selection_sets(),
                    env,
                    "lr4gpm (metricwrap default)",
                ),
            )
        ]
    if name == "ablation":
        return [
            Sweep(
                "driving-lr4gpm" if k == "full" else f"driving-{k}",
                "specs/driving_paper.yaml",
                v,
                "driving-ablation",
                k,
            )
            for k, v in ABLATIONS.items()
        ]
    if name == "ablation-defaults":
        return [
            Sweep(
                f"driving-defaults-{k}",
                "specs/driving.yaml",
                DEFAULTS_ABLATION_SETS + ABLATIONS[k],
                "driving-defaults-ablation",
                k,
            )
            for k in (*ACTING, "no-reward-diversity")
        ]
    if name == "ablation-diversity":
        return [
            Sweep(
                f"driving-hybrid-{k}",
                "specs/driving_hybrid.yaml",
                DEFAULTS_ABLATION_SETS + ABLATIONS[k],
                "driving-hybrid-diversity",
                k,
            )
            for k in ("full", *DIVERSITY)
        ]
    if name == "estimators":
        # chain_rule is the default advantage: its arm is the plain LR4GPM sweep
        sweeps = []
        for study in envs:
            if study not in ESTIMATOR_STUDIES:
                raise SystemExit(
                    f"--envs: no estimator study {study!r} ({', '.join(ESTIMATOR_STUDIES)})"
                )
            spec, base, sets = ESTIMATOR_STUDIES[study]
            group, path = f"{study}-estimators", f"specs/{spec}.yaml"
            sweeps += [
                Sweep(base, path, sets, group, "chain_rule"),
                Sweep(f"{base}-paper", path, (*sets, PAPER), group, "paper"),
            ]
        return sweeps
    raise SystemExit(
        f"unknown suite {name!r} (mujoco, ablation, ablation-defaults, ablation-diversity, "
        "estimators)"
    )


def run(sweep: Sweep, seeds: int, steps: int, concurrent: int) -> None:
    out = sweep.out(steps)
    cmd = [
        str(ROOT / ".venv/bin/metricwrap"),
        "sweep",
        sweep.spec,
        "--seeds",
        str(seeds),
        "--out",
        str(out),
        "--max-concurrent",
        str(concurrent),
        "--set",
        f"train.total_steps={steps}",
    ]
    for s in sweep.sets:
        cmd += ["--set", s]
    if out.exists():
        cmd.append("--resume")  # refused if its finished trials had other --set values
    if len(seed_runs(sweep, steps)) < seeds:
        record_start(out, cmd)
    subprocess.run(cmd, cwd=ROOT, check=True)


def record_start(out: Path, cmd: list[str]) -> None:
    """Append (commit, date, machine, command) to the sweep's ``provenance.jsonl``: the code
    its runs were made with, whatever commit later aggregates them."""
    from bench.provenance import git_commit, machine

    out.mkdir(parents=True, exist_ok=True)
    entry = {
        "commit": git_commit(*MEASURED),
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "machine": machine(),
        "command": " ".join(c.replace(str(ROOT) + "/", "") for c in cmd),
    }
    with open(out / PROVENANCE, "a") as fh:
        fh.write(json.dumps(entry) + "\n")


def provenance(sweep: Sweep, steps: int) -> list[dict]:
    path = sweep.out(steps) / PROVENANCE
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def seed_runs(sweep: Sweep, steps: int) -> list[Path]:
    """The sweep's finished seeds (those with an outcome), in seed order."""
    done = sweep.out(steps).glob("base/seed*/outcome.json")
    return one_experiment(sorted((p.parent for p in done), key=lambda p: int(p.name[4:])))


def mean_se(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def difference(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    """a − b of two (mean, s.e.) of independent samples, ± √(s.e.ₐ² + s.e.ᵦ²).

    >>> difference((0.75, 0.03), (0.5, 0.04))
    (0.25, 0.05)
    """
    return a[0] - b[0], float(np.hypot(a[1], b[1]))


def paired(a: dict[str, float], b: dict[str, float]) -> tuple[float, float, int] | None:
    """The mean of a − b over the seeds both have, ± its s.e., and how many seeds: runs of one
    seed share their initial networks, random fill and first episodes, so their difference
    carries less of the seed's luck than two independent means do. None under 2 seeds.

    >>> paired({"seed0": 0.5, "seed1": 0.75, "seed2": 0.25}, {"seed0": 0.25, "seed1": 0.5})
    (0.25, 0.0, 2)
    >>> paired({"seed0": 0.5}, {"seed0": 0.25}) is None
    True
    """
    common = sorted(set(a) & set(b))
    if len(common) < 2:
        return None
    m, se = mean_se([a[k] - b[k] for k in common])
    return m, se, len(common)


def show(m: tuple[float, float]) -> str:
    return f"{m[0]:.3f} ± {m[1]:.3f}"


def aggregate(sweeps: list[Sweep], steps: int) -> list[str]:
    """One table per group (final evaluation and mean of the last 3, mean ± s.e. over seeds;
    the differences of both from the group's first sweep, ± the s.e. of a difference,
    √(s.e.₁² + s.e.₂²), and of the final paired by seed (:func:`paired`); env steps and wall
    time per run) and learning-curve PNGs (one per panel of :data:`PANELS`, else one per
    group) under ``bench/results/reproduce/``; returns the markdown."""
    from bench.compare import env_steps, final_metrics
    from metricwrap.plot import plot_runs

    lines: list[str] = []
    groups: dict[str, list[Sweep]] = {}
    for sw in sweeps:
        groups.setdefault(sw.group, []).append(sw)
    for group, members in groups.items():
        name = f"{group}-{budget(steps)}"
        lines += [
            f"### {name}",
            "",
            f"| sweep | label | final (mean ± s.e.) | Δ final vs {members[0].label} "
            "| Δ final, paired by seed (seeds) "
            f"| last 3 (mean ± s.e.) | Δ last 3 vs {members[0].label} | seeds "
            "| per seed (final) | env steps (mean) | wall s (mean) |",
            "|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|",
        ]
        runs: dict[str, list[Path]] = {}
        reference: tuple[tuple[float, float], tuple[float, float]] | None = None
        reference_seeds: dict[str, float] = {}
        for sw in members:
            done = seed_runs(sw, steps)
            if not done:
                lines.append(f"| {sw.out(steps).name} | {sw.label} | not run | | | | | 0 | | | |")
                continue
            runs[sw.label] = done
            finals = [final_metrics(r) for r in done]
            by_seed = {r.name: v for r, v in zip(done, finals)}
            final, last3 = mean_se(finals), mean_se([final_metrics(r, last=3) for r in done])
            if sw is members[0]:
                reference, deltas, reference_seeds = (final, last3), ("", ""), by_seed
            elif reference is None:
                deltas = ("", "")
            else:
                deltas = tuple(show(difference(a, b)) for a, b in zip((final, last3), reference))
            pair = paired(by_seed, reference_seeds) if sw is not members[0] else None
            shown_pair = f"{show(pair[:2])} ({pair[2]})" if pair else ""
            lines.append(
                f"| {sw.out(steps).name} | {sw.label} | {show(final)} | {deltas[0]} "
                f"| {shown_pair} | {show(last3)} | {deltas[1]} | {len(done)} "
                f"| {', '.join(f'{v:.3f}' for v in finals)} "
                f"| {int(np.mean([env_steps(r) for r in done])):,} "
                f"| {np.mean([wall_time(r) for r in done]):.0f} |"
            )
        lines += efficiency(members, runs)
        starts = {(e["commit"], e["date"][:10]) for sw in members for e in provenance(sw, steps)}
        if starts:
            made = "; ".join(f"{c} on {d}" for c, d in sorted(starts, key=lambda x: x[1]))
            lines += ["", f"Runs started at commit {made} (`{PROVENANCE}` in each sweep folder)."]
        for panel, labels in PANELS.get(group, {"": list(runs)}).items():
            shown = {r: label for label in labels for r in runs.get(label, [])}
            if not shown:
                continue
            png = RESULTS / f"{name}{'-' + panel if panel else ''}.png"
            title = f"{name} {panel} (mean, ± s.e., ± s.d.)".replace("  ", " ")
            plot_runs(list(shown), png, title=title, labels=shown)
            lines += ["", f"![{png.stem}]({png.name})"]
        lines.append("")
    return lines


def steps_to(run: Path, target: float) -> int | None:
    """Env steps at the first evaluation reaching ``target``; None if none does."""
    return next((step for step, metric in curve(run) if metric >= target), None)


def shares(run: Path) -> tuple[float, float, float]:
    """(random fill, selection (candidate rollouts + evaluations), of which reused for
    training) as shares of the run's env steps, from its last row."""
    with open(run / "metrics.csv") as fh:
        last = list(csv.DictReader(fh))[-1]
    total = int(last["env_steps"])
    pick = lambda key: float(last.get(key) or 0.0)  # noqa: E731 - a column, absent as 0
    select = pick("steps/candidate") + pick("steps/select")
    return pick("steps/random") / total, select / total, pick("steps/select_reused") / total


def efficiency(members: list[Sweep], runs: dict[str, list[Path]]) -> list[str]:
    """Where a group has a PPO arm: each arm's env steps to reach 90 % of the way from the
    initial policy's score (the first evaluation, mean over PPO's seeds) to PPO's final score
    (mean over seeds) — for a positive metric starting near 0, about 0.9 × PPO's — and the
    shares of steps the random fill and the selection took."""
    ppo = next(
        (runs[sw.label] for sw in members if sw.label.startswith("ppo") and sw.label in runs), None
    )
    if ppo is None:
        return []
    start = float(np.mean([curve(r)[0][1] for r in ppo]))
    final = float(np.mean([final_metrics(r) for r in ppo]))
    target = start + 0.9 * (final - start)
    lines = [
        "",
        f"Sample efficiency: env steps to reach {target:.3f} (90 % of the way from the initial "
        f"policy's {start:.3f} to PPO's final {final:.3f}, means over seeds; every env step "
        "counted), and the shares of each run's steps spent on the random fill and on "
        "selection (candidate rollouts and evaluations; the part of them that also trained "
        "the kept policy in brackets).",
        "",
        "| label | env steps to target (mean ± s.e.) | seeds reaching it | random fill | "
        "selection (reused) | fill + selection |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for label, done in runs.items():
        reached = [s for s in (steps_to(r, target) for r in done) if s is not None]
        m, se = mean_se(reached) if reached else (0.0, 0.0)
        when = f"{m:,.0f} ± {se:,.0f}" if reached else "not reached"
        fill, select, reused = (float(np.mean(v)) for v in zip(*(shares(r) for r in done)))
        lines.append(
            f"| {label} | {when} | {len(reached)} of {len(done)} | {fill:.1%} | "
            f"{select:.1%} ({reused:.1%}) | {fill + select:.1%} |"
        )
    return lines


def wall_time(run: Path) -> float:
    with open(run / "metrics.csv") as fh:
        return float(list(csv.DictReader(fh))[-1]["wall_time"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", required=True)
    ap.add_argument(
        "--envs",
        default=None,
        help="mujoco: hopper,reacher,halfcheetah,walker2d; estimators: reacher,iroko,driving",
    )
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--max-concurrent", type=int, default=2)
    ap.add_argument("--only", default=None, help="run only these sweeps (names, comma-separated)")
    ap.add_argument("--aggregate", action="store_true", help="only tabulate what exists")
    args = ap.parse_args()
    default = ",".join(PPO_TABLE if args.suite == "mujoco" else ESTIMATOR_SPECS)
    sweeps = suite(args.suite, (args.envs or default).split(","))
    only = set(args.only.split(",")) if args.only else {sw.name for sw in sweeps}
    if unknown := only - {sw.name for sw in sweeps}:
        raise SystemExit(f"--only: no sweep {sorted(unknown)} in this suite")
    if not args.aggregate:
        for sw in (sw for sw in sweeps if sw.name in only):
            run(sw, args.seeds, args.steps, args.max_concurrent)
    lines = aggregate(sweeps, args.steps)
    argv = [a for a in sys.argv[1:] if a != "--aggregate"]
    command = " ".join([".venv/bin/python -m bench.reproduce", *argv])
    envs = (args.envs or "all").replace(",", "+")
    report = RESULTS / f"{args.suite}-{envs}-{budget(args.steps)}.md"
    note = [
        "The commit above is this page's (the same command with `--aggregate` rebuilds it from",
        "the runs under `bench/runs/reproduce/`); each group names the commit its runs were",
        "started at.",
        "",
    ]
    report.write_text("\n".join(header(f"reproduce: {args.suite} suite", command) + note + lines))
    print("\n".join(lines))
    print(f"→ {report.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
