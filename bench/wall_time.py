"""Wall time of the default LR4GPM against PPO, paired: the same spec with every ``outer``
field at its default, ``train.method`` the only difference, both runs at once on the
machine's two cores (one torch thread each), so that a slow hour slows both.

Per env and arm the page gives the run's wall time with and without periodic evaluation (its
cost follows episode length, which a better policy lengthens), the time of every phase summed
from metrics.csv's ``time/*`` columns, the milliseconds per training step by quarter of the
run, and the ratio LR4GPM / PPO. ``--profile STEPS`` adds a cProfile of a short LR4GPM run of
the first env: the functions that take the most time; ``--profile-fit STEPS`` the same of
its reward fits alone.

    .venv/bin/python -m bench.wall_time --envs hopper,halfcheetah,walker2d,reacher --steps 300000

Runs go to ``bench/runs/wall_time/<env>-<steps>/<arm>/`` and are kept: a rerun reports them.
"""

from __future__ import annotations

import argparse
import cProfile
import csv
import io
import json
import os
import pstats
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.compare import header  # noqa: E402 (after the sys.path insert)

RUNS = ROOT / "bench" / "runs" / "wall_time"
PAGE = ROOT / "bench" / "results" / "wall_time.md"
ARMS = {"lr4gpm": [], "ppo": ["train.method=ppo"]}
# phases as metrics.csv names them; "candidates" holds the candidates' updates and races
PHASES = [
    "random_fill",
    "rollout",
    "reward_inference",
    "ppo_update",
    "reward_fit",
    "candidate_ppo_update",
    "candidate_evaluation",
    "candidates",
    "eval",
    "write",
]


def default_outer_spec(env: str, out: Path) -> Path:
    """specs/<env>.yaml with its ``outer`` section removed: every outer field at its default."""
    from metricwrap.loader import yaml_rt

    y = yaml_rt()
    doc = y.load((ROOT / "specs" / f"{env}.yaml").read_text())
    doc.pop("outer", None)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{env}.yaml"
    with open(path, "w") as fh:
        y.dump(doc, fh)
    return path


def run_arm(spec: Path, arm: str, steps: int, seed: int, run: Path, sets: list[str]) -> dict:
    """Train one arm (kept when finished); its wall clock as the bench saw it."""
    done = run / "bench.json"
    if done.exists():
        return json.loads(done.read_text())
    cmd = [sys.executable, "-m", "metricwrap.cli", "train", str(spec), "--no-progress",
           "--seed", str(seed), "--steps", str(steps), "--out", str(run)]  # fmt: skip
    for s in ARMS[arm] + (sets if arm == "lr4gpm" else []):
        cmd += ["--set", s]
    if run.exists():  # an interrupted run starts again: its wall clock must be whole
        subprocess.run(["rm", "-rf", str(run)], check=True)
    run.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    with open(run.parent / f"{arm}.log", "w") as log:
        subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, check=True, env=env)
    result = {"process_wall_s": time.perf_counter() - t0}
    done.write_text(json.dumps(result))
    return result


def phases(run: Path) -> dict:
    """Σ of each ``time/*`` column, the run's wall, steps, and ms per training step (periodic
    evaluation excluded) by quarter of the training steps."""
    with open(run / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))

    def num(row: dict, key: str) -> float:
        return float(row.get(key) or 0.0)

    sums = {p: sum(num(r, f"time/{p}") for r in rows) for p in PHASES}
    last = rows[-1]
    steps = int(last["env_steps"])
    # (env steps, wall without evaluation so far) at each row
    points, evaluated = [(0, 0.0)], 0.0
    for r in rows:
        evaluated += num(r, "time/eval")
        points.append((int(r["env_steps"]), float(r["wall_time"]) - evaluated))
    quarters, previous = [], points[0]
    for q in range(1, 5):
        point = next(p for p in points if p[0] >= steps * q / 4)
        quarters.append(1000 * (point[1] - previous[1]) / max(1, point[0] - previous[0]))
        previous = point
    return {
        "sums": sums,
        "wall": float(last["wall_time"]),
        "wall_no_eval": float(last["wall_time"]) - sums["eval"],
        "steps": steps,
        "eval_steps": int(last["eval_steps"]),
        "metric": float(next(r["metric"] for r in reversed(rows) if r["metric"])),
        "quarters_ms": quarters,
    }


def profile(env: str, steps: int, out: Path) -> list[str]:
    """The top of a cProfile of a short LR4GPM run (the default outer fields)."""
    spec = default_outer_spec(env, out / "specs")
    prof, run = out / f"profile-{env}-{steps}.prof", out / f"profile-{env}-{steps}"
    if not prof.exists():
        subprocess.run(["rm", "-rf", str(run)], check=True)
        cmd = [sys.executable, "-m", "cProfile", "-o", str(prof), "-m", "metricwrap.cli",
               "train", str(spec), "--no-progress", "--steps", str(steps),
               "--out", str(run)]  # fmt: skip
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True,
                       env={**os.environ, "OMP_NUM_THREADS": "1"})  # fmt: skip
    return _top(str(prof), f"### cProfile: LR4GPM on {env}, {steps:,} steps, by own time (top 20)")


