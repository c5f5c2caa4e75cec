"""The plateau rule of a learning curve: is a training run still rising at the end of its budget?

A curve is a run's periodic evaluations: the env steps at each and the mean return of its
episodes (fixed seeds, the same at every evaluation). The rule compares the last two fifths of
the budget, the budget being the env steps of the curve's last evaluation:

* the *last fifth* holds the evaluations after 80% of the budget, the *fifth before* those
  after 60% and up to 80% (the untrained evaluation at step 0 is in neither);
* the run is **on its plateau** when the mean return over the last fifth exceeds the mean over
  the fifth before by no more than ``max(2% of |mean before|, 2 SE)``, where
  ``SE = sqrt(s1^2 / n1 + s2^2 / n2)`` is the standard error of the difference of the two means,
  from the sample standard deviations (``ddof=1``) of the per-evaluation returns in each fifth;
* with fewer than :data:`MIN_PER_FIFTH` evaluations in either fifth the rule does not judge.

The rule asks whether the curve is still rising: a fall between the two fifths passes it, and
so does a collapse in the last evaluation, which moves the last fifth's mean by a fraction of
the drop. :attr:`Plateau.ends_in_collapse` flags that case separately (the final evaluation
more than :data:`COLLAPSE_SD` sample standard deviations below the mean of the last fifth's
other evaluations): the final model is what ships, so a reader needs to know. An
(algorithm, scene) pair is on its plateau when at least :data:`MIN_SEEDS` seeds were judged and
every one is on its plateau (:func:`pair_verdict`).

Both halves of the test hold only for evaluations dense and large enough: at least 25 over the
budget (5 per fifth) on at least 20 episodes each. :class:`~smpc_gym.agents.training.TrainingRun`
evaluates that way by default.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MIN_PER_FIFTH = 5
"""Fewest evaluations in each of the last two fifths for a verdict."""
MIN_SEEDS = 3
"""Fewest seeds for a verdict on an (algorithm, scene) pair."""
MIN_EPISODES = 20
"""Fewest episodes per evaluation the rule is stated for (a curve records the mean only, so
:func:`plateau_test` cannot check it; callers that know the count report it)."""
RELATIVE_TOLERANCE = 0.02
"""The rise allowed as a fraction of the magnitude of the mean over the fifth before."""
SE_MULTIPLE = 2.0
"""The rise allowed in standard errors of the difference of the two means."""
COLLAPSE_SD = 2.0
"""How many sample standard deviations of the last fifth's other evaluations the final one must
fall below their mean (and by more than :data:`RELATIVE_TOLERANCE` of it) to count as a
collapse at the end."""

ON_PLATEAU = "on plateau"
RISING = "rising"
TOO_FEW = "too few evaluations"


class TooFewEvaluations(ValueError):
    """The last two fifths of a curve hold too few evaluations for the plateau rule."""


@dataclass(frozen=True)
class Plateau:
    """The plateau rule's numbers for one curve. With too few evaluations (``judged`` false) the
    means and the spread are those of whatever the fifths hold (NaN for an empty fifth or, for
    the SE, a fifth of fewer than 2), and ``on_plateau`` is None."""

    mean_before: float
    """Mean return over the evaluations after 60% and up to 80% of the budget."""
    mean_last: float
    """Mean return over the evaluations after 80% of the budget."""
    difference: float
    """``mean_last - mean_before``."""
    two_se: float
    """Twice the standard error of ``difference``."""
    threshold: float
    """``max(RELATIVE_TOLERANCE * |mean_before|, two_se)``: the largest rise on a plateau."""
    n_before: int
    """Evaluations in the fifth before the last."""
    n_last: int
    """Evaluations in the last fifth."""
    budget: float
    """Env steps of the last evaluation: the fifths are fifths of this."""
    on_plateau: bool | None
    """Whether ``difference <= threshold``; None when the rule does not judge."""
    final: float = float("nan")
    """Return of the evaluation at the most env steps (of a finished run: the final model's;
    of several at the same step, the highest)."""
    rest_mean: float | None = None
    """Mean return of the last fifth's evaluations other than the final one (None for none)."""
    rest_sd: float | None = None
    """Their sample standard deviation (None with fewer than 2)."""

    @property
    def ends_in_collapse(self) -> bool:
        """Whether the final evaluation lies more than :data:`COLLAPSE_SD` sample standard
        deviations, and more than :data:`RELATIVE_TOLERANCE` of their magnitude, below the
        mean of the last fifth's other evaluations (at least :data:`MIN_PER_FIFTH` - 1 of them).
        Not part of the plateau rule; a flag beside it."""
        if self.n_last - 1 < MIN_PER_FIFTH - 1 or self.rest_mean is None or self.rest_sd is None:
            return False
        drop = self.rest_mean - self.final
        return bool(drop > COLLAPSE_SD * self.rest_sd
                    and drop > RELATIVE_TOLERANCE * abs(self.rest_mean))

    @property
    def judged(self) -> bool:
        """Whether both fifths hold at least :data:`MIN_PER_FIFTH` evaluations."""
        return self.on_plateau is not None

    @property
    def verdict(self) -> str:
        """``"on plateau"``, ``"rising"`` or ``"too few evaluations (...)"`` naming the counts."""
        if self.on_plateau is None:
            return (f"{TOO_FEW} ({self.n_before} and {self.n_last} in the last two fifths; "
                    f"needs {MIN_PER_FIFTH} each)")
        return ON_PLATEAU if self.on_plateau else RISING


