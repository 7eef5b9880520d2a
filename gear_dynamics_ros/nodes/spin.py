"""main() of the package's long-running nodes: spin until SIGINT or SIGTERM, then shut down cleanly, in bounded time."""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..model.parameters import ParameterError
from .executor import DirectExecutor
from .parameter_gate import CommandLineParameters

#: what rcl raises for a parameter file it cannot parse
RCLError = _rclpy.RCLError

#: By default rclpy gives every publisher and subscription two event handlers (warnings on an
#: incompatible QoS or type), and the executor walks every handler on every wake: at 100 batches
#: per second over a dozen topics that bookkeeping was a large part of the nodes' CPU. The package's
#: own data topics go without them: a foreign node on the other side of a mismatch still warns with its
#: own handlers, and between sim_node and the analysis node a stream that never arrives shows as the
#: analysis node's "waiting for mesh_displacement" status. The inputs users publish to (speed, damping)
#: keep them.
QUIET_PUBLISHER = PublisherEventCallbacks(use_default_callbacks=False)
QUIET_SUBSCRIPTION = SubscriptionEventCallbacks(use_default_callbacks=False)

#: after SIGINT or SIGTERM, the longest each step of the shutdown may take (s); the first step (start-up
#: or the callback under way, then the drain) gets the node's drain_s on top
STEP_LIMIT_S = 5.0
#: the longest the node's close() may take (s): a recorder writes its queued messages and the file's summary
CLOSE_LIMIT_S = 10.0
#: the exit status of a node whose shutdown overran a limit (the watchdog ended it)
STUCK_STATUS = 124
#: faulthandler's backstop fires this long after a step's limit (s), for a watchdog that could not run
BACKSTOP_S = 1.0
#: how often the watchdog looks at the clock (s)
WATCH_PERIOD_S = 0.1
#: the signal that prints every thread's Python stack to stderr, the node going on (for one that seems stuck)
STACKS_SIGNAL = signal.SIGUSR1


def release_handles(executor: Executor) -> None:
    """Let go of the entity handles the executor still holds, then shut it down.

    rclpy's spin_once can leave its ready-callback generator (``_cb_iter``) suspended inside the block
    that holds every entity's handle "in use"; a node destroyed then has the destruction of those entities
    deferred past its own. Executor.shutdown only drops its reference to the generator, which lets the
    handles go only when the generator is collected, so the generator is closed here first.
    """
    pending = getattr(executor, "_cb_iter", None)  # rclpy's own attribute (the pinned Jazzy rclpy)
    if pending is not None:
        pending.close()
        executor._cb_iter = None
    executor.shutdown(timeout_sec=1.0)


class StopWatchdog:
    """Ends the process when a step of its shutdown overruns (see run_until_signal).

    1. Idle until the first step(); each step() replaces the one before (what, its limit, may_close).
    2. A step past its limit: one line on stderr naming it; then, for a step that may_close, the node's
       close() (its recording) runs in the watchdog's thread, given CLOSE_LIMIT_S; then every thread's
       stack on stderr and os._exit(STUCK_STATUS).
    3. The watchdog is a Python thread: it cannot run while the main thread holds the interpreter in native
       code. faulthandler's own thread needs no interpreter lock; it ends the process BACKSTOP_S after the
       limit (every thread's stack on stderr, exit status 1).
    """

    def __init__(self, node_name: str, close: Callable[[], None] | None = None) -> None:
        self._name = node_name
        self._close = close
        self._step: tuple[str, float, float, bool] | None = None  # what, limit, deadline, may_close
        # started now, not from the signal handler: starting a thread there could wait for a lock the
        # interrupted main thread holds
        threading.Thread(target=self._watch, name="stop-watchdog", daemon=True).start()

    def step(self, what: str, limit_s: float, may_close: bool = False) -> None:
        """Start a step of the shutdown that must end within limit_s (safe in a signal handler)."""
        self._step = (what, limit_s, time.monotonic() + limit_s, may_close)  # one assignment: read whole
        self._backstop(limit_s + BACKSTOP_S)

    @property
    def armed(self) -> bool:
        return self._step is not None

    def _backstop(self, seconds: float) -> None:
        try:
            faulthandler.dump_traceback_later(seconds, exit=True, file=sys.__stderr__)
        except (AttributeError, ValueError, OSError, RuntimeError):
            pass  # no usable stderr: the watchdog alone

    def _say(self, text: str) -> None:
        try:
            os.write(2, f"[ERROR] [{self._name}]: {text}\n".encode())
        except OSError:
            pass

    def _watch(self) -> None:
        while (step := self._step) is None or time.monotonic() < step[2]:
            time.sleep(WATCH_PERIOD_S)
        what, limit_s, _, may_close = step
        self._say(f"shutdown stuck: {what} took more than {limit_s:g} s; "
                  + ("closing the recording, then " if may_close and self._close else "")
                  + f"exiting with status {STUCK_STATUS} (thread stacks follow)")
        if may_close and self._close is not None:
            self._backstop(CLOSE_LIMIT_S + BACKSTOP_S)
            try:
                self._close()
            except Exception as err:  # noqa: BLE001 - exiting anyway; say why the file may be unfinished
                self._say(f"closing the recording failed: {err!r}")
        try:
            faulthandler.dump_traceback(file=sys.__stderr__, all_threads=True)
        except (AttributeError, ValueError, OSError):
            pass
        os._exit(STUCK_STATUS)


