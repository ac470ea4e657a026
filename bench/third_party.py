"""The third-party metric suite: metricwrap's default LR4GPM on envs and metrics nobody here
tuned for, against what a user has without it (issue 34, item 1).

    .venv/bin/python -m bench.third_party run --seeds 1                  # every task, every arm
    .venv/bin/python -m bench.third_party run --seeds 3 --tasks acrobot_risk --arms ppo,lr4gpm
    .venv/bin/python -m bench.third_party report                         # tables from what ran
    .venv/bin/python -m bench.third_party wall --tasks dst_maxmin         # paired wall time

Each task is one spec under ``bench/suite/`` (written from docs/authoring-specs.md alone, with
the budget a user would give it: its ``train.total_steps``). Per task, the arms:

- ``random``: the metric of a uniformly random policy, scored as training scores a policy
  (``train.eval_sets`` sets of ``metric.set_size`` fresh episodes, the mean over sets of
  ρ(mean ν)); "seed" k resets its episodes from seed 1000·(k + 1);
- ``ppo``: ``train.method: ppo`` on the env's own reward (a vector-reward env's is the
  equal-weight sum of its objectives: metricwrap's scalarising wrapper returns that sum);
- ``ppo-grid``: ``train.method: ppo`` on each of 2–3 linear scalarisations of the metric's
  parts (``train.engineered_reward``, :data:`TASKS`), one ``metricwrap sweep`` configuration
  each; the table keeps the weighting whose final metric (mean over seeds) is best — chosen on
  the same metric and the same evaluations it reports, so it is an optimistic baseline;
- ``lr4gpm``: the spec as written, ``train.method: lr4gpm``, every other field its default;
- ``lr4gpm-fit-rows`` (asked for by name): the same with ``reward.fit_rows: 64``, the fit's
  gradient through 64 sampled steps of a longer trajectory (an option, measured here);
- ``lr4gpm-sac`` (asked for by name, continuous-action tasks only: its runs take about ten
  times PPO's wall time): the same with ``agent.backend: sac`` at the backend's defaults (no
  candidates, the reward fit and 𝔅 from every finished episode).

Every trained arm runs through ``metricwrap sweep`` (one trial at a time, ``--max-concurrent
1``), resumable: a folder that exists is continued with ``--resume`` (finished trials kept,
interrupted ones resumed from their checkpoints). Raw runs go to ``bench/runs/third_party/
<task>/<arm>/`` (git-ignored); ``report`` writes ``bench/results/third_party.md`` (per task: arm
→ final metric mean ± s.e. over seeds, env steps as counted against the budget, evaluation
steps, wall time; a summary with the normalised score, random = 0, best baseline = 1; the
issue's targets beside what was measured), ``third_party.curves.csv`` (:mod:`bench.curves`'s
rows) and ``third_party.png`` (the normalised scores).

``wall`` times the two at once: per task, PPO on the env's reward and the default LR4GPM started
together at seed 0, one torch thread each (the machine's two cores), so that a slow minute
slows both; the page compares their wall time without periodic evaluation (its cost follows
episode length, which a better policy lengthens). The arms' own wall times come from whatever
minutes each ran in and are not comparable on a shared machine. Runs go to
``bench/runs/third_party/_wall/<task>/``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SUITE = ROOT / "bench/suite"
OUT = ROOT / "bench/runs/third_party"
RESULTS = ROOT / "bench/results"
PAGE = RESULTS / "third_party.md"
PROVENANCE = "provenance.jsonl"
ARMS = ("random", "ppo", "ppo-grid", "lr4gpm")  # what ``run`` runs unless --arms says otherwise
SAC = "lr4gpm-sac"  # the off-policy backend's arm: by name, on the continuous-action tasks
#: the default LR4GPM with its fit back-propagating through 64 sampled steps of a longer
#: trajectory (reward.fit_rows: 64, the loss on every step): by name, beside the default
FIT_ROWS = "lr4gpm-fit-rows"
ALL_ARMS = (*ARMS, FIT_ROWS, SAC)
TRAINED = {"ppo": ("train.method=ppo",), "ppo-grid": ("train.method=ppo",), "lr4gpm": (),
           FIT_ROWS: ("reward.fit_rows=64",), SAC: ("agent.backend=sac",)}  # fmt: skip

HEIGHT = "(-obs[0] - (obs[0] * obs[2] - obs[1] * obs[3]))"  # Acrobot's tip height, in [-2, 2]


@dataclass(frozen=True)
class Task:
    name: str  # bench/suite/<name>.yaml
    family: str
    grid: tuple[str, ...]  # the linear scalarisations: train.engineered_reward values
    grid_note: str  # what the weights weigh, for the page

    @property
    def spec(self) -> Path:
        return SUITE / f"{self.name}.yaml"

    @property
    def arms(self) -> tuple[str, ...]:
        """The arms this task has: the sac arm only where the actions are continuous."""
        return ALL_ARMS if self.name in CONTINUOUS else (*ARMS, FIT_ROWS)


#: the suite, cheapest first (a first pass at one seed reaches the most tasks)
TASKS = (
    Task(
        "cartpole_sharpe", "classic control",
        ("reward - 0.2 * abs(obs[0])", "reward - 1.0 * abs(obs[0])"),
        "the env's reward less w·|cart position|, w ∈ {0.2, 1}",
    ),
    Task(
        "cartpole_episode", "classic control",
        ("1 - 1.0 * abs(obs[0]) / 2.4", "1 - 5.0 * abs(obs[0]) / 2.4"),
        "1 a step (the length) less w·|x|/2.4 (the drift), w ∈ {1, 5}",
    ),
    Task(
        "acrobot_risk", "classic control",
        (f"reward + 0.1 * {HEIGHT}", f"reward + 0.5 * {HEIGHT}"),
        "the env's reward plus w·(tip height), w ∈ {0.1, 0.5}",
    ),
    Task(
        "dst_maxmin", "MO-Gymnasium",
        (
            "(reward + 1) / 23.7 - 1 / 19",
            "2 * (reward + 1) / 23.7 - 1 / 19",
            "(reward + 1) / 23.7 - 2 / 19",
        ),
        "w_t·treasure/23.7 + w_s·time/19 with (w_t, w_s) ∈ {(1, 1), (2, 1), (1, 2)}; the "
        "scalar reward is treasure − 1, so treasure = reward + 1 (a per-step "
        "`info.vector_reward[i]` stops the run: see what the suite found)",
    ),
    Task(
        "fourroom_logwelfare", "MO-Gymnasium",
        (
            "2 * info.vector_reward[0] + info.vector_reward[1] + info.vector_reward[2]",
            "info.vector_reward[0] + 2 * info.vector_reward[1] + info.vector_reward[2]",
        ),
        "w · (blue, green, red) with w ∈ {(2, 1, 1), (1, 2, 1)} (only `info.vector_reward[i]` "
        "reads one objective per step)",
    ),
    Task(
        "resource_ggf", "MO-Gymnasium",
        (
            "info.vector_reward[0] + 2 * info.vector_reward[1] + info.vector_reward[2]",
            "info.vector_reward[0] + info.vector_reward[1] + 2 * info.vector_reward[2]",
        ),
        "w · (enemy, gold, gem) with w ∈ {(1, 2, 1), (1, 1, 2)} (only `info.vector_reward[i]` "
        "reads one objective per step)",
    ),
    Task(
        "mcc_goal_per_fuel", "classic control",
        ("reward + 0.09 * square(action[0])", "reward - 0.9 * square(action[0])"),
        "the env's +100 at the flag less w·a² with w ∈ {0.01, 1} (the env's own: 0.1)",
    ),
    Task(
        "invpend_success", "MuJoCo",
        ("reward - 5 * square(obs[1])", "reward - 0.5 * square(obs[0])"),
        "the env's +1 a step less 5·(pole angle)², or less 0.5·(cart position)²",
    ),
    Task(
        "pendulum_entropic", "classic control",
        ("reward + 1 * obs[0]", "reward + 4 * obs[0]"),
        "the env's reward plus w·cos θ (upright), w ∈ {1, 4}",
    ),
    Task(
        "momc_tchebycheff", "MO-Gymnasium",
        (
            "-0.5 * (1 - terminated) - 0.25 * (action[0] == 0) - 0.25 * (action[0] == 2)",
            "-(1 - terminated) - 0.1 * (action[0] == 0) - 0.1 * (action[0] == 2)",
        ),
        "−w·(time, reverse, forward penalties) with w ∈ {(0.5, 0.25, 0.25), (1, 0.1, 0.1)}, "
        "written from the actions (the env pays −1 a step, −1 for action 0, −1 for action 2; "
        "`action == 0` is refused, `action[0] == 0` accepted: see what the suite found)",
    ),
    Task(
        "lunar_success", "Box2D",
        ("reward + 0.3 * (action[0] == 2)", "reward + 100 * terminated * (reward > 50)"),
        "the env's reward with the main engine's fuel refunded, or with the landing bonus doubled",
    ),
    Task(
        "lunarc_fuel_budget", "Box2D",
        ("reward / 100 - 0.005 * (action[0] > 0)", "reward / 100 - 0.02 * (action[0] > 0)"),
        "the return in hundreds less w per main-engine step, w ∈ {0.005, 0.02} (the metric's "
        "penalty: 0.02 a step beyond 100)",
    ),
    Task(
        "swimmer_ratio", "MuJoCo",
        (
            "0.04 * info.x_velocity - 1 * (square(action[0]) + square(action[1])) / 1000",
            "0.04 * info.x_velocity - 10 * (square(action[0]) + square(action[1])) / 1000",
        ),
        "distance − w·effort, w ∈ {1, 10}",
    ),
    Task(
        "mohopper_energy_budget", "MO-Gymnasium (MuJoCo)",
        ("info.x_velocity + 1 * info.reward_ctrl", "info.x_velocity + 5 * info.reward_ctrl"),
        "forward speed + w·(minus the control cost), w ∈ {1, 5}",
    ),
)  # fmt: skip
BY_NAME = {t.name: t for t in TASKS}
#: the tasks whose actions are a Box (the sac backend's)
CONTINUOUS = frozenset({
    "mcc_goal_per_fuel", "invpend_success", "pendulum_entropic", "lunarc_fuel_budget",
    "swimmer_ratio", "mohopper_energy_budget",
})  # fmt: skip


def arm_dir(task: Task, arm: str) -> Path:
    return OUT / task.name / arm


# ---------------------------------------------------------------------------------------- run


def sweep_command(task: Task, arm: str, seeds: int) -> list[str]:
    out = arm_dir(task, arm)
    cmd = [
        str(ROOT / ".venv/bin/metricwrap"), "sweep", str(task.spec.relative_to(ROOT)),
        "--seeds", str(seeds), "--out", str(out.relative_to(ROOT)),
        "--max-concurrent", "1", "--num-cpus", "1",
    ]  # fmt: skip
    for s in TRAINED[arm]:
        cmd += ["--set", s]
    if arm == "ppo-grid":
        cmd += ["--set", "train.engineered_reward=" + ",".join(json.dumps(g) for g in task.grid)]
    if out.exists():
        cmd.append("--resume")
    return cmd


def record(out: Path, entry: dict) -> None:
    """Append a line to the arm's ``provenance.jsonl``: the code its runs were made with."""
    from bench.provenance import git_commit, machine

    out.mkdir(parents=True, exist_ok=True)
    entry = {
        "commit": git_commit("agents", "metrics", "metricwrap", "bench/suite", "bench/*.py"),
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "machine": machine(),
        **entry,
    }
    with open(out / PROVENANCE, "a") as fh:
        fh.write(json.dumps(entry) + "\n")


