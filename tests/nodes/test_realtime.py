"""The real-time schedule (nodes/realtime.py), without DDS: due samples, the batch cap, skipping ahead."""

from __future__ import annotations

from gear_dynamics_ros.nodes.realtime import RealtimeSchedule


def schedule() -> RealtimeSchedule:
    # 1000 samples/s, 10 per batch, at most 4 batches at once, a backlog beyond 0.1 s (100 samples) is dropped
    return RealtimeSchedule(rate=1000.0, nominal=10, max_backlog_s=0.1, max_batch_factor=4)


def test_the_first_call_starts_the_clock():
    s = schedule()
    assert s.behind(4.0, 0) is None
    assert s.next_batch(4.0, 0) == (0, 0)  # nothing is due at the origin itself
    assert (s.origin_s, s.origin_sample) == (4.0, 0)
    assert s.next_batch(4.015625, 0) == (15, 0)  # 15.6 ms later: 15 whole samples
    assert s.behind(4.015625, 15) == 0


def test_a_late_batch_is_capped_and_counted():
    s = schedule()
    s.next_batch(0.0, 0)
    n, dropped = s.next_batch(0.065, 0)  # 65 samples due: capped at 4 batches
    assert (n, dropped) == (40, 0) and s.late_batches == 1
    assert s.behind(0.065, 40) == 25


def test_a_backlog_beyond_the_limit_is_dropped_and_time_stays_contiguous():
    s = schedule()
    s.next_batch(0.0, 0)
    n, dropped = s.next_batch(0.5, 30)  # 470 samples due > 100: keep one batch, drop the rest
    assert (n, dropped) == (10, 460)
    assert (s.skips, s.dropped_samples, s.origin_sample) == (1, 460, -460)
    # the published index goes on from 30; the schedule now lags the wall clock by the 460 dropped samples
    assert s.next_batch(0.5, 40) == (0, 0)
    assert s.next_batch(0.51, 40) == (10, 0)


def test_origin_starts_at_the_current_sample():
    s = schedule()
    s.next_batch(2.0, 1234)  # a stream that integrated a transient first
    assert s.next_batch(2.02, 1234) == (20, 0)
