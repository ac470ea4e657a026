"""The sac backend against Stable-Baselines3's SAC: speed side by side on HalfCheetah-v5, and
100k-step runs of each on the env's reward (HalfCheetah-v5, or Hopper-v5 with ``--env hopper``).

Run from the repository root, one process at a time (each step is resumable: re-run the same
command after an interruption):

    .venv/bin/python bench/sac_compare.py speed --steps 3000 --rounds 2   # env steps/s
    .venv/bin/python bench/sac_compare.py run ours --steps 100000 --seed 0
    .venv/bin/python bench/sac_compare.py run sb3 --steps 100000 --seed 0
    .venv/bin/python bench/sac_compare.py run ours --env hopper --steps 100000 --seed 0
    .venv/bin/python bench/sac_compare.py run lr4gpm_sac --steps 20000 --seed 0
    .venv/bin/python bench/sac_compare.py run lr4gpm_ppo --steps 20000 --seed 0
    .venv/bin/python bench/sac_compare.py probe --seed 0                   # r_ψ off its data
    .venv/bin/python bench/sac_compare.py report                           # the results page

``speed`` alternates the two learners in one process, ``rounds`` times: each does
``--warmup`` steps of uniformly random actions (SAC's learning_starts; untimed) and then
``--steps`` env steps, each followed by one gradient step, timed. Both use the SAC literature's
settings (Adam 3·10⁻⁴, batch 256, 256×256 ReLU nets, τ 0.005, γ 0.99, automatic α, replay 10⁶)
and one torch thread; ours runs through the backend's own ``learn`` on an EnvRunner exactly as
the trainer calls it, SB3 through ``SAC.learn``. The raw env's step rate is measured in the same
process as a ceiling.

``run ours`` is ``metricwrap train`` of ``specs/<env>.yaml``'s metric (ν = the discounted return
at the spec's γ — 0.999 for halfcheetah, 0.99 for hopper — ρ = identity) with
``train.method: ppo`` (the env's own reward) and ``agent.backend: sac`` at its defaults,
evaluated at the end on 2 sets of 5 fresh episodes (resumed with ``--resume`` if its run
directory holds a checkpoint). ``run sb3`` is SB3's SAC
with the same settings (learning_starts 5,000 as ours, not SB3's default 100), saved with its
replay buffer every 5,000 steps (resumed from there),
evaluated on the same 10 fresh episodes with the same ν. ``run lr4gpm_sac`` / ``lr4gpm_ppo``
are LR4GPM with r_ψ learning ν (``reward.decompose: learned``, the spec's) on either backend,
metricwrap's default outer loop (default fill, selection within 20 % of the steps; ppo races 8
candidates, sac has none), the spec's PPO parameters for ppo and sac's defaults;
``lr4gpm_sac_rrd`` is lr4gpm_sac with ``reward.fit_loss: rrd`` (each episode's own ν as the target
of its sampled subsequences, instead of sets' ρ).

``probe`` asks what the learned reward of a finished ``lr4gpm_sac`` run (HalfCheetah, its seed)
would pay elsewhere: it plays fresh episodes of SAC trained on the env's reward (``run ours``, the
same seed), of the lr4gpm_sac run's own policy and of uniformly random actions, and scores each
with the true ν and with the run's r_ψ (its learned return R_ψ at ν's γ), with the per-step
correlation of r_ψ with the env's reward and with the forward velocity. Raw output goes to
``bench/runs/sac/``; ``report`` writes ``bench/results/sac.md`` from it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.provenance import git_commit, machine  # noqa: E402 (after the sys.path insert)

ENV_ID = "HalfCheetah-v5"  # the speed comparison's env
#: the learning runs' envs: (env id, ν's γ as specs/<env>.yaml states it)
ENVS = {"halfcheetah": ("HalfCheetah-v5", 0.999), "hopper": ("Hopper-v5", 0.99)}
RAW = ROOT / "bench" / "runs" / "sac"
RESULTS = ROOT / "bench" / "results" / "sac.md"
NOTES = "<!-- written by hand below: report keeps it -->"
CODE = ("agents/sac",)
LEARNING_STARTS = 5000  # both learners: uniformly random steps before the first update


def _threads() -> None:
    import torch

    torch.set_num_threads(1)


def _append(name: str, row: dict) -> None:
    RAW.mkdir(parents=True, exist_ok=True)
    row = {**row, "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
           "commit": git_commit(*CODE)}  # fmt: skip
    with open(RAW / name, "a") as f:
        f.write(json.dumps(row) + "\n")


# ---- speed ---------------------------------------------------------------------------------


def ours_speed(warmup: int, steps: int, seed: int) -> float:
    """Env steps/s of the sac backend's learn loop after `warmup` random steps."""
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from metricwrap.agents.sac import BACKEND
    from metricwrap.data.runner import EnvRunner, StepCounter
    from metricwrap.methods.base import identity_rho
    from metricwrap.reward.source import EnvReward

    envs = SyncVectorEnv([lambda: gym.make(ENV_ID)], autoreset_mode=AutoresetMode.SAME_STEP)
    runner = EnvRunner(envs, StepCounter(), set())
    runner.reset(seed=seed)
    chunk = 500
    agent = BACKEND.create(
        runner.single_observation_space, runner.single_action_space, 1,
        {"learning_starts": warmup, "steps_per_learn": chunk}, seed,
    )  # fmt: skip
    reward = EnvReward()
    for _ in range(warmup // chunk):
        agent.learn(runner, reward, identity_rho)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps // chunk):
        agent.learn(runner, reward, identity_rho)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    envs.close()
    done = (steps // chunk) * chunk
    return done / dt, done / dc


def sb3_speed(warmup: int, steps: int, seed: int) -> float:
    """Env steps/s of SB3's SAC.learn after `warmup` random steps (learning_starts)."""
    import gymnasium as gym
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    class Clock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.start: tuple[float, float] | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps == warmup:
                self.start = (time.perf_counter(), time.process_time())
            return True

    model = SAC("MlpPolicy", gym.make(ENV_ID), learning_starts=warmup, seed=seed, device="cpu")
    clock = Clock()
    model.learn(warmup + steps, callback=clock)
    dt, dc = time.perf_counter() - clock.start[0], time.process_time() - clock.start[1]
    return steps / dt, steps / dc


def raw_speed(steps: int, seed: int) -> float:
    import gymnasium as gym

    env = gym.make(ENV_ID)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def speed(args: argparse.Namespace) -> None:
    _threads()
    for r in range(args.rounds):
        for name, fn in (("ours", ours_speed), ("sb3", sb3_speed)):
            rate, cpu_rate = fn(args.warmup, args.steps, r)
            _append("speed.jsonl", {"learner": name, "round": r, "warmup": args.warmup,
                                    "steps": args.steps, "steps_per_s": rate,
                                    "steps_per_cpu_s": cpu_rate})  # fmt: skip
            print(f"round {r} {name}: {rate:.1f} env steps/s, {cpu_rate:.1f} per CPU s", flush=True)
        rate = raw_speed(5000, r)
        _append("speed.jsonl", {"learner": "raw env", "round": r, "steps": 5000,
                                "steps_per_s": rate})  # fmt: skip
        print(f"round {r} raw env: {rate:.0f} env steps/s", flush=True)


# ---- 100k runs -----------------------------------------------------------------------------


def evaluate(act, env_name: str, episodes: int = 10) -> dict:
    """ν (the discounted return at the spec's γ) of `episodes` fresh episodes (seeds
    10,000 + k) of ``act(obs, deterministic)``, deterministic and sampled: means and standard
    errors."""
    import gymnasium as gym
    import numpy as np

    env_id, nu_gamma = ENVS[env_name]
    env = gym.make(env_id)
    out = {}
    for name, deterministic in (("deterministic", True), ("sampled", False)):
        returns = []
        for k in range(episodes):
            obs, _ = env.reset(seed=10_000 + k)
            ret, disc, done = 0.0, 1.0, False
            while not done:
                obs, r, term, trunc, _ = env.step(act(obs, deterministic))
                ret += disc * float(r)
                disc *= nu_gamma
                done = term or trunc
            returns.append(ret)
        out[f"metric_{name}"] = float(np.mean(returns))
        out[f"metric_{name}_se"] = float(np.std(returns) / len(returns) ** 0.5)
    return out


def _run_dir(env_name: str, learner: str, seed: int, steps: int) -> Path:
    """``bench/runs/sac/<learner>_s<seed>_<steps>``, prefixed ``<env>_`` beside halfcheetah."""
    prefix = "" if env_name == "halfcheetah" else f"{env_name}_"
    return RAW / f"{prefix}{learner}_s{seed}_{steps}"


def run_ours(env_name: str, steps: int, seed: int) -> dict:
    from metricwrap.loader import load_plan
    from metricwrap.train import train

    out = _run_dir(env_name, "ours", seed, steps)
    plan = load_plan(str(ROOT / "specs" / f"{env_name}.yaml"), {
        "train.method": "ppo", "train.total_steps": steps, "train.eval_every": steps,
        "train.eval_sets": 2, "agent.backend": "sac", "agent.params": {},
        "train.torch_threads": 1,
    })  # fmt: skip
    resume = (out / "checkpoint.pt").exists()
    result = train(plan, seed=seed, run_dir=out, resume=resume, progress=False)
    rows = result.records()
    return {
        "trainer_metric": result.final_metric,  # the trainer's evaluation: sampled actions
        **evaluate(lambda obs, det: result.act(obs, deterministic=det), env_name),
        "env_steps": result.env_steps,
        "train_wall_s": float(rows[-1]["wall_time"]),
        "resumed": resume,
    }


#: LR4GPM on the learned reward (specs/halfcheetah.yaml: reward.decompose learned), metricwrap's
#: default outer loop rather than the spec's paper settings, per backend
LR4GPM_OUTER = {
    "outer.initial_trajectories": None,  # the default fill (a share of the steps)
    "outer.selection_budget": 0.2,
    "outer.candidate_episodes": True,
}
LR4GPM_BACKENDS = {
    "lr4gpm_sac": {"agent.backend": "sac", "agent.params": {}, "outer.candidates": 0,
                   "outer.candidate_data": "fresh", "outer.selection_reuse": False},
    "lr4gpm_ppo": {"outer.candidates": 8, "outer.candidate_data": "rollout",
                   "outer.selection_reuse": True},  # the spec's PPO parameters
}  # fmt: skip
LR4GPM_BACKENDS["lr4gpm_sac_rrd"] = {**LR4GPM_BACKENDS["lr4gpm_sac"], "reward.fit_loss": "rrd"}


def run_lr4gpm(env_name: str, learner: str, steps: int, seed: int) -> dict:
    from metricwrap.loader import load_plan
    from metricwrap.train import train

    out = _run_dir(env_name, learner, seed, steps)
    overrides = {
        "train.method": "lr4gpm", "train.total_steps": steps, "train.eval_every": steps,
        "train.eval_sets": 2, "train.torch_threads": 1, **LR4GPM_OUTER,
        **LR4GPM_BACKENDS[learner],
    }  # fmt: skip
    plan = load_plan(str(ROOT / "specs" / f"{env_name}.yaml"), overrides)
    resume = (out / "checkpoint.pt").exists()
    result = train(plan, seed=seed, run_dir=out, resume=resume, progress=False)
    rows = result.records()
    return {
        "trainer_metric": result.final_metric,
        **evaluate(lambda obs, det: result.act(obs, deterministic=det), env_name),
        "env_steps": result.env_steps,
        "train_wall_s": float(rows[-1]["wall_time"]),
        "resumed": resume,
    }


def run_sb3(env_name: str, steps: int, seed: int) -> dict:
    import gymnasium as gym
    from stable_baselines3 import SAC

    out = _run_dir(env_name, "sb3", seed, steps)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(ENVS[env_name][0])
    chunk, model_file, buffer_file = 5000, out / "model.zip", out / "replay.pkl"
    clock_file = out / "wall.json"
    wall = json.loads(clock_file.read_text())["wall"] if clock_file.exists() else 0.0
    if model_file.exists():
        model = SAC.load(model_file, env=env, device="cpu")
        model.load_replay_buffer(buffer_file)
    else:
        # the SAC literature's 5,000 random steps, as ours (SB3's own default is 100)
        model = SAC("MlpPolicy", env, seed=seed, device="cpu", learning_starts=LEARNING_STARTS)
    while model.num_timesteps < steps:
        t0 = time.perf_counter()
        model.learn(min(chunk, steps - model.num_timesteps), reset_num_timesteps=False)
        wall += time.perf_counter() - t0
        model.save(model_file)
        model.save_replay_buffer(buffer_file)
        clock_file.write_text(json.dumps({"wall": wall, "steps": model.num_timesteps}))
    return {
        **evaluate(lambda obs, det: model.predict(obs, deterministic=det)[0], env_name),
        "env_steps": int(model.num_timesteps),
        "train_wall_s": wall,
    }


def run(args: argparse.Namespace) -> None:
    _threads()
    if args.learner in LR4GPM_BACKENDS:
        row = run_lr4gpm(args.env, args.learner, args.steps, args.seed)
    else:
        row = (run_ours if args.learner == "ours" else run_sb3)(args.env, args.steps, args.seed)
    _append("runs.jsonl", {"env": args.env, "learner": args.learner, "seed": args.seed,
                           "steps": args.steps, **row})  # fmt: skip
    print(json.dumps(row), flush=True)


# ---- the results page ----------------------------------------------------------------------


# ---- what the learned reward pays off its data --------------------------------------------


def probe(args: argparse.Namespace) -> None:
    """Score fresh episodes of three policies with the true ν and with a finished lr4gpm_sac
    run's r_ψ (see the module docstring)."""
    import gymnasium as gym
    import numpy as np
    import torch

    from metricwrap.evaluation import load_run_agent
    from metricwrap.loader import load_plan
    from metricwrap.reward.network import RewardNet
    from metricwrap.train import checkpoint

    _threads()
    env_id, gamma = ENVS["halfcheetah"]
    learned = _run_dir("halfcheetah", "lr4gpm_sac", args.seed, args.steps)
    state = checkpoint.load(learned / "checkpoint.pt")["reward"]["net"]
    env = gym.make(env_id)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    widths = [v.shape[0] for k, v in state.items() if k.endswith("weight")]
    net = RewardNet(obs_dim, act_dim, widths[-1], widths[:-1])
    net.load_state_dict(state)

    def policy(run: Path):
        plan = load_plan(str(run / "spec.yaml"))
        agent = load_run_agent(run, plan, env.observation_space, env.action_space)
        return lambda obs: np.asarray(agent.act(obs[None], deterministic=True)).reshape(-1)

    rng = np.random.default_rng(args.seed)
    policies = {
        "SAC on the env's reward (run ours)": policy(_run_dir("halfcheetah", "ours", args.seed,
                                                              args.steps)),
        "LR4GPM on sac (the run's own policy)": policy(learned),
        "uniformly random actions": lambda obs: rng.uniform(-1.0, 1.0, act_dim),
    }  # fmt: skip
    discount = gamma ** np.arange(env.spec.max_episode_steps)
    for name, act in policies.items():
        for k in range(args.episodes):
            obs, _ = env.reset(seed=20_000 + k)
            rows, rewards, done = [], [], False
            while not done:
                action = np.asarray(act(obs), dtype=np.float32)
                rows.append(np.concatenate([obs, action]))
                obs, reward, terminated, truncated, _ = env.step(action)
                rewards.append(reward)
                done = terminated or truncated
            x = torch.as_tensor(np.array(rows), dtype=torch.float32)
            with torch.no_grad():
                r_psi = net(x[:, :obs_dim], x[:, obs_dim:]).sum(-1).numpy()
            r, d = np.array(rewards), discount[: len(rewards)]
            velocity = x[:, 8].numpy()  # HalfCheetah's observation 8: the torso's x velocity
            _append("probe.jsonl", {
                "seed": args.seed, "steps": args.steps, "policy": name, "episode": k,
                "nu": float(d @ r), "learned": float(d @ r_psi),
                "corr_reward": float(np.corrcoef(r, r_psi)[0, 1]),
                "corr_velocity": float(np.corrcoef(velocity, r_psi)[0, 1]),
            })  # fmt: skip
            print(f"{name} episode {k}: ν {d @ r:.1f}, R_ψ {d @ r_psi:.1f}", flush=True)


def _rows(name: str) -> list[dict]:
    path = RAW / name
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def report(args: argparse.Namespace) -> None:
    lines = [
        "# SAC: the sac backend beside Stable-Baselines3's SAC (HalfCheetah-v5, Hopper-v5)",
        "",
        "Generated by `bench/sac_compare.py report` from the raw output of the commands below "
        "(see the script's docstring for what each measures).",
        "",
        f"- machine: {machine()}",
        f"- report written: {datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')}",
        "",
        "## Env steps per second, side by side",
        "",
        "Command: `.venv/bin/python bench/sac_compare.py speed --steps S --warmup W --rounds R`. "
        "One gradient step per env step, batch 256, 256×256 nets, one torch thread; the rate "
        "counts the timed steps after the random warm-up, updates included. The learners "
        "alternate in one process; the machine is shared with other work, so only the ratios "
        "within a round are comparable.",
        "",
        "| date | commit | round | warm-up | timed steps | ours (steps/s) | SB3 SAC (steps/s) "
        "| ours / SB3 | ours (steps/CPU s) | SB3 (steps/CPU s) | ours / SB3 (CPU) "
        "| raw env (steps/s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    speed_rows = _rows("speed.jsonl")
    groups: list[dict] = []  # a round: ours, then SB3 and the raw env, in the order written
    for row in speed_rows:
        if row["learner"] == "ours" or not groups or groups[-1]["round"] != row["round"]:
            groups.append({"round": row["round"]})
        groups[-1][row["learner"]] = row
    ratios, cpu_ratios = [], []
    for group in groups:
        if "ours" not in group or "sb3" not in group:
            continue
        ours, sb3, r, commit = group["ours"], group["sb3"], group["round"], group["ours"]["commit"]
        raw = group.get("raw env", {}).get("steps_per_s")
        ratio = ours["steps_per_s"] / sb3["steps_per_s"]
        ratios.append(ratio)
        cpu = ["", "", ""]  # rounds measured before CPU time was recorded
        if "steps_per_cpu_s" in ours and "steps_per_cpu_s" in sb3:
            cpu_ratio = ours["steps_per_cpu_s"] / sb3["steps_per_cpu_s"]
            cpu_ratios.append(cpu_ratio)
            cpu = [f"{ours['steps_per_cpu_s']:.1f}", f"{sb3['steps_per_cpu_s']:.1f}",
                   f"{cpu_ratio:.2f}"]  # fmt: skip
        lines.append(
            f"| {ours['date']} | {commit} | {r} | {ours['warmup']} | {ours['steps']} | "
            f"{ours['steps_per_s']:.1f} | {sb3['steps_per_s']:.1f} | {ratio:.2f} | "
            f"{' | '.join(cpu)} | {'' if raw is None else f'{raw:.0f}'} |"
        )
    if ratios:
        lines += ["", f"Median ratio ours / SB3 over {len(ratios)} rounds: wall "
                  f"{statistics.median(ratios):.2f}"
                  + (f", CPU time {statistics.median(cpu_ratios):.2f} over {len(cpu_ratios)}"
                     if cpu_ratios else "") + "."]  # fmt: skip
    runs = _rows("runs.jsonl")
    lines += [
        "",
        "## Learning runs",
        "",
        "Commands: `.venv/bin/python bench/sac_compare.py run LEARNER --steps STEPS --seed S` "
        "(ours and sb3: SAC on the env's reward; lr4gpm_sac and lr4gpm_ppo: LR4GPM with r_ψ "
        "learning ν, `reward.decompose: learned`). "
        "ν: the discounted return at the spec's γ (specs/halfcheetah.yaml's 0.999, "
        "specs/hopper.yaml's 0.99), mean of 10 fresh "
        "episodes (seeds 10,000–10,009) of the final policy, with deterministic and with sampled "
        "actions; train wall: the learner's training time (evaluation excluded for SB3; the "
        "trainer's wall time, its two evaluations included, for ours).",
        "",
    ]
    if runs:
        lines += [
            "| date | commit | env | learner | seed | env steps | ν deterministic (± se) "
            "| ν sampled (± se) | train wall (s) | env steps/s |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for row in runs:
            if "metric_deterministic" not in row:
                continue
            rate = row["env_steps"] / row["train_wall_s"] if row.get("train_wall_s") else 0.0
            lines.append(
                f"| {row['date']} | {row['commit']} | {row.get('env', 'halfcheetah')} | "
                f"{row['learner']} | {row['seed']} | "
                f"{row['env_steps']} | {row['metric_deterministic']:.1f} ± "
                f"{row['metric_deterministic_se']:.1f} | {row['metric_sampled']:.1f} ± "
                f"{row['metric_sampled_se']:.1f} | {row['train_wall_s']:.0f} | {rate:.1f} |"
            )
    else:
        lines.append("Not run yet.")
    probes = _rows("probe.jsonl")
    if probes:
        lines += [
            "",
            "## What the learned reward pays off its data",
            "",
            "Command: `.venv/bin/python bench/sac_compare.py probe --seed S` (HalfCheetah-v5). "
            "The r_ψ of the finished lr4gpm_sac run of seed S scores fresh episodes (seeds "
            "20,000…) of three policies, acting deterministically where they have a mode: ν "
            "and R_ψ at ν's γ (0.999), and the per-step correlation of r_ψ with the env's reward "
            "and with the forward velocity (observation 8). Means over the episodes.",
            "",
            "| date | seed | steps | policy | episodes | ν | R_ψ | corr(r_ψ, env reward) "
            "| corr(r_ψ, velocity) |",
            "|---|---:|---:|---|---:|---:|---:|---:|---:|",
        ]
        groups: dict[tuple, list[dict]] = {}
        for row in probes:
            groups.setdefault((row["date"][:13], row["seed"], row["steps"], row["policy"]),
                              []).append(row)  # fmt: skip
        for (_date, seed, steps, name), rs in groups.items():
            mean = {k: statistics.mean(r[k] for r in rs)
                    for k in ("nu", "learned", "corr_reward", "corr_velocity")}  # fmt: skip
            lines.append(
                f"| {rs[0]['date']} | {seed} | {steps} | {name} | {len(rs)} | {mean['nu']:.1f} "
                f"| {mean['learned']:.1f} | {mean['corr_reward']:.2f} "
                f"| {mean['corr_velocity']:.2f} |"
            )
    lines += ["", *args.notes] if args.notes else []
    # what follows the marker on the page (the reading of the numbers) is kept
    kept = RESULTS.read_text().partition(NOTES)[2] if RESULTS.exists() else ""
    RESULTS.write_text("\n".join(lines) + "\n\n" + NOTES + (kept or "\n"))
    print(f"wrote {RESULTS}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("speed")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--warmup", type=int, default=1000)
    p.add_argument("--rounds", type=int, default=2)
    p.set_defaults(fn=speed)
    p = sub.add_parser("run")
    p.add_argument("learner", choices=["ours", "sb3", *LR4GPM_BACKENDS])
    p.add_argument("--steps", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env", choices=list(ENVS), default="halfcheetah")
    p.set_defaults(fn=run)
    p = sub.add_parser("probe")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=100_000, help="the runs' train.total_steps")
    p.add_argument("--episodes", type=int, default=3)
    p.set_defaults(fn=probe)
    p = sub.add_parser("report")
    p.add_argument("--notes", nargs="*", default=[], help="paragraphs appended to the page")
    p.set_defaults(fn=report)
    args = parser.parse_args()
    args.fn(args)


if __name__ == "__main__":
    main()