def run_trained(task: Task, arm: str, seeds: int) -> int:
    out = arm_dir(task, arm)
    done = [t for t in trials(task, arm) if t["status"] == "done"]
    configs = len(task.grid) if arm == "ppo-grid" else 1
    if len({(t["config"], t["seed"]) for t in done if t["seed"] < seeds}) >= configs * seeds:
        return 0
    cmd = sweep_command(task, arm, seeds)
    shown = " ".join(c.replace(str(ROOT) + "/", "") for c in cmd)
    record(out, {"command": shown})
    print(f"[third_party] {task.name} {arm}: {shown}", flush=True)
    with open(out / "sweep.log", "a") as log:
        rc = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode
    record(out, {"finished": rc})
    return rc


WALL = OUT / "_wall"
WALL_ARMS = {"ppo": ["train.method=ppo"], "lr4gpm": []}


def run_wall(task: Task, seed: int = 0) -> dict:
    """PPO and the default LR4GPM on ``task`` started together; each arm's phases
    (:func:`bench.wall_time.phases`), kept in ``wall.json`` once both finished."""
    from bench.provenance import git_commit
    from bench.wall_time import phases

    out = WALL / task.name
    done = out / "wall.json"
    if done.exists():
        return json.loads(done.read_text())
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = {}
    for arm, sets in WALL_ARMS.items():
        run = out / arm
        subprocess.run(["rm", "-rf", str(run)], check=True)  # a wall clock must be whole
        run.parent.mkdir(parents=True, exist_ok=True)
        cmd = [str(ROOT / ".venv/bin/metricwrap"), "train", str(task.spec), "--no-progress",
               "--seed", str(seed), "--out", str(run)]  # fmt: skip
        for x in sets:
            cmd += ["--set", x]
        log = open(out / f"{arm}.log", "w")
        procs[arm] = (subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                       env=env), log)  # fmt: skip
    for arm, (proc, log) in procs.items():
        if proc.wait() != 0:
            raise SystemExit(f"wall {task.name} {arm}: exit {proc.returncode}, see {log.name}")
        log.close()
    result = {
        "commit": git_commit("agents", "metrics", "metricwrap", "bench/suite", "bench/*.py"),
        "date": time.strftime("%Y-%m-%d %H:%M %Z"),
        "seed": seed,
        **{arm: phases(out / arm) for arm in WALL_ARMS},
    }
    done.write_text(json.dumps(result))
    print(f"[third_party] wall {task.name}: {wall_ratio(result):.2f}x", flush=True)
    return result


