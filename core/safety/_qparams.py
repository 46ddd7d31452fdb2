"""Q-learning's actions (Eq 12), the move tables the kernels take, and :class:`QLearningParams`.

Part of :mod:`core.safety.qlearning` (which describes the method and re-exports every name here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..params import param, validate_params
from ..planners.neighbourhoods import INNER_RING, legality_masks

__all__ = ["ACTIONS", "ACTION_NAMES", "MoveTables", "move_tables", "MOVES", "QLearningParams"]

ACTIONS = np.array([[0, 1], [0, -1], [-1, 0], [1, 0], [-1, 1], [1, 1], [-1, -1], [1, -1]], dtype=np.int64)
"""Eq 12, as ``[dx, dy]`` rows in the map frame (+y is Up)."""
ACTION_NAMES = ("Up", "Down", "Left", "Right", "Up-Left", "Up-Right", "Down-Left", "Down-Right")


class MoveTables(NamedTuple):
    """The moves of :data:`ACTIONS` as the compiled kernels take them (:mod:`core.safety._qkernels`):
    as arguments, never as globals, so that a cached kernel never runs with a table of an older
    source (the legality rule lives in :mod:`core.planners.neighbourhoods`)."""

    required: np.ndarray
    """Per action: the bits of the inner-ring cells (``INNER_RING`` order) that must be free for the
    move to be legal, from the planners' one rule (:func:`legality_masks` without corner cutting):
    the target, and for a diagonal both orthogonal cells beside it."""
    dx: np.ndarray
    """Per action: its x step [cells]."""
    dy: np.ndarray
    """Per action: its y step [cells]."""
    ring_dx: np.ndarray
    """Per inner-ring cell (``INNER_RING`` order): its x offset [cells]."""
    ring_dy: np.ndarray
    """Per inner-ring cell: its y offset [cells]."""


def move_tables() -> MoveTables:
    """The :class:`MoveTables` of :data:`ACTIONS` and the planners' rule (int64 arrays, read-only)."""
    required, _ = legality_masks(corner_cutting=False)
    tables = MoveTables(
        required=np.array([required[INNER_RING.index((dx, dy))] for dx, dy in ACTIONS.tolist()], np.int64),
        dx=ACTIONS[:, 0].copy(),
        dy=ACTIONS[:, 1].copy(),
        ring_dx=np.array([d[0] for d in INNER_RING], np.int64),
        ring_dy=np.array([d[1] for d in INNER_RING], np.int64),
    )
    for t in tables:
        t.setflags(write=False)
    return tables


MOVES = move_tables()
"""The tables every Q-learning kernel call passes."""


