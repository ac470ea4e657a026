"""Per-agent credit on `make run`'s policy: specs/iroko_per_host.yaml (``agent.params.per_agent``)
against specs/iroko_shared.yaml (one scalar advantage per step), and make run itself
(specs/iroko.yaml: per-host credit, σ annealed to 0.01), seed by seed, one training process at a
time.

Each arm is a ``metricwrap sweep`` (resumable: a finished trial is kept, an interrupted one
resumes from its checkpoint). The arms take turns: round k runs each arm until k + 1 of its
seeds are done (the sweep is stopped with SIGINT once it starts the next seed), so that both
arms have as many seeds as the time allowed. ``--report`` prints each arm's final metrics and
their mean ± s.e. from the trials' ``outcome.json``.

    nohup .venv/bin/python bench/iroko_per_host.py --seeds 5 > bench/runs/iroko_per_host.log &
    nohup .venv/bin/python bench/iroko_per_host.py --seeds 5 --arms make_run > … &
    .venv/bin/python bench/iroko_per_host.py --report
    .venv/bin/python bench/iroko_per_host.py --fresh     # final policies on fresh episodes
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "runs" / "iroko_per_host"
ARMS = {
    "on": "specs/iroko_per_host.yaml",
    "off": "specs/iroko_shared.yaml",
    "make_run": "specs/iroko.yaml",
}


def outcomes(arm: str) -> dict[int, dict]:
    """The finished trials of one arm: seed → its outcome.json."""
    import json

    done = {}
    for path in sorted((OUT / arm / "base").glob("seed*/outcome.json")):
        outcome = json.loads(path.read_text())
        if outcome["status"] == "done":
            done[int(outcome["seed"])] = outcome
    return done


def run_until(arm: str, seeds: int, target: int) -> None:
    """Run `arm`'s sweep of `seeds` seeds until `target` of them are done (then SIGINT)."""
    if len(outcomes(arm)) >= target:
        return
    out = OUT / arm
    started = (out / "base").exists()
    cmd = [str(ROOT / ".venv/bin/metricwrap"), "sweep", ARMS[arm], "--seeds", str(seeds),
           "--max-concurrent", "1", "--num-cpus", "1", "--out", str(out)]  # fmt: skip
    if started:
        cmd.append("--resume")
    print(time.strftime("%H:%M:%S"), " ".join(cmd), flush=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    with open(OUT / f"{arm}.log", "a") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
        while proc.poll() is None:
            time.sleep(15)
            if len(outcomes(arm)) >= target and target < seeds:
                proc.send_signal(signal.SIGINT)  # the next seed stops at its first checkpoint
                try:
                    proc.wait(timeout=300)
                except subprocess.TimeoutExpired:
                    proc.terminate()
                    proc.wait()
    print(time.strftime("%H:%M:%S"), arm, "done:", sorted(outcomes(arm)), flush=True)


def evaluations(arm: str, seed: int) -> list[tuple[int, float]]:
    """(training env steps, metric) of each in-training evaluation of one finished seed."""
    import csv

    with open(OUT / arm / "base" / f"seed{seed}" / "metrics.csv") as f:
        return [(int(r["env_steps"]), float(r["metric"])) for r in csv.DictReader(f) if r["metric"]]


def mean_se(values: list[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n if n else float("nan")
    var = sum((v - mean) ** 2 for v in values) / (n - 1) if n > 1 else float("nan")
    return mean, math.sqrt(var / n) if n > 1 else float("nan")


def report() -> None:
    """Each arm's finals (mean ± s.e., s.d.) and its evaluations along training (mean over the
    finished seeds at each evaluation)."""
    for arm, spec in ARMS.items():
        done = outcomes(arm)
        finals = [done[s]["final"] for s in sorted(done)]
        mean, se = mean_se(finals)
        sd = se * math.sqrt(len(finals)) if len(finals) > 1 else float("nan")
        shown = ", ".join(f"seed {s}: {done[s]['final']:.4f}" for s in sorted(done))
        print(f"{arm} ({spec}): n = {len(finals)}, final {mean:.4f} ± {se:.4f} s.e. "
              f"(s.d. {sd:.4f})  [{shown}]")  # fmt: skip
        if not done:
            continue
        curves = [dict(evaluations(arm, s)) for s in sorted(done)]
        steps = sorted(set.intersection(*(set(c) for c in curves)))
        row = ", ".join(f"{k // 1000}k {mean_se([c[k] for c in curves])[0]:.3f}" for k in steps)
        print(f"  along training (mean over seeds): {row}")
        best = [max(v for _, v in evaluations(arm, s)) for s in sorted(done)]
        print(f"  best evaluation per seed: {', '.join(f'{b:.4f}' for b in best)}")


FRESH_SEEDS = (777, 12345, 2)  # docs/RESULTS.md's fresh-episode protocol for make run


def fresh() -> None:
    """Each finished seed's final policy on fresh episodes: 5 sets of n_η at each evaluation
    seed of FRESH_SEEDS, on the run's own metric (both specs' ν read the same totals)."""
    from metricwrap.evaluation import evaluate_run

    for arm in ARMS:
        means = []
        for s in sorted(outcomes(arm)):
            run = OUT / arm / "base" / f"seed{s}"
            scores = [evaluate_run(run, 5, seed)[1].score for seed in FRESH_SEEDS]
            means.append(sum(scores) / len(scores))
            shown = ", ".join(f"{x:.4f}" for x in scores)
            print(f"{arm} seed {s}: fresh {means[-1]:.4f} ({shown})", flush=True)
        if means:
            mean, se = mean_se(means)
            print(f"{arm}: fresh episodes, mean over seeds {mean:.4f} ± {se:.4f}", flush=True)


def shared_advantage(seed: int) -> None:
    """Ablation, one run: specs/iroko_per_host.yaml with every host's advantage replaced by
    their sum, Â_t,i := Σ_j Â_t,j = ∇ρ̂(Ĵ) · A^GAE_t of the summed rewards and values (GAE is
    linear in both) — the scalar advantage of specs/iroko_shared.yaml, but under the per-dimension
    ratios and clip of the factorised surrogate. It separates what the per-agent credit buys
    from what the per-dimension clip does. Patched in this process only; resumable."""
    import metricwrap
    from metricwrap.agents.ppo import agent as ppo_agent
    from metricwrap.agents.ppo.per_agent import agent_advantages

    def summed(rollout, rewards, rho_hat, cfg):
        adv, returns, rho_of_j = agent_advantages(rollout, rewards, rho_hat, cfg)
        return adv.sum(-1, keepdim=True).expand_as(adv).contiguous(), returns, rho_of_j

    ppo_agent.agent_advantages = summed
    run_dir = OUT / "shared_advantage" / f"seed{seed}"
    resume = (run_dir / "checkpoint.pt").exists()
    result = metricwrap.train(ARMS["on"], seed=seed, run_dir=run_dir, resume=resume, progress=False)
    print(f"shared_advantage seed {seed}: final {result.final_metric:.4f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--arms", default="on,off", help="the order within a round")
    parser.add_argument("--report", action="store_true")
    parser.add_argument("--fresh", action="store_true", help="score the final policies anew")
    parser.add_argument("--ablation-seed", type=int, help="run shared_advantage at this seed")
    args = parser.parse_args()
    if args.report:
        report()
        return
    if args.fresh:
        fresh()
        return
    if args.ablation_seed is not None:
        shared_advantage(args.ablation_seed)
        return
    OUT.mkdir(parents=True, exist_ok=True)
    for k in range(args.seeds):
        for arm in args.arms.split(","):
            run_until(arm, args.seeds, k + 1)
    report()


if __name__ == "__main__":
    sys.exit(main())
