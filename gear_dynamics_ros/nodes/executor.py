"""DirectExecutor: a single-threaded rclpy executor that serves everything one wait found in one pass.

rclpy's SingleThreadedExecutor, for every callback, rebuilds its wait set through a
context manager per entity, creates a timer for a timed wait, wraps the callback in a
Task and wakes itself twice (so the next wait returns at once and rebuilds again). With
a 127 kB batch and a Poincare message every 10 ms, and the sensor topics when
recording, that bookkeeping was most of the analysis node's CPU (measured by
bench/bench_recording.py and tests/nodes/test_executor.py's comparison).

This executor keeps the wait set between passes (rebuilt only when the number of
entities changes), waits once, then runs every ready timer, subscription (taking what
is queued, up to ``max_per_subscription`` messages), guard condition, service and
waitable directly in the calling thread. What it leaves out, on purpose:

- coroutine callbacks, pending tasks (``create_task``), service clients and waitables
  with entities other than events (action servers and clients): while there are any,
  each pass is rclpy's own SingleThreadedExecutor code, so nothing is lost, only the
  speed; once they are gone the direct passes resume;
- callback groups: everything runs in this one thread, one callback at a time, which
  is what both kinds of group allow;
- other threads: rclpy holds every entity's handle through the wait so that another
  thread cannot destroy it meanwhile; this executor does not, so the node it spins must
  not be changed from another thread (triggering a guard condition is fine).

The package's nodes (sim_node, analysis_node) run on it; tests drive them over DDS
from other processes, so every kind of entity they have (timers, raw and typed
subscriptions, parameter services, guard conditions, QoS event handlers) is
exercised on it.
"""

from __future__ import annotations

import contextlib
import inspect
from dataclasses import dataclass

from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

#: rclpy's own constant (rclpy.executors.timeout_sec_to_nsec): wait without limit
_FOREVER = -1


def _run_to_end(coroutine) -> None:
    """Run a coroutine that never suspends (a waitable's execute); refuse one that does."""
    try:
        coroutine.send(None)
    except StopIteration:
        return
    coroutine.close()
    raise RuntimeError("DirectExecutor: a waitable's execute() awaited something; use SingleThreadedExecutor")


@dataclass
class _Entities:
    """What the nodes hold at the start of a pass (a callback may destroy some of them during it)."""

    nodes: list
    subs: list
    timers: list
    guards: list
    services: list
    waitables: list
    events: int  # event handles of the waitables
    others: int  # other entities of waitables (action servers and clients)


class DirectExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor's interface, with each wake served in one direct pass (see the module)."""

    def __init__(self, *, context=None, max_per_subscription: int = 8) -> None:
        super().__init__(context=context)
        if max_per_subscription < 1:
            raise ValueError(f"max_per_subscription = {max_per_subscription!r}: allowed: an integer >= 1")
        self._max_take = max_per_subscription
        self._wait_set = None
        self._wait_counts: tuple[int, ...] | None = None
        self.passes = 0  # waits done (for benchmarks)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        # the kept wait set holds the context and pointers to the last wait's entities: not past the end
        self._wait_set = None
        self._wait_counts = None
        return super().shutdown(timeout_sec)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._is_shutdown or self._guard is None:
            return
        entities = self._entities()
        if self._needs_rclpy_path(entities):
            super().spin_once(timeout_sec)  # see the module: rclpy's path, for this pass
            return
        self._back_from_rclpy_path(entities.guards)
        ws = self._fill_wait_set(entities)
        ws.wait(_FOREVER if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9))
        self.passes += 1
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        self._dispatch(ws, entities)

    def _entities(self) -> _Entities:
        nodes = self.get_nodes()
        waitables = [w for n in nodes for w in n.waitables]
        events = others = 0  # others: entities of waitables that are not events
        for w in waitables:
            e = w.get_num_entities()
            events += e.num_events
            others += e.num_subscriptions + e.num_guard_conditions + e.num_timers + e.num_clients + e.num_services
        return _Entities(nodes, [s for n in nodes for s in n.subscriptions], [t for n in nodes for t in n.timers],
                         [g for n in nodes for g in n.guards], [s for n in nodes for s in n.services], waitables,
                         events, others)

    def _needs_rclpy_path(self, e: _Entities) -> bool:
        """Pending tasks, coroutine callbacks, clients or waitables with other entities: rclpy's own pass."""
        pending = False
        if self._tasks:
            with self._tasks_lock:
                self._tasks = [t for t in self._tasks if not t[0].done()]
                pending = bool(self._tasks)
        return bool(pending or e.others or any(n._clients for n in e.nodes)  # rclpy's own list
                    or any(inspect.iscoroutinefunction(x.callback) for x in (*e.subs, *e.timers, *e.guards,
                                                                                *e.services)))

    def _back_from_rclpy_path(self, guards: list) -> None:
        """After a pass of rclpy's: let its generator go, and re-arm the guard conditions it had taken from a
        wait but not yet handled."""
        if self._cb_iter is None:
            return
        self._cb_iter.close()
        self._cb_iter = None
        for g in guards:
            if g._executor_triggered:  # rclpy's own flag
                g._executor_triggered = False
                g.trigger()

    def _fill_wait_set(self, e: _Entities):
        """The kept wait set (rebuilt only when the number of entities changes), holding this pass's entities."""
        counts = (len(e.subs), len(e.guards) + 2, len(e.timers), 0, len(e.services), e.events)
        if counts != self._wait_counts:
            self._wait_set = _rclpy.WaitSet(*counts, self._context.handle)
            self._wait_counts = counts
        ws = self._wait_set
        ws.clear_entities()
        for s in e.subs:
            ws.add_subscription(s.handle)
        for g in e.guards:
            ws.add_guard_condition(g.handle)
        ws.add_guard_condition(self._guard.handle)
        ws.add_guard_condition(self._sigint_gc.handle)
        for t in e.timers:
            ws.add_timer(t.handle)
        for s in e.services:
            ws.add_service(s.handle)
        for w in e.waitables:
            w.add_to_wait_set(ws)
        return ws

    def _dispatch(self, ws, e: _Entities) -> None:
        """Run every ready entity's callback; one destroyed by an earlier callback of this pass is skipped."""
        ready = ws.get_ready_entities("timer")
        for t in e.timers if ready else ():
            with contextlib.suppress(InvalidHandle):
                if t.handle.pointer in ready and t.handle.is_timer_ready():
                    t.handle.call_timer()
                    t.callback()
        ready = ws.get_ready_entities("subscription")
        for s in e.subs if ready else ():
            with contextlib.suppress(InvalidHandle):
                if s.handle.pointer in ready:
                    self._take(s)
        ready = ws.get_ready_entities("guard_condition")
        for g in e.guards if ready else ():
            with contextlib.suppress(InvalidHandle):
                if g.handle.pointer in ready and g.callback is not None:
                    g.callback()
        ready = ws.get_ready_entities("service")
        for s in e.services if ready else ():
            with contextlib.suppress(InvalidHandle):
                if s.handle.pointer in ready:
                    request, header = s.handle.service_take_request(s.srv_type.Request)
                    if header is not None:
                        s.send_response(s.callback(request, s.srv_type.Response()), header)
        for w in e.waitables:
            with contextlib.suppress(InvalidHandle):
                if w.is_ready(ws):
                    data = w.take_data()
                    for future in w._futures:  # as rclpy's own executor does
                        future._set_executor(self)
                    _run_to_end(w.execute(data))

    def _take(self, sub: Subscription) -> None:
        """Up to max_per_subscription queued messages of one subscription, each to its callback."""
        message_only = sub._callback_type is Subscription.CallbackType.MessageOnly
        for _ in range(self._max_take):
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            result = sub.callback(taken[0]) if message_only else sub.callback(*taken)
            if inspect.iscoroutine(result):
                _run_to_end(result)
