"""Bounded queues between the live stages, and per-stage latency meters.

A live stage never makes the one before it wait: when a consumer falls
behind, :class:`DropOldestQueue` throws away its oldest frame to make room
for the newest one, and counts it. Memory is therefore bounded by the queue
lengths whatever the input rate.

Examples
--------
>>> q = DropOldestQueue(2, "demo")
>>> for k in range(5):
...     _ = q.put(k)
>>> q.get(timeout_s=0), q.get(timeout_s=0), q.dropped
(3, 4, 3)
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

from fmcw.errors import ParameterError

__all__ = ["DropOldestQueue", "StageMeter", "Closed"]


class Closed(Exception):
    """Raised by :meth:`DropOldestQueue.get` once the queue is closed and empty."""


class DropOldestQueue:
    """A thread-safe FIFO of at most ``maxlen`` items that drops the oldest item when full.

    Parameters
    ----------
    maxlen : int
        Capacity (>= 1).
    name : str
        For metrics.
    key : callable, optional
        ``key(item)``: what :attr:`dropped_by` counts the drops by (e.g. the radar of a frame).

    Attributes
    ----------
    dropped : int
        Items thrown away because the consumer was behind.
    dropped_by : dict
        With ``key``: the drops by ``key(item)``.
    put_count : int
        Items offered.
    """

    def __init__(self, maxlen: int, name: str = "queue", key=None):
        if int(maxlen) < 1:
            raise ParameterError(f"queue length = {maxlen!r} of {name!r} is outside the allowed range [1, inf)")
        self.name = name
        self.maxlen = int(maxlen)
        self._items = collections.deque()
        self._cond = threading.Condition()
        self._closed = False
        self.dropped = 0
        self.dropped_by = collections.Counter()
        self._key = key
        self.put_count = 0

    def put(self, item) -> bool:
        """Append ``item``; returns False when an older item was dropped to make room."""
        with self._cond:
            if self._closed:
                return True
            self.put_count += 1
            ok = True
            while len(self._items) >= self.maxlen:
                gone = self._items.popleft()
                self.dropped += 1
                if self._key is not None:
                    self.dropped_by[self._key(gone)] += 1
                ok = False
            self._items.append(item)
            self._cond.notify()
            return ok

    def get(self, timeout_s: float | None = None):
        """The oldest item; waits up to ``timeout_s`` (None: forever).

        Raises
        ------
        TimeoutError
            Nothing arrived in time.
        Closed
            The queue was closed and is empty.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._cond:
            while not self._items:
                if self._closed:
                    raise Closed(self.name)
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    raise TimeoutError(self.name)
                self._cond.wait(remaining)
            return self._items.popleft()

    def close(self) -> None:
        """No more items: consumers drain what is left, then get :class:`Closed`."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed

    def __len__(self) -> int:
        return len(self._items)


class StageMeter:
    """Latencies of one stage over its last ``window`` frames (a fixed-size ring: no growth).

    Examples
    --------
    >>> m = StageMeter("chain_r1", window=4)
    >>> for ms in (1.0, 2.0, 3.0, 4.0, 5.0):
    ...     m.add(ms / 1e3)
    >>> m.count, round(m.summary()["median_ms"], 3)
    (5, 3.5)
    """

    def __init__(self, name: str, window: int = 256):
        if int(window) < 1:
            raise ParameterError(f"window = {window!r} is outside the allowed range [1, inf)")
        self.name = name
        self._ring = np.zeros(int(window), np.float64)
        self._lock = threading.Lock()
        self.count = 0

    def add(self, seconds: float) -> None:
        with self._lock:
            self._ring[self.count % self._ring.size] = seconds
            self.count += 1

    def summary(self) -> dict:
        """``{"median_ms", "p99_ms", "last_ms", "count"}`` over the window (None before the first frame)."""
        with self._lock:
            n = min(self.count, self._ring.size)
            if n == 0:
                return {"median_ms": None, "p99_ms": None, "last_ms": None, "count": 0}
            v = self._ring[:n] * 1e3
            last = self._ring[(self.count - 1) % self._ring.size] * 1e3
        return {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99)), "last_ms": float(last),
                "count": int(self.count)}
