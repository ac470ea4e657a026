"""Iroko's scenarios on the Linux network stack: ``metricwrap/IrokoEmu-v0``.

An optional extra (``pip install 'metricwrap[emu]'``, root): the same env as the fluid
``metricwrap/Iroko-v0`` on network namespaces, veth links and tbf queues, in real time — a
fidelity and evaluation backend beside the fast simulation. Modules, one concept each:
``netns`` (namespaces, clean-up, sweep), ``fabric`` (topology builder), ``routing`` (kernel
ECMP), ``traffic`` (senders, receivers, timestamps), ``counters`` (kernel queue counters),
``network`` (one episode, stepped), ``env`` (the gymnasium env), ``capability`` (what is
missing here).
"""

from metricwrap.envs.iroko_emu.capability import EmulationUnavailable, missing
from metricwrap.envs.iroko_emu.env import IrokoEmuConfig, IrokoEmuEnv
from metricwrap.envs.iroko_emu.netns import sweep

__all__ = ["EmulationUnavailable", "IrokoEmuConfig", "IrokoEmuEnv", "missing", "sweep"]