@dataclass(frozen=True)
class QLearningParams:
    """Tabular Q-learning for one unsafe segment. Defaults: Sec 3.1 and Eq 14, plus our choices."""

    alpha: float = param(
        0.1, lo=0.0, hi=1.0, lo_open=True, source="Eq 15, Sec 3.1",
        doc="""Learning rate of Eq 15 [-]. Paper Sec 3.1.""")
    gamma: float = param(
        0.9, lo=0.0, hi=1.0, hi_open=True, source="Eq 15, Sec 3.1",
        doc="""Discount factor of Eq 15 [-]. Paper Sec 3.1.""")
    epsilon: float = param(
        0.2, lo=0.0, hi=1.0, source="Sec 3.1",
        doc="""Exploration rate of the epsilon-greedy policy at the first episode [-]. Paper Sec 3.1. In [0, 1].""")
    epsilon_decay: float = param(
        1.0, lo=0.0, hi=1.0, lo_open=True,
        doc="""Per-episode factor on epsilon (the abstract's "adaptive exploration") [-]. 1 = constant (the
        paper's 0.2 throughout).""")
    epsilon_min: float = param(0.0, lo=0.0, hi="epsilon", doc="""Floor for the decayed epsilon [-].""")
    reward_goal: float = param(
        100.0, lo=0.0, hi=1e12, lo_open=True, source="Eq 14",
        doc="""Reward on entering the sub-goal [-]. Eq 14.""")
    reward_collision: float = param(
        -50.0, lo=-1e12, hi=0.0, hi_open=True, source="Eq 14",
        doc="""Reward of a collision (obstacle, off the window, cut corner) [-]. Eq 14.""")
    step_cost: float = param(
        1.0, lo=0.0, hi=1e12, source="Eq 14",
        doc="""Constant cost of every other step (the ``-1`` of Eq 14) [-].""")
    distance_weight: float = param(
        0.2, unit="1/cell", lo=0.0, hi=1e12, source="Eq 14",
        doc="""lambda of Eq 14: cost per cell of Euclidean distance to the sub-goal [1/cell].""")
    clearance_weight: float = param(
        1.0, unit="1/cell", lo=0.0, hi=1e12,
        doc="""Cost per cell of clearance missing below ``clearance_target_cells`` [1/cell]. Ours, not in
        the paper (see module doc); 0 gives Eq 14 exactly.""")
    clearance_target_cells: float = param(
        3.0, unit="cells", lo=0.0, hi=1e12, lo_open=True,
        doc="""Clearance above which a cell costs nothing extra [cells].""")
    q_init: str = param(
        "heuristic", choices=("heuristic", "zero"),
        doc="""Initial Q-table: ``"heuristic"`` (optimistic values of the straight obstacle-free run to
        the sub-goal, see ``_init_q``; ours, learns far faster) or ``"zero"`` (all 0, the textbook
        start; the paper does not say). Either converges to the same Q*.""")
    episodes: int = param(
        2000, lo=1, hi=1_000_000,
        doc="""Cap on learning episodes per segment, each from the sub-start (see ``check_every``).""")
    check_every: int = param(
        50, lo=0, hi=1_000_000,
        doc="""Every this many episodes the greedy route is rolled out; 0 = never (run all episodes).""")
    patience: int = param(
        3, lo=1, hi=1_000,
        doc="""Stop learning once the greedy route has reached the sub-goal, unchanged, at this many
        checks in a row.""")
    max_steps_per_episode: int | None = param(
        None, kind="int", lo=1, hi=10_000_000,
        doc="""Step cap per episode; None = 4 x (window width + height).""")
    window_margin_cells: int = param(
        3, unit="cells", lo=0, hi=10_000,
        doc="""Cells added on each side of the segment's bounding box to make the learning window in the
        first repair round; round ``k`` (0-based) uses ``window_margin_cells * (k + 1)`` (see
        ``repair_rounds``).""")
    repair_rounds: int = param(
        3, lo=1, hi=20,
        doc="""Rounds of :func:`repair_path` (ours; the paper re-plans each segment once, = 1). After a
        round the unsafe segments of the repaired path are found again and those still unsafe are
        re-planned with a wider window and a stronger clearance term (``round_clearance_growth``),
        if the window holds a route whose nodes all keep more clearance than the segment's worst node;
        a later round's route replaces the current one only if it passes the acceptance rule *and*
        improves the route (higher min clearance, or fewer nodes at or below the threshold at the same
        min). Stops early when a round changes nothing. Default 3: on ``tunnel:7`` round 0 leaves 3
        nodes beside a wall, rounds 1-2 remove them; on the paper maps 72 -> 56 unsafe nodes
        (docs/paper-notes.md, "Eq 11-15").""")
    round_clearance_growth: float = param(
        3.0, lo=1.0, hi=100.0,
        doc="""Factor on ``clearance_weight`` per repair round (round ``k`` uses ``clearance_weight *
        round_clearance_growth**k``: 1, 3, 9; ours) [-]. A wider window alone does not help: with
        gamma = 0.9 each extra step of a detour costs about ``(1 - gamma) * reward_goal`` = 10 of
        discounted goal reward, far more than weight 1 saves per wall-side node, so the learned route
        stays by the wall. Weight 9 outweighs it; using it from round 0 on every segment makes learning
        slower and worse (more greedy rollouts that fail), so it is kept for the segments that need it.
        ``clearance_weight = 0`` stays 0 (Eq 14 exactly) in every round.""")
    clearance_target_extra_m: float = param(
        0.1, unit="m", lo=0.0, hi=1e6,
        doc="""Robot safety profile only: the clearance term's target is the robot's ``radius + margin``
        plus this [m] (the paper profile uses ``clearance_target_cells``). Ours.""")
    window_margin_m: float = param(
        0.6, unit="m", lo=0.0, hi=1e6,
        doc="""Robot safety profile only: the first round's window margin [m] (at least
        ``window_margin_cells`` cells), grown per round as ``window_margin_cells`` is; wide enough for a
        route that keeps ``radius + margin`` beside the old one. Ours.""")
    max_window_cells: int = param(
        250_000, unit="cells", lo=4, hi=4_000_000,
        doc="""Largest learning window [cells]; a segment whose window is larger is kept with a reason
        (its Q-table would take 64 bytes per cell).""",
        why="""its Q-table takes 64 bytes per cell: 4 million cells is 256 MB per segment, learned on several
        threads at once""")
    seed: int = param(0, lo=0, hi=2**63 - 1, doc="""Seed of the kernel's generator (mixed with the segment's index).""")
    trace_max_episodes: int = param(
        200, lo=0, hi=100_000,
        doc="""At most this many episodes' trajectories are kept in the trace (evenly spaced, first and
        last included).""")
    trace_max_points: int = param(
        200, lo=2, hi=100_000,
        doc="""Each kept trajectory (and greedy route) is subsampled to at most this many points (ends
        kept). In [2, 100_000].""")
    trace_max_greedy: int = param(
        40, lo=0, hi=10_000,
        doc="""At most this many of the greedy routes rolled out every ``check_every`` episodes are kept in
        the trace (evenly spaced, the last check included), for the studio's "greedy path while
        learning".""")

    def __post_init__(self) -> None:
        validate_params(self)
        if self.max_steps_per_episode is not None and self.episodes * self.max_steps_per_episode > MAX_LEARNING_STEPS:
            raise ValueError(
                f"QLearningParams.episodes = {self.episodes} x max_steps_per_episode = {self.max_steps_per_episode} "
                f"is {self.episodes * self.max_steps_per_episode:,} steps per segment, more than the cap of "
                f"{MAX_LEARNING_STEPS:,}; lower one of them")


MAX_LEARNING_STEPS = 2_000_000_000
"""Most learning steps per segment and round (``episodes * max_steps_per_episode`` when the step cap
is given): tens of seconds of the learning kernel; beyond, one repair takes hours."""
