"""Finite MDPs with sparse transitions.

Notation (the MDP tuple ``<S, A, P, R>``; Abbeel & Ng 2004 write ``(S, A, T, gamma, D, R)``):

=================  ====================================  ======================
symbol             meaning                               here
=================  ====================================  ======================
``S``, ``A``       number of states, actions             ``num_states``, ``num_actions``
``P(s'|s, a)``     transition probability                ``transitions[s * A + a, s']``
``p_0(s)``         initial-state distribution            ``initial_distribution``
``phi(s)``         state features (``k`` of them)        ``features[s]``, shape ``(S, k)``
``R(s)``           the true (hidden) state reward        ``reward`` (optional)
``gamma``          discount                              ``discount``
``T``              finite horizon (number of actions)    ``horizon``
=================  ====================================  ======================

``transitions`` is a ``scipy.sparse`` CSR array with one row per ``(s, a)`` pair, so memory
grows with the number of non-zero transitions, never with ``S^2 x A``.

Conventions shared by every planner and IRL algorithm in :mod:`mimetic.tabular` and
:mod:`mimetic.irl`:

* Rewards are state rewards ``R(s_t)``, collected at each of the ``T`` decision steps
  ``t = 0 .. T-1`` of a finite-horizon episode (``sum_t gamma^t R(s_t)``), or forever when
  ``horizon`` is ``None`` (then ``discount < 1`` is required).
* Terminal states end the episode on entry: the agent collects ``R(s)`` of the terminal state
  once and nothing more. Their transition rows are ignored (any valid row will do; builders use
  self-loops). Episodes start in non-terminal states (``p_0`` is zero on terminal states), so
  every episode has at least one decision.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

ROW_SUM_TOLERANCE = 1e-8


@dataclass(frozen=True)
class SuccessorGroups:
    """Successors laid out for per-group log-sum-exp as dense array operations.

    A *group* is a set of transition rows that share one shift in log space: all ``A`` rows of
    a state (``by == "state"``: the union of the state's successors over its actions), or each
    row alone (``by == "row"``). Padded to the widest group, a layout is used only where it
    holds at most twice the sparse matrix's non-zeros (states first, then rows); otherwise
    (``by == "ragged"``: rows of very different widths, e.g. one "reset" action that reaches
    every state) each row's successors are kept unpadded, in CSR order. With ``G`` groups,
    ``K`` successors per group and ``B`` rows per group (``A`` or 1)::

        states[k, g]      the k-th successor of group g (padding repeats the first one)
        weights[k, b, g]  P(states[k, g] | row b of group g)  (0 for padding)

    Ragged: ``states`` and ``weights`` are the CSR matrix's ``(nnz,)`` columns and
    probabilities, and ``starts`` ``(S A,)`` the offset of each row.

    For deterministic MDPs ``by == "state"``, ``K == A``, ``states[a, s]`` is the successor
    of ``(s, a)`` and ``weights`` is None (the identity).

    Slip: when every action of a state shares a common part and differs from it in at most
    one successor -- the "with probability epsilon a random action" noise of most tabular
    benchmarks -- ``weights[k, a, s] = common[k, s] + deviation[a, s] [k == slot[a, s]]``
    exactly, and the passes use the ``(K, S)`` common part plus one gather per row instead
    of the ``(K, A, S)`` weights (found by :func:`successor_groups`, never assumed).
    """

    by: str
    states: np.ndarray
    weights: np.ndarray | None
    common: np.ndarray | None = None
    deviation: np.ndarray | None = None
    slot: np.ndarray | None = None
    """``(A, S)`` flat index ``k * S + s`` into ``(K, S)`` arrays of each row's deviating
    successor (with ``common`` and ``deviation``, or None)."""
    target: np.ndarray | None = None
    """``(A, S)`` the deviating successor's state, ``states.ravel()[slot]`` (slip only)."""
    common_matrix: sp.csr_array | None = None
    """``(S, S)`` CSR of the common part, for linear (expectation) passes (slip only)."""
    starts: np.ndarray | None = None
    """``(S A,)`` first entry of each row (ragged only)."""

    @property
    def rows_per_group(self) -> int:
        """``B``: ``A`` when grouped by state, 1 when by row."""
        if self.by != "state":
            return 1
        return self.states.shape[0] if self.weights is None else self.weights.shape[1]


def successor_groups(transitions: sp.csr_array, num_actions: int) -> SuccessorGroups:
    """:class:`SuccessorGroups` of a checked CSR transition matrix (``(S A, S)``, sorted)."""
    num_rows, num_states = transitions.shape
    counts = np.diff(transitions.indptr)
    rows = np.repeat(np.arange(num_rows), counts)
    columns = transitions.indices.astype(np.int64)
    if np.all(counts == 1):
        states = columns.reshape(num_states, num_actions).T.copy()
        return SuccessorGroups(by="state", states=_readonly(states), weights=None)
    keys = (rows // num_actions) * num_states + columns
    unique, where = np.unique(keys, return_inverse=True)
    widths = np.bincount(unique // num_states, minlength=num_states)
    budget = 2 * transitions.nnz  # padded entries allowed
    if int(widths.max()) * num_rows <= budget:
        by, group, member, members = "state", unique // num_states, unique % num_states, num_actions
        slot_of_entry, block = where, rows % num_actions
        group_of_entry = rows // num_actions
    elif int(counts.max()) * num_rows > budget:
        return SuccessorGroups(by="ragged", states=_readonly(columns),
                               weights=_readonly(transitions.data.copy()),
                               starts=_readonly(transitions.indptr[:-1].astype(np.int64)))
    else:
        widths = counts
        by, group, member, members = "row", rows, columns, 1
        slot_of_entry, block = np.arange(len(rows)), np.zeros(len(rows), dtype=np.int64)
        group_of_entry = rows
    width = int(widths.max())
    begins = np.cumsum(widths) - widths
    rank = np.arange(len(group)) - begins[group]
    states = np.empty((width, len(widths)), dtype=np.int64)
    states[:] = member[begins]
    states[rank, group] = member
    weights = np.zeros((width, members, len(widths)))
    weights[rank[slot_of_entry], block, group_of_entry] = transitions.data
    if by == "state":
        common = weights.min(axis=1)
        deviation = weights - common[:, None, :]
        if np.all(np.count_nonzero(deviation, axis=0) <= 1):
            slot = deviation.argmax(axis=0)
            flat = slot * num_states + np.arange(num_states)
            sources = np.broadcast_to(np.arange(num_states), common.shape)
            common_matrix = _compact(sp.csr_array(
                (common.ravel(), (sources.ravel(), states.ravel())),
                shape=(num_states, num_states)))
            return SuccessorGroups(
                by=by, states=_readonly(states), weights=_readonly(weights),
                common=_readonly(common),
                deviation=_readonly(np.take_along_axis(deviation, slot[None], axis=0)[0]),
                slot=_readonly(flat), target=_readonly(states.ravel()[flat]),
                common_matrix=common_matrix)
    return SuccessorGroups(by=by, states=_readonly(states), weights=_readonly(weights))


def _compact(matrix: sp.csr_array) -> sp.csr_array:
    """``matrix`` without explicit zeros and with 32-bit indices where they fit (a third less
    memory traffic per product)."""
    matrix.sum_duplicates()
    matrix.eliminate_zeros()
    if max(matrix.shape) < np.iinfo(np.int32).max and matrix.nnz < np.iinfo(np.int32).max:
        matrix.indices = matrix.indices.astype(np.int32)
        matrix.indptr = matrix.indptr.astype(np.int32)
    return matrix


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class TabularMDP:
    """A finite MDP with sparse transitions, state features and a horizon or a discount.

    Args:
        transitions: (S * A, S) sparse (or dense) matrix, row s * A + a is
            P(. | s, a). Rows must be non-negative and sum to 1.
        num_actions: A.
        initial_distribution: (S,) probabilities p_0.
        features: (S, k) feature matrix phi.
        terminal: optional (S,) boolean mask of terminal (absorbing, episode-ending) states.
        horizon: number of decision steps T, or None for an infinite horizon.
        discount: gamma in (0, 1]; must be < 1 when horizon is None.
        reward: optional (S,) true reward R(s) (hidden from IRL learners; used for
            expert demonstrations, environments and evaluation).
        layout: optional (rows, cols) when states are cells of a grid, state
            s = row * cols + col; used for rendering and heat maps.
        name: a short human-readable name.
    """

    transitions: sp.csr_array
    num_actions: int
    initial_distribution: np.ndarray
    features: np.ndarray
    terminal: np.ndarray | None = None
    horizon: int | None = None
    discount: float = 1.0
    reward: np.ndarray | None = None
    layout: tuple[int, int] | None = None
    name: str = "mdp"

    def __post_init__(self) -> None:
        if not isinstance(self.num_actions, (int, np.integer)) or self.num_actions < 1:
            raise ValueError(f"num_actions: expected a positive integer, got {self.num_actions!r}")
        num_actions = int(self.num_actions)
        object.__setattr__(self, "num_actions", num_actions)
        transitions = sp.csr_array(self.transitions, dtype=np.float64, copy=True)
        rows, num_states = transitions.shape
        if rows != num_states * num_actions:
            raise ValueError(
                f"transitions: expected shape (S * A, S) = ({num_states * num_actions}, "
                f"{num_states}) for S = {num_states} states and A = {num_actions} actions, "
                f"got {transitions.shape}")
        transitions.sum_duplicates()
        transitions.sort_indices()
        _check_transition_rows(transitions, num_actions)
        transitions.eliminate_zeros()
        for array in (transitions.data, transitions.indices, transitions.indptr):
            array.setflags(write=False)
        object.__setattr__(self, "transitions", transitions)

        p0 = np.array(self.initial_distribution, dtype=np.float64)
        if p0.shape != (num_states,):
            raise ValueError(f"initial_distribution: expected shape ({num_states},), "
                             f"got {p0.shape}")
        if not np.all(np.isfinite(p0)) or np.any(p0 < 0):
            bad = int(np.flatnonzero(~np.isfinite(p0) | (p0 < 0))[0])
            raise ValueError(f"initial_distribution: expected non-negative probabilities, "
                             f"got {p0[bad]} for state {bad}")
        if abs(p0.sum() - 1.0) > ROW_SUM_TOLERANCE * max(1, num_states):
            raise ValueError(f"initial_distribution: expected probabilities summing to 1, "
                             f"got sum {p0.sum():.12g}")
        object.__setattr__(self, "initial_distribution", _readonly(p0))

        features = np.array(self.features, dtype=np.float64)
        if features.ndim != 2 or features.shape[0] != num_states:
            raise ValueError(f"features: expected shape (S, k) = ({num_states}, k), "
                             f"got {features.shape}")
        if not np.all(np.isfinite(features)):
            s, j = np.argwhere(~np.isfinite(features))[0]
            raise ValueError(f"features: expected finite values, got {features[s, j]} "
                             f"for state {s}, feature {j}")
        object.__setattr__(self, "features", _readonly(features))

        if self.terminal is not None:
            terminal = np.array(self.terminal)
            if terminal.shape != (num_states,) or terminal.dtype != bool:
                raise ValueError(f"terminal: expected a boolean mask of shape ({num_states},), "
                                 f"got dtype {terminal.dtype} and shape {terminal.shape}")
            object.__setattr__(self, "terminal", _readonly(terminal))
            starts = np.flatnonzero(terminal & (p0 > 0))
            if starts.size:
                raise ValueError(
                    f"initial_distribution: puts probability {p0[starts[0]]:.6g} on terminal "
                    f"state {int(starts[0])}; every episode must start in a non-terminal state "
                    "(renormalise p_0 over the non-terminal states)")

        if self.horizon is not None:
            if not isinstance(self.horizon, (int, np.integer)) or self.horizon < 1:
                raise ValueError(f"horizon: expected a positive integer or None, "
                                 f"got {self.horizon!r}")
            object.__setattr__(self, "horizon", int(self.horizon))
        if not 0.0 < float(self.discount) <= 1.0:
            raise ValueError(f"discount: expected a value in (0, 1], got {self.discount}")
        object.__setattr__(self, "discount", float(self.discount))
        if self.horizon is None and self.discount >= 1.0:
            raise ValueError("an infinite horizon (horizon=None) needs discount < 1, "
                             f"got discount={self.discount}; set a finite horizon or a discount")

        if self.reward is not None:
            reward = np.array(self.reward, dtype=np.float64)
            if reward.shape != (num_states,):
                raise ValueError(f"reward: expected shape ({num_states},), got {reward.shape}")
            if not np.all(np.isfinite(reward)):
                raise ValueError("reward: expected finite values")
            object.__setattr__(self, "reward", _readonly(reward))

        if self.layout is not None:
            layout = (int(self.layout[0]), int(self.layout[1]))
            if layout[0] * layout[1] != num_states:
                raise ValueError(f"layout: expected rows * cols = S = {num_states}, "
                                 f"got {layout}")
            object.__setattr__(self, "layout", layout)

    # ------------------------------------------------------------------------------ views
    @property
    def num_states(self) -> int:
        """``S``."""
        return int(self.transitions.shape[1])

    @property
    def num_features(self) -> int:
        """``k``, the number of state features."""
        return int(self.features.shape[1])

    @property
    def nnz(self) -> int:
        """Number of stored non-zero transition probabilities."""
        return int(self.transitions.nnz)

    @cached_property
    def terminal_mask(self) -> np.ndarray:
        """``(S,)`` boolean mask, all ``False`` when the MDP has no terminal states."""
        if self.terminal is None:
            return _readonly(np.zeros(self.num_states, dtype=bool))
        return self.terminal

    @cached_property
    def transitions_transposed(self) -> sp.csr_array:
        """``(S, S * A)`` CSR of ``P^T``, for forward (visitation) passes."""
        return sp.csr_array(self.transitions.T)

    @cached_property
    def forward_operator(self) -> sp.csr_array:
        """``P^T`` for forward passes over action-major flows ``f`` (``f[a, s]`` = mass moving
        from ``s`` by action ``a``): ``D' = operator @ x``.

        Without slip the operator is ``(S, A S)``, column ``a S + s`` for row ``(s, a)``, and
        ``x = f.ravel()``. With slip (:class:`SuccessorGroups`) its first ``A S`` columns hold
        only each row's deviation and ``A S + s`` the common part of state ``s``, so
        ``x = [f.ravel(), sum_a f[a]]``: 2.5 times fewer non-zeros on a 5-action gridworld.
        """
        groups = self.successor_groups
        num_states, num_actions = self.num_states, self.num_actions
        if groups.common is None:
            order = (np.arange(num_states)[None, :] * num_actions
                     + np.arange(num_actions)[:, None]).ravel()
            operator = sp.csr_array(self.transitions[order].T)
        else:
            assert groups.deviation is not None and groups.target is not None
            assert groups.common_matrix is not None
            flows = num_actions * num_states
            deviations = sp.csr_array((groups.deviation.ravel(),
                                       (groups.target.ravel(), np.arange(flows))),
                                      shape=(num_states, flows))
            operator = sp.hstack([deviations, groups.common_matrix.T], format="csr")
        return _compact(operator)

    @cached_property
    def cumulative_transitions(self) -> np.ndarray:
        """Running sum of the CSR data, for inverse-CDF sampling of next states."""
        return _readonly(np.cumsum(self.transitions.data))

    @cached_property
    def is_deterministic(self) -> bool:
        """Whether every ``(s, a)`` row has exactly one successor."""
        return bool(np.all(np.diff(self.transitions.indptr) == 1))

    @cached_property
    def successor_groups(self) -> SuccessorGroups:
        """The padded successor layout of the log-space passes (see :class:`SuccessorGroups`)."""
        return successor_groups(self.transitions, self.num_actions)

    @cached_property
    def successors(self) -> np.ndarray:
        """``(S, A)`` successor state, defined only for deterministic MDPs."""
        if not self.is_deterministic:
            raise ValueError("successors: the MDP has stochastic transitions")
        return _readonly(self.transitions.indices.reshape(self.num_states, self.num_actions)
                         .astype(np.int64))

    def with_changes(self, **changes: object) -> TabularMDP:
        """A copy with some fields replaced (e.g. ``horizon``, ``reward``), checked again."""
        fields = {name: getattr(self, name) for name in (
            "transitions", "num_actions", "initial_distribution", "features", "terminal",
            "horizon", "discount", "reward", "layout", "name")}
        fields.update(changes)
        return TabularMDP(**fields)

    @classmethod
    def from_dense(cls, transitions: np.ndarray, **kwargs: object) -> TabularMDP:
        """Build from a dense ``(S, A, S)`` array (small MDPs and tests only)."""
        dense = np.asarray(transitions, dtype=np.float64)
        if dense.ndim != 3 or dense.shape[0] != dense.shape[2]:
            raise ValueError(f"transitions: expected a dense (S, A, S) array, got {dense.shape}")
        s, a, _ = dense.shape
        return cls(transitions=sp.csr_array(dense.reshape(s * a, s)), num_actions=a,
                   **kwargs)  # type: ignore[arg-type]

    def __repr__(self) -> str:
        extent = f"horizon={self.horizon}" if self.horizon else f"discount={self.discount}"
        return (f"TabularMDP({self.name!r}, S={self.num_states}, A={self.num_actions}, "
                f"k={self.num_features}, nnz={self.nnz}, {extent})")


def _check_transition_rows(transitions: sp.csr_array, num_actions: int) -> None:
    """Raise a ValueError naming the first bad ``(s, a)`` row."""
    data = transitions.data
    bad = ~np.isfinite(data) | (data < 0)
    if np.any(bad):
        position = int(np.flatnonzero(bad)[0])
        row = int(np.searchsorted(transitions.indptr, position, side="right") - 1)
        column = int(transitions.indices[position])
        raise ValueError(
            f"transitions: row {row} (state {row // num_actions}, action {row % num_actions}) "
            f"has probability {data[position]} for next state {column}; expected values in "
            "[0, 1]")
    sums = np.asarray(transitions.sum(axis=1)).ravel()
    wrong = np.abs(sums - 1.0) > ROW_SUM_TOLERANCE
    if np.any(wrong):
        row = int(np.flatnonzero(wrong)[0])
        raise ValueError(
            f"transitions: row {row} (state {row // num_actions}, action {row % num_actions}) "
            f"sums to {sums[row]:.12g}; expected every row P(.|s, a) to sum to 1 "
            f"({int(wrong.sum())} bad rows in all)")
