"""The node programs' entry points: a signal that comes before a node is up ends it with one line, status 0.

Until a node's main installs its own handlers, Python answers SIGINT with a KeyboardInterrupt wherever the
start-up happens to be. Inside an import written in C that becomes something else: numpy's import of
``datetime`` turns it into an ImportError and a forty-line traceback. So each program first answers
SIGINT and SIGTERM with one line and exit status 0 (nothing is open yet, so nothing can be lost), and
only then imports its node. The handlers the node installs replace these ones.

``ros2 run`` starts the functions below (setup.py's console scripts); ``python -m
gear_dynamics_ros.nodes.<node>`` calls :func:`stop_quietly_during_start_up` at the top of that module.
This module imports only the standard library, so that it is in place within milliseconds.
"""

from __future__ import annotations

import importlib
import os
import signal


def stop_quietly_during_start_up(program: str) -> None:
    """Answer SIGINT and SIGTERM with one line on stderr and exit status 0, at once, until replaced."""

    def stop(signum: int, _frame: object) -> None:
        # os._exit, not an exception: an exception raised here can surface as an unrelated error of the
        # import it interrupts; os.write, not print: no buffer left behind
        os.write(2, f"[INFO] [{program}]: stopped by {signal.Signals(signum).name} during start-up\n".encode())
        os._exit(0)

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)


def _run(program: str) -> int:
    stop_quietly_during_start_up(program)
    return importlib.import_module(f"{__package__}.{program}").main()


def sim_node() -> int:
    return _run("sim_node")


def analysis_node() -> int:
    return _run("analysis_node")


def recorder_node() -> int:
    return _run("recorder_node")


def view_node() -> int:
    return _run("view_node")


def condition_node() -> int:
    return _run("condition_node")


def fleet_node() -> int:
    return _run("fleet_node")


def replay() -> int:
    return _run("replay")
