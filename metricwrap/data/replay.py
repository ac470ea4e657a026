"""The replay buffer 𝔅 of whole trajectories, each stored with its true ν(η).

Trajectories are kept as per-trajectory tensors in a ring of capacity n_𝔅; a batch of sets is
gathered into one flat ``(Σ T, obs_dim + act_dim)`` tensor plus a trajectory index per row, so
that the learned returns R_ψ(η) = Σ_t γ^t r_ψ(s_t, a_t) of every sampled trajectory come from
one batched forward pass and one ``index_add_``. :class:`SampledRows` is the same buffer read
through a sample of each trajectory's steps (a budgeted or ``reward.fit_rows`` fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .trajectory import Trajectory


@dataclass
class FlatBatch:
    """The union of the trajectories of sampled sets, flattened.

    ``obs (R, obs_dim)``, ``action (R, act_dim)``, ``discount (R,)`` = γ^t,
    ``row_traj (R,)`` the position (in ``unique``) of each row's trajectory,
    ``sets (S, n_η)`` positions in ``unique`` of each set's trajectories, ``nu (S, n_η, D)``.
    """

    obs: torch.Tensor
    action: torch.Tensor
    discount: torch.Tensor
    row_traj: torch.Tensor
    sets: torch.Tensor | None = None
    nu: np.ndarray | None = None
    #: the rows a gradient reads, where the fit's loss is valued on every row of this batch
    #: (:class:`SampledRows` with ``exact_loss``); None: the gradient reads this batch
    sampled: FlatBatch | None = None


def choose_sets(rng: np.random.Generator, n: int, k: int, count: int) -> np.ndarray:
    """``count`` draws of ``rng.choice(n, k, replace=False)`` stacked, ``(count, k)``: the same
    numbers and the same generator state after, bit for bit, from one vectorised draw instead
    of ``count`` calls (each ~9 µs of Python around a few nanoseconds of sampling).

    For n ≤ 10,000 (or k ≤ n // 50), numpy's ``choice`` runs Floyd's algorithm and then
    shuffles the k picks, each draw ``random_bounded_uint64(0, j)`` (Lemire's method on 32-bit
    outputs) — the draw ``rng.integers(0, j + 1)`` makes for an array of bounds:

        v_c ~ U{0 … j_c},  j_c = n − k + c,   pick_c = v_c if v_c ∉ {pick_0 … pick_{c−1}} else j_c
        for i = k − 1 … 1:  swap pick_i with pick_u,  u ~ U{0 … i}

    so one ``rng.integers`` over the ``count · (2k − 1)`` bounds in that order draws what the
    calls would. Otherwise (numpy's tail shuffle) the calls are made one by one.

    Example:
        >>> a, b = np.random.default_rng(3), np.random.default_rng(3)
        >>> one_by_one = np.stack([a.choice(64, 5, replace=False) for _ in range(42)])
        >>> bool((choose_sets(b, 64, 5, 42) == one_by_one).all()), a.random() == b.random()
        (True, True)
    """
    if n > 10_000 and k > n // 50:  # choice's tail shuffle, not Floyd's algorithm
        return np.stack([rng.choice(n, k, replace=False) for _ in range(count)])
    bounds = np.concatenate([np.arange(n - k + 1, n + 1), np.arange(k, 1, -1)])
    draws = rng.integers(0, np.tile(bounds, count)).reshape(count, 2 * k - 1)
    picks = np.empty((count, k), np.int64)
    for c in range(k):  # Floyd: v_c, or j_c where v_c was picked before
        v = draws[:, c]
        taken = (picks[:, :c] == v[:, None]).any(axis=1)
        picks[:, c] = np.where(taken, n - k + c, v)
    rows = np.arange(count)
    for step, i in enumerate(range(k - 1, 0, -1)):  # the shuffle, each set's own swaps
        u = draws[:, k + step]
        held = picks[rows, i].copy()
        picks[rows, i] = picks[rows, u]
        picks[rows, u] = held
    return picks


def flat_batch(obs: list[torch.Tensor], action: list[torch.Tensor], gamma: float) -> FlatBatch:
    """U trajectories' ``(T_u, obs_dim)`` / ``(T_u, act_dim)`` tensors as one flat batch with
    discounts γ^t and each row's trajectory index (``sets``/``nu`` left unset).

    Example:
        >>> import torch
        >>> b = flat_batch([torch.zeros(2, 1), torch.zeros(1, 1)], [torch.zeros(2, 1)] * 2, 0.5)
        >>> b.discount.tolist(), b.row_traj.tolist()
        ([1.0, 0.5, 1.0], [0, 0, 1])
    """
    lengths = torch.tensor([len(o) for o in obs])
    row_traj = torch.repeat_interleave(torch.arange(len(obs)), lengths)
    starts = torch.cumsum(lengths, 0) - lengths
    t = torch.arange(int(lengths.sum())) - torch.repeat_interleave(starts, lengths)
    return FlatBatch(
        obs=torch.cat(obs),
        action=torch.cat(action),
        discount=torch.pow(torch.tensor(gamma, dtype=torch.float32), t.float()),
        row_traj=row_traj,
    )


class TrajectoryBuffer:
    """A ring of at most ``capacity`` whole trajectories with their ν values.

    Example:
        >>> import numpy as np
        >>> from metricwrap.data.trajectory import Trajectory
        >>> buf = TrajectoryBuffer(capacity=2)
        >>> for k in range(3):
        ...     f = {"obs": np.zeros((k + 1, 3), np.float32),
        ...          "action": np.zeros((k + 1, 1), np.float32),
        ...          "reward": np.zeros(k + 1)}
        ...     buf.add(Trajectory(f, np.zeros(3, np.float32), nu=np.array([float(k)])))
        >>> len(buf), sorted(buf.nus[:, 0].tolist())   # the oldest was evicted
        (2, [1.0, 2.0])
    """

    def __init__(self, capacity: int):
        self.capacity = capacity
        self.obs: list[torch.Tensor] = []
        self.action: list[torch.Tensor] = []
        self._nus: list[np.ndarray] = []
        self._stacked: np.ndarray | None = None  # np.stack(self._nus), until the next write
        self._next = 0  # ring position of the next write once full
        self.added = 0

    def __len__(self) -> int:
        return len(self.obs)

    @property
    def nus(self) -> np.ndarray:
        """ν of every stored trajectory, ``(n, D)``."""
        if self._stacked is None:  # read at every gradient step, written once per episode
            self._stacked = np.stack(self._nus)
            self._stacked.flags.writeable = False
        return self._stacked

    @property
    def lengths(self) -> np.ndarray:
        return np.array([len(o) for o in self.obs])

    def add(self, traj: Trajectory) -> None:
        assert traj.nu is not None, "evaluate ν before storing a trajectory"
        # numpy reshapes and casts, then one zero-copy from_numpy each (torch ops cost ~10 µs)
        obs = torch.from_numpy(np.ascontiguousarray(traj.obs, dtype=np.float32))
        act = np.ascontiguousarray(traj.action, dtype=np.float32).reshape(len(obs), -1)
        act = torch.from_numpy(act)
        if len(self.obs) < self.capacity:
            self.obs.append(obs)
            self.action.append(act)
            self._nus.append(np.asarray(traj.nu, dtype=np.float64))
            self._stacked = None
        else:
            self.obs[self._next], self.action[self._next] = obs, act
            self._nus[self._next] = np.asarray(traj.nu, dtype=np.float64)
            self._stacked = None
            self._next = (self._next + 1) % self.capacity
        self.added += 1

    def copy(self) -> TrajectoryBuffer:
        """A frozen view of the buffer now (the trajectories' tensors are shared, never
        written): a background fit reads it while episodes keep entering the original."""
        other = TrajectoryBuffer(self.capacity)
        other.obs, other.action, other._nus = list(self.obs), list(self.action), list(self._nus)
        other._next, other.added = self._next, self.added
        return other

    def sample_sets(self, rng: np.random.Generator, num_sets: int, set_size: int) -> np.ndarray:
        """``(num_sets, set_size)`` indices; within a set without replacement (when possible)."""
        n = len(self)
        if n >= set_size:
            return choose_sets(rng, n, set_size, num_sets)
        return rng.integers(0, n, size=(num_sets, set_size))

    def gather(self, sets: np.ndarray, gamma: float) -> FlatBatch:
        """Flatten the union of the trajectories in ``sets`` for one batched reward pass."""
        unique, inverse = np.unique(sets, return_inverse=True)
        batch = flat_batch([self.obs[i] for i in unique], [self.action[i] for i in unique], gamma)
        batch.sets = torch.as_tensor(inverse.reshape(sets.shape))
        batch.nu = self.nus[sets]
        return batch

    def state_dict(self) -> dict:
        lengths = [len(o) for o in self.obs]
        return {
            "capacity": self.capacity,
            "next": self._next,
            "added": self.added,
            "lengths": torch.tensor(lengths, dtype=torch.long),
            "obs": torch.cat(self.obs) if self.obs else torch.zeros(0),
            "action": torch.cat(self.action) if self.action else torch.zeros(0),
            "nus": torch.as_tensor(self.nus) if self._nus else torch.zeros(0),
        }

    def load_state_dict(self, state: dict) -> None:
        self.capacity, self._next, self.added = state["capacity"], state["next"], state["added"]
        lengths = state["lengths"].tolist()
        self.obs = list(torch.split(state["obs"], lengths)) if lengths else []
        self.action = list(torch.split(state["action"], lengths)) if lengths else []
        self._nus = [row.numpy().copy() for row in state["nus"]] if lengths else []
        self._stacked = None


class SampledRows:
    """𝔅 as a budgeted fit reads it: :meth:`gather` takes, of each trajectory of T steps, one
    random step t_j in each of m = min(T, ``rows``) blocks [b_j, b_{j+1}), b_j = ⌊j·T/m⌋,
    weighted by the block's size, so that the learned return is estimated without bias from m
    rows instead of T:

        R̂_ψ(η) = Σ_j (b_{j+1} − b_j) · γ^{t_j} · r_ψ(s_{t_j}, a_{t_j}),   E[R̂_ψ(η)] = R_ψ(η)

    (T ≤ ``rows``: every step, R̂_ψ = R_ψ; where that holds for every trajectory of the
    union, the batch is the buffer's own, bit for bit, and nothing is drawn). The rest is the
    buffer's own (ν, sizes, set sampling). The steps are drawn with ``rng``, the loop's
    generator of set sampling.

    A loss of R̂_ψ is biased where the loss is not linear in it: E[(f(R̂) − y)²] adds
    f′² · Var R̂, a penalty on r_ψ's spread within a trajectory, which flattens a reward that
    pays at a few steps (an episode's end). With ``exact_loss`` the batch is every row and its
    ``sampled`` the sampled ones, so that the fit values its loss at the exact R_ψ and takes
    its gradient through R̂_ψ (:meth:`~metricwrap.reward.learner.RewardLearner.fit`):

        R = R_ψ(every row, no gradient) + (R̂_ψ − sg(R̂_ψ)),   ∇L = L′(R_ψ) · ∇R̂_ψ,

    an unbiased estimate of the exact loss's gradient, at one forward pass over every row
    (about a third of a forward and backward pass) and a backward pass over the sample.

    Example:
        >>> import numpy as np, torch
        >>> from metricwrap.data.trajectory import Trajectory
        >>> buf = TrajectoryBuffer(capacity=4)
        >>> buf.add(Trajectory({"obs": np.arange(8.0)[:, None], "action": np.zeros((8, 1)),
        ...                     "reward": np.zeros(8)}, np.zeros(1), nu=np.zeros(1)))
        >>> batch = SampledRows(buf, 4, np.random.default_rng(0)).gather(np.array([[0]]), 1.0)
        >>> batch.obs[:, 0].tolist(), batch.discount.tolist()  # one step of each pair, weight 2
        ([1.0, 2.0, 4.0, 6.0], [2.0, 2.0, 2.0, 2.0])
    """

    def __init__(
        self,
        buffer: TrajectoryBuffer,
        rows: int,
        rng: np.random.Generator,
        exact_loss: bool = False,
    ):
        self.buffer, self.rows, self.rng, self.exact_loss = buffer, rows, rng, exact_loss
        self.capacity, self.added = buffer.capacity, buffer.added
        self.obs, self.action = buffer.obs, buffer.action
        # taken once per fit (𝔅 does not change during one): ν, and every row side by side
        self.nus = buffer.nus
        self._lengths = np.array([len(o) for o in self.obs])
        self._starts = np.cumsum(self._lengths) - self._lengths
        self._obs = np.concatenate([o.numpy() for o in self.obs])
        self._action = np.concatenate([a.numpy() for a in self.action])

    def __len__(self) -> int:
        return len(self.buffer)

    def sample_sets(self, rng: np.random.Generator, num_sets: int, set_size: int) -> np.ndarray:
        return self.buffer.sample_sets(rng, num_sets, set_size)

    def gather(self, sets: np.ndarray, gamma: float) -> FlatBatch:
        """The sampled rows of the union of the trajectories in ``sets``, as one flat batch
        whose ``discount`` is the block weight times γ^t (with ``exact_loss``: every row, the
        sampled ones as its ``sampled``)."""
        unique, inverse = np.unique(sets, return_inverse=True)
        lengths = self._lengths[unique]
        if lengths.max() <= self.rows:  # every step read: the whole-trajectory batch, no draw
            return self.buffer.gather(sets, gamma)
        if self.exact_loss:
            batch = self.buffer.gather(sets, gamma)
            batch.sampled = self._sampled(unique, inverse, lengths, sets, gamma)
            return batch
        return self._sampled(unique, inverse, lengths, sets, gamma)

    def _sampled(
        self,
        unique: np.ndarray,
        inverse: np.ndarray,
        lengths: np.ndarray,
        sets: np.ndarray,
        gamma: float,
    ) -> FlatBatch:
        m = np.minimum(lengths, self.rows)
        traj = np.repeat(np.arange(len(unique)), m)
        j = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)  # block within trajectory
        size, blocks = lengths[traj], m[traj]
        lo, hi = j * size // blocks, (j + 1) * size // blocks
        t = lo + (self.rng.random(len(j)) * (hi - lo)).astype(np.int64)
        rows = self._starts[unique][traj] + t  # positions among every row of 𝔅
        discount = ((hi - lo) * np.power(gamma, t.astype(np.float64))).astype(np.float32)
        return FlatBatch(
            obs=torch.from_numpy(self._obs[rows]),
            action=torch.from_numpy(self._action[rows]),
            discount=torch.from_numpy(discount),
            row_traj=torch.from_numpy(traj),
            sets=torch.as_tensor(inverse.reshape(sets.shape)),
            nu=self.nus[sets],
        )
