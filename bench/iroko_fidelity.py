"""How far the fluid simulation (metricwrap/Iroko-v0) is from the Linux network stack
(metricwrap/IrokoEmu-v0): the same episodes on both, side by side.

Run from the repository root, as root, with the extra installed (real time: about 4 min;
not under ``nice``: the senders and the kernel's forwarding need the CPU on time):

    .venv/bin/python bench/iroko_fidelity.py

Writes ``bench/results/iroko_fidelity.md``. Each case is one episode (seed 0) of
``EPISODE_S`` seconds on both envs with the same flows and paths (``ecmp="fluid"``): constant
rates, the reference controllers of ``metricwrap.envs.iroko.reference`` (AIMD, DCTCP,
proportional fair, the oracle) and a PPO policy trained here, in the fluid env, on Iroko's
engineered reward (``TRAIN_STEPS`` steps of Stable-Baselines3 PPO on the dumbbell; no trained
Iroko policy is kept in bench/runs/: their checkpoints are not committed). Per case: bytes
delivered, mean per-byte delay, bytes dropped, the episode's native return, and the spec
metric of specs/iroko.yaml (catalog ``networking``, δ = 1: log(throughput in Mbit/s) −
log(delay in ms)); the gap is emulation − fluid.
"""

from __future__ import annotations

import datetime
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.provenance import git_commit, machine  # noqa: E402 (after the sys.path insert)
from metricwrap.envs.iroko import (  # noqa: E402
    AIMDController,
    DCTCPController,
    IrokoEnv,
    OracleController,
    ProportionalFairController,
)

EPISODE_S = 10.0
TRAIN_STEPS = 30_000
DELTA = 1.0
TOPOLOGIES = [("dumbbell", "incast"), ("fat_tree", "stag_prob_0_2_3")]
OUT = ROOT / "bench" / "results" / "iroko_fidelity.md"


class Constant:
    def __init__(self, rate: float):
        self.rate = rate

    def reset(self, env) -> None:
        return None

    def act(self, env, obs=None) -> np.ndarray:
        return np.full(env.unwrapped.num_hosts, self.rate, dtype=np.float32)


class Reference:
    """A reference controller (``act(env)``) in the bench's ``act(env, obs)`` form."""

    def __init__(self, controller):
        self.controller = controller

    def reset(self, env) -> None:
        self.controller.reset(env)

    def act(self, env, obs=None) -> np.ndarray:
        return self.controller.act(env)


class Policy:
    def __init__(self, model):
        self.model = model

    def reset(self, env) -> None:
        return None

    def act(self, env, obs) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]


def episode(env, controller, seed: int = 0) -> dict:
    obs, _ = env.reset(seed=seed)
    controller.reset(env)
    row = dict.fromkeys(("bytes_sent", "bytes_delivered", "bytes_dropped", "delay_bytes"), 0.0)
    row["return"], truncated, steps, duration = 0.0, False, 0, 0.0
    start = time.perf_counter()
    while not truncated:
        obs, reward, _, truncated, info = env.step(controller.act(env, obs))
        for key in ("bytes_sent", "bytes_delivered", "bytes_dropped", "delay_bytes"):
            row[key] += info[key]
        row["return"] += reward
        steps += 1
        duration += info["interval_s"]  # the emulation's are real: 0.1 s ± a few ms
    row["wall_s"] = time.perf_counter() - start
    throughput = 8e-6 * row["bytes_delivered"] / duration
    row["mbps"], row["duration_s"] = throughput, duration
    row["lost_pct"] = 100 * row["bytes_dropped"] / max(row["bytes_sent"], 1.0)
    row["delay_ms"] = 1e3 * row["delay_bytes"] / max(row["bytes_delivered"], 1.0)
    row["metric"] = math.log(throughput) - DELTA * math.log(row["delay_ms"])
    row["overruns"] = getattr(env.unwrapped.sim, "overruns", 0)
    return row


def train_policy(kwargs: dict):
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", IrokoEnv(**kwargs), seed=0, n_steps=1024, verbose=0, device="cpu")
    start = time.perf_counter()
    model.learn(TRAIN_STEPS)
    return model, time.perf_counter() - start


