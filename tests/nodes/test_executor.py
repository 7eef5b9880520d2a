"""DirectExecutor, the executor the package's nodes spin on, against a peer in another process over DDS.

The peer publishes numbered messages and then sets a parameter of the node under
test through its parameter service; the node here has a timer, a guard condition,
a raw subscription with message info, a typed one and a QoS event handler. Every
message must arrive once, in order, and every kind of callback must run.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

PEER = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from rcl_interfaces.srv import SetParameters
from std_msgs.msg import Int64
count = int(sys.argv[1])
rclpy.init()
node = Node("executor_peer")
qos = QoSProfile(depth=count, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
pubs = [node.create_publisher(Int64, name, qos) for name in ("numbers_raw", "numbers_typed")]
deadline = time.monotonic() + 30
while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
for i in range(count):
    for p in pubs:
        p.publish(Int64(data=i))
    if i % 50 == 0:
        time.sleep(0.01)  # some messages alone, some queued together
client = node.create_client(SetParameters, "/executor_under_test/set_parameters")
client.wait_for_service(timeout_sec=30)
future = client.call_async(SetParameters.Request(parameters=[Parameter("gain", value=7).to_parameter_msg()]))
rclpy.spin_until_future_complete(node, future, timeout_sec=30)
print("result", future.result().results[0].successful, flush=True)
time.sleep(1.0)  # reliable delivery of the tail before this participant leaves
node.destroy_node()
rclpy.shutdown()
"""


