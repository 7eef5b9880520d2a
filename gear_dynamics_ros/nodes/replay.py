"""replay: republish an MCAP recording with its recorded timing, like ``ros2 bag play``.

    replay FILE.mcap [--rate R] [--loop] [--topics T ...] [--start-offset SECONDS]
                     [--clock [HZ]] [--qos-from-file] [--delay SECONDS]
                     [--wait-for-subscribers SECONDS] [--ros-args ...]

Works on any ROS 2 MCAP file (profile ros2, cdr messages), whoever wrote it, finalised or
truncated (what is readable is played and the rest reported). Messages are published
as recorded (the CDR bytes, not re-serialised) in file order, message k at
``start + (log_time_k - log_time_first) / rate`` of the wall clock (monotonic); a message
whose time has passed goes out at once.

QoS per topic: without ``--qos-from-file``, the reliability and durability the recorded
publisher offered (channel metadata ``offered_qos_profiles``), keep-last 100 (for a
transient-local topic the recorded depth); without that metadata, reliable, volatile,
keep-last 100. With ``--qos-from-file``, the whole recorded profile (history, depth,
deadline, lifespan, liveliness). Transient-local ("latched") topics stay latched, and
with ``--start-offset`` the last message of each such topic before the offset is
published at the start, so late state (e.g. a stream description) is not lost.

``--clock [HZ]``: publish /clock (rosgraph_msgs/Clock) at HZ (default 40), the recorded
log time at the current playback position. Types that are not installed are skipped
with a warning. SIGINT and SIGTERM end it cleanly (exit 0), as does the end of the file
unless ``--loop``; a file that cannot be played exits 2 with the reason, no traceback.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: a signal before the node is up ends it quietly (entry_points.py)
    from .entry_points import stop_quietly_during_start_up

    stop_quietly_during_start_up("replay")

import argparse
import contextlib
import math
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

NODE_NAME = "replay"
DEFAULT_DEPTH = 100
ACK_TIMEOUT_S = 2.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="replay", description="Republish an MCAP recording with its recorded timing.")
    p.add_argument("file", metavar="FILE.mcap")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (2: twice as fast)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until interrupted")
    p.add_argument("--topics", nargs="+", metavar="T", help="only these topics")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="SECONDS",
                   help="skip this much of the recording (log time) at the start")
    p.add_argument("--clock", type=float, nargs="?", const=40.0, default=None, metavar="HZ",
                   help="publish /clock at HZ (default 40) with the recorded time")
    p.add_argument("--qos-from-file", action="store_true",
                   help="use the whole recorded QoS profile (default: its reliability and durability)")
    p.add_argument("--delay", type=float, default=0.0, metavar="SECONDS",
                   help="wait this long after creating the publishers before playing")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="SECONDS",
                   help="wait up to this long until every topic has a subscriber before playing")
    return p


def _check(args: argparse.Namespace) -> str | None:
    if not (math.isfinite(args.rate) and args.rate > 0):
        return f"--rate {args.rate!r}: allowed: a finite number > 0"
    for name in ("start_offset", "delay", "wait_for_subscribers"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0):
            return f"--{name.replace('_', '-')} {value!r}: allowed: seconds >= 0"
    if args.clock is not None and not (math.isfinite(args.clock) and args.clock > 0):
        return f"--clock {args.clock!r}: allowed: a rate in Hz > 0"
    return None


def playback_qos(metadata: dict[str, str], whole_profile: bool) -> tuple[Any, str]:
    """(QoSProfile, where it came from) for a channel's metadata (see the module notes)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from ..recording.schemas import qos_profiles_from_yaml

    default = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEFAULT_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    try:
        profiles = qos_profiles_from_yaml(metadata.get("offered_qos_profiles", ""))
    except ValueError as err:
        return default, f"default (unreadable offered_qos_profiles: {err})"
    if not profiles:
        return default, "default (no offered_qos_profiles)"
    first = profiles[0]
    if whole_profile:
        return first, "recorded profile"
    reliable = all(p.reliability != ReliabilityPolicy.BEST_EFFORT for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    depth = DEFAULT_DEPTH
    if latched and first.history == HistoryPolicy.KEEP_LAST and first.depth > 0:
        depth = first.depth
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                     reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    return qos, "recorded reliability and durability"


class ReplayNode:
    """The ROS side: one publisher per played channel (and /clock); no timing here."""

    def __init__(self, context: Any, channels: list[Any], whole_profile: bool, clock: bool):
        import rclpy
        from rclpy.qos import DurabilityPolicy
        from rosgraph_msgs.msg import Clock

        from ..recording.reader import message_type

        self.node = rclpy.create_node(NODE_NAME, context=context)
        self.log = self.node.get_logger()
        self.channels = list(channels)  # the recording's channels being played
        self.publishers: dict[int, Any] = {}
        self.latched: set[int] = set()
        by_topic: dict[str, Any] = {}
        for info in channels:
            if info.topic in by_topic:  # several channels of one topic: one publisher
                self.publishers[info.id] = by_topic[info.topic]
                continue
            cls = message_type(info)
            qos, source = playback_qos(info.metadata, whole_profile)
            pub = self.node.create_publisher(cls, info.topic, qos)
            by_topic[info.topic] = pub
            self.publishers[info.id] = pub
            if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                self.latched.add(info.id)
            self.log.info(f"{info.topic} [{info.type_name}]: {qos.reliability.name.lower()}, "
                          f"{qos.durability.name.lower()}, depth {qos.depth} ({source})")
        self.clock_pub = self.node.create_publisher(Clock, "/clock", 10) if clock else None
        self._clock_cls = Clock

    def publish(self, channel_id: int, data: bytes) -> None:
        self.publishers[channel_id].publish(data)

    def publish_clock(self, log_time_ns: int) -> None:
        from builtin_interfaces.msg import Time

        sec, nsec = divmod(max(0, int(log_time_ns)), 1_000_000_000)
        self.clock_pub.publish(self._clock_cls(clock=Time(sec=min(sec, 2**31 - 1), nanosec=nsec)))

    def all_matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in set(self.publishers.values()))

    def wait_for_acks(self) -> None:
        from rclpy.duration import Duration

        for pub in set(self.publishers.values()):
            with contextlib.suppress(Exception):  # best effort publishers, or an rmw without the call
                pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))

    def destroy(self) -> None:
        self.node.destroy_node()


