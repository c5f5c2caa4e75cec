"""The horizon QP's layout by name: where each variable block and each row block sits.

Decision vector (columns), for a horizon of ``T`` steps and ``K`` obstacle slots::

    z = [ x_0 .. x_T  (NX each) | u_0 .. u_{T-1} (NU each) | eps_road (T) | eps_obs (K T) ]

Rows, in the order they are stored (OSQP's form ``l <= A z <= u``)::

    initial     NX      x_0 = measured state
    dynamics    NX T    x_{k+1} - A_k x_k - B_k u_k = c_k           (thesis eq. 3.7 / 3.13a)
    input_box   NU T    u_min <= u_k <= u_max
    input_rate  NU T    |u_k - u_{k-1}| <= du_max, u_{-1} the applied input (eq. 3.9)
    road        2 T     e_y - eps_road <= upper, e_y + eps_road >= lower (eq. 3.8, tightened)
    comfort     2 T     |r| <= a_y,max / vx, relaxed by the road slack
    obstacle    K T     n_s s + n_e e_y + eps_obs >= rhs  (eq. 3.21-3.23, tightened)
    slack       T + K T every slack >= 0

:class:`QPLayout` owns these offsets. The builder (:mod:`.qp`), the compiled value pass
(:mod:`.assemble`, through :meth:`QPLayout.rows`), every backend (:mod:`.backends`) and the
condensing (:mod:`.condense`) read them from it; nothing re-derives them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from ..vehicle.dynamics import NU, NX


class RowOffsets(NamedTuple):
    """The first row of each block and the first input column, as plain integers for the
    compiled passes (numba reads a named tuple's fields by name)."""

    initial: int
    dynamics: int
    input_box: int
    input_rate: int
    road: int
    comfort: int
    obstacle: int
    slack: int
    inputs: int
    """The first input column (u_0's delta_f)."""


@dataclass(frozen=True)
class QPLayout:
    """Column and row offsets of the horizon QP with ``T`` steps and ``K`` obstacle slots."""

    T: int
    K: int

    def __post_init__(self) -> None:
        for name, v, lo in (("T", self.T, 1), ("K", self.K, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"QPLayout: {name} must be an integer >= {lo}, got {v!r}")

    # --- columns ---------------------------------------------------------------------------
    @property
    def inputs(self) -> int:
        """First input column (u_0)."""
        return NX * (self.T + 1)

    @property
    def road_slack(self) -> int:
        """First road-slack column (one per step)."""
        return self.inputs + NU * self.T

    @property
    def obstacle_slack(self) -> int:
        """First obstacle-slack column (T per obstacle slot, slot-major)."""
        return self.road_slack + self.T

    @property
    def n_vars(self) -> int:
        """Number of decision variables."""
        return self.obstacle_slack + self.K * self.T

    def state(self, k: int, i: int) -> int:
        """Column of state component ``i`` at step ``k`` (0..T)."""
        return NX * k + i

    def input(self, k: int, j: int) -> int:
        """Column of input ``j`` at step ``k`` (0..T-1)."""
        return self.inputs + NU * k + j

    # --- rows ------------------------------------------------------------------------------
    @property
    def initial(self) -> int:
        """First initial-state row."""
        return 0

    @property
    def dynamics(self) -> int:
        """First dynamics row (step k's rows: ``dynamics + NX k .. + NX``)."""
        return NX

    @property
    def input_box(self) -> int:
        """First input-box row."""
        return self.dynamics + NX * self.T

    @property
    def input_rate(self) -> int:
        """First input-rate row."""
        return self.input_box + NU * self.T

    @property
    def road(self) -> int:
        """First road-bound row (step k: upper at ``road + 2k``, lower at ``road + 2k + 1``)."""
        return self.input_rate + NU * self.T

    @property
    def comfort(self) -> int:
        """First comfort (yaw-rate) row, laid out as the road rows."""
        return self.road + 2 * self.T

    @property
    def obstacle(self) -> int:
        """First obstacle row (slot j, step k: ``obstacle + j T + k``)."""
        return self.comfort + 2 * self.T

    @property
    def slack(self) -> int:
        """First slack-sign row (``eps >= 0``, one per slack column, in column order)."""
        return self.obstacle + self.K * self.T

    @property
    def n_rows(self) -> int:
        """Number of constraint rows."""
        return self.slack + self.n_vars - self.road_slack

    def rows(self) -> RowOffsets:
        """The offsets as a :class:`RowOffsets` for the compiled passes."""
        return RowOffsets(self.initial, self.dynamics, self.input_box, self.input_rate,
                          self.road, self.comfort, self.obstacle, self.slack, self.inputs)

    def block(self, name: str) -> slice:
        """The rows of block ``name`` (one of :data:`ROW_BLOCKS`) or the columns of a
        variable block (one of :data:`COLUMN_BLOCKS`), as a slice."""
        try:
            return self._blocks[name]
        except KeyError:
            raise ValueError(f"unknown QP block {name!r}; rows: {list(ROW_BLOCKS)}, "
                             f"columns: {list(COLUMN_BLOCKS)}") from None

    @cached_property
    def _blocks(self) -> dict[str, slice]:
        """Every block's slice, computed once per layout (backends ask per solve)."""
        bounds = {"initial": (self.initial, self.dynamics),
                  "dynamics": (self.dynamics, self.input_box),
                  "input_box": (self.input_box, self.input_rate),
                  "input_rate": (self.input_rate, self.road),
                  "road": (self.road, self.comfort), "comfort": (self.comfort, self.obstacle),
                  "obstacle": (self.obstacle, self.slack), "slack": (self.slack, self.n_rows),
                  "states": (0, self.inputs), "inputs": (self.inputs, self.road_slack),
                  "road_slack": (self.road_slack, self.obstacle_slack),
                  "obstacle_slack": (self.obstacle_slack, self.n_vars)}
        return {k: slice(*v) for k, v in bounds.items()}

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(states (T+1, NX), inputs (T, NU), road slack (T,), obstacle slack (K, T)) of a
        decision vector (views)."""
        T = self.T
        return (z[:self.inputs].reshape(T + 1, NX),
                z[self.inputs:self.road_slack].reshape(T, NU),
                z[self.road_slack:self.obstacle_slack],
                z[self.obstacle_slack:].reshape(self.K, T))


ROW_BLOCKS = ("initial", "dynamics", "input_box", "input_rate", "road", "comfort", "obstacle",
              "slack")
"""The row blocks, in storage order."""
COLUMN_BLOCKS = ("states", "inputs", "road_slack", "obstacle_slack")
"""The variable blocks, in storage order."""
