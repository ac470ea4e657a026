"""Env steps per second: our `ppo` baseline and `lr4gpm` vs Stable-Baselines3 PPO on Hopper-v5.

Same rollout size (2048), minibatch (64), epochs (10), network (64, 64), one env, one torch
thread, side by side in one process and interleaved over repeats (ratios are what count on a
shared machine). Periodic evaluation is excluded from all three (SB3 has none); `lr4gpm`'s
steps include every candidate rollout and candidate evaluation.

    .venv/bin/python bench/throughput.py --steps 20480 --repeats 2
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.provenance import git_commit, machine  # noqa: E402 (after the sys.path insert)

COMMON = {
    "agent.params.num_steps": 2048,
    "agent.params.minibatch_size": 64,
    "agent.params.update_epochs": 10,
    "agent.params.hidden_sizes": [64, 64],
}


def run_sb3(steps: int, seed: int) -> dict:
    import gymnasium as gym
    from stable_baselines3 import PPO

    env = gym.make("Hopper-v5")
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=2048,
        batch_size=64,
        n_epochs=10,
        seed=seed,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    dt = time.perf_counter() - t0
    env.close()
    return {"steps": steps, "seconds": dt}


def run_ours(method: str, steps: int, seed: int) -> dict:
    from metricwrap.loader import load_spec, resolve
    from metricwrap.train.loop import Trainer

    spec = load_spec(ROOT / "specs/hopper.yaml", {**COMMON, "train.method": method})
    trainer = Trainer(resolve(spec), seed)
    parts: dict[str, float] = defaultdict(float)
    t0 = time.perf_counter()
    trainer.start()
    parts["time/random_fill"] += time.perf_counter() - t0
    while trainer.counter.method < steps:
        stats = trainer.iterate()
        for k, v in stats.items():
            if k.startswith("time/"):
                parts[k] += v
    dt = time.perf_counter() - t0
    trainer.close()
    out = {
        "steps": trainer.counter.method,
        "seconds": dt,
        "parts": dict(parts),
        "phases": {k: v for k, v in trainer.counter.items()},
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20480)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "bench/results/throughput.md")
    args = ap.parse_args()
    torch.set_num_threads(1)
    results: dict[str, list[dict]] = defaultdict(list)
    for r in range(args.repeats):
        for name, fn in (
            ("sb3_ppo", lambda r=r: run_sb3(args.steps, r)),
            ("ppo", lambda r=r: run_ours("ppo", args.steps, r)),
            ("lr4gpm", lambda r=r: run_ours("lr4gpm", args.steps, r)),
        ):
            res = fn()
            res["fps"] = res["steps"] / res["seconds"]
            results[name].append(res)
            print(
                f"repeat {r} {name}: {res['steps']} steps in {res['seconds']:.1f} s = "
                f"{res['fps']:.0f} steps/s",
                flush=True,
            )
    fps = {k: statistics.median(x["fps"] for x in v) for k, v in results.items()}
    # wall time for the same env steps = steps / fps
    lr_ratio = fps["ppo"] / fps["lr4gpm"]
    lr = results["lr4gpm"][-1]
    total = lr["seconds"]
    commit = git_commit("agents", "metrics", "metricwrap", "bench/*.py")
    lines = [
        "# Throughput: our PPO and LR4GPM vs Stable-Baselines3 PPO (Hopper-v5)",
        "",
        "- command: `.venv/bin/python bench/throughput.py "
        f"--steps {args.steps} --repeats {args.repeats}`",
        f"- commit: {commit}",
        f"- date: {time.strftime('%Y-%m-%d %H:%M %Z')}",
        f"- machine: {machine()}, 1 torch thread",
        "- setting: 1 env, rollout 2048, minibatch 64, 10 epochs, MLP (64, 64), periodic "
        "evaluation excluded; medians over repeats, interleaved",
        "",
        "| runner | env steps/s (median) | runs |",
        "|---|---:|---|",
    ]
    for k in ("sb3_ppo", "ppo", "lr4gpm"):
        each = ", ".join(f"{x['fps']:,.0f}" for x in results[k])
        lines.append(f"| {k} | {fps[k]:,.0f} | {each} |")
    # paired ratios: the three runners of one repeat ran back to back, under the same load
    ppo_vs_sb3 = [p["fps"] / b["fps"] for p, b in zip(results["ppo"], results["sb3_ppo"])]
    lr_vs_ppo = [p["fps"] / q["fps"] for p, q in zip(results["ppo"], results["lr4gpm"])]
    lines += [
        "",
        f"- **our PPO / SB3 PPO = {statistics.median(ppo_vs_sb3):.2f}×** (median of the "
        f"paired per-repeat ratios {', '.join(f'{r:.2f}' for r in ppo_vs_sb3)}; target ≥ 1.5×)",
        f"- **LR4GPM wall time / our PPO wall time for the same env steps = "
        f"{statistics.median(lr_vs_ppo):.2f}×** (paired ratios "
        f"{', '.join(f'{r:.2f}' for r in lr_vs_ppo)}; ratio of medians {lr_ratio:.2f}; "
        "target ≤ 1.5×)",
        "",
        f"Where LR4GPM's time goes (last repeat, {lr['steps']} env steps in {total:.1f} s; env "
        f"steps by phase: {lr['phases']}):",
        "",
        "| part | seconds | share |",
        "|---|---:|---:|",
    ]
    for k, v in sorted(lr["parts"].items(), key=lambda kv: -kv[1]):
        lines.append(f"| {k.removeprefix('time/')} | {v:.2f} | {100 * v / total:.0f} % |")
    other = total - sum(v for k, v in lr["parts"].items() if not k.startswith("time/candidate_"))
    lines.append(
        f"| other (clones, buffer, bookkeeping) | {other:.2f} | {100 * other / total:.0f} % |"
    )
    lines += [
        "",
        "`candidates` is the whole optimistic update; its parts are the `candidate_*` "
        "rows (each candidate's fresh rollout, reward inference, PPO update, and its "
        "evaluation on n_η fresh episodes). The other rows are the inner loop's.",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