def test_direct_executor_serves_every_kind_of_entity(ros_env):
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Int64

    from gear_dynamics_ros.nodes.executor import DirectExecutor
    from gear_dynamics_ros.nodes.spin import release_handles

    count = 400
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_env["domain"])
    node = Node("executor_under_test", context=context)
    executor = DirectExecutor(context=context)
    executor.add_node(node)
    raw, typed, infos, ticks, guarded = [], [], [], [], []
    node.declare_parameter("gain", 1)
    qos = QoSProfile(depth=count, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)

    def on_raw(data: bytes, info: dict) -> None:
        raw.append(deserialize_message(data, Int64).data)
        infos.append(info)

    node.create_subscription(Int64, "numbers_raw", on_raw, qos, raw=True)  # default QoS event handlers: waitables
    node.create_subscription(Int64, "numbers_typed", lambda m: typed.append(m.data), qos)
    guard = node.create_guard_condition(lambda: guarded.append(time.monotonic()))
    node.create_timer(0.05, lambda: (ticks.append(time.monotonic()), guard.trigger()))
    peer = subprocess.Popen([sys.executable, "-c", PEER, str(count)], env=ros_env["env"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 90
        while (len(typed) < count or len(raw) < count or node.get_parameter("gain").value != 7) \
                and time.monotonic() < deadline and peer.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        out, _ = peer.communicate(timeout=60)
    finally:
        if peer.poll() is None:
            peer.kill()
        release_handles(executor)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert "result True" in out, out
    assert raw == list(range(count))
    assert typed == list(range(count))
    assert all(info["source_timestamp"] > 0 and info["received_timestamp"] >= info["source_timestamp"]
               for info in infos)
    assert node.get_parameter("gain").value == 7
    assert len(ticks) >= 3 and len(guarded) >= 3
    # fewer waits than messages: a wait serves whatever is queued
    assert executor.passes < 2 * count


def test_direct_executor_skips_entities_a_callback_destroyed_and_runs_tasks(ros_env):
    import rclpy
    from rclpy.node import Node

    from gear_dynamics_ros.nodes.executor import DirectExecutor
    from gear_dynamics_ros.nodes.spin import release_handles

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_env["domain"])
    node = Node("executor_destroying", context=context)
    executor = DirectExecutor(context=context)
    executor.add_node(node)
    fired = []
    timers = []

    def first() -> None:  # destroys the second timer, which is ready in the same pass
        fired.append("first")
        node.destroy_timer(timers[1])

    timers.append(node.create_timer(0.01, first))
    timers.append(node.create_timer(0.01, lambda: fired.append("second")))
    try:
        time.sleep(0.05)  # both ready before the first wait
        executor.spin_once(timeout_sec=0.5)
        assert fired[:1] == ["first"]
        node.destroy_timer(timers[0])

        async def job():
            return 42

        task = executor.create_task(job)  # a task: served by rclpy's own path, not dropped
        deadline = time.monotonic() + 5
        while not task.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert task.result() == 42
        passes = executor.passes
        executor.spin_once(timeout_sec=0.01)  # the task is done: the direct passes resume
        assert executor.passes == passes + 1

        async def tick() -> None:  # a coroutine callback: rclpy's path runs it, while it exists
            fired.append("coroutine")

        coroutine_timer = node.create_timer(0.01, tick)
        deadline = time.monotonic() + 5
        while "coroutine" not in fired and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert "coroutine" in fired and executor.passes == passes + 1
        node.destroy_timer(coroutine_timer)
        executor.spin_once(timeout_sec=0.01)
        assert executor.passes == passes + 2
        with pytest.raises(ValueError, match="max_per_subscription"):
            DirectExecutor(context=context, max_per_subscription=0)
    finally:
        release_handles(executor)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


#: what DirectExecutor (nodes/executor.py) and release_handles (nodes/spin.py) use of rclpy beyond its
#: public API, as (where, attribute); checked on real objects of the installed rclpy
RCLPY_INTERNALS = [
    ("Executor", "_cb_iter"), ("Executor", "_tasks"), ("Executor", "_tasks_lock"), ("Executor", "_is_shutdown"),
    ("Executor", "_guard"), ("Executor", "_sigint_gc"), ("Executor", "_context"),
    ("Node", "_clients"), ("GuardCondition", "_executor_triggered"), ("Subscription", "_callback_type"),
    ("Subscription.CallbackType", "MessageOnly"), ("Waitable", "_futures"), ("Future", "_set_executor"),
    ("_rclpy", "WaitSet"), ("_rclpy", "RCLError"),
    *(("_rclpy.WaitSet", m) for m in ("clear_entities", "add_subscription", "add_guard_condition", "add_timer",
                                      "add_service", "wait", "get_ready_entities")),
    ("subscription handle", "pointer"), ("subscription handle", "take_message"),
    ("timer handle", "pointer"), ("timer handle", "is_timer_ready"), ("timer handle", "call_timer"),
    ("service handle", "service_take_request"), ("guard condition handle", "pointer"),
]
#: underscore names in executor.py and spin.py that are not rclpy's: the package's own, and os._exit
NOT_RCLPY = {"_max_take", "_wait_set", "_wait_counts", "_take", "_backstop", "_close", "_done", "_lock", "_name",
             "_say", "_step", "_watch", "_exit", "_back_from_rclpy_path", "_dispatch", "_entities", "_fill_wait_set",
             "_needs_rclpy_path", "_spin", "_shut_down"}


def test_installed_rclpy_has_the_internals_the_direct_executor_uses(ros_env):
    import re
    from importlib.metadata import version

    import rclpy
    from rclpy.event_handler import EventHandler
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node
    from rclpy.subscription import Subscription
    from rclpy.task import Future
    from std_msgs.msg import Int64

    from tests.support import ROOT
    used = set()
    for name in ("executor.py", "spin.py"):
        used |= set(re.findall(r"\.(_[A-Za-z]\w*)", (ROOT / "gear_dynamics_ros" / "nodes" / name).read_text()))
    unlisted = sorted(used - NOT_RCLPY - {attr for _, attr in RCLPY_INTERNALS})
    assert not unlisted, f"nodes/executor.py or spin.py uses {unlisted}: list each in RCLPY_INTERNALS (rclpy's) " \
                         "or NOT_RCLPY (the package's own)"

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_env["domain"])
    node = Node("internals_check", context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        sub = node.create_subscription(Int64, "internals_check", lambda m: None, 10)  # default event handlers
        guard = node.create_guard_condition(lambda: None)
        timer = node.create_timer(1.0, lambda: None)
        waitable = next(w for w in node.waitables if isinstance(w, EventHandler))
        wait_set = _rclpy.WaitSet(1, 1, 1, 0, 0, 0, context.handle)
        where = {"Executor": executor, "Node": node, "GuardCondition": guard, "Subscription": sub,
                 "Subscription.CallbackType": Subscription.CallbackType, "Waitable": waitable, "Future": Future,
                 "_rclpy": _rclpy, "_rclpy.WaitSet": wait_set, "subscription handle": sub.handle,
                 "timer handle": timer.handle, "service handle": next(iter(node.services)).handle,
                 "guard condition handle": guard.handle}
        missing = [f"{owner}.{attr}" for owner, attr in RCLPY_INTERNALS if not hasattr(where[owner], attr)]
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert not missing, (f"rclpy {version('ros-jazzy-rclpy')} has no {', '.join(missing)}: DirectExecutor "
                         "(nodes/executor.py) and release_handles (nodes/spin.py) rely on it; adapt them, or spin the "
                         "nodes on rclpy's SingleThreadedExecutor")
