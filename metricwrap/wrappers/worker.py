"""The reward fit in a child process: the ``refit="process"`` server of the wrappers.

A refit is r_ψ's and ρ̂_ξ's H gradient steps on small tensors: mostly Python and torch's
dispatcher, holding the GIL. In a thread (``refit="background"``) it competes with the caller's
own Python loop (SB3's); in a child process it runs on the other core beside it.

The child runs a :class:`~metricwrap.reward.refit.RewardRefit` of its own, built from the same
spec (resolved there: a compiled metric does not cross a pipe), spaces, window, seed and budget
as the parent's (hence the same initial r_ψ). Messages on one pipe, in order:

- parent → child ``("refit", episodes, fit)`` at a refit point: the finished episodes since the
  previous refit point (with their ν, computed once by the parent), which enter the child's 𝔅
  and r_ψ's input statistics exactly as they enter the parent's; if ``fit`` (𝔅 holds at least
  n_η trajectories) the child refits and answers ``("fit", fit state, Fitted)``;
- parent → child ``("load", state)`` (the parent loaded a state, or changed its nets by hand)
  and ``("close",)``;
- child → parent ``("error", message, is_run_error)`` when a fit failed (the child then exits).

The parent's component is a mirror (ν, ``recent_nus``, ``state_dict``): it loads the child's fit
state when a fit comes back, so that its state is the synchronous mode's given the same refit
points. Torch states cross the pipe as numpy arrays (:func:`as_numpy`).

The child is started with multiprocessing's ``spawn`` context (never a fork of a process holding
torch's threads), runs torch on one thread, is a daemon (stopped when the parent exits), and
returns when the parent's end of the pipe closes (the parent died), so it never outlives it.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import traceback
import weakref
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np
import torch

from ..errors import RunError
from ..loader import resolve, wrapper_reward
from ..reward.refit import Fitted, RewardRefit
from ..spec import Spec

HINT = (
    "the child is started with multiprocessing's spawn: a script that starts training at top "
    "level needs `if __name__ == '__main__':`"
)


def as_numpy(tree: Any) -> Any:
    """A state with its tensors as numpy arrays (dicts, lists and tuples walked), to cross the
    pipe by plain pickling: torch's own pickling of tensors goes through shared memory, and
    ``torch.load`` of a few kB costs milliseconds at every take-in.

    Example:
        >>> as_torch(as_numpy({"w": torch.ones(2), "steps": [torch.tensor(3.0)], "n": 3}))
        {'w': tensor([1., 1.]), 'steps': [tensor(3.)], 'n': 3}
    """
    return _map_leaves(tree, torch.Tensor, lambda t: t.detach().cpu().numpy().copy())


def as_torch(tree: Any) -> Any:
    """The inverse of :func:`as_numpy` (every numpy array becomes a tensor)."""
    return _map_leaves(tree, np.ndarray, torch.from_numpy)


def _map_leaves(tree: Any, leaf: type, fn: Any) -> Any:
    """``tree`` (dicts, lists, tuples) with every ``leaf`` instance replaced by ``fn(leaf)``."""
    if isinstance(tree, leaf):
        return fn(tree)
    if isinstance(tree, dict):
        return {k: _map_leaves(v, leaf, fn) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(_map_leaves(v, leaf, fn) for v in tree)
    return tree


class ProcessRefit:
    """The refit server whose fits run in a child process (the parent's handle on it).

    Args:
        refit: the parent's component, the child's mirror: it takes the child's fits in.
        spec, observation_space, action_space, seed: those the parent's component was built
            from; the child builds its own from them.
        poll_every: steps between two looks at the pipe (and at every episode end).

    ``pending`` says whether a fit was asked for and its answer not yet received.
    """

    def __init__(
        self,
        refit: RewardRefit,
        spec: Spec,
        observation_space: gym.Space,
        action_space: gym.Space,
        seed: int,
        poll_every: int,
    ):
        self.refit, self.poll_every = refit, poll_every
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        args = (child, spec, observation_space, action_space, refit.window, seed, refit.budget)
        self.process = ctx.Process(
            target=serve, args=args, daemon=True, name="metricwrap-reward-fit"
        )
        try:
            self.process.start()
        except Exception as err:  # pickling the spec or the spaces, starting the interpreter
            self._conn.close()
            raise RunError(
                f"refit='process': could not start the reward-fit process ({err}); "
                "use refit='sync' or 'background'"
            ) from err
        finally:
            child.close()  # the child's end lives in the child only: its exit closes the pipe
        self.pending = False
        self._error: str | None = None  # why the worker cannot be used any more
        self._finalizer = weakref.finalize(self, _stop, self.process, self._conn)

    @property
    def busy(self) -> bool:
        """Is a fit in progress? (a finished one is taken in by the next :meth:`collect`)"""
        return self.pending

    def start(self, episodes: list, fit: bool) -> None:
        """Send a refit point's new episodes; ``fit``: refit after taking them in."""
        self._send(("refit", episodes, fit))
        self.pending = fit

    def collect(self) -> Fitted | None:
        """The fit that came back, taken into the parent's component, if one is there; never
        waits. Raises RunError if the child failed or stopped."""
        self._check()
        try:
            ready = self._conn.poll()
        except (OSError, ValueError):
            ready = True  # a broken pipe: receiving says why
        return self._take(self._receive()) if ready else None

    def wait(self) -> Fitted | None:
        """Block until the pending fit is back (None if none is pending: then a stopped child
        is no error, so that the parent's state can still be saved)."""
        return self._take(self._receive()) if self.pending else None

    def _take(self, answer: tuple) -> Fitted:
        state, fitted = answer
        self.refit.load_fit_state(as_torch(state))
        return fitted

    def load(self, state: dict) -> None:
        """Make the child's component ``state`` (a ``RewardRefit.state_dict()``)."""
        self._send(("load", as_numpy(state)))

    def close(self, why: str = "the env was closed") -> None:
        """Stop the child (a fit in progress is dropped)."""
        if self._error is None:
            self._error = f"refit='process': the reward-fit process was stopped ({why})"
        self._finalizer()

    @property
    def alive(self) -> bool:
        return self.process.is_alive()

    def _check(self) -> None:
        if self._error is not None:
            raise RunError(self._error)

    def _send(self, message: tuple) -> None:
        self._check()
        try:
            self._conn.send(message)
        except (OSError, ValueError):
            self._fail(self._stopped())

    def _receive(self) -> tuple:
        try:
            kind, *body = self._conn.recv()
        except (EOFError, OSError, ValueError):
            self._fail(self._stopped())
        if kind == "error":
            message, is_run_error = body
            self._fail(
                message if is_run_error else f"refit='process': the reward fit failed: {message}"
            )
        self.pending = False
        return tuple(body)

    def _stopped(self) -> str:
        self.process.join(timeout=1.0)
        code = self.process.exitcode
        how = "is still running" if code is None else f"exit code {code}"
        return f"refit='process': the reward-fit process stopped unexpectedly ({how}); {HINT}"

    def _fail(self, message: str) -> NoReturn:
        self._error = message
        self.pending = False
        self._finalizer()
        raise RunError(message)


def _stop(process: multiprocessing.process.BaseProcess, conn: Any) -> None:
    try:
        conn.send(("close",))
    except (OSError, ValueError):
        pass
    conn.close()  # a child blocked sending an answer gets a broken pipe and returns
    process.join(timeout=5.0)
    if process.is_alive():
        process.terminate()
        process.join(timeout=1.0)


def serve(*args: Any) -> None:
    """The child's main: :func:`_serve` with the same arguments, then an immediate exit
    (nothing to flush or save; an interpreter tear-down with torch loaded takes seconds on a
    loaded machine)."""
    code = 0
    try:
        _serve(*args)
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _serve(
    conn: Any,
    spec: Spec,
    observation_space: gym.Space,
    action_space: gym.Space,
    window: int,
    seed: int,
    budget: float | None,
) -> None:
    """The child's loop (see the module docstring); returns when the parent closes or dies."""
    torch.set_num_threads(1)
    try:
        plan = wrapper_reward(resolve(spec))
        refit = RewardRefit(
            plan, observation_space, action_space, window=window, seed=seed, budget=budget
        )
    except Exception as err:
        with contextlib.suppress(OSError, ValueError):
            conn.send(("error", "".join(traceback.format_exception(err)), False))
        return
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        kind = message[0]
        if kind == "close":
            return
        try:
            answer = _answer(refit, message)
        except RunError as err:
            answer = ("error", str(err), True)
        except Exception as err:
            answer = ("error", "".join(traceback.format_exception(err)), False)
        if answer is None:
            continue
        try:
            conn.send(answer)
        except (OSError, ValueError):
            return
        if answer[0] == "error":
            return


def _answer(refit: RewardRefit, message: tuple) -> tuple | None:
    """One message's answer (None: it needs none)."""
    kind = message[0]
    if kind == "refit":
        _, episodes, fit = message
        refit.add(episodes)
        refit.observe()
        if not fit:
            return None
        fitted = refit.fit()
        return ("fit", as_numpy(refit.fit_state()), fitted)
    if kind == "load":
        refit.load_state_dict(as_torch(message[1]))
        return None
    raise ValueError(f"unknown message {kind!r}")
