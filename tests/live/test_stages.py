"""Bounded drop-oldest queues, latency meters and the streaming R-1/R-2 association."""

import threading

import numpy as np
import pytest

from fmcw.errors import ParameterError
from live.associate import Associator
from live.stages import Closed, DropOldestQueue, StageMeter


def test_queue_drops_oldest_and_counts():
    q = DropOldestQueue(3, "q")
    for k in range(10):
        q.put(k)
    assert len(q) == 3 and q.dropped == 7 and q.put_count == 10
    assert [q.get(timeout_s=0) for _ in range(3)] == [7, 8, 9]
    with pytest.raises(TimeoutError):
        q.get(timeout_s=0.01)


def test_queue_close_wakes_consumer_after_drain():
    q = DropOldestQueue(2)
    got = []

    def consume():
        try:
            while True:
                got.append(q.get())
        except Closed:
            got.append("closed")

    t = threading.Thread(target=consume)
    t.start()
    q.put(1)
    q.close()
    t.join(2.0)
    assert not t.is_alive() and got[-1] == "closed"


def test_bad_lengths_refused():
    with pytest.raises(ParameterError, match="queue length"):
        DropOldestQueue(0, "in_R-1")
    with pytest.raises(ParameterError, match="window"):
        StageMeter("x", window=0)


def test_meter_window_is_bounded():
    m = StageMeter("s", window=10)
    for k in range(1000):
        m.add(k * 1e-3)
    s = m.summary()
    assert s["count"] == 1000 and s["median_ms"] == pytest.approx(np.median(np.arange(990, 1000)))
    assert s["last_ms"] == pytest.approx(999.0)


def test_associator_pairs_within_tolerance_and_counts_unmatched():
    a = Associator(0.01)
    pairs = []
    # R-1 every 50 ms; R-2 3 ms later, but R-2's frames 2 and 5 lost and an extra R-2 frame far off
    for k in range(8):
        r = a.add("R-1", 0.05 * k, ("a", k))
        if r:
            pairs.append(r)
        if k not in (2, 5):
            r = a.add("R-2", 0.05 * k + 0.003, ("b", k))
            if r:
                pairs.append(r)
    r = a.add("R-2", 0.05 * 7 + 0.03, ("b", "late"))
    assert r is None
    a.flush()
    assert [(p[0][1], p[1][1]) for p in pairs] == [(k, k) for k in range(8) if k not in (2, 5)]
    assert a.pairs == 6
    assert a.unmatched == {"R-1": 2, "R-2": 1}


def test_associator_picks_nearest_and_skips_older():
    a = Associator(0.02)
    a.add("R-2", 0.000, "b0")
    a.add("R-2", 0.015, "b1")
    assert a.add("R-1", 0.014, "a") == ("a", "b1")
    assert a.unmatched["R-2"] == 1


def test_associator_bad_input():
    with pytest.raises(ParameterError, match="tolerance_s"):
        Associator(float("nan"))
    with pytest.raises(ParameterError, match="radar"):
        Associator(0.01).add("R-3", 0.0, None)


def test_one_radar_a_queue_ahead_loses_no_pair_when_pending_holds_two_queues():
    """R-1's chain 12 frames ahead of R-2's (R-2 warming up): the session's associator, sized by its
    queues (64 frames: 128 pending), pairs every frame; the old fixed 8 lost the first 4 of each radar."""
    from live.associate import Associator

    def offer(a):
        got = [a.add("R-1", 0.05 * k, k) for k in range(12)] + [a.add("R-2", 0.05 * k + 0.001, k) for k in range(12)]
        return [p for p in got if p is not None]

    small = Associator(0.025, max_pending=8)
    assert [p[0] for p in offer(small)] == list(range(4, 12))
    small.flush()  # R-2's first 4 never find a partner: counted at the end of the run
    assert small.unmatched == {"R-1": 4, "R-2": 4}
    sized = Associator(0.025, max_pending=2 * 64)
    assert [p for p in offer(sized)] == [(k, k) for k in range(12)] and sized.unmatched == {"R-1": 0, "R-2": 0}
