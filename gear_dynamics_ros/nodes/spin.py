"""main() of the package's long-running nodes: spin until SIGINT or SIGTERM, then shut down cleanly."""

from __future__ import annotations

import signal
import sys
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


def run_until_signal(make_node: Callable[[], Node], node_name: str, args: list[str] | None = None,
                     drain_s: float = 0.0) -> int:
    """Spin the node made by make_node; returns 0 on a signal or external shutdown, 1 for bad parameters.

    Our handlers only set a flag and rclpy installs none of its own, so the loop ends between
    two callbacks, never inside one (no half-published batch, no traceback). After a signal
    the node goes on taking what is already queued for ``drain_s`` seconds (a recorder then
    keeps the messages in flight), and a node with a ``close()`` method (the recorder's) gets
    it called before it is destroyed.
    """
    stop: dict[str, int | None] = {"signal": None}

    def on_signal(signum: int, _frame: Any) -> None:
        stop["signal"] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    status = 0
    try:
        # the parameter files are checked before rcl parses them (its errors are many-line tracebacks)
        command_line = CommandLineParameters.from_args(sys.argv if args is None else args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = make_node(command_line=command_line)
        executor = DirectExecutor()
        executor.add_node(node)
        while stop["signal"] is None and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        deadline = time.monotonic() + drain_s
        while rclpy.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, InvalidParameterTypeException, InvalidParameterValueException, RCLError) as err:
        # one line, also before rclpy.init (whose logging is not set up then)
        text = " ".join(str(err).split("\n", 1)[0].split())
        print(f"[FATAL] [{node_name}]: invalid parameters: {text}", file=sys.stderr, flush=True)
        status = 1
    finally:
        if executor is not None:
            release_handles(executor)
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return status
