"""Build a :class:`~metricwrap.envs.smarts.loop.LoopMap` into a SMARTS scenario, once, in the cache.

The build (about 1.5 s): the description's SUMO plain-XML nodes and edges → ``netconvert`` →
``map.net.xml``; then SMARTS's scenario studio (``smarts.sstudio.gen_scenario``) writes the
map's meshes, the traffic routes (SUMO's ``duarouter``) and the ego mission under ``build/``.
SMARTS's build artefacts hold absolute paths and pickles, so they live in the cache
(:mod:`.cache`), keyed by a hash of the description and of the SMARTS and SUMO versions —
never in the source tree. Concurrent builders (vector-env workers) serialise on a file lock;
a build interrupted half-way leaves no ``BUILT`` marker and is redone.

The traffic: vehicle k of ``LoopMap.vehicles`` starts at ``LoopMap.traffic_starts()[k]`` and
drives its lane round the loop for ever (a SMARTS flow with ``repeat_route``, one vehicle per
flow), at ``traffic_speed`` times the limit. The ego's mission is endless (no goal): the env
ends the episode when its own route is complete.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import random
import shutil
import subprocess
from collections.abc import Iterator
from importlib.metadata import version
from pathlib import Path

import numpy as np

from metricwrap.envs.smarts.cache import smarts_dir
from metricwrap.envs.smarts.extra import import_smarts
from metricwrap.envs.smarts.loop import LoopMap

BUILT = "BUILT"  # marker file written last: its presence means the build is complete
BUILD_VERSION = 1  # bump when the build recipe changes: it is part of the cache key
NEXT_EDGE = {"S": "E", "E": "N", "N": "W", "W": "S"}
PREVIOUS_EDGE = {b: a for a, b in NEXT_EDGE.items()}


def scenario_dir(loop: LoopMap) -> Path:
    """``<cache>/smarts/scenarios/loop-<hash>``, the build folder of ``loop``."""
    versions = f"build {BUILD_VERSION}, smarts {version('smarts')}, sumo {version('eclipse-sumo')}"
    digest = hashlib.sha256(f"{loop.key()}|{versions}".encode()).hexdigest()[:16]
    return smarts_dir() / "scenarios" / f"loop-{digest}"


def ensure_built(loop: LoopMap) -> Path:
    """The scenario folder of ``loop``, built first if it is not in the cache yet."""
    import_smarts("smarts.sstudio")
    folder = scenario_dir(loop)
    if (folder / BUILT).exists():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    with _locked(folder.with_suffix(".lock")):
        if not (folder / BUILT).exists():  # another process may have built it meanwhile
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            _build(loop, folder)
            (folder / BUILT).write_text(loop.key() + "\n")
    return folder


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    with open(path, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _build(loop: LoopMap, folder: Path) -> None:
    sumo = import_smarts("sumo")
    (folder / "loop.nod.xml").write_text(loop.sumo_nodes())
    (folder / "loop.edg.xml").write_text(loop.sumo_edges())
    netconvert = [
        os.path.join(sumo.SUMO_HOME, "bin", "netconvert"),
        "--node-files=loop.nod.xml",
        "--edge-files=loop.edg.xml",
        "--output-file=map.net.xml",
        "--no-turnarounds=true",
        "--offset.disable-normalization=true",  # keep the description's coordinates
    ]
    done = subprocess.run(netconvert, cwd=folder, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"netconvert failed on {folder}: {done.stderr.strip()[-500:]}")

    gen_scenario = import_smarts("smarts.sstudio").gen_scenario
    t = import_smarts("smarts.sstudio.sstypes")
    flows = [
        t.Flow(
            route=t.Route(begin=(edge, lane, offset), end=(PREVIOUS_EDGE[edge], lane, "max")),
            repeat_route=True,
            # One vehicle per flow: SUMO inserts the first at t = 0; 1 per hour until t = 1 s
            # inserts no second one.
            rate=1,
            end=1,
            actors={
                t.TrafficActor(
                    name="car", speed=t.Distribution(mean=loop.traffic_speed, sigma=0.0)
                ): 1
            },
        )
        for edge, lane, offset in loop.traffic_starts()
    ]
    scenario = t.Scenario(
        traffic={"loop": t.Traffic(flows=flows)} if flows else None,
        ego_missions=[t.EndlessMission(begin=("S", loop.ego_lane, loop.ego_offset))],
    )
    # gen_scenario seeds Python's and numpy's global generators: give the caller theirs back.
    state = random.getstate(), np.random.get_state()
    try:
        gen_scenario(scenario, output_dir=folder, seed=0)
    finally:
        random.setstate(state[0])
        np.random.set_state(state[1])
