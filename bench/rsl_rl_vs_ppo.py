"""The rsl_rl backend against the built-in ppo backend on Hopper-v5, through the same trainer.

Run from the repository root:

    .venv/bin/python bench/rsl_rl_vs_ppo.py

Writes ``bench/results/rsl_rl_vs_ppo.md``. Each case is one `metricwrap.train.train` run of
``specs/hopper.yaml`` (backend ppo) or ``specs/hopper_rsl_rl.yaml`` (backend rsl_rl, the same
PPO settings under rsl-rl's names), with the same seed and step budget, evaluated once at the
end. Reported per case: the method's env steps per second of wall time (every step the method
used: rollouts, candidates, selection, buffer — evaluation excluded from the count but not from
the time), the rollout speed of the inner loop alone (2048 steps / ``time/rollout``), the mean
PPO update time, and the final metric (mean over ``eval_sets`` sets of 5 fresh episodes of the
discounted return). The cases run one after the other in one process, so the ratios are
comparable; the machine is shared, so absolute numbers are noisy. A handful of PPO iterations is
far from convergence: the final metrics say that both backends learn, not which learns better.
"""

from __future__ import annotations

import csv
import datetime
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.provenance import cpu_model, git_commit  # noqa: E402 (after the sys.path insert)
from metricwrap.loader import load_spec  # noqa: E402 (after the sys.path insert)
from metricwrap.train import train  # noqa: E402 (after the sys.path insert)

SEED = 0
CASES = [  # (method, spec, total env steps)
    ("ppo", "specs/hopper.yaml", 40_000),
    ("ppo", "specs/hopper_rsl_rl.yaml", 40_000),
    ("lr4gpm", "specs/hopper.yaml", 40_000),
    ("lr4gpm", "specs/hopper_rsl_rl.yaml", 40_000),
]
RESULTS = ROOT / "bench" / "results" / "rsl_rl_vs_ppo.md"


def run(method: str, spec_path: str, steps: int, out: Path) -> dict:
    spec = load_spec(
        str(ROOT / spec_path),
        {
            "train.method": method,
            "train.total_steps": steps,
            "train.eval_every": steps,
            "train.eval_sets": 4,
        },
    )
    start = time.perf_counter()
    result = train(spec, seed=SEED, run_dir=out, progress=False)
    wall = time.perf_counter() - start
    with open(out / "metrics.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["time/rollout"]]
    rollout = [float(r["time/rollout"]) + float(r["time/reward_inference"] or 0) for r in rows]
    update = [float(r["time/ppo_update"]) for r in rows]
    return {
        "method": method,
        "backend": spec.agent.backend,
        "steps": result.env_steps,
        "eval_steps": result.eval_steps,
        "wall": wall,
        "sps": result.env_steps / wall,
        "rollout_sps": 2048 / statistics.mean(rollout),
        "update_s": statistics.mean(update),
        "metric": result.final_metric,
        "iterations": len(rows),
    }


def main() -> None:
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (method, spec_path, steps) in enumerate(CASES):
            r = run(method, spec_path, steps, Path(tmp) / f"run{i}")
            print(
                f"{r['method']:7s} {r['backend']:7s} {r['steps']:6d} steps  {r['wall']:6.1f} s  "
                f"{r['sps']:6.0f} steps/s  rollout {r['rollout_sps']:6.0f} steps/s  "
                f"update {r['update_s']:.2f} s  metric {r['metric']:.1f}",
                flush=True,
            )
            results.append(r)
    import torch

    lines = [
        "# rsl_rl backend vs built-in ppo backend (Hopper-v5)",
        "",
        "- Command: `.venv/bin/python bench/rsl_rl_vs_ppo.py`",
        f"- Commit: {git_commit('agents', 'bench/rsl_rl_vs_ppo.py')}",
        f"- Date: {datetime.datetime.now().isoformat(timespec='seconds')}",
        (
            f"- Machine: {cpu_model()}, nproc={os.cpu_count()}, Python "
            f"{platform.python_version()}, torch {torch.__version__} (CPU; shared with other jobs: "
            "absolute numbers are noisy)"
        ),
        (
            f"- Seed {SEED}; one env (`env.num_envs: 1`); 2048 steps per rollout, 10 epochs of "
            "16 minibatches of 128; lr4gpm with the specs' outer loop (8 fresh-rollout candidates)"
        ),
        "",
        (
            "| method | backend | env steps | wall s | env steps/s | rollout steps/s | "
            "PPO update s | final metric |"
        ),
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['method']} | {r['backend']} | {r['steps']:,} | {r['wall']:.1f} | "
            f"{r['sps']:,.0f} | {r['rollout_sps']:,.0f} | {r['update_s']:.2f} | "
            f"{r['metric']:.1f} |"
        )
    by = {(r["method"], r["backend"]): r for r in results}
    lines += [
        "",
        "Ratios rsl_rl / ppo (env steps/s): "
        + ", ".join(
            f"{m} {by[(m, 'rsl_rl')]['sps'] / by[(m, 'ppo')]['sps']:.2f}×"
            for m in dict.fromkeys(r["method"] for r in results)
        ),
    ]
    lines += [
        "",
        "env steps/s: the method's env steps (evaluation excluded) over the whole run's wall",
        "time. Rollout steps/s: 2048 / the mean `time/rollout` (+ `time/reward_inference`) of",
        "the inner loop. The built-in ppo runs its actor in numpy on weights copied once per",
        "update and computes values and log-probabilities after the rollout in one batch;",
        "rsl-rl runs actor, critic and log-probability in torch at every step (it is built for",
        "thousands of GPU envs per step), so on one CPU env its rollout pays torch's per-call",
        "overhead several times per step. With lr4gpm the rsl_rl adapter also calls the reward",
        "network once per step (r_t = w · r_ψ(s_t, a_t) is fed to rsl-rl as the step happens),",
        "where the built-in ppo scores a whole rollout in one batched pass after it.",
        "Final metrics: after about 20 PPO iterations, far from convergence; they show that both",
        "backends learn, not which learns better (one seed).",
    ]
    RESULTS.write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
