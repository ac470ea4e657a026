"""Reproduce the paper's claims through `metricwrap sweep` (resumable), then aggregate.

    .venv/bin/python -m bench.reproduce --suite mujoco --envs hopper --seeds 3 --steps 1000000
    .venv/bin/python -m bench.reproduce --suite ablation --seeds 3 --steps 100000
    .venv/bin/python -m bench.reproduce --suite estimators --seeds 3 --steps 200000
    .venv/bin/python -m bench.reproduce --suite mujoco --aggregate     # tables from what exists

Every suite is a list of sweeps (a spec, fixed `--set` values, seeds); each sweep's folder is
`bench/runs/reproduce/<name>`; re-running a suite resumes it (finished trials are kept). The
aggregate prints, per sweep, the final metric (mean ± s.e. over seeds) at the env steps the runs
reached, every env step counted.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

from bench.compare import ROOT

OUT = ROOT / "bench/runs/reproduce"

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


@dataclass(frozen=True)
class Sweep:
    name: str
    spec: str
    sets: tuple[str, ...] = ()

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


ESTIMATOR_SPECS = ("reacher", "iroko", "driving")


def suite(name: str, envs: list[str]) -> list[Sweep]:
    if name == "mujoco":
        return [
            s
            for env in envs
            for s in (
                Sweep(f"{env}-lr4gpm", f"specs/{env}.yaml"),
                Sweep(f"{env}-ppo", f"specs/{env}.yaml", ppo_sets(env)),
            )
        ]
    if name == "ablation":
        return [
            Sweep("driving-lr4gpm" if k == "full" else f"driving-{k}", "specs/driving.yaml", v)
            for k, v in ABLATIONS.items()
        ]
    if name == "estimators":
        # chain_rule is the default advantage: its arm is the plain LR4GPM sweep
        return [
            s
            for spec in envs
            for s in (
                Sweep(f"{spec}-lr4gpm", f"specs/{spec}.yaml"),
                Sweep(
                    f"{spec}-lr4gpm-paper", f"specs/{spec}.yaml", ("agent.params.advantage=paper",)
                ),
            )
        ]
    raise SystemExit(f"unknown suite {name!r} (mujoco, ablation, estimators)")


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
    subprocess.run(cmd, cwd=ROOT, check=True)


def aggregate(sweeps: list[Sweep], steps: int) -> list[str]:
    lines = [
        "| sweep | final metric (mean ± s.e.) | seeds | env steps (mean) |",
        "|---|---:|---:|---:|",
    ]
    for sw in sweeps:
        summary = sw.out(steps) / "summary.json"
        if not summary.exists():
            lines.append(f"| {sw.name} | not run | 0 | |")
            continue
        data = json.loads(summary.read_text())
        for c in data["configurations"]:
            se = "" if c.get("se") is None else f" ± {c['se']:.3f}"
            mean = "failed" if c.get("mean") is None else f"{c['mean']:.3f}{se}"
            reached = [
                t["env_steps"]
                for t in data["trials"]
                if t["label"] == c["label"] and t.get("env_steps")
            ]
            shown = f"{sum(reached) // len(reached):,}" if reached else ""
            lines.append(f"| {sw.name} | {mean} | {c['n']} | {shown} |")
    return lines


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
    ap.add_argument("--aggregate", action="store_true", help="only tabulate what exists")
    args = ap.parse_args()
    default = ",".join(PPO_TABLE if args.suite == "mujoco" else ESTIMATOR_SPECS)
    sweeps = suite(args.suite, (args.envs or default).split(","))
    if not args.aggregate:
        for sw in sweeps:
            run(sw, args.seeds, args.steps, args.max_concurrent)
    print("\n".join(aggregate(sweeps, args.steps)))


if __name__ == "__main__":
    main()
