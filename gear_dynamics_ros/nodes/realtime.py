"""The real-time schedule of a streaming node, without ROS: which samples are due on the wall clock, and
what to drop when the node cannot keep up."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class RealtimeSchedule:
    """Sample k is due at wall time ``origin_s + (k - origin_sample) / rate`` (seconds of time.monotonic).

    rate: samples per second. nominal: samples per batch. max_backlog_s: a backlog beyond this is dropped;
    the schedule skips ahead (origin_sample moves back) so the published samples stay contiguous in
    simulated time and then lag the wall clock by what was dropped. max_batch_factor: a batch never
    integrates more than this many nominal batches; the rest waits for the next one.
    """

    rate: float
    nominal: int
    max_backlog_s: float
    max_batch_factor: int = 4
    origin_s: float | None = None
    origin_sample: int = 0
    dropped_samples: int = 0
    skips: int = 0
    late_batches: int = 0  # batches more than two nominal batches behind

    def due(self, now: float, index: int) -> int:
        """Samples due at wall time now, the next sample to integrate being index (the first call starts the
        clock)."""
        if self.origin_s is None:
            self.origin_s, self.origin_sample = now, index
        return self.origin_sample + int((now - self.origin_s) * self.rate) - index

    def next_batch(self, now: float, index: int) -> tuple[int, int]:
        """(samples to integrate now, samples dropped by a skip ahead in this call: 0 if none)."""
        due = self.due(now, index)
        dropped = 0
        if due > self.max_backlog_s * self.rate:
            dropped = due - self.nominal
            self.origin_sample -= dropped
            self.dropped_samples += dropped
            self.skips += 1
            due = self.nominal
        if due > 2 * self.nominal:
            self.late_batches += 1
        return max(0, min(due, self.max_batch_factor * self.nominal)), dropped

    def behind(self, now: float, index: int) -> int | None:
        """Samples due but not yet integrated; None before the clock started."""
        if self.origin_s is None:
            return None
        return max(0, self.origin_sample + int((now - self.origin_s) * self.rate) - index)


def batch_size(schedule: RealtimeSchedule, realtime: bool, index: int, on_skip: Callable[[int], None]) -> int:
    """Samples a node's batch timer integrates now, the next sample being index: in real time what the
    schedule says is due (on_skip(dropped) after it skipped ahead), else one nominal batch; 0 for none."""
    if not realtime:
        return schedule.nominal
    n, dropped = schedule.next_batch(time.monotonic(), index)
    if dropped:
        on_skip(dropped)
    return n