def wall_ratio(w: dict) -> float:
    return w["lr4gpm"]["wall_no_eval"] / w["ppo"]["wall_no_eval"]


def walls() -> dict[str, dict]:
    return {t.name: json.loads(p.read_text()) for t in TASKS
            if (p := WALL / t.name / "wall.json").exists()}  # fmt: skip


def wall_section() -> list[str]:
    """The paired wall times: per task, both arms' wall without periodic evaluation, the
    ratio, and where LR4GPM's time went."""
    found = walls()
    lines = [
        "## Wall time, paired",
        "",
        "`.venv/bin/python -m bench.third_party wall`: PPO on the env's reward and the default "
        "LR4GPM started together at seed 0, one torch thread each, on the same steps; wall "
        "time without periodic evaluation (s). The machine was shared with other work while "
        "they ran: the pair's ratio holds, the seconds do not.",
        "",
    ]
    if not found:
        return lines + ["Not measured yet.", ""]
    lines += [
        "| task | commit, date | PPO s | LR4GPM s | LR4GPM / PPO | LR4GPM's largest phases (s) |",
        "|---|---|---:|---:|---:|---|",
    ]
    for name, w in found.items():
        top = sorted(w["lr4gpm"]["sums"].items(), key=lambda kv: -kv[1])
        shown = ", ".join(f"{k} {v:.0f}" for k, v in top if k != "eval" and v >= 1)[:120]
        lines.append(
            f"| {name} | {w['commit'].split(' ')[0]}, {w['date']} | "
            f"{w['ppo']['wall_no_eval']:.0f} | {w['lr4gpm']['wall_no_eval']:.0f} | "
            f"{wall_ratio(w):.2f} | {shown} |"
        )
    return lines + [""]


