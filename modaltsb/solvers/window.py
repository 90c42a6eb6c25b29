"""The active window: integrate only the part of the structure near the train.

The default case's track is 812.5 m long (260 m approaches on either side of the 292.5 m
bridge, so that the whole train starts and ends on track), while the train and the track
that moves with it span about 300 m.  The coordinates far ahead of the first wheel have not
been reached yet, and those far behind the last wheel have come to rest, unless a bridge
keeps them moving.  On a structure whose coordinates are ordered along the track
(``CoupledModel.x_s``: the mirror halves of an FE structure) the active coordinates are one
contiguous range lo … hi − 1, and the stepper (:func:`modaltsb.solvers.coupled.integrate`)
solves the model restricted to it: the matrices' block on the range, its own factor of S,
the contact rows renumbered (:meth:`~modaltsb.interaction.contact.ContactRows.window`).
The coordinates outside are held at zero (at rest).

* The front edge is ``ahead`` metres beyond the first wheel or beyond ``keep_to`` (the
  bridge's far end), whichever is further; it moves on by ``step`` metres at a time, so
  that a new factor is needed only every ``step`` metres.  It is checked every step.
* A coordinate behind leaves once it is ``behind`` metres behind the last wheel **and**
  its displacement, velocity and acceleration in every column are below ``tol`` times the
  largest of the active state (each state on its own, over all the block's columns: a
  PEM block's columns add up to one σ², so a column small against the block's largest
  adds little to it; checked every ``every`` steps).  A bridge still ringing after the
  train has left it, or the approach track next to it, fails the test and stays active;
  the window's back edge stops at the first coordinate that fails.

Holding a coordinate at zero is exact only for a coordinate at rest.  The error this makes
is measured against the unwindowed run per standard response (docs/performance.md,
"The active window"); ``analysis.window_m = 0`` turns the window off.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from modaltsb.solvers.factor import factorize

__all__ = ["WindowSpec", "ActiveWindow", "embed"]


@dataclass(frozen=True)
class WindowSpec:
    """Where the active window ends (module docstring).

    Attributes
    ----------
    ahead : float
        Distance of the front edge beyond the first wheel [m].
    behind : float
        Distance behind the last wheel from which a coordinate may leave [m].
    tol : float
        Relative size below which a coordinate behind is at rest.
    step : float
        Advance of the front edge at a time [m].
    every : int
        Steps between two checks of the back edge (the front edge is checked every step).
    keep_to : float
        The front edge is at least ``ahead`` beyond this x [m] (the bridge's far end: a
        bridge carries the train's effect ahead of it along its spans and piers).
    """

    ahead: float
    behind: float
    tol: float = 1e-6
    step: float = 10.0
    every: int = 20
    keep_to: float = -np.inf


def embed(w: np.ndarray, lo: int, n: int) -> np.ndarray:
    """Rows lo … lo + len(w) − 1 of a full-length C-ordered array of n rows, zero elsewhere.

    Parameters
    ----------
    w : ndarray (m, ...)
        The window's rows.
    lo, n : int
        First row and full length.

    Returns
    -------
    ndarray (n, ...)
    """
    out = np.zeros((n,) + w.shape[1:], w.dtype)
    out[lo:lo + w.shape[0]] = w
    return out


class _WindowSolve:
    """S⁻¹ b on the full coordinates with the window's factor: zero outside it."""

    def __init__(self, lu, lo: int, hi: int, n: int) -> None:
        self.lu, self.lo, self.hi, self.n = lu, lo, hi, n

    def solve(self, b: np.ndarray) -> np.ndarray:
        return embed(self.lu.solve(np.ascontiguousarray(b[self.lo:self.hi])), self.lo, self.n)


class ActiveWindow:
    """The active range lo … hi − 1 of a model's structural coordinates, with the model
    and the factor of S restricted to it.

    Parameters
    ----------
    model : CoupledModel
        With ``x_s`` (ascending) and ``window``.
    cm, cc, ck : float
        S = cm M + cc C + ck K.

    Attributes
    ----------
    lo, hi : int
        The active range.
    model : CoupledModel
        The model on the range (its M_s, C_s, K_s are the range's block).
    S : Factor
        The factor of S on the range.
    solver : object
        ``solve(b)`` for full-length b with that factor (zero outside the range), for the
        compliance cache.
    """

    def __init__(self, model, cm: float, cc: float, ck: float) -> None:
        self.whole, self.spec = model, model.window
        self.x = np.asarray(model.x_s, dtype=float)
        self.c = (cm, cc, ck)
        self.lo, self.hi = 0, 0
        self.model = self.S = self.solver = None
        self._retry = -np.inf    # the last wheel's x from which a failed back edge retries

    @classmethod
    def of(cls, model, cm: float, cc: float, ck: float):
        """The window of a model, or None when it has none (no ``window`` or ``x_s``,
        no structure, system modes)."""
        if (model.window is None or model.x_s is None or not model.n_s
                or model.modal is not None or model.reader is None):
            return None
        return cls(model, cm, cc, ck)

    def _reach(self, positions: np.ndarray) -> float:
        """The x the front edge must cover: ``ahead`` beyond the first wheel or the bridge."""
        return max(positions.max(), self.spec.keep_to) + self.spec.ahead

    def _front(self, positions: np.ndarray) -> int:
        return int(np.searchsorted(self.x, self._reach(positions) + self.spec.step,
                                   side="right"))

    def start(self, positions: np.ndarray) -> None:
        """The window at the start of the run for the wheels at ``positions`` [m]."""
        lo = int(np.searchsorted(self.x, positions.min() - self.spec.behind, side="left"))
        self._set(lo, self._front(positions))

    def _set(self, lo: int, hi: int) -> None:
        cm, cc, ck = self.c
        w = self.whole
        A = {name: getattr(w, name)[lo:hi, lo:hi].tocsr() for name in ("M_s", "C_s", "K_s")}
        self.model = dataclasses.replace(w, **A, x_s=self.x[lo:hi], window=None)
        self.model.__dict__["vehicle_blocks"] = w.vehicle_blocks    # the same train
        self.S = factorize(cm * A["M_s"] + cc * A["C_s"] + ck * A["K_s"])
        self.solver = _WindowSolve(self.S, lo, hi, w.n_s)
        self.lo, self.hi = lo, hi

    def update(self, positions: np.ndarray, states, back_edge: bool = True) -> bool:
        """Move the edges for the wheels at ``positions`` [m]; ``states`` (u, v, a, …:
        full-length arrays, zero outside the range) lose the rows that leave.

        Parameters
        ----------
        positions : ndarray (n_r,)
            x of the rail inputs [m].
        states : tuple of ndarray (n_s, n_col)
            The structural states.
        back_edge : bool
            Also test the back edge (the rest test reads the active states).

        Returns
        -------
        bool
            Whether the range changed (a new model and factor).
        """
        spec, x = self.spec, self.x
        lo, hi = self.lo, self.hi
        if x[hi - 1] < self._reach(positions) and hi < len(x):
            hi = self._front(positions)
        rear = positions.min()
        back = int(np.searchsorted(x, rear - spec.behind, side="left"))
        if (back_edge and back > lo and x[back - 1] - x[lo] >= spec.step
                and rear >= self._retry):
            lo = self._rest_until(lo, back, states)
            if lo == self.lo:        # still moving: test again once the train is a step on
                self._retry = rear + spec.step
        if (lo, hi) == (self.lo, self.hi):
            return False
        for s in states:
            s[self.lo:lo] = 0.0
        self._set(lo, hi)
        return True

    def _rest_until(self, lo: int, back: int, states) -> int:
        """The first row of lo … back − 1 that is not at rest (at the start of its
        position), or back when all are."""
        still = np.ones(back - lo, bool)
        for s in states:
            a = np.abs(s[lo:self.hi])
            peak = a.max()
            still &= a[:back - lo].max(axis=1) <= self.spec.tol * peak
        moving = np.flatnonzero(~still)
        if not moving.size:
            return back
        first = lo + int(moving[0])
        return int(np.searchsorted(self.x, self.x[first], side="left"))
