"""Lipschitz screening: ``h`` along a sampled motion, evaluated only where it may be below a level.

If ``h`` is ``L``-Lipschitz in ``x`` and ``L_t``-Lipschitz in ``t``, one evaluated sample ``j``
bounds ``h`` at every other sample ``i`` of the motion:

    h(y_i, t_i) >= h(y_j, t_j) - L |y_i - y_j| - L_t |t_i - t_j|.

The distance ``|y_i - y_j|`` is that of the two samples themselves (the motion is known at every
sample; only ``h`` is costly), so the bound needs no estimate of how far the motion travels.
:func:`screen` evaluates ``h`` on every ``stride``-th sample, bounds every other sample from the
two evaluated samples around it (the larger bound), and splits each window between consecutive
evaluated samples in which a bound is below the level (evaluating the samples between its
parts), until the window has no sample left to evaluate. A sample whose ``h`` is below the level therefore always ends up evaluated (its bound is
below its ``h``), and a sample that is never evaluated has a bound at or above the level.

A sample may also stand for a stretch of time around it: ``slack`` (n,) is then subtracted from
its bound, the drop of ``h`` from the sample to anywhere in its stretch (the certificate's
between-samples bound); an evaluated sample's bound is then ``h_i - slack_i``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

STRIDE = 16
"""Samples between the first evaluations of ``h`` where screening pays (:func:`first_stride`)."""
SPLIT = 4
"""Parts a window is split into each time it is refined."""


class Screening(NamedTuple):
    """``lower`` (n,): a lower bound of ``h`` (less ``slack``) at every sample; ``h`` (n,): ``h``
    where evaluated, NaN elsewhere; ``evaluated`` (n,) bool."""

    lower: np.ndarray
    h: np.ndarray
    evaluated: np.ndarray


def first_stride(safe_set):
    """:data:`STRIDE` if screening ``safe_set``'s ``h`` pays, else 1 (every sample evaluated at
    once, nothing screened): a Cartesian :class:`~cdmp.SafeSet`'s few SDFs cost less on every
    sample than the screening's bookkeeping does; a joint-space set's ``h`` goes through the
    forward kinematics of every sphere of the arm."""
    from .safe_set import SafeSet  # here: safe_set imports CasADi, which `import cdmp` does not

    return 1 if isinstance(safe_set, SafeSet) else STRIDE


def screen(
    h,
    y,
    t,
    lipschitz,
    speed,
    level=0.0,
    slack=0.0,
    within=None,
    stride=STRIDE,
    split=SPLIT,
    todo=None,
    groups=1,
):
    """Lower bounds of ``h`` along a sampled motion, exact wherever they could be below ``level``.

    Parameters
    ----------
    h : callable
        ``h(Y, T)`` for positions (m, d) at times (m,); shape (m,).
    y : array, shape (n, d)
    t : array, shape (n,)
    lipschitz, speed : float
        Lipschitz constants of ``h`` in ``x`` and in ``t``.
    level : float
        Every sample whose bound is below it (or not finite) is evaluated.
    slack : float or array, shape (n,)
        Subtracted from each sample's bound (see the module docstring).
    within : float, optional
        Also evaluate wherever the bound is more than ``within`` slacks below the smallest bound
        at an evaluated sample (the slack of that sample), so that the smallest bound is about as
        close to the smallest value there is as it would be with every sample evaluated.
    stride : int
        Samples between the first evaluations; 1 evaluates every sample (of ``todo``) at once.
    split : int
        Parts each window to refine is split into.
    todo : array of bool, shape (n,), optional
        Only these samples are screened (their bounds are still sound elsewhere, but may be
        anything there); default all.
    groups : int
        The samples form this many consecutive groups of equal size, and a group with an
        evaluated ``h`` below ``level`` is screened no further: it is known to fall below it.

    Returns
    -------
    Screening
        ``lower >= level`` (finite) at every sample of ``todo`` that is not evaluated, in every
        group that is not known to fall below ``level``.
    """
    n = len(t)
    slack = np.broadcast_to(np.asarray(slack, dtype=float), (n,))
    if stride == 1 and todo is None:
        values = h(y, t)
        return Screening(values - slack, values, np.ones(n, dtype=bool))
    if stride == 1:
        values = np.full(n, np.nan)
        values[todo] = h(y[todo], t[todo])
        return Screening(values - slack, values, todo)
    first = np.zeros(n, dtype=bool)
    first[::stride] = first[-1] = True
    if todo is not None:
        # only the windows between first samples that hold a sample to screen
        ends = np.flatnonzero(first)
        needed = np.logical_or.reduceat(todo, ends)[:-1] | todo[ends[1:]]
        first[:] = False
        first[ends[:-1][needed]] = first[ends[1:][needed]] = True
    evaluated = np.zeros(n, dtype=bool)
    values = np.full(n, np.nan)
    lower = np.full(n, -np.inf)
    new = np.flatnonzero(first)
    pending = np.arange(n) if todo is None else np.flatnonzero(todo)
    floor = level if within is None else np.inf
    while new.size:
        values[new] = h(y[new], t[new])
        evaluated[new] = True
        lower[new] = values[new] - slack[new]  # screened or not: its own bound is the best
        E = np.flatnonzero(evaluated)
        right = E[np.minimum(np.searchsorted(E, pending), len(E) - 1)]
        left = E[np.maximum(np.searchsorted(E, pending, side="right") - 1, 0)]
        lower[pending] = (
            np.fmax(
                _reach(values, y, t, left, pending, lipschitz, speed),
                _reach(values, y, t, right, pending, lipschitz, speed),
            )
            - slack[pending]
        )
        if within is not None:  # kept from rising, so that what met it before still does
            j = E[np.argmin(lower[E])]
            floor = max(level, min(floor, lower[j] - within * slack[j]))
        short = ~(np.isfinite(lower[pending]) & (lower[pending] >= floor)) & ~evaluated[pending]
        if groups > 1:
            below = (evaluated & ~(values >= level)).reshape(groups, -1).any(axis=1)
            short &= ~below[pending // (n // groups)]
        # the windows (left, right) holding a sample whose bound is short: split each
        lo, hi = left[short], right[short]
        # sorted without repeats (not np.unique: its first call imports numpy.ma, 20 ms of an
        # arm's first plan in a new process)
        new = lo[:, None] + (hi - lo)[:, None] * np.arange(1, split) // split
        new = np.array(sorted(set(new.ravel().tolist())), dtype=int)
        new = new[~evaluated[new]]
        pending = pending[np.isin(left, lo) & np.isin(right, hi)] if new.size else pending[:0]
    return Screening(lower, values, evaluated)


def _reach(values, y, t, j, i, lipschitz, speed):
    """The bound of ``h`` at samples ``i`` from the evaluated samples ``j`` (same shape)."""
    dy = y[i] - y[j]
    return values[j] - lipschitz * np.sqrt(np.einsum("ij,ij->i", dy, dy)) - speed * np.abs(t[i] - t[j])