def profile_fit(env: str, steps: int, out: Path) -> list[str]:
    """The top of a cProfile of the reward fits alone (``RewardLearner.fit``) in a short LR4GPM
    run of `env` (the default outer fields), in this process at one torch thread."""
    import torch

    from metricwrap.loader import load_plan
    from metricwrap.reward import learner
    from metricwrap.train import train

    torch.set_num_threads(1)
    spec = default_outer_spec(env, out / "specs")
    run = out / f"profile-fit-{env}-{steps}"
    subprocess.run(["rm", "-rf", str(run)], check=True)
    prof, fits, fit = cProfile.Profile(), [0, 0.0], learner.RewardLearner.fit

    def profiled(self, *args, **kwargs):
        t0 = time.perf_counter()
        prof.enable()
        try:
            return fit(self, *args, **kwargs)
        finally:
            prof.disable()
            fits[0] += 1
            fits[1] += time.perf_counter() - t0

    learner.RewardLearner.fit = profiled
    try:
        plan = load_plan(str(spec), {"train.total_steps": steps, "train.eval_every": 10**9})
        train(plan, seed=0, run_dir=run, progress=False)
    finally:
        learner.RewardLearner.fit = fit
    title = (
        f"### cProfile: the reward fits alone, LR4GPM on {env}, {steps:,} steps, by own time "
        f"(top 20; {fits[0]} fits, {fits[1]:.1f} s under the profiler)"
    )
    return _top(prof, title)


def _top(profile_source, title: str) -> list[str]:
    """The page's lines for a profile (a file or a `cProfile.Profile`): `title`, then its 20
    functions of most own time, paths relative to the repository."""
    buf = io.StringIO()
    pstats.Stats(profile_source, stream=buf).sort_stats("tottime").print_stats(20)
    text = buf.getvalue()
    body = text[text.index("ncalls") :] if "ncalls" in text else text
    return [title, "", "```", body.rstrip().replace(str(ROOT) + "/", ""), "```", ""]


def report(results: dict, args: argparse.Namespace, command: str) -> list[str]:
    lines = header("Default LR4GPM against PPO: wall time, paired", command)
    lines += [
        f"- torch threads: 1 per run; both arms of an env at once (load at the start: "
        f"{' / '.join(f'{x:.2f}' for x in os.getloadavg())})",
        "",
        "## Wall time without periodic evaluation",
        "",
        "| env | PPO s | LR4GPM s | LR4GPM / PPO | target | PPO steps | LR4GPM steps | "
        "PPO metric | LR4GPM metric |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|",
    ]
    for env, arms in results.items():
        p, lr = arms["ppo"], arms["lr4gpm"]
        ratio = lr["wall_no_eval"] / p["wall_no_eval"]
        lines.append(
            f"| {env} | {p['wall_no_eval']:.0f} | {lr['wall_no_eval']:.0f} | **{ratio:.2f}×** | "
            f"≤ 1.25× | {p['steps']:,} | {lr['steps']:,} | {p['metric']:.1f} | "
            f"{lr['metric']:.1f} |"
        )
    lines += ["", "## Where the time goes (s, summed over the run)", ""]
    lines += ["| env | arm | " + " | ".join(PHASES) + " | wall | process wall |",
              "|---|---|" + "---:|" * (len(PHASES) + 2)]  # fmt: skip
    for env, arms in results.items():
        for arm, r in arms.items():
            cells = " | ".join(f"{r['sums'][p]:.1f}" for p in PHASES)
            lines.append(
                f"| {env} | {arm} | {cells} | {r['wall']:.0f} | {r['process_wall_s']:.0f} |"
            )
    lines += [
        "",
        "`candidates` is the whole optimistic update (its updates and races included); "
        "`wall` is metrics.csv's wall_time (iterations, evaluations and the random fill); "
        "`process wall` the command's, start-up and checkpoints included.",
        "",
        "## Milliseconds per training step, periodic evaluation excluded, by quarter of the run",
        "",
        "| env | arm | 1st | 2nd | 3rd | 4th |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for env, arms in results.items():
        for arm, r in arms.items():
            lines.append(
                f"| {env} | {arm} | " + " | ".join(f"{q:.2f}" for q in r["quarters_ms"]) + " |"
            )
    lines.append("")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--envs", default="hopper,halfcheetah,walker2d,reacher")
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile", type=int, default=0, help="cProfile an LR4GPM run of STEPS")
    ap.add_argument("--profile-fit", type=int, default=0,
                    help="cProfile the reward fits alone in an LR4GPM run of STEPS")  # fmt: skip
    ap.add_argument("--page", default=str(PAGE))
    ap.add_argument("--lr4gpm-set", action="append", default=[], metavar="KEY=VALUE",
                    help="a setting of the LR4GPM arm only")  # fmt: skip
    args = ap.parse_args()
    command = "python -m bench.wall_time " + " ".join(sys.argv[1:])
    results: dict[str, dict] = {}
    for env in args.envs.split(","):
        out = RUNS / "-".join([env, str(args.steps), *args.lr4gpm_set])
        spec = default_outer_spec(env, out)
        with ThreadPoolExecutor(2) as pool:  # the pair at once: one core each
            futures = {
                arm: pool.submit(
                    run_arm, spec, arm, args.steps, args.seed, out / arm, args.lr4gpm_set
                )
                for arm in ARMS
            }
            walls = {arm: f.result() for arm, f in futures.items()}
        results[env] = {arm: {**phases(out / arm), **walls[arm]} for arm in ARMS}
        lines = report(results, args, command)
        Path(args.page).write_text("\n".join(lines) + "\n")  # after every env: a partial page
    if args.profile:
        lines += profile(args.envs.split(",")[0], args.profile, RUNS)
    if args.profile_fit:
        lines += profile_fit(args.envs.split(",")[0], args.profile_fit, RUNS)
    Path(args.page).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.page}")


if __name__ == "__main__":
    main()