def run_random(task: Task, seeds: int) -> None:
    """The random arm: ``train.eval_sets`` sets of n_η fresh random episodes per seed, scored
    as an evaluation scores a policy (:func:`metricwrap.data.collection.evaluate`)."""
    from metricwrap.data.collection import RandomPolicy, evaluate
    from metricwrap.data.runner import EnvRunner, StepCounter
    from metricwrap.envs import make_vector_env
    from metricwrap.loader import load_plan

    plan = load_plan(task.spec)
    out = arm_dir(task, "random")
    out.mkdir(parents=True, exist_ok=True)
    for seed in range(seeds):
        path = out / f"seed{seed}.json"
        if path.exists():
            continue
        counter = StepCounter()
        runner = EnvRunner(
            make_vector_env(plan.spec.env, num_envs=1), counter, plan.metric.info_keys
        )
        t0 = time.perf_counter()
        try:
            ev = evaluate(
                RandomPolicy(runner), runner, plan.metric, plan.spec.train.eval_sets, "eval",
                1000 * (seed + 1),
            )  # fmt: skip
        finally:
            runner.envs.close()
        row = {
            "metric": ev.score,
            "metric_se": ev.stderr,
            "eval_steps": counter.total,
            "wall_time": round(time.perf_counter() - t0, 3),
            "episodes": len(ev.trajectories),
        }
        path.write_text(json.dumps(row) + "\n")
        print(f"[third_party] {task.name} random seed{seed}: {row}", flush=True)


# ------------------------------------------------------------------------------------ results


