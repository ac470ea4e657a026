"""The learning check on Reacher-v5: does `lr4gpm`, which never sees the reward, close at least
80 % of the gap between the uniformly random policy and PPO on the true reward, at equal total
env steps (every step counted: random fill, candidates, candidate evaluations)?

    .venv/bin/python -m bench.reacher_learning --seeds 3 --steps 200000
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from bench.compare import ROOT, Method, header, plot_grouped, run_matrix, table
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.envs import make_vector_env
from metricwrap.evaluation import RandomPolicy, evaluate
from metricwrap.loader import load_spec, resolve

SPEC = "specs/reacher.yaml"
# PPO on the true reward with the paper's standard-PPO table (Reacher column)
PPO_SETS = (
    "train.method=ppo",
    "agent.params.learning_rate=0.0005",
    "agent.params.critic_learning_rate=0.0005",
    "agent.params.num_steps=2048",
    "agent.params.minibatch_size=64",
    "agent.params.gae_lambda=0.999",
    "agent.params.clip_coef=0.2",
    "agent.params.ent_coef=0.001",
)


def random_score(seed: int = 999) -> tuple[float, float]:
    spec = load_spec(ROOT / SPEC)
    metric = resolve(spec).metric
    runner = EnvRunner(make_vector_env(spec.env), StepCounter(), metric.info_keys)
    ev = evaluate(RandomPolicy(runner), runner, metric, 20, "eval", seed)
    runner.envs.close()
    return ev.score, ev.stderr


def curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(run / "metrics.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["metric"]]
    return np.array([float(r["env_steps"]) for r in rows]), np.array(
        [float(r["metric"]) for r in rows]
    )


def at(runs: list[Path], steps: float) -> np.ndarray:
    return np.array([np.interp(steps, *curve(r)) for r in runs])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--out", type=Path, default=ROOT / "bench/runs/reacher")
    ap.add_argument(
        "--estimators",
        action="store_true",
        help="also run lr4gpm with the paper's advantage estimator",
    )
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    methods = [Method("lr4gpm", SPEC), Method("ppo (true reward)", SPEC, PPO_SETS)]
    if args.estimators:  # the same LR4GPM with the paper's advantage ρ̂(G_t) − ρ̂(V(s_t))
        methods.append(Method("lr4gpm (paper advantage)", SPEC, ("agent.params.advantage=paper",)))
    grouped = run_matrix(methods, list(range(args.seeds)), args.steps, args.out, args.workers)
    rand, rand_se = random_score()
    plot = ROOT / "bench/results/reacher_learning.png"
    plot_grouped(grouped, plot, "Reacher-v5: discounted return", {"uniformly random": rand})
    lines = header(
        "Reacher-v5 learning check: LR4GPM vs PPO on the true reward",
        f".venv/bin/python -m bench.reacher_learning --seeds {args.seeds} --steps {args.steps}"
        + (" --estimators" if args.estimators else ""),
    )
    lines += table(grouped)
    lines += [
        "",
        f"Uniformly random policy: {rand:.3f} ± {rand_se:.3f} (20 sets of 5 episodes).",
        "",
        "Gap closed by LR4GPM, (lr4gpm − random) / (ppo − random), at equal total env steps "
        "(each run's evaluated curve interpolated):",
        "",
        "| env steps | lr4gpm | ppo | gap closed |",
        "|---:|---:|---:|---:|",
    ]
    end = min(curve(r)[0][-1] for runs in grouped.values() for r in runs)
    for s in np.linspace(end / 4, end, 4):
        lr, ppo = at(grouped["lr4gpm"], s).mean(), at(grouped["ppo (true reward)"], s).mean()
        lines.append(
            f"| {s:,.0f} | {lr:.2f} | {ppo:.2f} | {100 * (lr - rand) / (ppo - rand):.0f} % |"
        )
    lines += ["", f"![curves]({plot.name})", ""]
    (ROOT / "bench/results/reacher_learning.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