def _mean(x: np.ndarray) -> float:
    return float(x.mean()) if x.size else float("nan")


def _var_of_mean(x: np.ndarray) -> float:
    return float(x.var(ddof=1)) / x.size if x.size >= 2 else float("nan")


def plateau_test(timesteps: Sequence[float] | np.ndarray, returns: Sequence[float] | np.ndarray,
                 strict: bool = True) -> Plateau:
    """The plateau rule (module docstring) on a curve: ``timesteps[i]`` env steps at evaluation
    ``i``, ``returns[i]`` its mean episode return. The evaluations may come in any order; the
    budget is the largest ``timesteps``. ``strict``: raise :class:`TooFewEvaluations` (naming
    how many evaluations each fifth holds and how many it needs) instead of returning an
    unjudged result. Raises ValueError for an empty curve, unequal lengths or a non-finite
    value."""
    ts = np.asarray(timesteps, dtype=float)
    ret = np.asarray(returns, dtype=float)
    if ts.ndim != 1 or ts.shape != ret.shape:
        raise ValueError(f"timesteps and returns must be 1-d and of equal length, got shapes "
                         f"{ts.shape} and {ret.shape}")
    if ts.size == 0:
        raise ValueError("an empty curve has no plateau")
    if not (np.isfinite(ts).all() and np.isfinite(ret).all()):
        raise ValueError("timesteps and returns must be finite")
    budget = float(ts.max())
    in_last = ts > 0.8 * budget
    last = ret[in_last]
    i_final = np.lexsort((ret, ts))[-1]  # by env steps, ties by return: the best tied
    final = float(ret[i_final])
    in_last[i_final] = False
    rest = ret[in_last]
    before = ret[(ts > 0.6 * budget) & (ts <= 0.8 * budget)]
    m1, m2 = _mean(before), _mean(last)
    two_se = SE_MULTIPLE * float(np.sqrt(_var_of_mean(before) + _var_of_mean(last)))
    threshold = max(RELATIVE_TOLERANCE * abs(m1), two_se)
    judged = min(before.size, last.size) >= MIN_PER_FIFTH
    res = Plateau(mean_before=m1, mean_last=m2, difference=m2 - m1, two_se=two_se,
                  threshold=threshold, n_before=int(before.size), n_last=int(last.size),
                  budget=budget, on_plateau=bool(m2 - m1 <= threshold) if judged else None,
                  final=final, rest_mean=float(rest.mean()) if rest.size else None,
                  rest_sd=float(rest.std(ddof=1)) if rest.size >= 2 else None)
    if strict and not judged:
        raise TooFewEvaluations(
            f"the plateau rule needs at least {MIN_PER_FIFTH} evaluations in each of the last "
            f"two fifths of the budget ({budget:,.0f} env steps); this curve has "
            f"{res.n_before} after 60% and up to 80%, and {res.n_last} after 80%")
    return res


def pair_verdict(results: Sequence[Plateau], min_seeds: int = MIN_SEEDS) -> str:
    """Verdict for an (algorithm, scene) pair from its seeds' results: ``"on plateau"`` when at
    least ``min_seeds`` seeds were judged and all are on theirs; ``"rising"`` when a judged
    seed is rising (whatever the others); otherwise a refusal naming what is missing (too few
    seeds, or seeds the rule did not judge)."""
    rising = sum(r.on_plateau is False for r in results)
    unjudged = sum(r.on_plateau is None for r in results)
    if rising:
        return f"{RISING} ({rising} of {len(results)} seeds)"
    if unjudged:
        return f"{TOO_FEW} ({unjudged} of {len(results)} seeds not judged)"
    if len(results) < min_seeds:
        return f"too few seeds ({len(results)}; needs {min_seeds})"
    return ON_PLATEAU