def last_row(run: Path) -> dict:
    with open(run / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    evaluated = [r for r in rows if r["metric"]]
    return {**rows[-1], "metric": evaluated[-1]["metric"] if evaluated else ""}


def trials(task: Task, arm: str) -> list[dict]:
    """Every trial of a trained arm on disk: its configuration (the engineered reward for the
    grid), seed, status, error, and, where finished, its final metric and step counts."""
    out = arm_dir(task, arm)
    errors: dict[str, str] = {}  # a trial that raised writes no outcome: the summary has it
    if (out / "summary.json").exists():
        for c in json.loads((out / "summary.json").read_text()).get("configurations", []):
            errors[c["label"]] = "; ".join(c.get("errors") or [])
    found = []
    for run in sorted(p.parent for p in out.glob("*/seed*/run.json")):
        outcome = run / "outcome.json"
        o = (
            json.loads(outcome.read_text())
            if outcome.exists()
            else {"status": "failed" if errors.get(run.parent.name) else "unfinished",
                  "error": errors.get(run.parent.name, "")}
        )  # fmt: skip
        t = {
            "config": run.parent.name,
            "seed": int(run.name[4:]),
            "run": run,
            "status": o.get("status", ""),
            "error": o.get("error") or "",
        }
        if t["status"] == "done" and (run / "metrics.csv").exists():
            row = last_row(run)
            t.update(
                metric=float(row["metric"]),
                env_steps=int(row["env_steps"]),
                eval_steps=int(row["eval_steps"]),
                total_steps=int(row["total_steps"]),
                wall=float(row["wall_time"]),
            )
        t["commit"] = run_commit(run)
        found.append(t)
    return found


def run_commit(run: Path) -> str:
    """The commit a run's code was (log.txt's ``code:`` line), ``*`` where it had changes."""
    log = run / "log.txt"
    text = log.read_text() if log.exists() else ""
    m = re.search(r"\(git ([0-9a-f]+)(, uncommitted changes)?", text)
    return (m.group(1) + ("*" if m.group(2) else "")) if m else "?"


def random_rows(task: Task) -> list[dict]:
    return [
        {**json.loads(p.read_text()), "seed": int(p.stem[4:])}
        for p in sorted(arm_dir(task, "random").glob("seed*.json"))
    ]


def commits(task: Task, arm: str) -> list[str]:
    """The commits an arm's sweeps were started at, short, ``*`` where the tree had changes."""
    path = arm_dir(task, arm) / PROVENANCE
    if not path.exists():
        return []
    seen = []
    for e in map(json.loads, path.read_text().splitlines()):
        c = e["commit"].split(" ")[0] + ("*" if "uncommitted" in e["commit"] else "")
        if "command" in e and c not in seen:
            seen.append(c)
    return seen


def mean_se(values: list[float]) -> tuple[float, float | None]:
    v = np.asarray(values, dtype=float)
    return float(v.mean()), (float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else None)


def show(m: tuple[float, float | None]) -> str:
    return f"{m[0]:.4g}" + ("" if m[1] is None else f" ± {m[1]:.2g}")


@dataclass
class Arm:
    label: str
    seeds: list[int]
    metric: tuple[float, float | None]
    env_steps: float | None  # means over seeds
    eval_steps: float
    wall: float
    failed: list[str]
    config: str = ""
    per_seed: str = ""  # "value (commit)" per finished seed


def summarise(task: Task) -> dict[str, Arm | None]:
    """Per arm the seeds that finished and their means; the grid's best weighting (by mean
    final metric over the seeds it finished)."""
    arms: dict[str, Arm | None] = {}
    rand = random_rows(task)
    arms["random"] = (
        Arm(
            "random",
            [r["seed"] for r in rand],
            mean_se([r["metric"] for r in rand]),
            None,
            float(np.mean([r["eval_steps"] for r in rand])),
            float(np.mean([r["wall_time"] for r in rand])),
            [],
            per_seed=", ".join(f"{r['metric']:.4g}" for r in rand),
        )
        if rand
        else None
    )
    for arm in task.arms[1:]:
        ts = trials(task, arm)
        by_config: dict[str, list[dict]] = {}
        for t in ts:
            by_config.setdefault(t["config"], []).append(t)
        best: Arm | None = None
        for config, group in by_config.items():
            done = [t for t in group if "metric" in t]
            failed = [
                f"seed{t['seed']}: {t['error'] or t['status']}"
                for t in group
                if t not in done and t["status"] != "unfinished"
            ]
            if not done:
                if best is None:
                    best = Arm(arm, [], (math.nan, None), None, 0, 0, failed, config)
                continue
            a = Arm(
                arm,
                [t["seed"] for t in done],
                mean_se([t["metric"] for t in done]),
                float(np.mean([t["env_steps"] for t in done])),
                float(np.mean([t["eval_steps"] for t in done])),
                float(np.mean([t["wall"] for t in done])),
                failed,
                config,
                ", ".join(f"{t['metric']:.4g} ({t['commit']})" for t in done),
            )
            if best is None or not best.seeds or a.metric[0] > best.metric[0]:
                best = a
        arms[arm] = best
    return arms


def grid_rows(task: Task) -> list[str]:
    """Every weighting of the grid: its final metric, so the choice of the best is visible."""
    by_config: dict[str, list[dict]] = {}
    for t in trials(task, "ppo-grid"):
        by_config.setdefault(t["config"], []).append(t)
    lines = []
    for expr in task.grid:
        group = next((g for c, g in by_config.items() if _same(c, expr)), [])
        done = [t for t in group if "metric" in t]
        errors = sorted({t["error"].splitlines()[0][:160] for t in group if t["error"]})
        shown = show(mean_se([t["metric"] for t in done])) if done else "—"
        note = f" (failed: {'; '.join(errors)})" if errors else ""
        lines.append(f"  - `{expr}`: {shown}, {len(done)} seed(s){note}")
    return lines


def _same(label: str, expr: str) -> bool:
    from metricwrap.sweep.grid import _UNSAFE

    return label == _UNSAFE.sub("_", f"train.engineered_reward={expr}")


def best_baseline(arms: dict[str, Arm | None]) -> Arm | None:
    """The better of PPO on the env's reward and the grid's best weighting (None: neither ran)."""
    base = [a for k in ("ppo", "ppo-grid") if (a := arms.get(k)) is not None and a.seeds]
    return max(base, key=lambda a: a.metric[0]) if base else None


def normalised(arms: dict[str, Arm | None], key: str = "lr4gpm") -> tuple[float | None, str]:
    """(arm ``key`` − random) / (best baseline − random), and the baseline it took."""
    rand, lr, best = arms.get("random"), arms.get(key), best_baseline(arms)
    if rand is None or lr is None or not lr.seeds or best is None:
        return None, ""
    gap = best.metric[0] - rand.metric[0]
    if gap <= 0:
        return None, best.label
    return (lr.metric[0] - rand.metric[0]) / gap, best.label


def task_section(task: Task) -> tuple[list[str], dict]:
    from metricwrap.loader import load_plan

    spec = load_plan(task.spec).spec
    arms = summarise(task)
    lines = [
        f"### {task.name} ({task.family}: `{spec.env.id}`, {spec.train.total_steps:,} steps)",
        "",
        f"`bench/suite/{task.name}.yaml`; ρ = `{spec.metric.aggregator}` over "
        + ", ".join(f"{k} = `{v}`" for k, v in spec.metric.components.items())
        + f"; n_η = {spec.metric.set_size}; evaluation: {spec.train.eval_sets} sets every "
        f"{spec.train.eval_every:,} steps.",
        "",
        "| arm | final metric (mean ± s.e.) | seeds (ids) | env steps (budget) | eval steps "
        "| wall s | per seed (commit of its code) |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for key in task.arms:
        a = arms.get(key)
        if a is None:
            lines.append(f"| {key} | not run | 0 | | | | |")
            continue
        label = key if key != "ppo-grid" or not a.seeds else f"{key} (best weighting)"
        if not a.seeds:
            lines.append(f"| {label} | failed: {'; '.join(a.failed)[:300]} | 0 | | | | |")
            continue
        steps = "—" if a.env_steps is None else f"{a.env_steps:,.0f}"
        failed = f" ({len(a.failed)} failed)" if a.failed else ""
        ids = ",".join(map(str, a.seeds))
        lines.append(
            f"| {label} | {show(a.metric)} | {len(a.seeds)} ({ids}){failed} | {steps} "
            f"| {a.eval_steps:,.0f} | {a.wall:,.1f} | {a.per_seed} |"
        )
    fails = [f"  - {a.label} {f[:400]}" for a in arms.values() if a is not None for f in a.failed]
    lines += ["", "Trials that stopped:", *fails] if fails else []
    made = "; ".join(f"{a} {', '.join(c)}" for a in task.arms[1:] if (c := commits(task, a)))
    lines += ["", f"Grid ({task.grid_note}):", *grid_rows(task), ""]
    lines += [f"Runs started at: {made}.", ""] if made else []
    score, base = normalised(arms)
    return lines, {"task": task.name, "arms": arms, "score": score, "base": base}


def beats(lr: Arm, base: Arm) -> bool:
    """LR4GPM ≥ the baseline within one s.e. (of the difference; 0 where a side has 1 seed)."""
    se = math.hypot(lr.metric[1] or 0.0, base.metric[1] or 0.0)
    return lr.metric[0] >= base.metric[0] - se


def summary(rows: list[dict]) -> list[str]:
    paired = walls()
    lines = [
        "## Summary",
        "",
        "Normalised score = (LR4GPM − random) / (best baseline − random): random = 0, the better "
        "of PPO on the env's reward and the grid's best = 1 (undefined where no baseline beats "
        "random). Means over the seeds each arm finished.",
        "",
        "| task | random | best baseline | LR4GPM | normalised | LR4GPM ≥ best baseline "
        "(1 s.e.) | LR4GPM > random | wall LR4GPM / PPO (paired) |",
        "|---|---:|---:|---:|---:|---|---|---:|",
    ]
    for r in rows:
        arms = r["arms"]
        rand, lr, best = arms.get("random"), arms.get("lr4gpm"), best_baseline(arms)
        have_lr = lr is not None and bool(lr.seeds)
        cells = [
            show(rand.metric) if rand else "not run",
            f"{show(best.metric)} ({best.label})" if best else "not run",
            show(lr.metric)
            if have_lr
            else (("failed" if lr.failed else "not finished") if lr else "not run"),
            "—" if r["score"] is None else f"{r['score']:.3f}",
            ("yes" if beats(lr, best) else "no") if have_lr and best else "—",
            ("yes" if lr.metric[0] > rand.metric[0] else "no") if have_lr and rand else "—",
            f"{wall_ratio(w):.2f}" if (w := paired.get(r["task"])) else "—",
        ]
        lines.append(f"| {r['task']} | " + " | ".join(cells) + " |")
    return lines


def targets(rows: list[dict]) -> list[str]:
    compared = []
    for r in rows:
        arms = r["arms"]
        lr, best = arms.get("lr4gpm"), best_baseline(arms)
        if lr is not None and lr.seeds and best is not None:
            compared.append((r, lr, best))
    won = [r["task"] for r, lr, best in compared if beats(lr, best)]
    above = [
        r["task"]
        for r, lr, _ in compared
        if r["arms"].get("random") and lr.metric[0] > r["arms"]["random"].metric[0]
    ]
    scores = [r["score"] for r in rows if r["score"] is not None]
    failed = [
        f"{r['task']} {a.label}"
        for r in rows
        for a in r["arms"].values()
        if a is not None and a.failed
    ]
    paired = walls()
    walls_ = [(r["task"], wall_ratio(paired[r["task"]])) for r, _, _ in compared
              if r["task"] in paired]  # fmt: skip
    n = len(compared)
    return [
        "## The issue's targets, against what was measured",
        "",
        f"- LR4GPM ≥ the better PPO baseline (within one s.e.) on ≥ 75 % of the tasks: "
        f"{len(won)} of {n} tasks compared ({', '.join(won) or 'none'})"
        + (f" = {len(won) / n:.0%}" if n else ""),
        f"- LR4GPM above random on every task: {len(above)} of {n} "
        f"(not above: {', '.join(sorted(set(r['task'] for r, _, _ in compared) - set(above)))})",
        f"- mean normalised score ≥ 1.0: {np.mean(scores):.3f} over {len(scores)} tasks"
        if scores
        else "- mean normalised score ≥ 1.0: no task has one yet",
        f"- no task stops with an error: {'; '.join(failed) or 'no trial failed'}",
        "- wall time per task ≤ 2× PPO's (paired, without periodic evaluation): "
        + (", ".join(f"{t} {w:.2f}×" for t, w in walls_) or "nothing measured paired yet")
        + (
            f"; not measured paired: {', '.join(m)}"
            if (m := [r["task"] for r, _, _ in compared if r["task"] not in paired])
            else ""
        ),
        "- MuJoCo 1M figures of docs/RESULTS.md: not measured here (the suite does not run them)",
        "",
    ]


def _cell(a: Arm | None) -> str:
    return show(a.metric) if a is not None and a.seeds else "not run"


def fit_rows_section(rows: list[dict]) -> list[str]:
    """The default LR4GPM (every step read by the fit) beside ``reward.fit_rows: 64`` (the
    gradient through 64 sampled steps of a longer trajectory, the loss on every step):
    metric, normalised score and the difference in s.e."""
    if not any(r["arms"].get(FIT_ROWS) for r in rows):
        return []
    lines = [
        "## The fit's rows: `reward.fit_rows: 64` against every row (the default)",
        "",
        f"`--arms {FIT_ROWS}`: the default LR4GPM with `reward.fit_rows: 64`: each reward "
        "gradient step back-propagates through 64 sampled steps of a longer trajectory, the "
        "loss valued on every step. *difference* is 64 rows − every row in units of its "
        "standard error.",
        "",
        "| task | every row (the default) | normalised | `fit_rows: 64` | normalised "
        "| difference (s.e.) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        arms = r["arms"]
        old, new = arms.get("lr4gpm"), arms.get(FIT_ROWS)
        norm = {
            k: "—" if (v := normalised(arms, k)[0]) is None else f"{v:.3f}"
            for k in ("lr4gpm", FIT_ROWS)
        }
        diff = "—"
        if old is not None and old.seeds and new is not None and new.seeds:
            se = math.hypot(old.metric[1] or 0.0, new.metric[1] or 0.0)
            gap = new.metric[0] - old.metric[0]
            diff = f"{gap:+.3g} ({gap / se:+.1f})" if se > 0 else f"{gap:+.3g}"
        lines.append(
            f"| {r['task']} | {_cell(old)} | {norm['lr4gpm']} | {_cell(new)} | {norm[FIT_ROWS]} "
            f"| {diff} |"
        )
    return lines + [""]


def sac_section(rows: list[dict]) -> list[str]:
    """The continuous-action tasks: the default LR4GPM (ppo) beside LR4GPM on the sac backend,
    each normalised as the summary normalises (random = 0, best PPO baseline = 1)."""
    lines = [
        "## LR4GPM on the sac backend (the continuous-action tasks)",
        "",
        f"`--arms {SAC}`: the spec as written with `agent.backend: sac` at its defaults (one "
        "gradient step per env step, no candidates; every env step counted as for the other "
        "arms). Normalised as in the summary; *wall s* is each arm's own run (not paired).",
        "",
        "| task | random | best baseline | LR4GPM (ppo) | normalised | LR4GPM (sac) | normalised "
        "| seeds (sac) | env steps (sac) | wall s (ppo, sac) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["task"] not in CONTINUOUS:
            continue
        arms = r["arms"]
        rand, ppo, sac = arms.get("random"), arms.get("lr4gpm"), arms.get(SAC)
        best = best_baseline(arms)
        norm = {
            k: "—" if (v := normalised(arms, k)[0]) is None else f"{v:.3f}" for k in ("lr4gpm", SAC)
        }
        ran = sac is not None and sac.seeds
        lines.append(
            f"| {r['task']} | {_cell(rand)} | {_cell(best)} | {_cell(ppo)} | {norm['lr4gpm']} "
            f"| {_cell(sac)} | {norm[SAC]} | {len(sac.seeds) if ran else 0} "
            f"| {f'{sac.env_steps:,.0f}' if ran else '—'} "
            f"| {f'{ppo.wall:,.0f}' if ppo is not None and ppo.seeds else '—'}, "
            f"{f'{sac.wall:,.0f}' if ran else '—'} |"
        )
    return lines + [""]


def status() -> list[str]:
    """What ran and what did not, per task and arm (seeds finished, failed, absent)."""
    lines = ["## What ran", "", "| task | " + " | ".join(ALL_ARMS) + " |",
             "|---|" + "---|" * len(ALL_ARMS)]  # fmt: skip
    for task in TASKS:
        cells = []
        for arm in ALL_ARMS:
            if arm not in task.arms:
                cells.append("— (discrete actions)")
                continue
            if arm == "random":
                cells.append(f"{len(random_rows(task))} seed(s)")
                continue
            ts = trials(task, arm)
            done = sum(1 for t in ts if "metric" in t)
            bad = sum(1 for t in ts if t["status"] not in ("done", "unfinished"))
            going = sum(1 for t in ts if t["status"] == "unfinished")
            started = (arm_dir(task, arm) / PROVENANCE).exists()
            cells.append(
                f"{done} run(s) done"
                + (f", {bad} failed" if bad else "")
                + (f", {going} unfinished (running or interrupted)" if going else "")
                if ts
                else ("started, none finished" if started else "not run")
            )
        lines.append(f"| {task.name} | " + " | ".join(cells) + " |")
    return lines + [""]


def curves() -> Path | None:
    """bench/results/third_party.curves.csv: :func:`bench.curves.aggregate` over every trained
    arm (each grid weighting its own arm)."""
    from bench.curves import FIELDS, aggregate

    arms = ["ppo", "ppo-grid/*", "lr4gpm", FIT_ROWS, SAC]
    rows = aggregate(ROOT / "bench/runs", [f"third_party/*/{a}" for a in arms])
    if not rows:
        return None
    path = RESULTS / "third_party.curves.csv"
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return path


def plot(rows: list[dict]) -> Path | None:
    scored = [r for r in rows if r["score"] is not None]
    if not scored:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.45 * len(scored) + 1.2))
    names = [r["task"] for r in scored]
    ax.barh(names, [r["score"] for r in scored], color="tab:blue")
    ax.axvline(0, color="grey", lw=0.8)
    ax.axvline(1, color="tab:red", lw=1, ls="--", label="best baseline")
    ax.invert_yaxis()
    ax.set_xlabel("normalised score of default LR4GPM (random = 0, best PPO baseline = 1)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    path = RESULTS / "third_party.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: the page's hand-written sections (the reading of the numbers; the library problems the
#: suite met, each with its spec, command and message), carried over when the tables are rewritten
KEPT = ("## Reading the numbers", "## What the suite found")


def kept(heading: str) -> str:
    """Section ``heading`` of the page as it stands (up to the next ``## ``), or a stub."""
    text = PAGE.read_text() if PAGE.exists() else ""
    if heading not in text:
        return f"{heading}\n\n(none written yet)\n"
    return heading + text.split(heading, 1)[1].split("\n## ", 1)[0].rstrip("\n") + "\n"


def report() -> None:
    from bench.provenance import git_commit, machine

    sections, rows = [], []
    for task in TASKS:
        lines, row = task_section(task)
        sections += lines
        rows.append(row)
    curves_path, png = curves(), plot(rows)
    starts = sorted({c for task in TASKS for arm in task.arms[1:] for c in commits(task, arm)})
    notes = [kept(h) for h in KEPT]
    text = [
        "# The third-party metric suite: default LR4GPM against what a user has without it",
        "",
        "- command: `.venv/bin/python -m bench.third_party run --seeds N` (resumable), then "
        "`.venv/bin/python -m bench.third_party report`",
        f"- page written at commit {git_commit('agents', 'metrics', 'metricwrap', 'bench/*.py')}, "
        f"{time.strftime('%Y-%m-%d %H:%M %Z')}; machine: {machine()}",
        f"- runs started at {len(starts)} commits ({', '.join(starts) or 'none yet'}; * = with "
        "uncommitted changes): the library changed under the suite while it ran; each task "
        "names its arms' commits, each arm's `provenance.jsonl` the full record",
        "",
        "Every env step is counted: *env steps* is what the method spent against "
        "`train.total_steps` (random fill, training, candidates, selection: metrics.csv's "
        "`env_steps`), *eval steps* the periodic evaluations counted apart (`eval_steps`; "
        "`total_steps` = the two together), *wall s* the run's `wall_time` (evaluations included). "
        "The random arm spends only evaluation steps.",
        "",
        *status(),
        *summary(rows),
        "",
        *([f"![normalised scores]({png.name})", ""] if png else []),
        *targets(rows),
        *wall_section(),
        *fit_rows_section(rows),
        *sac_section(rows),
        *notes,
        "## Tasks",
        "",
        *sections,
        "## Curves and raw runs",
        "",
        "Mean ± s.e. over seeds at each evaluation of every trained arm (each grid weighting its "
        "own arm): [`third_party.curves.csv`](third_party.curves.csv), the rows of "
        "`bench.curves.aggregate`. The raw runs are not committed: `python -m bench.third_party "
        "run` writes them under `bench/runs/third_party/<task>/<arm>/`, resuming what is there."
        if curves_path
        else "No trained run has finished yet.",
        "",
    ]
    PAGE.write_text("\n".join(text))
    print(f"→ {PAGE.relative_to(ROOT)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("command", choices=("run", "report", "wall"))
    ap.add_argument("--seeds", type=int, default=3, help="seeds 0 … N−1 per arm")
    ap.add_argument("--tasks", default=None, help="comma-separated (default: every task)")
    ap.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated of {ALL_ARMS}")
    args = ap.parse_args()
    tasks = [BY_NAME[n] for n in args.tasks.split(",")] if args.tasks else list(TASKS)
    arms = args.arms.split(",")
    if unknown := set(arms) - set(ALL_ARMS):
        raise SystemExit(f"--arms: unknown {sorted(unknown)} (known: {', '.join(ALL_ARMS)})")
    if args.command == "wall":
        for task in tasks:
            run_wall(task)
    if args.command == "run":
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        # random everywhere first (seconds), then each task's PPO and LR4GPM, then the grids:
        # a first pass reaches every task's two main arms before any grid
        if "random" in arms:
            for task in tasks:
                run_random(task, args.seeds)
        for task in tasks:
            for arm in (a for a in ("ppo", "lr4gpm", FIT_ROWS) if a in arms):
                run_trained(task, arm, args.seeds)
        if "ppo-grid" in arms:
            for task in tasks:
                run_trained(task, "ppo-grid", args.seeds)
        if SAC in arms:
            for task in (t for t in tasks if SAC in t.arms):
                run_trained(task, SAC, args.seeds)
    report()


if __name__ == "__main__":
    sys.exit(main())
