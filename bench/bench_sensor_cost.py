"""What the physical outputs and accelerometers cost sim_node, measured in one process.

Two real sim_node instances (sensor_outputs false and true) in this process, each
advancing and publishing one 512-sample batch per call of its timer callback
(realtime off, so the wall clock does not gate it; no subscribers). The two are
timed alternately in many short rounds, so that changes in the shared machine's speed hit
both alike. The machine's load only ever adds time, so the figure is the ratio of the two
configurations' fastest rounds; the median of the round-by-round ratios is printed beside it.
The node-level figures over DDS are bench/bench_sim_node.py's. Last, the dimensionless
node's batch is timed after pauses of 0 to 9 ms, as the real-time node sleeps between
batches: the cold start that makes its compute share higher than back-to-back timing.

Run: .venv/bin/python bench/bench_sensor_cost.py [--batches 50] [--rounds 30]
"""

from __future__ import annotations

import argparse
import os
import random
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--batches", type=int, default=50, help="batches per timing")
    parser.add_argument("--rounds", type=int, default=30)
    args = parser.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from gear_dynamics_ros.nodes.sim_node import SimNode

    nodes, contexts = {}, []
    for flag in (False, True):
        context = Context()
        rclpy.init(context=context, domain_id=random.randint(1, 200))
        node = SimNode(context=context, parameter_overrides=[Parameter("sensor_outputs", value=flag)])
        node._realtime = False  # one nominal batch per call
        for _ in range(30):  # warm caches and kernels
            node._on_batch()
        nodes[flag], contexts = node, contexts + [context]
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(args.rounds):
        for flag, node in nodes.items():
            start = time.perf_counter()
            for _ in range(args.batches):
                node._on_batch()
            times[flag].append((time.perf_counter() - start) / args.batches * 1e3)
    extra = sorted(b / a - 1 for a, b in zip(times[False], times[True]))
    best = {flag: min(v) for flag, v in times.items()}
    print("# sim_node timer callback (advance + publish one 512-sample batch), one process, "
          f"{args.rounds} alternated rounds of {args.batches} batches")
    for flag, label in ((False, "dimensionless stream"), (True, "with physical outputs")):
        v = sorted(times[flag])
        print(f"ms per batch, {label}: fastest round {v[0]:.3f}, median {v[len(v) // 2]:.3f}, slowest {v[-1]:.3f}")
    print(f"physical outputs cost: {100 * (best[True] / best[False] - 1):.1f} % (fastest rounds); "
          f"round by round: median {100 * extra[len(extra) // 2]:.1f} %, "
          f"quartiles {100 * extra[len(extra) // 4]:.1f} % to {100 * extra[3 * len(extra) // 4]:.1f} %")
    # the real-time node idles between batches: what a pause before a batch does to its cost
    node = nodes[False]
    print("# the dimensionless node's batch after a pause (as in real time, where it sleeps between batches)")
    for pause in (0.0, 0.001, 0.004, 0.009):
        spent = []
        for _ in range(150):
            if pause:
                time.sleep(pause)
            start = time.perf_counter()
            node._on_batch()
            spent.append(time.perf_counter() - start)
        spent.sort()
        print(f"pause {1e3 * pause:.0f} ms before each batch: median {1e3 * spent[75]:.3f} ms, "
              f"fastest {1e3 * spent[0]:.3f} ms")
    for node, context in zip(nodes.values(), contexts):
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    main()
