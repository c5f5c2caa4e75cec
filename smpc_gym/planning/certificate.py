"""A feasibility certificate for a pinned first input, without a QP solve.

The predictive safety filter asks, at every step, whether the tightened SMPC problem has a
plan whose first input is the proposed one (u_0 pinned, :meth:`HorizonQP.set_first_input`).
Any plan that meets every row of that problem answers "yes"; the QP solve is only one way to
find one. The candidates checked here are tube-MPC ones: the proposed u_0, then the guess's
inputs (the previous plan's, shifted one step), open loop or corrected by a feedback gain on
the deviation from the linearisation trajectory ``X_ref`` (the states the guess's inputs
give),

    u_k = clip(U_k + K (x_k - X_k)),  k = 1 .. T-1,

clipped into the input box and the rate limits (eq. 3.9), and the states rolled out through
the QP's own linearised dynamics rows (eq. 3.13a as written in ``Ax`` and ``l``). The
candidate meets the initial-state, dynamics and box rows and the rate rows from k = 1 by
construction; rate row 0 (u_0 against the applied input) holds where the pin does. Its
slacks are the least that meet the road, comfort and obstacle rows (eq. 3.19-3.23,
tightened).

The planner takes a candidate as a certificate only when it needs no slack and violates no
row beyond :data:`CERTIFICATE_TOLERANCE` (rounding, not accuracy): it then meets every
tightened constraint, as a solved plan of a feasible problem does (the exact slack penalty
keeps those at zero slack). A looser test, slack up to ``slack_tolerance``, lets the kept
plans ride along the outside of the tightened bounds step after step (docs/performance.md,
section The safety filter's pass step).

A certificate is sufficient, not necessary: when it fails, the pinned QP is solved as before.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..vehicle.dynamics import NU, NX
from .layout import RowOffsets

CERTIFICATE_TOLERANCE = 1e-6
"""Largest slack and row violation (m; rad, m/s, rad/s on other rows) a certificate may have:
floating-point rounding of the rollout and of the env's rate clipping, nothing more."""


@njit(cache=True)
def _rollout(Ax, a_idx, b_idx, l, u, rows, X_ref, U_ref, gain, du_max, z):
    """Write the candidate's states and inputs into ``z`` (slacks left at 0)."""
    T = U_ref.shape[0]
    iu = rows.inputs
    for i in range(NX):  # x_0: the initial-state rows' bound
        z[i] = l[rows.initial + i]
    for j in range(NU):  # u_0: the centre of its (pinned) box rows
        z[iu + j] = 0.5 * (l[rows.input_box + j] + u[rows.input_box + j])
    for k in range(T):
        if k > 0:
            for j in range(NU):
                v = U_ref[k, j]
                for m in range(NX):
                    v += gain[j, m] * (z[k * NX + m] - X_ref[k, m])
                prev = z[iu + (k - 1) * NU + j]
                lo = max(l[rows.input_box + k * NU + j], prev - du_max[j])
                hi = min(u[rows.input_box + k * NU + j], prev + du_max[j])
                z[iu + k * NU + j] = min(max(v, lo), hi)
        for i in range(NX):  # x_{k+1} = A_k x_k + B_k u_k + c_k (Ax stores -A_k, -B_k)
            v = l[rows.dynamics + k * NX + i]
            for m in range(NX):
                p = a_idx[k, i, m]
                if p >= 0:
                    v -= Ax[p] * z[k * NX + m]
            for j in range(NU):
                p = b_idx[k, i, j]
                if p >= 0:
                    v -= Ax[p] * z[iu + k * NU + j]
            z[(k + 1) * NX + i] = v


@njit(cache=True)
def _least_slacks(indptr, indices, data, l, u, z, first_slack, first_slack_row):
    """Set each slack of ``z`` to the least value meeting every row it relaxes (the rows
    above ``first_slack_row``, the slacks' own ``>= 0`` rows excluded); return the largest."""
    n = z.shape[0]
    Az = np.zeros(l.shape[0])
    for c in range(first_slack):
        for p in range(indptr[c], indptr[c + 1]):
            Az[indices[p]] += data[p] * z[c]
    worst = 0.0
    for c in range(first_slack, n):
        need = 0.0
        for p in range(indptr[c], indptr[c + 1]):
            r, a = indices[p], data[p]
            if r >= first_slack_row:
                continue
            if a > 0.0:
                need = max(need, (l[r] - Az[r]) / a)
            elif a < 0.0:
                need = max(need, (Az[r] - u[r]) / -a)
        z[c] = need
        worst = max(worst, need)
    return worst


def pinned_candidate(qp, X_ref: np.ndarray, U_ref: np.ndarray, gain: np.ndarray,
                     ) -> tuple[np.ndarray, float]:
    """The candidate plan of ``qp`` (a :class:`~smpc_gym.planning.qp.HorizonQP` whose values
    are written for this step and whose u_0 is pinned) as its decision vector, and its largest
    slack (m).

    ``U_ref`` (T, 2): the guess's inputs (the previous plan shifted one step; ``U_ref[0]`` is
    not used, u_0 is the pin); ``X_ref`` (T+1, 6): the linearisation trajectory, the reference
    the feedback ``gain`` (2, 6), u = U + K (x - X), steers back to (zeros: open loop)."""
    L = qp.layout
    rows: RowOffsets = qp.index.rows
    z = np.zeros(L.n_vars)
    _rollout(qp.Ax, qp.index.a, qp.index.b, qp.l, qp.u, rows,
             np.ascontiguousarray(X_ref, dtype=float), np.ascontiguousarray(U_ref, dtype=float),
             np.ascontiguousarray(gain, dtype=float), qp.du_max, z)
    slack = _least_slacks(qp.A.indptr, qp.A.indices, qp.Ax, qp.l, qp.u, z, L.road_slack,
                          L.slack)
    return z, float(slack)


def certificate(qp, X_ref: np.ndarray, U_ref: np.ndarray, gains) -> tuple[np.ndarray, float,
                                                                          float] | None:
    """The first candidate of ``qp`` (pinned u_0, values written) that needs no slack and
    violates no row beyond :data:`CERTIFICATE_TOLERANCE`, trying the feedback ``gains`` (each
    (2, 6)) in order: ``(z, largest slack, largest violation)``, or None when none does."""
    for gain in gains:
        z, slack = pinned_candidate(qp, X_ref, U_ref, gain)
        violation = qp.violation(z)
        if max(slack, violation) <= CERTIFICATE_TOLERANCE:
            return z, slack, violation
    return None