class Player:
    """Timing: plays a recording through a ReplayNode at a rate, from an offset, once or in a loop."""

    def __init__(self, recording: Any, ros: ReplayNode, topics: list[str] | None, rate: float,
                 start_offset_s: float, clock_hz: float | None, stopped: Callable[[], bool]):
        self.recording, self.ros, self.topics = recording, ros, topics
        self.rate, self.offset_ns = rate, round(start_offset_s * 1e9)
        self.clock_period = 1.0 / clock_hz if clock_hz else None
        self.stopped = stopped
        self.published = 0
        self.reports: list[Any] = []
        self.next_clock = 0.0  # monotonic time of the next /clock message

    def _wait_until(self, due: float, wall0: float, start_ns: int) -> bool:
        """Sleep until monotonic time due (publishing /clock meanwhile); False if stopped."""
        while True:
            now = time.monotonic()
            if self.stopped():
                return False
            # the clock's schedule lives across calls: one wait per played message, so a schedule made
            # per call would publish /clock once per message instead of at the chosen rate
            if self.clock_period is not None and now >= self.next_clock:
                self.ros.publish_clock(start_ns + int((now - wall0) * self.rate * 1e9))
                self.next_clock = now + self.clock_period
            remaining = due - now
            if remaining <= 0:
                return True
            step = min(remaining, 0.05)
            if self.clock_period is not None:
                step = min(step, max(0.0, self.next_clock - now))
            time.sleep(step)

    def play_once(self, first_ns: int) -> bool:
        """One pass; False if stopped."""
        from ..recording.reader import ReadReport

        report = ReadReport(str(self.recording.path))
        self.reports.append(report)
        start_ns = first_ns + self.offset_ns
        held: dict[int, bytes] = {}  # latched topics: last message before the start offset
        wall0: float | None = None
        for info, record in self.recording.iter_raw(self.topics, report):
            if info.id not in self.ros.publishers:
                continue
            if record.log_time < start_ns:
                if info.id in self.ros.latched:
                    held[info.id] = record.data
                if self.stopped():
                    return False
                continue
            if wall0 is None:
                wall0 = time.monotonic()
                for channel_id, data in held.items():
                    self.ros.publish(channel_id, data)
                    self.published += 1
                held.clear()
            if not self._wait_until(wall0 + (record.log_time - start_ns) / 1e9 / self.rate, wall0, start_ns):
                return False
            self.ros.publish(info.id, record.data)
            self.published += 1
        for channel_id, data in held.items():  # nothing after the offset: still hand out the latched state
            self.ros.publish(channel_id, data)
            self.published += 1
        return not self.stopped()


def _error(text: str) -> int:
    print(f"replay: error: {text}", file=sys.stderr)
    return 2