def controllers(topology: str, policy) -> list[tuple[str, object]]:
    cases = [(f"constant {r}", Constant(r)) for r in (0.3, 0.6, 1.0)]
    cases += [
        ("AIMD", Reference(AIMDController())),
        ("DCTCP", Reference(DCTCPController())),
        ("proportional fair", Reference(ProportionalFairController())),
        ("oracle", Reference(OracleController(delta=DELTA))),
    ]
    if policy is not None and topology == "dumbbell":
        cases.append(("PPO (trained in the fluid env)", Policy(policy)))
    return cases


def main() -> None:
    import torch

    from metricwrap.envs.iroko_emu import IrokoEmuEnv

    torch.set_num_threads(1)
    commit = git_commit("metricwrap/envs", "bench/iroko_fidelity.py")  # the code measured
    rows = []
    notes = [f"load average at the start: {os.getloadavg()[0]:.1f} (2 cores)"]
    for topology, traffic in TOPOLOGIES:
        kwargs = {"topology": topology, "traffic": traffic, "episode_s": EPISODE_S}
        policy = None
        if topology == "dumbbell":
            policy, train_s = train_policy(kwargs)
            notes.append(f"PPO: {TRAIN_STEPS} steps on {topology}/{traffic}, {train_s:.0f} s")
        fluid = IrokoEnv(**kwargs)
        emu = IrokoEmuEnv(**kwargs)
        notes.append(f"{topology}: emulated network built in {emu.fabric.build_s:.2f} s")
        try:
            for name, controller in controllers(topology, policy):
                f = episode(fluid, controller)
                e = episode(emu, controller)
                rows.append((f"{topology}/{traffic}", name, f, e))
                print(
                    f"{topology:9s} {name:32s} metric fluid {f['metric']:+.3f} emu "
                    f"{e['metric']:+.3f}",
                    flush=True,
                )
        finally:
            emu.close()
    notes.append(f"load average at the end: {os.getloadavg()[0]:.1f}")
    write(rows, notes, commit)


def write(rows, notes, commit: str) -> None:
    lines = [
        "# Iroko: fluid simulation against the Linux network stack",
        "",
        "Command: `.venv/bin/python bench/iroko_fidelity.py` (as root)",
        f"Commit: `{commit}` (at the start of the run)",
        f"Date: {datetime.datetime.now().isoformat(timespec='seconds')}",
        f"Machine: {machine()} (shared with other jobs)",
        "",
        f"One episode each (seed 0, {EPISODE_S:g} s = {round(EPISODE_S / 0.1)} steps of 0.1 s), "
        "same flows and same paths in both envs. Throughput: bytes delivered (Ethernet frame "
        "bytes, 1514 per MTU packet) over the episode's duration (the emulation's measured). "
        "Delay: mean per-byte delay of the delivered bytes (fixed per-path delay included in "
        "both). Lost: bytes dropped at switch ports ÷ bytes sent. Return: the native "
        "(engineered) reward summed. Metric: the spec metric of specs/iroko.yaml, "
        "log(Mbit/s) − log(ms). Gap = emulation − fluid.",
        "",
        "| case | controller | throughput Mbit/s fluid / emu | delay ms fluid / emu | "
        "lost % fluid / emu | return fluid / emu | metric fluid / emu | metric gap | "
        "emu duration s | emu overruns |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case, name, f, e in rows:
        lines.append(
            f"| {case} | {name} | {f['mbps']:.2f} / {e['mbps']:.2f} | "
            f"{f['delay_ms']:.1f} / {e['delay_ms']:.1f} | {f['lost_pct']:.1f} / "
            f"{e['lost_pct']:.1f} | {f['return']:.1f} / {e['return']:.1f} | "
            f"{f['metric']:.3f} / {e['metric']:.3f} | {e['metric'] - f['metric']:+.3f} | "
            f"{e['duration_s']:.2f} | {e['overruns']} |"
        )
    lines += [
        "",
        "Notes:",
        *[f"- {n}" for n in notes],
        "- emu overruns: intervals the caller came back to after their deadline (the static "
        "controllers solve their allocation after reset, inside the first interval)",
        "",
    ]
    OUT.write_text("\n".join(lines))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