class _Closer:
    """The node's close() (finalises its recording), run once, by the main thread or the watchdog."""

    def __init__(self) -> None:
        self.node: Node | None = None
        self._lock = threading.Lock()  # held while closing: the other thread waits for the file
        self._done = False

    def close(self) -> None:
        with self._lock:
            if self._done or self.node is None:
                return
            self._done = True
            close = getattr(self.node, "close", None)
            if close is not None:
                close()


def run_until_signal(make_node: Callable[..., Node], node_name: str, args: list[str] | None = None,
                     drain_s: float = 0.0, make_executor: Callable[[], Executor] = DirectExecutor) -> int:
    """Spin the node made by make_node; returns 0 on a signal or external shutdown, 1 for bad parameters.

    Our handlers only set a flag and rclpy installs none of its own, so the loop ends between
    two callbacks, never inside one (no half-published batch, no traceback). After a signal
    the node goes on taking what is already queued for ``drain_s`` seconds (a recorder then
    keeps the messages in flight); then its ``close()``, if it has one (the recording is
    finalised first, before anything of rclpy is torn down), then the executor and the node
    go and rclpy shuts down.

    A signal also starts a StopWatchdog: each of those steps, and the process's exit after this
    returns, must end within STEP_LIMIT_S (the first drain_s more, close() CLOSE_LIMIT_S), or the
    process ends with one line naming the step and status STUCK_STATUS (1 where the main thread
    held the interpreter). A node stuck before close() still gets its recording closed. This is
    a process's main: after a signal the watchdog stays armed until the process exits.

    STACKS_SIGNAL (SIGUSR1) prints every thread's stack to stderr at any time, the node going on.
    """
    stop: dict[str, int | None] = {"signal": None}
    _print_stacks_on(STACKS_SIGNAL)
    closer = _Closer()
    watchdog = StopWatchdog(node_name, closer.close)

    def on_signal(signum: int, _frame: Any) -> None:
        if stop["signal"] is None:
            watchdog.step(f"leaving the spin loop after {signal.Signals(signum).name} and draining {drain_s:g} s",
                          drain_s + STEP_LIMIT_S, may_close=True)
        stop["signal"] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    made: dict[str, Any] = {"node": None, "executor": None}
    status = 0
    try:
        _spin(make_node, make_executor, args, drain_s, stop, closer, made)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, InvalidParameterTypeException, InvalidParameterValueException, RCLError) as err:
        # one line, also before rclpy.init (whose logging is not set up then)
        text = " ".join(str(err).split("\n", 1)[0].split())
        print(f"[FATAL] [{node_name}]: invalid parameters: {text}", file=sys.stderr, flush=True)
        status = 1
    finally:
        _shut_down(made["node"], made["executor"], closer, watchdog)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if watchdog.armed:
            # the process exits next: its last garbage collections would walk the whole heap (numba, scipy),
            # seconds on a loaded machine, to free memory the exit frees anyway
            gc.freeze()
            watchdog.step("exiting the process", STEP_LIMIT_S)
    return status


def _print_stacks_on(signum: int) -> None:
    """faulthandler answers signum with every thread's stack: its handler is native, so it answers also while
    the main thread is held in native code (a middleware call that does not return), where a Python handler,
    and so SIGINT, waits."""
    try:
        faulthandler.register(signum, file=sys.__stderr__, all_threads=True)
    except (AttributeError, ValueError, OSError, RuntimeError):
        pass  # no usable stderr: nothing to print to


def _spin(make_node: Callable[..., Node], make_executor: Callable[[], Executor], args: list[str] | None,
          drain_s: float, stop: dict[str, int | None], closer: _Closer, made: dict[str, Any]) -> None:
    """Start rclpy and the node (unless a signal came first), spin until a signal, then drain."""
    # the parameter files are checked before rcl parses them (its errors are many-line tracebacks)
    command_line = CommandLineParameters.from_args(sys.argv if args is None else args)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    if stop["signal"] is not None:  # a signal during start-up: no node to make
        return
    node = made["node"] = closer.node = make_node(command_line=command_line)
    executor = made["executor"] = make_executor()
    executor.add_node(node)
    while stop["signal"] is None and rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
    deadline = time.monotonic() + drain_s
    while rclpy.ok() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


def _shut_down(node: Node | None, executor: Executor | None, closer: _Closer, watchdog: StopWatchdog) -> None:
    """The node's close() (its recording first: nothing after touches it), the executor, the node, rclpy; each
    step bounded by the watchdog once a signal came."""
    steps: list[tuple[str, float, Callable[[], Any]]] = [("closing the node (its recording)", CLOSE_LIMIT_S,
                                                          closer.close)]
    if executor is not None:
        steps.append(("releasing the executor's handles", STEP_LIMIT_S, lambda: release_handles(executor)))
    if node is not None:
        steps.append(("destroying the node", STEP_LIMIT_S, node.destroy_node))
    steps.append(("shutting rclpy down", STEP_LIMIT_S, rclpy.try_shutdown))
    stopping = watchdog.armed
    for what, limit, action in steps:
        if stopping:
            watchdog.step(what, limit)
        action()