def _open(options: argparse.Namespace) -> tuple[Any, Any]:
    """(the recording, its scan of the wanted topics); RecordingError if unreadable, a warning if truncated."""
    from ..recording.errors import RecordingError
    from ..recording.reader import McapRecording

    recording = McapRecording(options.file)
    scan = recording.scan(options.topics)
    if scan.report.unreadable_bytes or not scan.report.finalised:
        print(f"replay: warning: {scan.report.describe()}; playing what is readable", file=sys.stderr)
    if not scan.channels:
        wanted = f" on {', '.join(options.topics)}" if options.topics else ""
        raise RecordingError(f"{options.file}: no readable messages{wanted}")
    return recording, scan


def _playable(scan: Any, file: str) -> list[Any]:
    """The scanned channels whose message types are installed (the others skipped, with a warning each)."""
    from ..recording.errors import RecordingError
    from ..recording.reader import message_type

    playable, skipped = [], []
    for info in scan.channels.values():
        try:
            message_type(info, file)
            playable.append(info)
        except RecordingError as err:
            skipped.append(err.problem)
    for text in skipped:
        print(f"replay: warning: skipping {text}", file=sys.stderr)
    if not playable:
        raise RecordingError(f"{file}: none of its topics can be played ({'; '.join(skipped)})")
    return playable


def _wait_before_playing(ros: ReplayNode, options: argparse.Namespace, stopped: Callable[[], bool]) -> None:
    """--wait-for-subscribers, then --delay (both end early on a signal)."""
    deadline = time.monotonic() + options.wait_for_subscribers
    while options.wait_for_subscribers and not ros.all_matched() and time.monotonic() < deadline:
        if stopped():
            return
        time.sleep(0.01)
    if options.wait_for_subscribers and not ros.all_matched():
        ros.log.warning(f"not every topic has a subscriber after {options.wait_for_subscribers:g} s; playing anyway")
    end = time.monotonic() + options.delay
    while time.monotonic() < end and not stopped():
        time.sleep(min(0.05, end - time.monotonic()))


def _play(recording: Any, scan: Any, ros: ReplayNode, options: argparse.Namespace,
          stopped: Callable[[], bool]) -> int:
    """Play (and loop) the playable channels; 0, or 2 for an offset beyond the end."""
    playable = ros.channels
    first_ns = min(scan.first_log_time[info.id] for info in playable)
    span = (max(scan.last_log_time[info.id] for info in playable) - first_ns) / 1e9
    if options.start_offset > span:
        return _error(f"--start-offset {options.start_offset:g} s is beyond the end of the recording "
                      f"({span:.3f} s of log time)")
    player = Player(recording, ros, options.topics, options.rate, options.start_offset, options.clock, stopped)
    ros.log.info(f"playing {options.file}: it holds {sum(scan.message_counts[i.id] for i in playable)} messages "
                 f"on {len(playable)} topics over {span:.3f} s; from {options.start_offset:g} s at rate "
                 f"{options.rate:g}" + (", looping" if options.loop else ""))
    start = time.monotonic()
    while not stopped():
        finished = player.play_once(first_ns)
        if not finished or not options.loop:
            break
    if not stopped():
        ros.wait_for_acks()
    ros.log.info(f"{'interrupted' if stopped() else 'done'}: published {player.published} messages in "
                 f"{time.monotonic() - start:.3f} s")
    return 0


def main(args: list[str] | None = None) -> int:
    """Play the file; returns the exit status (0 done or interrupted, 2 bad arguments or file)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from ..model.parameters import ParameterError
    from ..recording.errors import RecordingError
    from .parameter_gate import CommandLineParameters

    argv = list(sys.argv if args is None else ["replay", *args])
    try:  # a bad --params-file is one line here (rcl's own parser raises a traceback)
        CommandLineParameters.from_args(argv)
    except ParameterError as err:
        return _error(str(err))
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    problem = _check(options)
    if problem:
        return _error(problem)
    try:
        recording, scan = _open(options)
    except RecordingError as err:
        return _error(str(err))
    stop: dict[str, int | None] = {"signal": None}
    previous = {s: signal.signal(s, lambda signum, _frame: stop.update(signal=signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    ros = None
    try:
        rclpy.init(args=argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
        ros = ReplayNode(context, _playable(scan, options.file), options.qos_from_file, options.clock is not None)

        def stopped() -> bool:
            return stop["signal"] is not None or not context.ok()

        _wait_before_playing(ros, options, stopped)
        return 0 if stopped() else _play(recording, scan, ros, options, stopped)
    except KeyboardInterrupt:
        return 0
    except RecordingError as err:
        return _error(str(err))
    finally:
        if ros is not None:
            ros.destroy()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
