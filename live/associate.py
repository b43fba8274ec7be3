"""R-1 and R-2 frames paired by timestamp, as they arrive.

The two radars run on their own clocks (or one host clock) and their frames
arrive in any interleaving. :class:`Associator` keeps a few unpaired frames
of each radar; a frame pairs with the other radar's pending frame nearest in
time when the two are at most ``tolerance_s`` apart. A pending frame that
can no longer pair (the other radar has moved past it by more than the
tolerance, or the bounded pending list overflows) is counted unmatched.

Examples
--------
>>> a = Associator(0.01)
>>> a.add("R-1", 0.000, "a0"), a.add("R-2", 0.003, "b0")
(None, ('a0', 'b0'))
>>> a.add("R-1", 0.050, "a1"), a.add("R-1", 0.100, "a2"), a.add("R-2", 0.102, "b2")
(None, None, ('a2', 'b2'))
>>> a.unmatched
{'R-1': 1, 'R-2': 0}
"""

from __future__ import annotations

import collections
import math

from fmcw.errors import ParameterError

__all__ = ["Associator", "RADARS"]

RADARS = ("R-1", "R-2")


class Associator:
    """Streaming timestamp association of R-1 and R-2 frames.

    Parameters
    ----------
    tolerance_s : float
        Largest ``|t_R-1 - t_R-2|`` of a pair (>= 0).
    max_pending : int
        Unpaired frames kept per radar (the oldest beyond it count unmatched).

    Attributes
    ----------
    pairs : int
    unmatched : dict
        Frames of each radar that found no partner.
    """

    def __init__(self, tolerance_s: float, max_pending: int = 8):
        tol = float(tolerance_s)
        if not math.isfinite(tol) or tol < 0:
            raise ParameterError(f"tolerance_s = {tolerance_s!r} must be finite and >= 0 (seconds)")
        if int(max_pending) < 1:
            raise ParameterError(f"max_pending = {max_pending!r} is outside the allowed range [1, inf)")
        self.tolerance_s = tol
        self.max_pending = int(max_pending)
        self._pending = {r: collections.deque() for r in RADARS}
        self.pairs = 0
        self.unmatched = {r: 0 for r in RADARS}

    def add(self, radar: str, timestamp_s: float, item):
        """Offer one frame; returns ``(item_R-1, item_R-2)`` when it completes a pair, else None."""
        if radar not in self._pending:
            raise ParameterError(f"radar = {radar!r} is not one of {RADARS}")
        t = float(timestamp_s)
        other = "R-2" if radar == "R-1" else "R-1"
        theirs = self._pending[other]
        # the other radar's frames too old to pair with this one or any later one of ours
        while theirs and theirs[0][0] < t - self.tolerance_s:
            theirs.popleft()
            self.unmatched[other] += 1
        best = None
        for i, (tt, _) in enumerate(theirs):
            d = abs(tt - t)
            if d <= self.tolerance_s and (best is None or d < best[0]):
                best = (d, i)
        if best is not None:
            i = best[1]
            for _ in range(i):  # older frames of the other radar, skipped over
                theirs.popleft()
                self.unmatched[other] += 1
            _, partner = theirs.popleft()
            self.pairs += 1
            return (item, partner) if radar == "R-1" else (partner, item)
        mine = self._pending[radar]
        mine.append((t, item))
        while len(mine) > self.max_pending:
            mine.popleft()
            self.unmatched[radar] += 1
        return None

    def pending(self) -> dict:
        """Frames of each radar still waiting for a partner."""
        return {r: len(q) for r, q in self._pending.items()}

    def flush(self) -> None:
        """Count what is still pending as unmatched (at the end of a run)."""
        for r, q in self._pending.items():
            self.unmatched[r] += len(q)
            q.clear()
